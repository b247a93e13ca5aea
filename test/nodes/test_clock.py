"""Nodes on a simulated clock (use_sim_time): when /clock stops, the wheels are held at zero and
/diagnostics says so, within the watchdog's timeout and a margin of wall time; when it moves
again, the nodes run again."""

from __future__ import annotations

import time
import uuid

import can
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from stepclimb_ros.core.can_protocol import MotorProtocol, default_ids
from stepclimb_ros.nodes.clock import CLOCK_CHECK_PERIOD, CLOCK_TIMEOUT
from stepclimb_ros.nodes.reference_node import ReferenceNode
from stepclimb_ros.nodes.wheel_driver_node import WheelDriverNode
from stepclimb_ros.sim.motor_emulator import EmulatedWheel, MotorDriverEmulator

pytestmark = pytest.mark.graph
WHEELS = [f"wheel_{i}" for i in range(1, 8)]
JOINTS = ["front_pitch", "front_roll", "rear_pitch", "rear_roll"]
REPORT_BOUND = CLOCK_TIMEOUT + CLOCK_CHECK_PERIOD + 0.5
"""s of wall time from the last /clock to zero torque at the drives: the watchdog's timeout, one
check period, and 0.5 s for a late check and the frames on a loaded 2-core machine (with the 0.6 s
timeout then, 0.63-0.80 s beside a CPU burner, the check 0.03-0.1 s late)."""
SIM_TIME = [Parameter("use_sim_time", value=True)]
INPUT_PERIOD = 0.02
"""s of wall time between two /clock messages and two rounds of inputs: 50 Hz, well inside the
wheel driver's 0.25 s reference timeout and the reference node's input timeouts."""


