"""wheel_driver_node with real rclpy against emulated motor drivers on python-can's virtual bus."""

from __future__ import annotations

import time
import uuid

import can
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from stepclimb_ros.core.can_protocol import MotorProtocol, WheelCommand, default_ids
from stepclimb_ros.core.wheel_control import COMMANDER_HOLD, DriverState
from stepclimb_ros.nodes.wheel_driver_node import WheelDriverNode
from stepclimb_ros.sim.motor_emulator import EmulatedWheel, MotorDriverEmulator

pytestmark = pytest.mark.graph
WHEELS = [f"wheel_{i}" for i in range(1, 8)]
TARGET = 3.8  # rad/s: 0.25 m/s on 66 mm wheels


@pytest.fixture
def rig(ros, params_path):
    """A wheel driver, seven emulated motor drivers and a reference publisher on one virtual channel."""
    channel = f"test-{uuid.uuid4().hex[:8]}"
    protocol = MotorProtocol(
        params_path.parent / "stepclimb.dbc", default_ids(tuple(WHEELS), 0x100), default_ids(tuple(WHEELS), 0x180)
    )
    emulator_bus = can.Bus(interface="virtual", channel=channel)
    emulator = MotorDriverEmulator(emulator_bus, protocol, [EmulatedWheel(w) for w in WHEELS], watchdog=0.2)
    emulator.send_feedback_all()
    emulator.start(period=0.001)
    node = WheelDriverNode(
        parameter_overrides=[
            Parameter("can_interface", value="virtual"),
            Parameter("can_channel", value=channel),
            Parameter("control_rate", value=200.0),
            Parameter("reference_timeout", value=0.3),
            Parameter("feedback_timeout", value=0.1),
        ]
    )
    helper = Node("reference_node")  # the driver obeys its reference_source, reference_node
    publisher = helper.create_publisher(JointState, "wheel_reference", 10)
    states: list[JointState] = []
    diagnostics: list[DiagnosticArray] = []
    helper.create_subscription(JointState, "wheel_states", states.append, 10)
    helper.create_subscription(DiagnosticArray, "diagnostics", diagnostics.append, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(helper)

    class Rig:
        pass

    rig = Rig()
    rig.node, rig.emulator, rig.executor, rig.protocol, rig.channel = node, emulator, executor, protocol, channel
    rig.states, rig.diagnostics = states, diagnostics

    def publish(value: float) -> None:
        publisher.publish(JointState(name=WHEELS, velocity=[value] * len(WHEELS)))

    def spin_until(condition, timeout: float, what: str, value: float | None = None) -> float:
        start = time.monotonic()
        next_publish = start
        while time.monotonic() - start < timeout:
            if value is not None and time.monotonic() >= next_publish:
                publish(value)
                next_publish += 0.02
            executor.spin_once(timeout_sec=0.002)
            if condition():
                return time.monotonic() - start
        pytest.fail(
            f"timed out after {timeout} s waiting for {what}; driver state {node.core.state.value}: "
            f"{node.core.state_reason}"
        )

    rig.publish, rig.spin_until = publish, spin_until
    yield rig
    emulator.shutdown()
    executor.shutdown()
    node.destroy_node()
    helper.destroy_node()
    emulator_bus.shutdown()


def wait_for(condition, timeout: float, what: str) -> None:
    """Bounded wait without spinning (the emulator runs in its own thread)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.001)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


def error_reported(rig, text: str) -> bool:
    """An ERROR status whose message holds ``text`` on /diagnostics."""
    return any(
        status.level == DiagnosticStatus.ERROR and text in status.message
        for array in rig.diagnostics
        for status in array.status
    )


def all_stopped(emulator) -> bool:
    return all(not w.enabled and w.torque == 0.0 for w in emulator.wheels.values())


def all_at(emulator, target: float, band: float) -> bool:
    return all(abs(w.velocity - target) <= band for w in emulator.wheels.values())


def test_reference_in_emulated_wheels_reach_it(rig) -> None:
    assert rig.node.core.state is DriverState.WAITING
    start = time.monotonic()
    rig.spin_until(lambda: rig.node.core.state is DriverState.RUNNING, 5.0, "running", value=TARGET)
    rig.spin_until(
        lambda: all_at(rig.emulator, TARGET, 0.05 * TARGET), 5.0, "wheels within 5 % of omega_ref", value=TARGET
    )
    # Hold it there for 0.5 s: settled, not passing through.
    rig.spin_until(lambda: time.monotonic() - start > 1.5, 5.0, "hold", value=TARGET)
    assert all_at(rig.emulator, TARGET, 0.05 * TARGET)
    history = list(rig.emulator.wheels["wheel_4"].torque_history)
    assert history and max(abs(t) for _, t in history) <= 8.0
    # wheel_states: the measured velocity and, as effort, the torque that was commanded.
    rig.spin_until(lambda: len(rig.states) > 10, 2.0, "wheel_states", value=TARGET)
    last = rig.states[-1]
    assert list(last.name) == WHEELS and len(last.position) == len(last.velocity) == len(last.effort) == 7
    assert all(abs(v - TARGET) < 0.1 * TARGET for v in last.velocity)
    assert all(0.0 < e <= 8.0 for e in last.effort)


def test_reference_timeout_ramps_down_and_disables(rig) -> None:
    rig.spin_until(lambda: all_at(rig.emulator, TARGET, 0.1 * TARGET), 6.0, "wheels at speed", value=TARGET)
    rig.spin_until(lambda: rig.node.core.state is DriverState.WAITING, 3.0, "ramp finished and disabled")
    rig.spin_until(lambda: all_stopped(rig.emulator), 1.0, "emulated drivers disabled")


def test_a_silent_motor_driver_stops_every_wheel(rig) -> None:
    rig.spin_until(lambda: rig.node.core.state is DriverState.RUNNING, 5.0, "running", value=TARGET)
    rig.emulator.set_silent("wheel_3")
    rig.spin_until(lambda: rig.node.core.state is DriverState.FAULT, 3.0, "fault", value=TARGET)
    assert "wheel_3: feedback silent" in rig.node.core.state_reason
    rig.spin_until(
        lambda: all(w.torque == 0.0 for w in rig.emulator.wheels.values()), 1.0, "all torques zero", value=TARGET
    )
    rig.spin_until(lambda: error_reported(rig, "wheel_3"), 3.0, "ERROR on diagnostics naming wheel_3", value=TARGET)
    values = {kv.key: kv.value for kv in rig.diagnostics[-1].status[0].values}
    assert values["state"] == "fault" and "disabled" in values["wheel_3"] and float(values["loop_period_p50_ms"]) > 0


def test_a_second_commander_on_the_bus_stops_every_wheel_and_is_named(rig) -> None:
    """Another sender of wheel_3's command frames (a second wheel driver holding at zero, as this
    one does while it sees the other): every wheel zero and disabled, ERROR on diagnostics naming
    the frame; once it has been gone COMMANDER_HOLD (1 s), the references still coming start the
    wheels again (bound: the hold plus 3 s for the restart, the PID and a loaded machine)."""
    rig.spin_until(lambda: all_at(rig.emulator, TARGET, 0.2 * TARGET), 6.0, "wheels moving", value=TARGET)
    other = can.Bus(interface="virtual", channel=rig.channel)
    counter, last_sent = 0, 0.0

    def second_driver() -> None:
        nonlocal counter, last_sent
        counter = (counter + 1) % 16
        frame_id, data = rig.protocol.encode_command(WheelCommand("wheel_3", 0.0, False, counter))
        other.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        last_sent = time.monotonic()

    try:
        start = time.monotonic()
        while time.monotonic() - start < 0.5:
            second_driver()
            rig.spin_until(lambda: True, 1.0, "a spin", value=TARGET)
            time.sleep(0.005)
        assert rig.node.core.state is DriverState.FAULT
        assert "wheel_3's command frame (id 0x103) came from another sender" in rig.node.core.state_reason
        rig.spin_until(lambda: error_reported(rig, "another sender"), 3.0, "ERROR on diagnostics", value=TARGET)
        wait_for(lambda: all_stopped(rig.emulator), 1.0, "every wheel zero and disabled")
        assert int(rig.node.core.counters.foreign_commands) >= 10
    finally:
        other.shutdown()
    rig.spin_until(lambda: time.monotonic() - last_sent >= 0.8 * COMMANDER_HOLD, 3.0, "most of the hold", value=TARGET)
    assert rig.node.core.state is DriverState.FAULT and all_stopped(rig.emulator)
    rig.spin_until(
        lambda: all_at(rig.emulator, TARGET, 0.2 * TARGET), COMMANDER_HOLD + 3.0, "driving again", value=TARGET
    )


def test_garbage_frames_are_counted_not_fatal(rig) -> None:
    for _ in range(5):
        rig.emulator.send_garbage("wheel_2")
    rig.spin_until(lambda: rig.node.link.decode_errors >= 5, 3.0, "five rejected frames")
    assert rig.node.core.state is not DriverState.FAULT


def test_destroying_the_node_sends_zero_and_disable_before_the_bus_closes(rig) -> None:
    rig.spin_until(lambda: all_at(rig.emulator, TARGET, 0.2 * TARGET), 6.0, "wheels moving", value=TARGET)
    assert any(w.torque != 0.0 for w in rig.emulator.wheels.values())
    rig.node.destroy_node()
    assert rig.node.link.bus is None
    wait_for(lambda: all_stopped(rig.emulator), 1.0, "zero and disable at every emulated driver")


def test_an_exception_in_the_control_callback_sends_zero_and_the_node_goes_on(rig, monkeypatch) -> None:
    rig.spin_until(lambda: all_at(rig.emulator, TARGET, 0.2 * TARGET), 6.0, "wheels moving", value=TARGET)
    real_step = rig.node.core.step
    calls = {"n": 0}

    def broken(now: float):
        calls["n"] += 1
        if calls["n"] <= 3:
            raise RuntimeError("injected")
        return real_step(now)

    monkeypatch.setattr(rig.node.core, "step", broken)
    for _ in range(50):
        rig.executor.spin_once(timeout_sec=0.01)  # the exception does not escape the callback
    wait_for(lambda: all_stopped(rig.emulator), 1.0, "zero and disable at every emulated driver")
    assert (
        rig.node.core.state is DriverState.FAULT
        and "control step failed: RuntimeError: injected" in rig.node.core.state_reason
    )
    rig.spin_until(
        lambda: rig.node.core.state is DriverState.RUNNING, 5.0, "running again after a new reference", value=TARGET
    )


def test_send_failure_stops_commanding_and_reopens_with_backoff(rig, monkeypatch) -> None:
    rig.spin_until(lambda: rig.node.core.state is DriverState.RUNNING, 5.0, "running", value=TARGET)

    def fail(*args, **kwargs):
        raise can.CanOperationError("Network is down")

    monkeypatch.setattr(rig.node.link.bus, "send", fail)
    rig.spin_until(lambda: rig.node.link.bus is None, 2.0, "bus closed after the send error", value=TARGET)
    assert rig.node.core.state is DriverState.FAULT and "Network is down" in rig.node.link.error
    reopened = rig.spin_until(lambda: rig.node.link.bus is not None, 3.0, "bus reopened", value=TARGET)
    assert reopened >= 0.09  # the first back-off is 0.1 s, not a busy loop
    rig.spin_until(
        lambda: rig.node.core.state is DriverState.RUNNING, 5.0, "running again after a new reference", value=TARGET
    )


def test_gains_are_settable_in_range_and_refused_outside(rig) -> None:
    node = rig.node
    ok = node.set_parameters([Parameter("gains.wheel_1.kp", value=0.8)])[0]
    assert ok.successful and node.core._pids["wheel_1"].gains.kp == 0.8
    too_big = node.set_parameters([Parameter("gains.wheel_1.kp", value=80.0)])[0]
    assert not too_big.successful
    read_only = node.set_parameters([Parameter("can_channel", value="can1")])[0]
    assert not read_only.successful and "read-only" in read_only.reason


def test_unstamped_references_that_queued_while_the_node_stood_are_refused(rig) -> None:
    """A backlog of references without a stamp (this rig's publisher leaves the header empty), found
    after the node stood still longer than reference_timeout, is refused: the wheels stay off."""
    rig.spin_until(lambda: rig.node.core.state is DriverState.RUNNING, 5.0, "running", value=TARGET)
    rig.spin_until(lambda: rig.node.core.state is DriverState.WAITING, 3.0, "the reference timeout, disabled")
    rejected = rig.node.core.counters.references_rejected
    for _ in range(5):  # the subscription keeps 5 (CONTROL_SUBSCRIPTION_QOS)
        rig.publish(TARGET)
        time.sleep(0.02)
    time.sleep(0.5)  # the node does not spin: the references wait in its queue (reference_timeout 0.3 s here)
    rig.spin_until(
        lambda: rig.node.core.counters.references_rejected >= rejected + 5, 2.0, "the 5 queued references refused"
    )
    assert "stood still" in rig.node.core.counters.last_rejection, rig.node.core.counters.last_rejection
    assert rig.node.core.state is DriverState.WAITING, f"the backlog restarted the driver: {rig.node.core.state_reason}"
    rig.spin_until(
        lambda: rig.node.core.state is DriverState.RUNNING, 3.0, "running again on fresh references", value=TARGET
    )
