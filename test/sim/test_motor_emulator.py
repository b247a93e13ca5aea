"""The emulated motor driver follows config/PROTOCOL.md: enable, rolling counter, watchdog, fault reset."""

from __future__ import annotations

import uuid

import can
import pytest

from stepclimb_ros.core.can_protocol import MotorProtocol, WheelCommand, WheelFeedback, default_ids
from stepclimb_ros.sim.motor_emulator import EmulatedWheel, MotorDriverEmulator

WHEELS = ("wheel_1",)


@pytest.fixture
def setup(params_path):
    channel = f"emu-{uuid.uuid4().hex[:8]}"
    protocol = MotorProtocol(
        params_path.parent / "stepclimb.dbc", default_ids(WHEELS, 0x100), default_ids(WHEELS, 0x180)
    )
    with (
        can.Bus(interface="virtual", channel=channel) as driver_bus,
        can.Bus(interface="virtual", channel=channel) as computer,
    ):
        emulator = MotorDriverEmulator(driver_bus, protocol, [EmulatedWheel("wheel_1")], watchdog=0.015)
        yield emulator, computer, protocol


def send(computer, protocol, torque, enable, counter):
    frame_id, data = protocol.encode_command(WheelCommand("wheel_1", torque, enable, counter))
    computer.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))


def last_feedback(computer, protocol) -> WheelFeedback:
    feedback = None
    while (message := computer.recv(timeout=0.0)) is not None:
        decoded = protocol.decode(message.arbitration_id, bytes(message.data))
        if isinstance(decoded, WheelFeedback):
            feedback = decoded
    assert feedback is not None, "the emulator answers every valid command"
    return feedback


def test_enable_applies_torque_and_every_command_is_answered(setup) -> None:
    emulator, computer, protocol = setup
    send(computer, protocol, 2.0, True, 0)
    emulator.step(0.0)
    assert emulator.torque_of("wheel_1") == 2.0
    emulator.step(0.01)
    assert emulator.wheels["wheel_1"].velocity > 0.0
    assert last_feedback(computer, protocol).enabled


def test_watchdog_zeroes_torque_and_latches_until_a_disable_frame(setup) -> None:
    emulator, computer, protocol = setup
    send(computer, protocol, 2.0, True, 0)
    emulator.step(0.0)
    emulator.step(0.010)
    assert emulator.torque_of("wheel_1") == 2.0  # within 15 ms
    emulator.step(0.016)
    assert emulator.torque_of("wheel_1") == 0.0 and "watchdog" in emulator.wheels["wheel_1"].latched_faults
    send(computer, protocol, 2.0, True, 1)  # enabling again does not clear it
    emulator.step(0.017)
    assert emulator.torque_of("wheel_1") == 0.0 and "watchdog" in last_feedback(computer, protocol).faults
    send(computer, protocol, 0.0, False, 2)  # a disable frame resets it
    emulator.step(0.018)
    send(computer, protocol, 1.0, True, 3)
    emulator.step(0.019)
    assert emulator.torque_of("wheel_1") == 1.0 and not last_feedback(computer, protocol).faults


def test_a_frozen_counter_does_not_feed_the_watchdog(setup) -> None:
    emulator, computer, protocol = setup
    now = 0.0
    send(computer, protocol, 2.0, True, 5)
    emulator.step(now)
    for _ in range(10):  # the same frame again and again, as a hung sender's retransmission would
        now += 0.005
        send(computer, protocol, 2.0, True, 5)
        emulator.step(now)
    assert emulator.torque_of("wheel_1") == 0.0 and "watchdog" in emulator.wheels["wheel_1"].latched_faults


def test_injected_fault_keeps_the_stage_disabled(setup) -> None:
    emulator, computer, protocol = setup
    emulator.inject_fault("wheel_1", "overcurrent")
    send(computer, protocol, 2.0, True, 0)
    emulator.step(0.0)
    assert emulator.torque_of("wheel_1") == 0.0 and last_feedback(computer, protocol).faults == {"overcurrent"}


def test_injected_reply_delay_holds_the_feedback_back(setup) -> None:
    emulator, computer, protocol = setup
    emulator.wheels["wheel_1"].reply_delay = 0.010
    send(computer, protocol, 1.0, True, 0)
    emulator.step(0.0)
    assert computer.recv(timeout=0.0) is None  # not yet
    emulator.step(0.005)
    assert computer.recv(timeout=0.0) is None
    emulator.step(0.011)
    assert last_feedback(computer, protocol).enabled


def test_the_drives_bus_hands_its_frame_to_the_first_receiver_and_a_copy_to_each_other() -> None:
    """sim.session.DrivesBus: the virtual channel's behaviour without the copy nobody needs (the
    emulator never touches a frame it sent): each receiver gets the frame once, with python-can's
    receive fields, none shares another's object, the sender hears nothing of its own."""
    from stepclimb_ros.sim.session import DrivesBus

    channel = f"drives-{uuid.uuid4().hex[:8]}"
    with (
        DrivesBus(channel=channel) as drives,
        can.Bus(interface="virtual", channel=channel) as driver,
        can.Bus(interface="virtual", channel=channel) as tool,
    ):
        frame = can.Message(arbitration_id=0x181, data=b"\x01\x02\x03", is_extended_id=False)
        drives.send(frame)
        first, second = driver.recv(timeout=1.0), tool.recv(timeout=1.0)
        assert first is not None and second is not None, "a receiver got nothing"
        assert first is frame and second is not frame and second.equals(frame)
        for received in (first, second):
            assert received.is_rx and received.channel == channel and received.timestamp > 0
        assert drives.recv(timeout=0.0) is None and driver.recv(timeout=0.0) is None
    with pytest.raises(can.CanOperationError, match="closed bus"):
        drives.send(frame)


def test_the_drives_bus_polled_with_no_timeout_gives_each_frame_once_in_order_and_honours_filters() -> None:
    """DrivesBus.recv(timeout=0.0), the emulator's poll each physics step, takes the next frame
    straight off the queue: the same frames, in order, as python-can's receive gives, None when
    none waits; with filters set (or a timeout) it is python-can's receive; closed, it raises."""
    from stepclimb_ros.sim.session import DrivesBus

    channel = f"drives-{uuid.uuid4().hex[:8]}"
    with DrivesBus(channel=channel) as drives, can.Bus(interface="virtual", channel=channel) as driver:
        assert drives.recv(timeout=0.0) is None
        frames = [can.Message(arbitration_id=0x201 + i, data=bytes([i]), is_extended_id=False) for i in range(3)]
        for frame in frames:
            driver.send(frame)
        received = [drives.recv(timeout=0.0) for _ in frames]
        assert [m.arbitration_id for m in received if m is not None] == [0x201, 0x202, 0x203]
        assert all(m is not None and m.is_rx and m.channel == channel for m in received)
        assert drives.recv(timeout=0.0) is None
        drives.set_filters([{"can_id": 0x202, "can_mask": 0x7FF}])
        for frame in frames:
            driver.send(frame)
        polled = [drives.recv(timeout=0.0) for _ in frames]  # python-can's: None for a frame filtered out
        assert [m.arbitration_id for m in polled if m is not None] == [0x202], polled
    with pytest.raises(can.CanOperationError, match="closed bus"):
        drives.recv(timeout=0.0)