class ClockedRig:
    """The test's node: it publishes /clock (simulated time = wall time since start while ``running``),
    commands and references, and collects what comes back."""

    def __init__(self, *nodes: Node) -> None:
        self.node = Node("clock_test")
        self.clock = self.node.create_publisher(Clock, "/clock", 10)
        self.references = self.node.create_publisher(JointState, "wheel_reference", 10)
        self.cmd_vel = self.node.create_publisher(Twist, "cmd_vel", 10)
        self.joint_states = self.node.create_publisher(JointState, "joint_states", 10)
        self.diagnostics: list[DiagnosticArray] = []
        self.received: list[tuple[float, JointState]] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 100)
        self.node.create_subscription(
            JointState, "wheel_reference", lambda m: self.received.append((time.monotonic(), m)), 100
        )
        self.executor = SingleThreadedExecutor()
        for node in (self.node, *nodes):
            self.executor.add_node(node)
        self.running = True
        self.sim_time = 0.0
        self._last_wall = time.monotonic()

    def tick(self) -> None:
        """Advance and publish the clock (while running), and the inputs the nodes need."""
        wall = time.monotonic()
        if self.running:
            self.sim_time += wall - self._last_wall
            message = Clock()
            nanoseconds = round(self.sim_time * 1e9)
            message.clock.sec, message.clock.nanosec = divmod(nanoseconds, 1_000_000_000)
            self.clock.publish(message)
        self._last_wall = wall

    def spin_until(self, condition, timeout: float, what: str, every=None) -> float:
        """Spin until ``condition()``; the clock and ``every()`` go out every ``INPUT_PERIOD`` s of
        wall time, not on every spin: ``spin_once`` runs one callback, and publishing on each spin
        queued callbacks faster than they ran, so on a loaded machine the nodes' own timers
        (the clock watchdog's among them) waited behind a growing backlog."""
        start = due = time.monotonic()
        while (wall := time.monotonic()) - start < timeout:
            if wall >= due:
                due = wall + INPUT_PERIOD
                self.tick()
                if every is not None:
                    every()
            self.executor.spin_once(timeout_sec=0.005)
            if condition():
                return time.monotonic() - start
        pytest.fail(f"timed out after {timeout} s of wall time waiting for {what}")

    def latest(self, name: str) -> DiagnosticStatus | None:
        found = [s for a in self.diagnostics for s in a.status if s.name == name]
        return found[-1] if found else None

    def destroy(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def _zero_since(wheel: EmulatedWheel, after: float) -> float:
    """The drive's time of the first zero torque after ``after`` that no non-zero torque followed."""
    since = None
    for when, torque in wheel.torque_history:
        if when < after:
            continue
        if torque == 0.0:
            since = when if since is None else since
        else:
            since = None
    if since is None:
        pytest.fail(f"{wheel.name}: no zero torque after the clock stopped")
    return since


def _stopped(status: DiagnosticStatus | None) -> bool:
    return status is not None and status.level == DiagnosticStatus.ERROR and "simulated clock stopped" in status.message


def test_the_wheel_driver_holds_zero_while_the_clock_stands_and_runs_again_after(ros, params_path) -> None:
    channel = f"clock-{uuid.uuid4().hex[:8]}"
    protocol = MotorProtocol(
        params_path.parent / "stepclimb.dbc", default_ids(tuple(WHEELS), 0x100), default_ids(tuple(WHEELS), 0x180)
    )
    bus = can.Bus(interface="virtual", channel=channel)
    # The drives' own watchdog far beyond the test: what stops the wheels must be the node itself.
    emulator = MotorDriverEmulator(bus, protocol, [EmulatedWheel(w) for w in WHEELS], watchdog=30.0)
    emulator.send_feedback_all()
    emulator.start(period=0.001)
    driver = WheelDriverNode(
        parameter_overrides=[
            *SIM_TIME,
            Parameter("can_interface", value="virtual"),
            Parameter("can_channel", value=channel),
            Parameter("reference_source", value="clock_test"),
        ]
    )
    rig = ClockedRig(driver)

    def reference() -> None:
        message = JointState(name=WHEELS, velocity=[3.0] * len(WHEELS))
        message.header.stamp = driver.get_clock().now().to_msg()
        rig.references.publish(message)

    def driving() -> bool:
        return all(emulator.wheels[w].enabled and emulator.wheels[w].torque != 0.0 for w in WHEELS)

    try:
        rig.spin_until(driving, 15.0, "the drives enabled and driven", every=reference)
        rig.running = False
        stalled = time.monotonic()
        rig.spin_until(
            lambda: (
                not any(emulator.wheels[w].enabled or emulator.wheels[w].torque for w in WHEELS)
                and _stopped(rig.latest("wheel_driver_node: wheels"))
            ),
            REPORT_BOUND + 2.0,
            "zero torque, disabled drives and the ERROR",
            every=reference,
        )
        # Timed where it happened, by the drives' own clock, not when this loop next looked: the
        # test's single executor also runs the driver, so its own lag is not the node's.
        took = max(_zero_since(emulator.wheels[w], stalled) for w in WHEELS) - stalled
        assert took <= REPORT_BOUND, (
            f"the drives at zero {took:.2f} s after the clock stopped (bound {REPORT_BOUND:.2f} s)"
        )
        assert not any("watchdog" in emulator.wheels[w].latched_faults for w in WHEELS), (
            "the drives' watchdog stopped them, not the node"
        )
        rig.spin_until(
            lambda: time.monotonic() - stalled > took + 1.0,
            3.0,
            "the wheels held while the clock stands",
            every=reference,
        )
        assert not any(emulator.wheels[w].enabled for w in WHEELS), "a wheel was enabled while the clock stood"
        rig.running = True
        rig.spin_until(driving, 3.0, "the drives driven again once the clock moves", every=reference)
        rig.spin_until(
            lambda: (s := rig.latest("wheel_driver_node: wheels")) is not None and not _stopped(s),
            3.0,
            "the ERROR cleared",
            every=reference,
        )
    finally:
        rig.destroy()
        driver.destroy_node()
        emulator.shutdown()
        bus.shutdown()


def test_the_reference_node_publishes_zero_while_no_clock_has_ever_come(ros) -> None:
    """use_sim_time:=true and no /clock at all: zero references, and the ERROR within the bound."""
    reference = ReferenceNode(parameter_overrides=[*SIM_TIME, Parameter("joint_state_source", value="clock_test")])
    rig = ClockedRig(reference)
    rig.running = False

    def inputs() -> None:
        twist = Twist()
        twist.linear.x = 0.2
        rig.cmd_vel.publish(twist)
        rig.joint_states.publish(JointState(name=JOINTS, position=[0.0] * 4, velocity=[0.0] * 4))

    start = time.monotonic()
    try:
        took = rig.spin_until(
            lambda: _stopped(rig.latest("reference_node: reference")), REPORT_BOUND + 2.0, "the ERROR", every=inputs
        )
        assert took <= REPORT_BOUND, f"reported {took:.2f} s after start (bound {REPORT_BOUND:.2f} s)"
        rig.spin_until(
            lambda: time.monotonic() - start > REPORT_BOUND,
            REPORT_BOUND + 1.0,
            "zero references meanwhile",
            every=inputs,
        )
        assert rig.received and not any(any(m.velocity) for _, m in rig.received), (
            "a non-zero reference without a clock"
        )
    finally:
        rig.destroy()
        reference.destroy_node()


def test_use_sim_time_cannot_change_under_a_running_node(ros) -> None:
    reference = ReferenceNode()
    try:
        result = reference.set_parameters([Parameter("use_sim_time", value=True)])[0]
        assert not result.successful and "restart" in result.reason
        assert reference.get_parameter("use_sim_time").value is False
    finally:
        reference.destroy_node()


class _FakeTime:
    def __init__(self) -> None:
        self.nanoseconds = 0

    def now(self) -> _FakeTime:
        return self


class _FakeTimer:
    """rcl's rules: a reset sets the next call one period from now; a period change alone does not
    move it."""

    def __init__(self, clock: _FakeTime) -> None:
        self.clock, self.resets, self.timer_period_ns = clock, 0, 0
        self.next_call_ns: int | None = None

    def reset(self) -> None:
        self.resets += 1
        self.next_call_ns = self.clock.nanoseconds + self.timer_period_ns


class _FakeNode:
    def __init__(self) -> None:
        self.clock = _FakeTime()
        self.timer = _FakeTimer(self.clock)

    def get_clock(self) -> _FakeTime:
        return self.clock

    def create_timer(self, period, callback) -> _FakeTimer:
        return self.timer


def test_a_period_timer_skips_a_call_before_its_tick_and_rearms_for_it() -> None:
    """What EventsExecutor did on a slow simulated clock: a second call at 3.005 s (the 3.010 s
    tick's, early). It is skipped and the timer re-armed; the calls on the ticks run."""
    from stepclimb_ros.nodes.clock import PeriodTimer

    node, ran = _FakeNode(), []
    timer = PeriodTimer(node, 0.005, lambda: ran.append(node.clock.nanoseconds))  # type: ignore[arg-type]
    for tick in (3_000_000_000, 3_005_000_000, 3_005_000_000, 3_010_000_000, 3_015_000_000):
        node.clock.nanoseconds = tick
        timer._fire()
    assert ran == [3_000_000_000, 3_005_000_000, 3_010_000_000, 3_015_000_000]
    assert timer.early_calls == 1 and node.timer.resets == 1
    assert node.timer.next_call_ns == 3_010_000_000 and node.timer.timer_period_ns == 5_000_000
    node.clock.nanoseconds = 5_000_000  # a clock gone back (a simulator restarted): it runs
    timer._fire()
    assert ran[-1] == 5_000_000 and timer.early_calls == 1


def test_a_period_timer_longer_than_the_clock_step_is_rearmed_for_its_own_tick() -> None:
    """With every node in one executor, the joint-state node's 10 ms poll was called at 3.005 s
    (the clock steps by 5 ms) for its 3.010 s tick: it had run at 3.000 s, half a period before,
    and so ran off its grid. A call that reaches no new tick is early; the re-armed call comes at
    3.010 s (one period from the early call would be 3.015 s, off the grid again)."""
    from stepclimb_ros.nodes.clock import PeriodTimer

    node, ran = _FakeNode(), []
    timer = PeriodTimer(node, 0.010, lambda: ran.append(node.clock.nanoseconds))  # type: ignore[arg-type]
    node.clock.nanoseconds = 3_000_000_000
    timer._fire()
    node.clock.nanoseconds = 3_005_000_000
    timer._fire()
    assert ran == [3_000_000_000] and timer.early_calls == 1
    assert node.timer.next_call_ns == 3_010_000_000 and node.timer.timer_period_ns == 10_000_000
    for tick in (3_010_000_000, 3_020_000_000):
        node.clock.nanoseconds = tick
        timer._fire()
    assert ran == [3_000_000_000, 3_010_000_000, 3_020_000_000] and timer.early_calls == 1
