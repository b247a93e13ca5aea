"""The one CAN link both CAN nodes use, on python-can's virtual interface: traffic, counters,
reopening with back-off, and a close that is idempotent and missed loudly."""

from __future__ import annotations

import gc
import time
import uuid

import can
import pytest

from stepclimb_ros.core.can_protocol import MotorProtocol, WheelCommand, WheelFeedback, default_ids
from stepclimb_ros.nodes.can_io import BACKOFF_MAX, BACKOFF_START, CanLink

WHEELS = ("wheel_1", "wheel_2")


@pytest.fixture
def protocol(params_path):
    return MotorProtocol(params_path.parent / "stepclimb.dbc", default_ids(WHEELS, 0x100), default_ids(WHEELS, 0x180))


def _wait_for(link: CanLink, protocol: MotorProtocol, count: int) -> list:
    received: list = []
    deadline = time.monotonic() + 2.0
    while len(received) < count and time.monotonic() < deadline:
        received += link.poll(protocol)
        time.sleep(0.005)
    return received


def test_traffic_and_counters_on_a_virtual_bus(protocol) -> None:
    channel = f"link-{uuid.uuid4().hex[:8]}"
    with CanLink("virtual", channel) as link, can.Bus(interface="virtual", channel=channel) as drives:
        assert link.is_open and link.error == ""
        assert link.send(*protocol.encode_command(WheelCommand("wheel_1", 1.5, True, 3)))
        sent = drives.recv(timeout=1.0)
        assert sent is not None and sent.arbitration_id == 0x101 and link.frames_sent == 1
        frame_id, data = protocol.encode_feedback(WheelFeedback("wheel_2", 2.0, 1.0, True, frozenset(), 4))
        drives.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        drives.send(
            can.Message(arbitration_id=frame_id, data=b"\x01", is_extended_id=False)
        )  # too short: counted, skipped
        received = _wait_for(link, protocol, 1)
        assert [decoded.wheel for _, decoded in received] == ["wheel_2"]
        time.sleep(0.05)
        link.poll(protocol)
        assert link.decode_errors == 1 and "data bytes" in link.last_decode_error
        assert link.health()["bus"] == f"virtual:{channel} open"


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_a_missing_bus_is_retried_with_doubling_backoff_and_reported(protocol) -> None:
    clock = FakeClock()
    lost: list[tuple[str, float]] = []
    restored: list[bool] = []
    link = CanLink(
        "no_such_interface",
        "can9",
        on_lost=lambda reason, retry: lost.append((reason, retry)),
        on_restored=lambda: restored.append(True),
        clock=clock,
    )
    try:
        assert not link.is_open and "cannot open no_such_interface:can9" in link.error
        assert lost[0][1] == BACKOFF_START
        for _ in range(8):
            clock.now = link.reopen_at
            assert link.poll(protocol) == []
        retries = [retry for _, retry in lost]
        assert retries[:4] == [0.1, 0.2, 0.4, 0.8] and max(retries) == BACKOFF_MAX and not restored
        assert link.failures == len(lost) and link.health()["bus"].startswith(
            "no_such_interface:can9 down (cannot open"
        )
        before = len(lost)
        clock.now = link.reopen_at - 0.01
        link.poll(protocol)
        assert len(lost) == before  # not before the back-off
    finally:
        link.shutdown()


def test_a_send_failure_closes_the_bus_and_it_comes_back(protocol, monkeypatch) -> None:
    clock = FakeClock()
    events: list[str] = []
    with CanLink(
        "virtual",
        f"link-{uuid.uuid4().hex[:8]}",
        on_lost=lambda r, _: events.append(r),
        on_restored=lambda: events.append("up"),
        clock=clock,
    ) as link:
        assert events == ["up"]

        def fail(*args: object, **kwargs: object) -> None:
            raise can.CanOperationError("Network is down")

        monkeypatch.setattr(link.bus, "send", fail)
        assert not link.send(0x101, b"\x00" * 4)
        assert not link.is_open and link.send_errors == 1 and "Network is down" in events[-1]
        clock.now = link.reopen_at
        link.poll(protocol)
        assert link.is_open and events[-1] == "up" and link.backoff == BACKOFF_START


def test_close_is_idempotent_and_a_link_left_open_warns() -> None:
    link = CanLink("virtual", f"link-{uuid.uuid4().hex[:8]}")
    link.shutdown()
    link.shutdown()
    assert not link.is_open
    forgotten = CanLink("virtual", f"link-{uuid.uuid4().hex[:8]}")
    with pytest.warns(ResourceWarning, match="was not shut down"):
        del forgotten
        gc.collect()


def test_an_arrival_is_signalled_for_the_chosen_frames_and_a_failing_signal_stops_alone(protocol, monkeypatch) -> None:
    """``notify_arrival``: the callback runs (on the Notifier's thread) once each chosen frame is
    queued, not for other frames; one that raises is named in ``arrival_error`` and not called
    again, and the Notifier goes on queueing; a reopened bus signals again."""
    clock = FakeClock()
    channel = f"link-{uuid.uuid4().hex[:8]}"
    calls: list[int] = []
    with CanLink("virtual", channel, clock=clock) as link, can.Bus(interface="virtual", channel=channel) as board:
        sensor = min(protocol.sensor_ids)
        link.notify_arrival(protocol.sensor_ids, lambda: calls.append(len(link._listener.frames)))
        board.send(can.Message(arbitration_id=0x181, data=b"\x00" * 8, is_extended_id=False))  # a wheel's feedback
        board.send(can.Message(arbitration_id=sensor, data=b"\x00" * 8, is_extended_id=False))
        deadline = time.monotonic() + 2.0
        while not calls and time.monotonic() < deadline:
            time.sleep(0.005)
        assert calls == [2]  # once, for the sensor frame, after it was queued behind the other

        def broken() -> None:
            raise RuntimeError("guard condition gone")

        link.notify_arrival(protocol.sensor_ids, broken)
        for _ in range(2):
            board.send(can.Message(arbitration_id=sensor, data=b"\x00" * 8, is_extended_id=False))
        deadline = time.monotonic() + 2.0
        while len(link._listener.frames) < 4 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert len(link._listener.frames) == 4  # the Notifier still runs
        assert link.arrival_error == "RuntimeError: guard condition gone"
        link.notify_arrival(protocol.sensor_ids, lambda: calls.append(-1))

        def fail(*args: object, **kwargs: object) -> None:
            raise can.CanOperationError("Network is down")

        monkeypatch.setattr(link.bus, "send", fail)
        assert not link.send(0x101, b"\x00" * 4)  # the bus goes down, and is reopened
        clock.now = link.reopen_at
        link.poll(protocol)
        board.send(can.Message(arbitration_id=sensor, data=b"\x00" * 8, is_extended_id=False))
        deadline = time.monotonic() + 2.0
        while calls[-1] != -1 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert calls[-1] == -1 and link.arrival_error == "RuntimeError: guard condition gone"
