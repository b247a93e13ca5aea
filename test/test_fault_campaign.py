"""The fault campaign: hostile inputs against the running graph, counted (issue 12).

Three groups, each one test that tries every case and fails at the end if any did not hold; the
counts (tried, held, the worst measured time to zero) are printed at the end of the run:

* **The simulated graph** (``stepclimb-bringup --sim`` in its own process; the vehicle stands on a
  flat floor or drives at 5 cm/s): ``cmd_vel`` that is NaN, inf, huge, tiny, of the wrong type, a
  1 kHz flood, silence; ``joint_states`` and ``wheel_reference`` from a foreign node (NaN, out of
  range, duplicates, mismatched lengths, absurd rates, old, future and backwards stamps); every
  declared parameter set out of range, to the wrong type, to NaN, read-only ones at all, and
  contradictory settings; strangers on ``imu``, ``wheel_states`` and ``odom`` (a tilted IMU,
  spinning wheels at standstill, an odometry that would steer); SIGTERM at the end. What the
  motors were told is read from ``wheel_states`` (``effort`` is the torque the driver commanded).
* **The drives in their own process** (the emulator on a CAN bus across processes, the wheel
  driver in another, its references from a third): a drive gone silent, a fault bit, garbage
  frames, the bus gone and back, SIGSTOP/SIGCONT with stale references queued, the driver starved
  (stopped 30 ms in every 50) while driving and when its references stop, the reference node
  killed, SIGINT. What the motors were told is the emulator's own log of applied torque, and every
  command frame on the bus is decoded: nothing non-finite, nothing beyond the torque limit.
* **Files and arguments**: params files and command lines that must exit 2 with one line.
"""

from __future__ import annotations

import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, cast

import can
import pytest
import rclpy
from bag_tools import bag_velocities, write_numbered_references
from campaign import Campaign
from can_processes import BIN, WHEELS, CanServer, Emulator
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from graph_tools import (
    call_service,
    signal_and_wait,
    sim_seconds,
    spin_sim,
    spin_sim_until,
    spin_until,
    statuses,
    value,
)
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter as NodeParameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from stepclimb_ros.core.can_protocol import MotorProtocol, WheelCommand, default_ids

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.publisher import Publisher

pytestmark = [pytest.mark.graph, pytest.mark.timeout(420)]
JOINTS = ["front_pitch", "front_roll", "rear_pitch", "rear_roll"]
MAX_WHEEL_SPEED = 25.0  # rad/s: wheel_driver_node's max_wheel_speed default
TORQUE_LIMIT = 8.0  # N m: the PID's torque_limit default
STANDSTILL_TORQUE = 1.0
"""N m: the most a wheel may be told while the vehicle is meant to stand still (the issue saw 8)."""
REFERENCE_STOP_BOUND = 0.15
"""s from a refused joint_states to an all-zero wheel_reference: the next input or timer step."""
CMD_VEL_TIMEOUT = 0.5  # s: reference_node's default
TELEOP_ALLOWANCE = 0.5
"""s of simulated time for the teleop's last command to reach reference_node. The teleop is outside
the lockstep: its messages take whatever wall time DDS and the node's executor take while the
simulation runs on (runs measured 525-545 ms to zero, one 1000 ms in a fresh clone)."""
DRIVING_HOLD = 0.2
"""s of simulated time every reference must have been moving for the vehicle to count as driving."""
DRIVING_TIMEOUT = 2.0 * TELEOP_ALLOWANCE + DRIVING_HOLD + 2.0
"""s of simulated time from setting ``vx`` to a moving wheel_reference: the teleop's command reaching
reference_node (the once-measured 1000 ms, twice TELEOP_ALLOWANCE), one 10 ms control period and the
hold, with 2 s of margin for a loaded machine. A fixed 1 s window instead failed once, after the
parameter faults in a fresh clone run beside two CPU-bound jobs (no moving reference in it); it was
not reproduced alone or beside 1, 2 and 4 CPU burners."""
STANDSTILL_SPEED = 0.2
"""rad/s: every wheel slower than this on wheel_states is a vehicle standing still."""
STANDSTILL_HOLD = 0.2
"""s of simulated time the wheels must stay below STANDSTILL_SPEED."""
STANDSTILL_TIMEOUT = MAX_WHEEL_SPEED / 20.0 + 2.0
"""s of simulated time to come to rest: the longest ramp (max_wheel_speed at the default
stop_deceleration of 20 rad/s^2, 1.25 s) plus 2 s for the vehicle to settle."""


class Monitor:
    """The campaign's node: what the graph says, with receive times, and the hostile publishers.
    Every node here runs on the simulated clock (use_sim_time), as the graph does: receive times,
    stamps, waits and bounds are simulated seconds, whatever the machine's speed."""

    def __init__(self) -> None:
        sim_time = [NodeParameter("use_sim_time", value=True)]
        self.node = Node("campaign_monitor", parameter_overrides=sim_time)
        self.teleop = Node("teleop", parameter_overrides=sim_time)
        self.intruder = Node("intruder", parameter_overrides=sim_time)
        self.executor = SingleThreadedExecutor()
        for node in (self.node, self.teleop, self.intruder):
            self.executor.add_node(node)
        self.references: list[tuple[float, JointState]] = []
        self.wheel_states: list[tuple[float, JointState]] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.node.create_subscription(
            JointState, "wheel_reference", lambda m: self.references.append((self.now(), m)), 1000
        )
        self.node.create_subscription(
            JointState, "wheel_states", lambda m: self.wheel_states.append((self.now(), m)), 1000
        )
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 100)
        self.cmd_vel = self.teleop.create_publisher(Twist, "cmd_vel", 10)
        self.foreign_joints: Publisher | None = None
        """Made by the joint_states group: while it exists, reference_node holds every reference at zero."""
        self.foreign_references: Publisher | None = None
        """Made by the wheel_reference group: while it exists, the wheel driver holds every wheel."""
        self.vx = 0.0

    def destroy(self) -> None:
        for node in (self.node, self.teleop, self.intruder):
            node.destroy_node()

    def drive(self) -> None:
        twist = Twist()
        twist.linear.x = self.vx
        self.cmd_vel.publish(twist)

    def wait_matched(self, publisher: Publisher) -> None:
        """Until a new publisher has matched the graph's subscription: a message sent before
        discovery matched it is lost (volatile), and a case would wait for its refusal in vain."""

        def matched() -> bool:
            known = self.node.count_subscribers(publisher.topic_name)
            return known > 0 and publisher.get_subscription_count() >= known

        spin_until(
            self.executor,
            matched,
            10.0,
            f"{publisher.topic_name} matched by every subscriber",
            every=self.drive,
            period=0.02,
        )

    def wait_delivered(self, publisher: Publisher, probe: Callable[[], JointState], status_name: str, key: str) -> None:
        """Until a ``probe()`` sent on a new publisher has been counted under ``key`` in the status
        ``status_name``: then the graph's subscription has matched the publisher too. Matching is
        one-sided in DDS: :meth:`wait_matched` sees the writer match the reader, but the reader may
        not know the writer yet, and a best-effort reader drops what an unknown writer sends (a
        fresh clone lost the campaign's first single message that way, once in eight runs). The
        probe is made and sent every 0.1 s of simulated time (fresh stamps), once the writer's side
        has matched; the cases after it send theirs without retrying."""
        self.wait_matched(publisher)
        before = counter(self.status(status_name), key)

        def send() -> None:
            publisher.publish(probe())
            self.drive()

        spin_sim_until(
            self.executor,
            self.node,
            lambda: (status := self.status(status_name)) is not None and counter(status, key) > before,
            10.0,
            f"a probe on {publisher.topic_name} counted as {key}",
            every=send,
            period=0.1,
        )
        self.spin(1.2)  # one more status (1 Hz): every probe in flight is counted before the cases' "before"

    def now(self) -> float:
        """Simulated time (s)."""
        return sim_seconds(self.node)

    def spin(self, seconds: float) -> float:
        """Spin for ``seconds`` of simulated time, commanding ``vx`` at 50 Hz; returns when it started."""
        return spin_sim(self.executor, self.node, seconds, every=self.drive)

    def held(self, records: list, since: float, hold: float) -> list | None:
        """The messages of ``records`` received in the last ``hold`` s, or None while those received
        from ``since`` on do not yet reach back ``hold`` s."""
        now = self.now()
        received = [(t, m) for t, m in records if t >= since]
        if not received or received[0][0] > now - hold:
            return None
        return [m for t, m in received if t >= now - hold]

    def wait_driving(self, what: str) -> float:
        """Until every wheel_reference received in the last DRIVING_HOLD s, since the wait started,
        is a moving one (commanding ``vx``, set non-zero first), within DRIVING_TIMEOUT; returns when
        it started. Receive times come in the clock's 5 ms steps: the zero before the first moving
        reference can share its time, and a silence timed from then would find that zero."""
        start = self.now()

        def moving() -> bool:
            held = self.held(self.references, start, DRIVING_HOLD)
            if not held:
                return False
            return all(any(m.velocity) for m in held)

        spin_sim_until(
            self.executor,
            self.node,
            moving,
            DRIVING_TIMEOUT,
            what,
            every=self.drive,
        )
        return start

    def wait_standstill(self) -> None:
        """Until every wheel has been slower than STANDSTILL_SPEED for STANDSTILL_HOLD s (commanding
        ``vx``, which a case at standstill sets to zero first)."""

        def standing() -> bool:
            held = self.held(self.wheel_states, -math.inf, STANDSTILL_HOLD)
            return held is not None and all(abs(v) < STANDSTILL_SPEED for m in held for v in m.velocity)

        spin_sim_until(
            self.executor,
            self.node,
            standing,
            STANDSTILL_TIMEOUT,
            f"every wheel below {STANDSTILL_SPEED} rad/s for {STANDSTILL_HOLD} s",
            every=self.drive,
        )

    def stamped(
        self, names: list[str], positions: list[float], velocities: list[float], age: float | None = 0.0
    ) -> JointState:
        """A message stamped ``age`` s ago on the simulated clock; None: at sec = -1, before the epoch
        (rclpy's Time refuses it with an exception, which once ended the bringup)."""
        message = JointState(name=names, position=positions, velocity=velocities)
        if age is None:
            message.header.stamp.sec, message.header.stamp.nanosec = -1, 0
        else:
            message.header.stamp = (self.intruder.get_clock().now() - Duration(nanoseconds=int(age * 1e9))).to_msg()
        return message

    def since(self, records: list, start: float) -> list:
        return [m for t, m in records if t >= start]

    def status(self, name: str):
        found = statuses(self.diagnostics, name)
        return found[-1] if found else None

    def wait_status(self, name: str, condition, what: str, timeout: float = 3.0):
        """Until the latest status ``name`` meets ``condition``: ``timeout`` s of simulated time
        (diagnostics come at 1 Hz of it)."""
        spin_sim_until(
            self.executor,
            self.node,
            lambda: (s := self.status(name)) is not None and condition(s),
            timeout,
            what,
            every=self.drive,
        )
        return self.status(name)


def assert_bounded(monitor: Monitor, start: float, references: bool = True) -> None:
    """Nothing the graph told the wheels since ``start`` was non-finite or beyond its bound
    (``references``: check ``wheel_reference`` too, where no foreign node publishes on it)."""
    for message in monitor.since(monitor.references, start) if references else []:
        assert all(math.isfinite(v) and abs(v) <= MAX_WHEEL_SPEED for v in message.velocity), (
            f"wheel_reference {list(message.velocity)}"
        )
    states = monitor.since(monitor.wheel_states, start)
    assert states, "no wheel_states since the case began: the driver is not running"
    for message in states:
        assert all(math.isfinite(e) and abs(e) <= TORQUE_LIMIT for e in message.effort), (
            f"commanded torque {list(message.effort)}"
        )


def max_torque(monitor: Monitor, start: float) -> float:
    return max((abs(e) for m in monitor.since(monitor.wheel_states, start) for e in m.effort), default=0.0)


def first_zero_reference(monitor: Monitor, start: float) -> float | None:
    for t, message in monitor.references:
        if t >= start and not any(message.velocity):
            return t - start
    return None


def _signal_case(
    campaign: Campaign, process: subprocess.Popen, signum: int, executor, references: list, every=None
) -> None:
    """The signal ends the process with 0, and the last wheel_reference it sent is zero."""
    name = signal.Signals(signum).name
    with campaign.case(f"{name}: exit 0, the last reference zero"):
        assert process.poll() is None, "the process died during the campaign"
        count = len(references)
        signal_and_wait(process, signum, executor, every=every)
        after = references[count:]
        assert after and not any(after[-1][1].velocity), f"no zero reference after {name}"


def counter(status, key: str) -> int:
    return int(value(status, key)) if status is not None else -1


# -- the simulated graph -----------------------------------------------------------------------
def test_campaign_on_the_simulated_graph(ros, params_path, vehicle) -> None:
    campaign = Campaign("the simulated graph (bringup --sim)")
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "stepclimb_ros.tools.bringup",
            "--params",
            str(params_path),
            "--sim",
            "--step-height",
            "0",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    monitor = Monitor()
    try:
        spin_until(
            monitor.executor,
            lambda: len(monitor.wheel_states) > 20 and monitor.status("wheel_driver_node: wheels") is not None,
            60.0,
            "the graph up",
            every=monitor.drive,
        )
        monitor.wait_status("reference_node: reference", lambda s: True, "reference diagnostics", timeout=5.0)
        _cmd_vel_cases(campaign, monitor)
        _joint_state_cases(campaign, monitor)
        _wheel_reference_cases(campaign, monitor)
        _parameter_cases(campaign, monitor)
        _oscillation_case(campaign, monitor, vehicle)
        _diagnostics_spoof_case(campaign, monitor)
        _optional_input_cases(campaign, monitor)
        _odometry_stranger_case(campaign, monitor)
        _signal_case(campaign, process, signal.SIGTERM, monitor.executor, monitor.references)
    finally:
        if process.poll() is None:
            process.kill()
        process.communicate(timeout=10)
        monitor.destroy()
    campaign.finish()


def _cmd_vel_cases(campaign: Campaign, monitor: Monitor) -> None:
    for label, vx in (("NaN", math.nan), ("inf", math.inf), ("-inf", -math.inf), ("1e308", 1e308), ("-1e308", -1e308)):
        with campaign.case(f"cmd_vel vx = {label}"):
            before = counter(monitor.status("reference_node: reference"), "commands_rejected")
            monitor.vx = vx
            start = monitor.spin(0.3)
            monitor.vx = 0.0
            monitor.spin(0.3)
            assert_bounded(monitor, start)
            if not math.isfinite(vx):
                monitor.wait_status(
                    "reference_node: reference",
                    lambda s, before=before: counter(s, "commands_rejected") > before,
                    "the rejection counted",
                )
    with campaign.case("cmd_vel vx = 1e-6, below the deadband, at standstill: references exactly zero"):
        monitor.wait_standstill()  # the case before (-1e308, clamped to full speed) leaves the vehicle braking
        monitor.vx = 1e-6
        start = monitor.spin(0.5)
        monitor.vx = 0.0
        moving = [list(m.velocity) for m in monitor.since(monitor.references, start + 0.05) if any(m.velocity)]
        assert not moving, f"references from a 1e-6 m/s command: {moving[:2]}"
        assert max_torque(monitor, start) <= STANDSTILL_TORQUE
    with campaign.case("cmd_vel from a std_msgs/String publisher: reported with its type"):
        # Another participant: one may not hold two types on one topic.
        context = Context()
        rclpy.init(context=context)
        other = rclpy.create_node("wrong_type", context=context)
        try:
            other.create_publisher(String, "cmd_vel", 10)
            monitor.wait_status(
                "reference_node: reference",
                lambda s: "std_msgs/msg/String" in s.message,
                "the wrong type named",
                timeout=4.0,
            )
        finally:
            other.destroy_node()
            rclpy.shutdown(context=context)
    with campaign.case("cmd_vel flood at 1 kHz for 1 s: the graph runs on, bounded"):
        twist = Twist()
        twist.linear.x = 0.05
        start, wall_start = monitor.now(), time.monotonic()
        sent = 0
        while (
            time.monotonic() - wall_start < 1.0
        ):  # 1 kHz of wall time: the flood is the machine's, not the simulation's
            while sent < (time.monotonic() - wall_start) * 1000:
                monitor.cmd_vel.publish(twist)
                sent += 1
            monitor.executor.spin_once(timeout_sec=0.0005)
        flooded = monitor.now() - start
        monitor.vx = 0.0
        monitor.spin(0.2)
        assert_bounded(monitor, start)
        states = [t for t, _ in monitor.wheel_states if start <= t <= start + flooded]
        assert flooded > 0 and len(states) / flooded > 100, (
            f"wheel_states at {len(states) / max(flooded, 1e-9):.0f} Hz of simulated time during the flood (the driver "
            "runs at 200)"
        )
    with campaign.case("cmd_vel silence: references zero within cmd_vel_timeout"):
        monitor.vx = 0.05
        monitor.wait_driving("a moving reference before the silence")
        silent = monitor.now()
        spin_sim(monitor.executor, monitor.node, 1.5)  # no cmd_vel
        monitor.vx = 0.0
        zero = first_zero_reference(monitor, silent)
        assert zero is not None, "references never went to zero"
        campaign.stopped_after("cmd_vel silence -> zero reference", zero, CMD_VEL_TIMEOUT + 0.1 + TELEOP_ALLOWANCE)


def _joint_state_cases(campaign: Campaign, monitor: Monitor) -> None:
    good = [0.0, 0.0, 0.0, 0.0]
    cases = [
        ("NaN angle", JOINTS, [math.nan, 0.0, 0.0, 0.0], good, 0.0, "incomplete_joint_states"),
        ("angle 5 rad, outside the limits", JOINTS, [5.0, 0.0, 0.0, 0.0], good, 0.0, "refused_joint_states"),
        ("a joint named twice", [*JOINTS, "front_pitch"], [0.0] * 5, [0.0] * 5, 0.0, "incomplete_joint_states"),
        ("fewer angles than names", JOINTS, [0.0] * 3, good, 0.0, "incomplete_joint_states"),
        ("rate 1e3 rad/s", JOINTS, good, [1e3, 0.0, 0.0, 0.0], 0.0, "refused_joint_states"),
        ("rates 1e308", JOINTS, good, [1e308, 1e308, 0.0, 0.0], 0.0, "refused_joint_states"),
        ("stamped 2 s ago (time going backwards)", JOINTS, good, good, 2.0, "refused_joint_states"),
        ("stamped 1e6 s in the future", JOINTS, good, good, -1e6, "refused_joint_states"),
        ("stamped sec = -1, before the epoch", JOINTS, good, good, None, "refused_joint_states"),
    ]
    monitor.vx = 0.05
    monitor.spin(0.5)
    monitor.foreign_joints = monitor.intruder.create_publisher(JointState, "joint_states", 10)
    monitor.wait_delivered(
        monitor.foreign_joints,
        lambda: monitor.stamped(JOINTS, [math.nan] * 4, good),
        "reference_node: reference",
        "incomplete_joint_states",
    )
    for label, names, positions, velocities, age, key in cases:
        with campaign.case(f"foreign joint_states: {label}"):
            before = counter(monitor.status("reference_node: reference"), key)
            start = monitor.now()
            monitor.foreign_joints.publish(monitor.stamped(names, positions, velocities, age))
            monitor.spin(0.3)
            assert_bounded(monitor, start)
            if key == "refused_joint_states":
                zero = first_zero_reference(monitor, start)
                assert zero is not None, "the refused joint state did not stop the wheels"
                campaign.stopped_after("refused joint_states -> zero reference", zero, REFERENCE_STOP_BOUND)
            status = monitor.wait_status(
                "reference_node: reference",
                lambda s, key=key, before=before: counter(s, key) > before,
                f"{key} counted",
            )
            if key == "refused_joint_states":
                assert "joint_states" in value(status, "last_joint_refusal"), value(status, "last_joint_refusal")
    with campaign.case("foreign joint_states publisher: named on diagnostics, every reference held at zero"):
        status = monitor.wait_status(
            "reference_node: reference", lambda s: "/intruder" in s.message, "the foreign publisher named"
        )
        assert status.level == DiagnosticStatus.ERROR and "held at zero" in status.message, status.message
        start = monitor.spin(0.3)
        assert not any(any(m.velocity) for m in monitor.since(monitor.references, start)), (
            "a non-zero reference while a stranger publishes joint_states"
        )
    with campaign.case("the joint_states stranger gone: references again"):
        monitor.intruder.destroy_publisher(monitor.foreign_joints)
        start = monitor.now()
        spin_sim_until(
            monitor.executor,
            monitor.node,
            lambda: any(any(m.velocity) for m in monitor.since(monitor.references, start)),
            3.0,
            "a moving reference once the stranger is gone",
            every=monitor.drive,
        )
    monitor.vx = 0.0
    monitor.spin(0.8)


def _wheel_reference_cases(campaign: Campaign, monitor: Monitor) -> None:
    zero = [0.0] * len(WHEELS)
    names = list(WHEELS)
    cases = [
        ("NaN", names, [math.nan, *zero[1:]], 0.0),
        ("50 rad/s", names, [50.0] * 7, 0.0),
        ("1e308", names, [1e308] * 7, 0.0),
        ("-1e308", names, [-1e308] * 7, 0.0),
        ("a wheel named twice", [*names[:6], "wheel_1"], [3.0] * 7, 0.0),
        ("fewer velocities than names", names, [3.0] * 6, 0.0),
        ("an unknown wheel", [*names[:6], "wheel_9"], [3.0] * 7, 0.0),
        ("3 rad/s stamped 1e6 s in the future", names, [3.0] * 7, -1e6),
        ("3 rad/s stamped 2 s ago", names, [3.0] * 7, 2.0),
        ("3 rad/s stamped sec = -1, before the epoch", names, [3.0] * 7, None),
        # 10,000, not the 100,000 of issue 19: a message over Fast DDS's shared-memory segment
        # (512 kB) never arrives here; test_wheel_control.py refuses 100,000 on the core.
        ("10,000 names", [f"wheel_{i}" for i in range(10_000)], [3.0] * 10_000, 0.0),
        ("10,000 velocities for the seven names", names, [3.0] * 10_000, 0.0),
    ]
    monitor.vx = 0.0
    monitor.foreign_references = monitor.intruder.create_publisher(JointState, "wheel_reference", 10)
    monitor.wait_delivered(
        monitor.foreign_references,
        lambda: monitor.stamped(names, [], [math.nan] * 7),
        "wheel_driver_node: wheels",
        "references_rejected",
    )
    for label, wheel_names, velocities, age in cases:
        with campaign.case(f"foreign wheel_reference at standstill: {label}"):
            monitor.wait_standstill()
            before = counter(monitor.status("wheel_driver_node: wheels"), "references_rejected")
            start = monitor.now()
            for _ in range(5):
                monitor.foreign_references.publish(monitor.stamped(wheel_names, [], velocities, age))
                monitor.spin(0.02)
            monitor.spin(0.5)
            assert_bounded(monitor, start, references=False)
            torque = max_torque(monitor, start)
            assert torque <= STANDSTILL_TORQUE, f"{torque:.2f} N m at standstill"
            speeds = [abs(v) for m in monitor.since(monitor.wheel_states, start) for v in m.velocity]
            assert max(speeds) < 1.0, f"a wheel turned at {max(speeds):.2f} rad/s"
            monitor.wait_status(
                "wheel_driver_node: wheels",
                lambda s, before=before: counter(s, "references_rejected") >= before + 5,
                "the refusals counted",
            )
    with campaign.case("after the 10,000-name references: the driver's status stays under 4 kB"):
        status = monitor.wait_status(
            "wheel_driver_node: wheels",
            lambda s: "refused unread" in value(s, "last_reference_rejection"),
            "the refusal on diagnostics",
        )
        size = len(status.message) + sum(len(kv.key) + len(kv.value) for kv in status.values)
        assert size < 4096, f"a status of {size} characters"
    with campaign.case("foreign wheel_reference publisher: named on diagnostics"):
        monitor.wait_status(
            "wheel_driver_node: wheels",
            lambda s: "/intruder" in s.message or "/intruder" in str([kv.value for kv in s.values]),
            "the foreign publisher named",
        )
    for label, speed in (("20 rad/s", 20.0), ("3 rad/s", 3.0)):
        with campaign.case(
            f"a stranger publishing plausible references ({label}, fresh stamps, 200 Hz for 1 s) at standstill: every "
            "wheel held at zero, ERROR"
        ):
            monitor.wait_standstill()
            start, wall_start = monitor.now(), time.monotonic()
            while time.monotonic() - wall_start < 1.0:
                monitor.foreign_references.publish(monitor.stamped(names, [], [speed] * 7))
                monitor.executor.spin_once(timeout_sec=0.005)
            monitor.spin(0.3)
            torque = max_torque(monitor, start)
            assert torque <= STANDSTILL_TORQUE, f"{torque:.2f} N m from a stranger's references"
            speeds = [abs(v) for m in monitor.since(monitor.wheel_states, start) for v in m.velocity]
            assert max(speeds) < 1.0, f"a wheel turned at {max(speeds):.2f} rad/s"
            status = monitor.wait_status(
                "wheel_driver_node: wheels", lambda s: "/intruder" in s.message, "the stranger named"
            )
            assert status.level == DiagnosticStatus.ERROR and "held at zero" in status.message, status.message
    with campaign.case("the stranger gone: the driver obeys reference_node again and the wheels drive"):
        monitor.intruder.destroy_publisher(monitor.foreign_references)
        monitor.vx = 0.05
        start = monitor.now()
        spin_sim_until(
            monitor.executor,
            monitor.node,
            lambda: max_torque(monitor, start) > 0.0,
            5.0,
            "torque on the wheels again",
            every=monitor.drive,
        )
        monitor.vx = 0.0


def _call(monitor: Monitor, client, request):
    return call_service(monitor.executor, client, request, 5.0, f"{client.srv_name}", every=monitor.drive, period=0.02)


def _bad_values(descriptor, current: ParameterValue) -> list[tuple[str, ParameterValue]]:
    """Values that must be refused for a parameter: wrong type, out of range, NaN; for a
    read-only one, even its own value."""
    if descriptor.read_only:
        return [("read-only, set to its own value", current)]
    kind = current.type
    bad = (
        [("wrong type (a string)", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="nonsense"))]
        if kind != ParameterType.PARAMETER_STRING
        else [("wrong type (a double)", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.0))]
    )
    if kind == ParameterType.PARAMETER_DOUBLE:
        bad.append(("NaN", ParameterValue(type=kind, double_value=math.nan)))
        bad.append(("inf", ParameterValue(type=kind, double_value=math.inf)))
        for limits in descriptor.floating_point_range:
            bad.append(("below its range", ParameterValue(type=kind, double_value=limits.from_value - 1.0)))
            bad.append(("above its range", ParameterValue(type=kind, double_value=limits.to_value * 2 + 1.0)))
    if kind == ParameterType.PARAMETER_INTEGER:
        for limits in descriptor.integer_range:
            bad.append(("below its range", ParameterValue(type=kind, integer_value=limits.from_value - 1)))
            bad.append(("above its range", ParameterValue(type=kind, integer_value=limits.to_value + 1)))
    if kind == ParameterType.PARAMETER_STRING and descriptor.additional_constraints:
        bad.append(("not one of its choices", ParameterValue(type=kind, string_value="no_such_choice")))
    return bad


def _same(a: ParameterValue, b: ParameterValue) -> bool:
    if a.type == b.type == ParameterType.PARAMETER_DOUBLE:
        return a.double_value == b.double_value
    return a == b


def _parameter_cases(campaign: Campaign, monitor: Monitor) -> None:
    node = monitor.node
    for target in ("reference_node", "wheel_driver_node", "joint_state_node"):
        clients = {kind: node.create_client(srv, f"/{target}/{name}") for kind, srv, name in (
            ("list", ListParameters, "list_parameters"), ("describe", DescribeParameters, "describe_parameters"),
            ("get", GetParameters, "get_parameters"), ("set", SetParameters, "set_parameters"))}  # fmt: skip
        try:
            for client in clients.values():
                spin_until(
                    monitor.executor,
                    client.service_is_ready,
                    10.0,
                    f"{client.srv_name}",
                    every=monitor.drive,
                    period=0.02,
                )
            names = list(_call(monitor, clients["list"], ListParameters.Request()).result.names)
            descriptors = _call(monitor, clients["describe"], DescribeParameters.Request(names=names)).descriptors
            currents = _call(monitor, clients["get"], GetParameters.Request(names=names)).values
            for name, descriptor, current in zip(names, descriptors, currents):
                for label, bad in _bad_values(descriptor, current):
                    with campaign.case(f"parameter {target}.{name}: {label}"):
                        result = _call(
                            monitor, clients["set"], SetParameters.Request(parameters=[Parameter(name=name, value=bad)])
                        ).results[0]
                        assert not result.successful, f"accepted {bad}"
                        after = _call(monitor, clients["get"], GetParameters.Request(names=[name])).values[0]
                        assert _same(after, current), f"changed to {after}"
            with campaign.case(f"SetParameters with 10,000 entries to {target}: refused whole, unread"):
                # Each entry sets a parameter to its own value: set one by one (3-5 s of the node's
                # executor) every result would be a success, so all refused shows the request unread.
                flood = SetParameters.Request(parameters=[Parameter(name=names[0], value=currents[0])] * 10_000)
                results = _call(monitor, clients["set"], flood).results
                assert (
                    len(results) == 10_000
                    and not any(r.successful for r in results)
                    and "refused unread" in results[0].reason
                ), results[0].reason
            if target == "reference_node":
                for name, contradiction in (("joint_state_timeout", 0.005), ("cmd_vel_timeout", 0.01)):
                    with campaign.case(
                        f"parameter {target}.{name} = {contradiction}: shorter than two control periods"
                    ):
                        request = SetParameters.Request(
                            parameters=[
                                Parameter(
                                    name=name,
                                    value=ParameterValue(
                                        type=ParameterType.PARAMETER_DOUBLE, double_value=contradiction
                                    ),
                                )
                            ]
                        )
                        result = _call(monitor, clients["set"], request).results[0]
                        assert not result.successful and "control" in result.reason, result.reason
        finally:
            for client in clients.values():
                node.destroy_client(client)
    with campaign.case("after every parameter fault: the graph runs on and drives"):
        monitor.vx = 0.05
        start = monitor.wait_driving("a moving reference after the parameter faults")
        monitor.spin(0.5)
        monitor.vx = 0.0
        assert_bounded(monitor, start)


def _diagnostics_spoof_case(campaign: Campaign, monitor: Monitor) -> None:
    """A stranger sending OK in reference_node's name at 20 Hz: the real status says so (WARN)."""
    from diagnostic_msgs.msg import DiagnosticStatus as Status

    spoof = monitor.intruder.create_publisher(DiagnosticArray, "/diagnostics", 10)
    try:
        with campaign.case(
            "a spoofed OK on /diagnostics in reference_node's name at 20 Hz: the real status says another publisher "
            "uses its name"
        ):
            fake = DiagnosticArray(
                status=[Status(level=Status.OK, name="reference_node: reference", message="all fine")]
            )
            start = time.monotonic()

            def flagged() -> bool:
                status = monitor.status("reference_node: reference")
                return (
                    status is not None
                    and status.level >= Status.WARN
                    and "another publisher uses its name" in status.message
                )

            sent, sim_start = 0, monitor.now()
            while time.monotonic() - start < 15.0 and not flagged():
                spoof.publish(fake)
                sent += 1
                monitor.spin(0.05)
            last = monitor.status("reference_node: reference")
            assert flagged(), (
                f"no status said a second publisher uses reference_node's name: {sent} spoofs in "
                f"{time.monotonic() - start:.1f} s of wall time, {monitor.now() - sim_start:.1f} s simulated; the last "
                f"status: {last.message if last is not None else None!r}"
            )
            assert "/intruder" in monitor.status("reference_node: reference").message
    finally:
        monitor.intruder.destroy_publisher(spoof)


def _optional_input_cases(campaign: Campaign, monitor: Monitor) -> None:
    """Strangers on the joint-state node's optional inputs: a plausible IMU would tilt the back's
    joints and with them every reference; plausible wheel speeds would drive odom. The bringup
    names the simulator as the imu's source: any other imu publisher is a stranger."""
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu

    joints: list[tuple[float, list[float]]] = []
    odometry: list[tuple[float, float]] = []

    def on_joints(message: JointState) -> None:
        joints.append((monitor.now(), list(message.position)))

    def on_odometry(message: Odometry) -> None:
        odometry.append((monitor.now(), message.twist.twist.linear.x))

    listening = [
        monitor.node.create_subscription(JointState, "joint_states", on_joints, 1000),
        monitor.node.create_subscription(Odometry, "odom", on_odometry, 1000),
    ]
    status = "joint_state_node: joints"
    monitor.vx = 0.0
    monitor.wait_standstill()
    for degrees in (20.0, 60.0):
        imu = monitor.intruder.create_publisher(Imu, "imu", 10)
        try:
            with campaign.case(
                f"a stranger's imu (tilted {degrees:g} deg, fresh stamps, 50 Hz): the back's joints unmoved, WARN "
                "naming it"
            ):
                monitor.wait_matched(imu)
                before = monitor.now()
                monitor.spin(0.3)
                baseline = [sum(column) / len(column) for column in zip(*(p for t, p in joints if t >= before))]
                tilt = math.radians(degrees)

                def tilted(tilt=tilt, imu=imu) -> None:
                    message = Imu()
                    message.header.stamp = monitor.intruder.get_clock().now().to_msg()
                    message.orientation.w = 1.0
                    message.linear_acceleration.x, message.linear_acceleration.z = (
                        -9.80665 * math.sin(tilt),
                        9.80665 * math.cos(tilt),
                    )
                    imu.publish(message)
                    monitor.drive()

                start = spin_sim(monitor.executor, monitor.node, 1.0, every=tilted)
                moved = max(abs(p - b) for t, positions in joints if t >= start for p, b in zip(positions, baseline))
                assert moved < 0.02, f"a joint moved {moved:.3f} rad under the stranger's imu"
                found = monitor.wait_status(
                    status, lambda s: "imu also published by" in s.message, "the stranger named", timeout=3.0
                )
                assert found.level == DiagnosticStatus.WARN, found.message
        finally:
            monitor.intruder.destroy_publisher(imu)
        with campaign.case(f"the imu stranger ({degrees:g} deg) gone: the WARN clears"):
            monitor.wait_status(
                status, lambda s: "imu also published" not in s.message, "the WARN cleared", timeout=5.0
            )
    wheels = monitor.intruder.create_publisher(JointState, "wheel_states", 10)
    try:
        with campaign.case(
            "a stranger's wheel_states (every wheel at 10 rad/s, fresh stamps) at standstill: odom stays at rest, WARN "
            "naming it"
        ):
            monitor.wait_matched(wheels)

            def spinning() -> None:
                message = monitor.stamped(list(WHEELS), [0.0] * len(WHEELS), [10.0] * len(WHEELS))
                wheels.publish(message)
                monitor.drive()

            start = spin_sim(monitor.executor, monitor.node, 1.0, every=spinning)
            fast = [v for t, v in odometry if t >= start and abs(v) > 0.05]
            assert not fast, f"odom at {fast[:3]} m/s from the stranger's wheel speeds"
            found = monitor.wait_status(
                status, lambda s: "wheel_states also published by" in s.message, "the stranger named", timeout=3.0
            )
            assert found.level == DiagnosticStatus.WARN, found.message
    finally:
        monitor.intruder.destroy_publisher(wheels)
    with campaign.case("the wheel_states stranger gone: odom again, the WARN cleared"):
        monitor.wait_status(
            status, lambda s: "wheel_states also published" not in s.message, "the WARN cleared", timeout=5.0
        )
        count = len(odometry)
        monitor.spin(0.5)
        assert len(odometry) > count, "no odom after the stranger left"
    for subscription in listening:
        monitor.node.destroy_subscription(subscription)


def _odometry_stranger_case(campaign: Campaign, monitor: Monitor) -> None:
    """A stranger on ``odom`` while reference_node takes wheel 4's velocity from it
    (``body_velocity: odometry``, set at run time), cmd_vel 0.05 m/s forward: the stranger says the
    vehicle slides to its right at 0.5 m/s (fresh stamps, 50 Hz). Taken, that direction would steer
    the references: Eq. 14 keeps their size, but the rollers' wheels across the vehicle (wheel_2,
    wheel_6) would get 0.75 rad/s and the forward ones 0.08 (``ReferenceGenerator.compute`` with
    that velocity). Refused, the cross wheels' references stay those of a forward command (zero but
    for the joints' motion) and the WARN names the stranger."""
    from nav_msgs.msg import Odometry

    client = monitor.node.create_client(SetParameters, "/reference_node/set_parameters")
    status = "reference_node: reference"

    def body_velocity(value: str) -> None:
        request = SetParameters.Request(parameters=[NodeParameter("body_velocity", value=value).to_parameter_msg()])
        (result,) = _call(monitor, client, request).results
        assert result.successful, result.reason

    odometry = monitor.intruder.create_publisher(Odometry, "odom", 10)
    try:
        spin_until(monitor.executor, client.service_is_ready, 10.0, client.srv_name, every=monitor.drive, period=0.02)
        body_velocity("odometry")
        monitor.vx = 0.05
        with campaign.case(
            "a stranger's odom (sliding right at 0.5 m/s, fresh stamps, 50 Hz) under body_velocity odometry, "
            "cmd_vel 0.05 m/s: the references not steered, WARN naming it"
        ):
            monitor.wait_matched(odometry)

            def sliding() -> None:
                message = Odometry(child_frame_id="base_link")
                message.header.stamp, message.header.frame_id = monitor.intruder.get_clock().now().to_msg(), "odom"
                message.twist.twist.linear.x, message.twist.twist.linear.y = 0.05, -0.5
                odometry.publish(message)
                monitor.drive()

            start = spin_sim(monitor.executor, monitor.node, 1.0, every=sliding)
            messages = monitor.since(monitor.references, start)
            assert messages, "no wheel_reference while the stranger published"
            cross = [i for i, name in enumerate(messages[0].name) if name in ("wheel_2", "wheel_6")]
            steered = max(abs(m.velocity[i]) for m in messages for i in cross)
            # A quarter of the 0.75 rad/s the stranger's direction gives them.
            assert steered < 0.2, f"wheel_2/wheel_6 asked for {steered:.2f} rad/s under the stranger's odom"
            found = monitor.wait_status(
                status, lambda s: "odom also published by" in s.message, "the stranger named", timeout=3.0
            )
            assert found.level == DiagnosticStatus.WARN and "/intruder" in found.message, found.message
    finally:
        monitor.intruder.destroy_publisher(odometry)
    with campaign.case("the odom stranger gone: the WARN clears; body_velocity back to the default, front_path"):
        monitor.wait_status(status, lambda s: "odom also published" not in s.message, "the WARN cleared", timeout=5.0)
        body_velocity("front_path")
        monitor.vx = 0.0
    monitor.node.destroy_client(client)


def _oscillation_case(campaign: Campaign, monitor: Monitor, vehicle) -> None:
    """Gains in range that make every loop oscillate (kp 50, ki 500): WARN naming a wheel, within
    the torque limit; the default gains back, no WARN."""
    node = monitor.node
    client = node.create_client(SetParameters, "/wheel_driver_node/set_parameters")
    getter = node.create_client(GetParameters, "/wheel_driver_node/get_parameters")
    names = [f"gains.{w}.{k}" for w in vehicle.wheel_names for k in ("kp", "ki")]
    try:
        for c in (client, getter):
            spin_until(monitor.executor, c.service_is_ready, 10.0, c.srv_name, every=monitor.drive, period=0.02)
        defaults = _call(monitor, getter, GetParameters.Request(names=names)).values

        def set_all(values: list[ParameterValue]) -> None:
            results = _call(
                monitor,
                client,
                SetParameters.Request(parameters=[Parameter(name=n, value=v) for n, v in zip(names, values)]),
            ).results
            assert all(r.successful for r in results), [r.reason for r in results if not r.successful]

        with campaign.case(
            "gains that oscillate (kp 50, ki 500 on every wheel, in range): WARN naming the wheel, within the torque "
            "limit"
        ):
            hot = [
                ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=50.0 if n.endswith(".kp") else 500.0)
                for n in names
            ]
            set_all(hot)
            monitor.vx = 0.2
            start = monitor.now()
            status = monitor.wait_status(
                "wheel_driver_node: wheels",
                lambda s: s.level == DiagnosticStatus.WARN and "oscillates" in s.message,
                "the oscillation WARN",
                timeout=5.0,
            )
            assert "threshold" in status.message and any(w in status.message for w in vehicle.wheel_names), (
                status.message
            )
            assert_bounded(monitor, start)
        with campaign.case("the default gains back: the WARN clears"):
            set_all(list(defaults))
            monitor.wait_status(
                "wheel_driver_node: wheels", lambda s: "oscillates" not in s.message, "no oscillation WARN", timeout=5.0
            )
    finally:
        monitor.vx = 0.0
        node.destroy_client(client)
        node.destroy_client(getter)
    monitor.wait_standstill()


# -- stamped commands, and the sensors gone silent ------------------------------------------------
JOINT_STATE_TIMEOUT = 0.1  # s: reference_node's default


def test_campaign_on_stamped_commands_and_silent_sensors(ros, params_path) -> None:
    """reference_node alone (``cmd_vel_stamped:=true``), this test its joint-state source and its
    teleop: TwistStamped from the future, from long ago and unstamped; then the joint states stop."""
    from geometry_msgs.msg import TwistStamped

    campaign = Campaign("stamped cmd_vel and silent sensors (reference_node alone)")
    process = subprocess.Popen(
        [sys.executable, "-m", "stepclimb_ros.tools.bringup", "--params", str(params_path), "--only", "reference_node",
         "--ros-args", "-p", "reference_node:cmd_vel_stamped:=true"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    node = Node("joint_state_node")  # the expected publisher of joint_states
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    references: list[tuple[float, JointState]] = []
    diagnostics: list[DiagnosticArray] = []
    node.create_subscription(JointState, "wheel_reference", lambda m: references.append((time.monotonic(), m)), 1000)
    node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 100)
    cmd = node.create_publisher(TwistStamped, "cmd_vel", 10)
    joints = node.create_publisher(JointState, "joint_states", 10)
    state: dict = {"joints": True, "age": 0.0, "stamped": True}

    def publish() -> None:
        if state["joints"]:
            message = JointState(name=JOINTS, position=[0.0] * 4, velocity=[0.0] * 4)
            message.header.stamp = node.get_clock().now().to_msg()
            joints.publish(message)
        if not state.get("commands", True):
            return
        command = TwistStamped()
        command.twist.linear.x = 0.05
        if state["stamped"] and state["age"] is None:
            command.header.stamp.sec = -1
        elif state["stamped"]:
            command.header.stamp = (node.get_clock().now() - Duration(nanoseconds=int(state["age"] * 1e9))).to_msg()
        cmd.publish(command)

    def moving_since(start: float) -> list:
        return [list(m.velocity) for t, m in references if t >= start and any(m.velocity)]

    def rejected() -> int:
        found = statuses(diagnostics, "reference_node: reference")
        return int(value(found[-1], "commands_rejected")) if found else -1

    try:
        spin_until(
            executor,
            lambda: bool(moving_since(0.0)),
            60.0,
            "references from a fresh TwistStamped",
            every=publish,
            period=0.02,
        )
        for label, age in (
            ("stamped 1e6 s in the future", -1e6),
            ("stamped 10 s ago", 10.0),
            ("stamped sec = -1, before the epoch", None),
        ):
            with campaign.case(f"TwistStamped {label}: refused, counted, the wheels stop"):
                before = rejected()
                state["age"] = age
                start = time.monotonic()
                spin_until(
                    executor,
                    lambda start=start: any(not any(m.velocity) for t, m in references if t >= start),
                    CMD_VEL_TIMEOUT + 1.0,
                    "zero references once the refused commands let the last good one time out",
                    every=publish,
                    period=0.02,
                )
                settled = time.monotonic()
                spin_until(
                    executor,
                    lambda settled=settled: time.monotonic() - settled > 0.3,
                    1.0,
                    "0.3 s more",
                    every=publish,
                    period=0.02,
                )
                assert not moving_since(settled), f"references from a refused command: {moving_since(settled)[:2]}"
                spin_until(
                    executor,
                    lambda before=before: rejected() > before,
                    3.0,
                    "the refusal counted",
                    every=publish,
                    period=0.02,
                )
                state["age"] = 0.0
                spin_until(
                    executor,
                    lambda: bool(moving_since(time.monotonic() - 0.05)),
                    3.0,
                    "references again from fresh commands",
                    every=publish,
                    period=0.02,
                )
        with campaign.case("TwistStamped with a zero stamp: taken as unstamped"):
            state["stamped"] = False
            start = time.monotonic()
            spin_until(executor, lambda: time.monotonic() - start > 0.5, 1.0, "0.5 s", every=publish, period=0.02)
            assert moving_since(start + 0.1), "a zero-stamped command was not used"
        for frozen, driving in ((2.0, 1.0), (1.0, 0.4)):
            with campaign.case(
                f"SIGSTOP of reference_node for {frozen:g} s, the teleop driving {driving:g} s of it and then "
                "stopping; SIGCONT: the queued commands do not restart the wheels"
            ):
                # Unstamped (zero stamps): the backlog after the stall is refused. A Twist backlog drove
                # the wheels to 4.6 rad/s for 0.7 s once.
                spin_until(
                    executor,
                    lambda: bool(moving_since(time.monotonic() - 0.05)),
                    3.0,
                    "driving before the stop",
                    every=publish,
                    period=0.02,
                )
                os.kill(process.pid, signal.SIGSTOP)
                stopped = time.monotonic()
                try:
                    spin_until(
                        executor,
                        lambda stopped=stopped, driving=driving: time.monotonic() - stopped > driving,
                        driving + 1.0,
                        "the teleop driving",
                        every=publish,
                        period=0.02,
                    )
                    state["commands"] = False  # the operator stops: no more cmd_vel
                    spin_until(
                        executor,
                        lambda stopped=stopped, frozen=frozen: time.monotonic() - stopped > frozen,
                        frozen + 1.0,
                        "the freeze",
                        every=publish,
                        period=0.02,
                    )
                finally:
                    os.kill(process.pid, signal.SIGCONT)
                resumed = time.monotonic()
                spin_until(
                    executor,
                    lambda resumed=resumed: time.monotonic() - resumed > 1.0,
                    2.0,
                    "1 s after SIGCONT",
                    every=publish,
                    period=0.02,
                )
                assert any(t >= resumed for t, _ in references), "no reference after SIGCONT"
                assert not moving_since(resumed + 0.05), (
                    f"references from the queued commands after SIGCONT: {moving_since(resumed + 0.05)[:2]}"
                )
                state["commands"] = True
                spin_until(
                    executor,
                    lambda: bool(moving_since(time.monotonic() - 0.05)),
                    3.0,
                    "fresh commands driving again",
                    every=publish,
                    period=0.02,
                )
        state["stamped"] = True
        with campaign.case("joint_states silent: references zero within joint_state_timeout"):
            state["joints"] = False
            silent = time.monotonic()
            spin_until(
                executor,
                lambda: any(t >= silent and not any(m.velocity) for t, m in references),
                2.0,
                "zero references",
                every=publish,
                period=0.02,
            )
            zero = next(t for t, m in references if t >= silent and not any(m.velocity)) - silent
            campaign.stopped_after("joint_states silent -> zero reference", zero, JOINT_STATE_TIMEOUT + 0.05)
            spin_until(executor, lambda: time.monotonic() - silent > 0.6, 1.0, "0.6 s", every=publish, period=0.02)
            assert not moving_since(silent + zero + 0.01), "references while the sensors are silent"
        _no_clock_case(campaign, params_path, executor, node, diagnostics)
        _signal_case(campaign, process, signal.SIGINT, executor, references, every=publish)
    finally:
        if process.poll() is None:
            process.kill()
        process.communicate(timeout=10)
        node.destroy_node()
    campaign.finish()


def _no_clock_case(campaign: Campaign, params_path, executor, node, diagnostics: list) -> None:
    """``use_sim_time:=true`` and no ``/clock`` anywhere: every timer of a node on simulated time
    stands, unreported, unless the clock watchdog says so. A second bringup under ``/noclock``
    (this domain has no simulator): ERROR naming the clock, and only zero references."""
    with campaign.case("use_sim_time:=true with no /clock: ERROR on diagnostics, every reference zero"):
        references: list = []
        subscription = node.create_subscription(JointState, "/noclock/wheel_reference", references.append, 100)
        process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "stepclimb_ros.tools.bringup",
                "--params",
                str(params_path),
                "--only",
                "reference_node",
                "--ros-args",
                "-r",
                "__ns:=/noclock",
                "-p",
                "use_sim_time:=true",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        cmd = node.create_publisher(Twist, "/noclock/cmd_vel", 10)

        def command() -> None:
            twist = Twist()
            twist.linear.x = 0.2
            cmd.publish(twist)

        try:

            def reported() -> bool:
                found = statuses(diagnostics, "noclock/reference_node: reference")
                return bool(found) and found[-1].level == DiagnosticStatus.ERROR and "clock" in found[-1].message

            spin_until(executor, reported, 30.0, "the ERROR naming the clock", every=command, period=0.05)
            assert not any(any(m.velocity) for m in references), "a non-zero reference without a clock"
        finally:
            process.send_signal(signal.SIGINT)
            process.communicate(timeout=20)
            node.destroy_publisher(cmd)
            node.destroy_subscription(subscription)


# -- the drives in their own process -----------------------------------------------------------
WATCHDOG_MS = (
    50.0  # the emulator's; 15 ms is the protocol default, too tight for three Python processes on 2 shared cores
)
FEEDBACK_TIMEOUT = 0.3
REFERENCE_TIMEOUT = 0.25  # wheel_driver_node's default
STOP_DECELERATION = 20.0  # rad/s^2, wheel_driver_node's default
DRIVE_SPEED = 3.8  # rad/s


class BusTap:
    """Every command frame on the bus, decoded, from a client of its own. Stop it before the bus
    goes away and start it again after (a remote client cannot shut down cleanly without it)."""

    def __init__(self, url: str, protocol: MotorProtocol) -> None:
        self.url, self.protocol = url, protocol
        self.commands: list = []
        self.undecodable: list[str] = []
        self._command_ids = set(protocol.command_ids.values())
        self.start()

    def start(self) -> None:
        self._stop = threading.Event()
        self._bus = can.Bus(interface="remote", channel=self.url)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            message = self._bus.recv(timeout=0.1)
            if message is not None and message.arbitration_id in self._command_ids:
                try:
                    self.commands.append(
                        (time.monotonic(), self.protocol.decode_command(message.arbitration_id, bytes(message.data)))
                    )
                except Exception as exc:
                    self.undecodable.append(f"{message}: {exc}")

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5)
        self._bus.shutdown()


class Drives:
    """The bus server, the emulator, the wheel driver and the foreign reference publisher, each a
    process, plus a monitor node here."""

    def __init__(self, params_path) -> None:
        self.server = CanServer()
        self.server.start()
        self._started: list[str] = []
        """The attributes holding what started, in order (a case may replace one: a killed driver restarted)."""
        try:
            self._start(params_path)
        except BaseException:
            # A start that fails leaves nothing running (a fresh clone of 73a998b, whose publisher
            # never said ready, kept the bus server, the emulator and the driver for 40 minutes).
            self._stop_started()
            self.server.stop()
            raise

    def _start(self, params_path) -> None:
        wheels = tuple(WHEELS)
        self.protocol = MotorProtocol(
            params_path.parent / "stepclimb.dbc", default_ids(wheels, 0x100), default_ids(wheels, 0x180)
        )
        self.tap = BusTap(self.server.url, self.protocol)
        self._started.append("tap")
        self.emulator = self.start_emulator()
        self._started.append("emulator")
        self.driver = self.start_driver()
        self._started.append("driver")
        self.publisher = self.start_publisher()
        self._started.append("publisher")
        self.node = Node("campaign_drives_monitor")
        self.diagnostics: list[DiagnosticArray] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 100)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def start_driver(self) -> subprocess.Popen:
        return subprocess.Popen(
            [
                str(BIN / "wheel_driver_node"),
                "--ros-args",
                "-p",
                "can_interface:=remote",
                "-p",
                f"can_channel:={self.server.url}",
                "-p",
                f"feedback_timeout:={FEEDBACK_TIMEOUT}",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )

    def start_emulator(self) -> Emulator:
        emulator = Emulator(self.server.url, WATCHDOG_MS)
        emulator.wait(lambda e: e["event"] == "ready", 30, "emulator ready")
        return emulator

    def start_publisher(self) -> subprocess.Popen:
        publisher = subprocess.Popen(
            [sys.executable, str(os.path.join(os.path.dirname(__file__), "reference_publisher.py"))],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        # Lines until "ready": Fast DDS logs on the same standard output, before it, an SHM port
        # it could not lock and tried the next (a fresh clone of 73a998b: "RTPS_TRANSPORT_SHM
        # Error ... Failed init_port fastrtps_port7001: open_and_lock_file failed").
        assert publisher.stdout is not None
        before: list[str] = []
        while (line := publisher.stdout.readline()) and line.strip() != "ready" and len(before) < 100:
            before.append(line.strip())
        if line.strip() != "ready":
            publisher.kill()
            publisher.wait(timeout=10)
            pytest.fail(f"reference_publisher.py never printed ready; it printed {before!r}")
        return publisher

    def references(self, line: str) -> None:
        assert self.publisher.stdin is not None
        self.publisher.stdin.write(line + "\n")
        self.publisher.stdin.flush()

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def driven(self, timeout: float = 20.0, stamped: bool = True) -> None:
        """References on, until every wheel has torque: now, or at a later torque event (the
        emulator reports changes only, and rotors at a steady speed hold a steady torque)."""
        self.references(f"on {DRIVE_SPEED}" + ("" if stamped else " unstamped"))
        self.emulator.drain(0.2)  # the events already queued, so the torques are current
        if all(abs(t) > 0.0 for t in self.emulator.torque.values()):
            return
        self.emulator.wait(
            lambda e: all(abs(t) > 0.0 for t in self.emulator.torque.values()), timeout, "every wheel driven"
        )

    def zero_after(self, campaign: Campaign, kind: str, start: float, bound: float) -> None:
        zero_at, _ = self.emulator.wait_all_zero(timeout=max(5.0, 3 * bound))
        campaign.stopped_after(kind, zero_at - start, bound)

    def driver_status(self, condition, what: str, timeout: float = 4.0):
        def found():
            return any(condition(s) for s in statuses(self.diagnostics[-3:], "wheel_driver_node: wheels"))

        spin_until(self.executor, found, timeout, what)

    def shutdown(self) -> None:
        self._stop_started()
        self.server.stop()
        self.node.destroy_node()

    def _stop_started(self) -> None:
        """The processes killed, the emulator and the tap stopped: whatever of them started."""
        for name in reversed(self._started):
            started = getattr(self, name)
            if isinstance(started, subprocess.Popen):
                if started.poll() is None:
                    started.kill()
                started.wait(timeout=10)
            else:
                started.stop()
        self._started.clear()


def _text(status) -> str:
    return status.message + " " + " ".join(kv.value for kv in status.values)


STARVED_FOR, STARVE_PERIOD = 0.03, 0.05
"""s: the driver's process is stopped for 30 ms in every 50 (the issue's starved robot computer)."""


class Starver:
    """Stops a process for STARVED_FOR s in every STARVE_PERIOD s from a thread, while in the
    ``with`` block; always leaves it running."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.cycles = 0

    def _run(self) -> None:
        while not self._stop.is_set():
            os.kill(self.pid, signal.SIGSTOP)
            try:
                self._stop.wait(STARVED_FOR)
            finally:
                os.kill(self.pid, signal.SIGCONT)
            self.cycles += 1
            self._stop.wait(STARVE_PERIOD - STARVED_FOR)

    def __enter__(self) -> Starver:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        os.kill(self.pid, signal.SIGCONT)


def test_campaign_on_the_drives_in_their_own_process(ros, params_path) -> None:
    campaign = Campaign("the drives in their own process (CAN and process faults)")
    drives = Drives(params_path)
    ramp = DRIVE_SPEED / STOP_DECELERATION
    try:
        drives.driven(timeout=60.0)
        with campaign.case("a drive gone silent (wheel_7): every wheel to zero, reported, recovers"):
            start = time.monotonic()
            drives.emulator.inject("silent wheel_7")
            drives.zero_after(campaign, "a drive silent -> zero torque", start, FEEDBACK_TIMEOUT + 0.1)
            drives.driver_status(
                lambda s: "wheel_7" in _text(s) and "fault" in _text(s), "the silent drive on diagnostics"
            )
            drives.emulator.inject("talk wheel_7")
            drives.driven()
        for fault in ("overcurrent", "overtemperature", "encoder"):
            with campaign.case(f"a {fault} fault bit on wheel_3: every wheel to zero, reported, recovers"):
                start = time.monotonic()
                drives.emulator.inject(f"fault wheel_3 {fault}")
                drives.zero_after(campaign, "a fault bit -> zero torque", start, 0.1)
                drives.driver_status(lambda s, fault=fault: fault in _text(s), f"{fault} on diagnostics")
                drives.emulator.inject("clear wheel_3")
                drives.driven()
        with campaign.case("garbage frames on the feedback ids and elsewhere: the driver runs on, recovers"):
            rng = random.Random(7)
            feedback_ids = list(drives.protocol.feedback_ids.values())
            with can.Bus(interface="remote", channel=drives.server.url) as bus:
                for _ in range(400):
                    frame_id = rng.choice(feedback_ids) if rng.random() < 0.5 else rng.randrange(0x200, 0x7FF)
                    data = bytes(rng.randrange(256) for _ in range(rng.randrange(9)))
                    bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
                    time.sleep(0.001)
            assert drives.driver.poll() is None, "the driver died of garbage"
            drives.driven()
        with campaign.case("a second commander (wheel_3's command frames from another client): zero, named, recovers"):
            # As a second wheel driver would, holding at zero; the drives obey it for wheel_3, the
            # driver must take every other wheel off within a period or two (bound 0.1 s).
            sending = threading.Event()
            sending.set()

            def second_commander() -> None:
                with can.Bus(interface="remote", channel=drives.server.url) as bus:
                    counter = 0
                    while sending.is_set():
                        counter = (counter + 1) % 16
                        frame_id, data = drives.protocol.encode_command(WheelCommand("wheel_3", 0.0, False, counter))
                        bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
                        time.sleep(0.005)

            thread = threading.Thread(target=second_commander)
            start = time.monotonic()
            thread.start()
            try:
                drives.zero_after(campaign, "a second commander -> zero torque", start, 0.1)
                drives.driver_status(lambda s: "another sender" in _text(s), "the second commander on diagnostics")
            finally:
                sending.clear()
                thread.join(timeout=10)
            assert drives.driver.poll() is None, "the driver died of a second commander"
            drives.driven()
        with campaign.case("the bus gone and back: zero torque, reported, the driver runs on and drives again"):
            start = time.monotonic()
            drives.tap.stop()
            drives.server.stop()
            drives.driver_status(
                lambda s: "CAN" in _text(s) or "bus" in _text(s), "the lost bus on diagnostics", timeout=6.0
            )
            assert drives.driver.poll() is None, "the driver died with the bus"
            # its transport died with the server; a real drive would have stopped on its watchdog
            drives.emulator.stop()
            drives.server.start()
            drives.tap.start()
            drives.emulator = drives.start_emulator()
            drives.driven(timeout=20.0)
        for stamped in (True, False):
            kind = "references" if stamped else "unstamped references (zero stamps; 1.1-1.7 N m for 450 ms once)"
            with campaign.case(
                f"SIGSTOP for 2 s with {kind} queued, SIGCONT: the stale references do not restart the wheels"
            ):
                drives.references("off")
                drives.emulator.wait_all_zero(timeout=5.0)
                drives.driven(stamped=stamped)
                os.kill(drives.driver.pid, signal.SIGSTOP)
                frozen = time.monotonic()
                drives.emulator.wait_all_zero(timeout=2.0)  # the drives' watchdog
                drives.spin(0.5)  # references keep coming and queue up for the frozen driver
                drives.references("off")
                drives.spin(2.0 - (time.monotonic() - frozen))
                os.kill(drives.driver.pid, signal.SIGCONT)
                restarted = [e for e in drives.emulator.drain(1.0) if e["torque"] != 0.0]
                assert not restarted, f"wheels re-enabled after SIGCONT: {restarted[:3]}"
                drives.driven()
        with campaign.case(
            "the driver starved (stopped 30 ms in every 50 for 3 s) while driving: within the limit, never against the "
            "reference at full torque, the overruns on diagnostics"
        ):
            first = len(drives.emulator.log)
            with Starver(drives.driver.pid) as starver:
                drives.emulator.drain(3.0)
            assert starver.cycles >= 40, f"only {starver.cycles} starvation cycles"
            torques = [e["torque"] for e in drives.emulator.log[first:]]
            assert all(math.isfinite(t) and abs(t) <= TORQUE_LIMIT for t in torques), (
                f"torque beyond the limit: {max(map(abs, torques))}"
            )
            against = [t for t in torques if t <= -0.9 * TORQUE_LIMIT]  # every reference is +DRIVE_SPEED
            assert not against, f"{len(against)} torques of {min(against):.2f} N m against the reference"
            drives.driver_status(
                lambda s: (
                    int(value(s, "loop_overruns")) > 0
                    and float(value(s, "loop_period_worst_ms")) >= 1e3 * STARVED_FOR * 0.8
                ),
                "the overruns and the worst period on diagnostics",
            )
            drives.driven()
        with campaign.case(
            "the driver starved when its references stop: zero within the timeout and the ramp, or by the drives' "
            "watchdog"
        ):
            with Starver(drives.driver.pid):
                drives.spin(0.5)
                start = time.monotonic()
                drives.references("off")
                drives.zero_after(
                    campaign,
                    "starved driver, references stop -> zero torque",
                    start,
                    REFERENCE_TIMEOUT + ramp + STARVED_FOR + 0.15,
                )
            drives.driven()
        with campaign.case("the reference node killed (SIGKILL): every wheel to zero within the timeout and the ramp"):
            start = time.monotonic()
            drives.publisher.kill()
            drives.publisher.wait(timeout=10)
            drives.zero_after(campaign, "reference node killed -> zero torque", start, REFERENCE_TIMEOUT + ramp + 0.15)
            drives.publisher = drives.start_publisher()
            drives.driven()
        with campaign.case("SIGINT: exit 0, every wheel told zero torque and disabled"):
            start = time.monotonic()
            drives.driver.send_signal(signal.SIGINT)
            assert drives.driver.wait(timeout=15) == 0, drives.driver.stderr.read() if drives.driver.stderr else ""
            drives.zero_after(campaign, "SIGINT -> zero torque", start, 1.0)
            time.sleep(0.2)
            last = {}
            for _, command in drives.tap.commands:
                last[command.wheel] = command
            assert set(last) == set(WHEELS) and all(c.torque == 0.0 and not c.enable for c in last.values()), (
                f"last commands {last}"
            )
        with campaign.case("SIGKILL of a driving driver: the drives' watchdog zeroes every wheel"):
            drives.driver = drives.start_driver()
            drives.driven(timeout=30.0)
            start = time.monotonic()
            drives.driver.kill()
            drives.driver.wait(timeout=10)
            drives.zero_after(
                campaign, "driver SIGKILLed -> zero torque (the drives' watchdog)", start, WATCHDOG_MS / 1000.0 + 0.03
            )
        with campaign.case("every command frame on the bus: decodable, finite, within the torque limit"):
            commands = [c for _, c in drives.tap.commands]
            assert len(commands) > 1000, f"only {len(commands)} command frames seen"
            assert not drives.tap.undecodable, drives.tap.undecodable[:3]
            bad = [c for c in commands if not math.isfinite(c.torque) or abs(c.torque) > TORQUE_LIMIT]
            assert not bad, bad[:3]
    finally:
        drives.shutdown()
    campaign.finish()


# -- files and arguments -----------------------------------------------------------------------
def _params_with(params_path, tmp_path, name: str, old: str, new: str):
    text = params_path.read_text()
    assert old in text, old
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


def test_campaign_on_files_and_arguments(params_path, tmp_path) -> None:
    """Each bad file or argument: exit status 2, one line on stderr that names the problem, no
    traceback; all run at once (they are separate processes)."""
    campaign = Campaign("files and arguments")
    not_utf8 = tmp_path / "latin1.yaml"
    not_utf8.write_bytes(params_path.read_bytes() + "\n# caf\xe9\n".encode("latin-1"))
    yaml_error = tmp_path / "syntax.yaml"
    yaml_error.write_text("/**:\n  ros__parameters:\n    vehicle: [1, 2\n")
    bringup = [sys.executable, "-m", "stepclimb_ros.tools.bringup", "--sim", "--params"]
    experiment = [str(BIN / "stepclimb-experiment")]
    reference = [str(BIN / "stepclimb-reference")]
    cases = [
        ("bringup: a YAML syntax error", [*bringup, str(yaml_error)], "syntax.yaml"),
        ("bringup: a file that is not UTF-8", [*bringup, str(not_utf8)], "UTF-8"),
        (
            "bringup: simulation.seed -1",
            [*bringup, str(_params_with(params_path, tmp_path, "seed.yaml", "seed: 0", "seed: -1"))],
            "-1",
        ),
        (
            "bringup: a mixed-type list",
            [
                *bringup,
                str(
                    _params_with(
                        params_path, tmp_path, "mixed.yaml", "wheel_radius: 0.066", "wheel_radius: [0.066, abc]"
                    )
                ),
            ],
            "wheel_radius",
        ),
        (
            "bringup: a negative wheel radius",
            [
                *bringup,
                str(_params_with(params_path, tmp_path, "radius.yaml", "wheel_radius: 0.066", "wheel_radius: -1.0")),
            ],
            "-1.0",
        ),
        (
            "bringup: a wheel radius of 1e-300 m (a MuJoCo traceback once)",
            [
                *bringup,
                str(_params_with(params_path, tmp_path, "tiny.yaml", "wheel_radius: 0.066", "wheel_radius: 1.0e-300")),
            ],
            "wheel_radius = 1e-300",
        ),
        (
            "bringup: an unknown simulation key",
            [
                *bringup,
                str(
                    _params_with(params_path, tmp_path, "unknown.yaml", "seed: 0", "seed: 0\n      no_such_setting: 3")
                ),
            ],
            "no_such_setting",
        ),
        ("bringup: a file that does not exist", [*bringup, str(tmp_path / "absent.yaml")], "absent.yaml"),
        (
            "bringup: a key given twice",
            [
                *bringup,
                str(_params_with(params_path, tmp_path, "twice.yaml", "      seed: 0", "      seed: 0\n      seed: 1")),
            ],
            "'seed' is given twice",
        ),
        (
            "bringup: an override no node declares",
            [
                sys.executable,
                "-m",
                "stepclimb_ros.tools.bringup",
                "--only",
                "reference_node",
                "--ros-args",
                "-p",
                "no_such_parameter:=1",
            ],
            "no_such_parameter",
        ),
        ("experiment: --seed -1", [*experiment, "table2", "--seed", "-1"], "-1"),
        ("reference: --vx 1e308", [*reference, "--vx", "1e308"], "1e+308"),
        (
            "reference: --mode fixed --vx 1e308 --json",
            [*reference, "--mode", "fixed", "--vx", "1e308", "--json"],
            "1e+308",
        ),
        (
            "reference: --set front_pitch_rate=1e308",
            [*reference, "--vx", "0.1", "--set", "front_pitch_rate=1e308"],
            "1e+308",
        ),
        ("reference: --set front_pitch=5", [*reference, "--vx", "0.1", "--set", "front_pitch=5"], "front_pitch"),
        (
            "reference: --vx -1e-3 --wz -inf (negative numbers are values)",
            [*reference, "--vx", "-1e-3", "--wz", "-inf"],
            "wz = -inf",
        ),
        ("experiment: --friction -1e-3", [*experiment, "table2", "--friction", "-1e-3"], "--friction -0.001"),
    ]
    huge = tmp_path / "huge.yaml"
    huge.write_text(params_path.read_text() + "\n# " + "x" * (50 << 20) + "\n")
    steps = {
        count: _params_with(
            params_path,
            tmp_path,
            f"steps_{count}.yaml",
            "step_heights: [0.065]",
            "step_heights: [" + ", ".join(["0.01"] * count) + "]",
        )
        for count in (101, 10_000)
    }
    for count, path in steps.items():
        path.write_text(
            path.read_text().replace("step_distances: [0.3]", "step_distances: [" + ", ".join(["0.3"] * count) + "]", 1)
        )
    big_value = _params_with(params_path, tmp_path, "big_value.yaml", "mode: configuration", "mode: " + "x" * 900_000)
    cases += [
        (
            "bringup: a 900 kB bad value (a 52 MB error line once): the line cut, the rest counted",
            [*bringup, str(big_value)],
            "899,",
        ),
        ("bringup: a 50 MB params file (3.1 GB and a minute once)", [*bringup, str(huge)], "refused unread"),
        ("bringup: a 10,000-step world (3.1 GB and a minute once)", [*bringup, str(steps[10_000])], "10,000 items"),
        ("bringup: a 101-step world", [*bringup, str(steps[101])], "101 steps: at most 100"),
    ]
    record = [str(BIN / "stepclimb-record")]
    for index, (what, content) in enumerate(
        (("random bytes", random.Random(7).randbytes(5000)), ("an empty file", b""), ("text", b"not a bag\n" * 100))
    ):
        bag = tmp_path / f"not_mcap_{index}"
        bag.mkdir()
        (bag / f"not_mcap_{index}.mcap").write_bytes(content)
        cases.append(
            (
                f"record --reindex on an .mcap of {what} (exit 0 and an empty bag once)",
                [*record, "--reindex", str(bag)],
                "is not an MCAP file",
            )
        )
    # --ros-args --params-file, as a single node or the bringup passes it to rclpy: rcl's own parse
    # error was a traceback and a log line, exit 1.
    node_files = [
        ("a YAML syntax error", "reference_node:\n  ros__parameters:\n    mode: [fixed\n", "line 4"),
        ("a mixed-type list", "reference_node:\n  ros__parameters:\n    max_joint_rate: [1, fast]\n", "max_joint_rate"),
        (
            "an int beside a double in a list",
            "wheel_driver_node:\n  ros__parameters:\n    feedback_ids: [1, 2.5]\n",
            "feedback_ids",
        ),
        ("a list in a list", "joint_state_node:\n  ros__parameters:\n    can_channel: [[1], [2]]\n", "can_channel"),
        (
            "a key given twice",
            "reference_node:\n  ros__parameters:\n    mode: fixed\n    mode: configuration\n",
            "'mode' is given twice",
        ),
    ]
    for index, (problem, text, said) in enumerate(node_files):
        path = tmp_path / f"node_params_{index}.yaml"
        path.write_text(text)
        cases.append(
            (
                f"reference_node --ros-args --params-file with {problem}",
                [str(BIN / "reference_node"), "--ros-args", "--params-file", str(path)],
                said,
            )
        )
        cases.append(
            (
                f"bringup --ros-args --params-file with {problem}",
                [
                    sys.executable,
                    "-m",
                    "stepclimb_ros.tools.bringup",
                    "--only",
                    "reference_node",
                    "--ros-args",
                    "--params-file",
                    str(path),
                ],
                said,
            )
        )
    processes = [
        (label, subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True), said)
        for label, argv, said in cases
    ]
    for label, process, said in processes:
        with campaign.case(label):
            out, err = process.communicate(timeout=120)
            lines = [
                line for line in err.splitlines() if line.strip() and not line.startswith("[INFO]")
            ]  # a node's start-up line may come first
            assert process.returncode == 2, f"exit {process.returncode}: {err[-300:]}"
            assert "Traceback" not in err and len(lines) == 1, f"stderr: {err[-400:]}"
            assert said in lines[0], f"{said!r} not in {lines[0][:300]!r}"
            assert len(lines[0]) <= 1200, f"an error line of {len(lines[0]):,} characters"
            assert "Infinity" not in out, out[:200]
    # A SIGINT while a program starts: one line and exit 130, or (once its nodes run) the safe stop
    # and exit 0; never a traceback. Timed from rclpy's library appearing in the process's maps
    # (the package is imported before rclpy): Python's own start-up before it (site, the console
    # script's first line) is not the package's, and lasted 30-150 ms here, longer under load.
    interrupted = []
    for delay in (0.0, 0.1, 0.3, 0.6, 1.0, 2.0):
        for program in ([str(BIN / "stepclimb-bringup"), "--sim"], [str(BIN / "reference_node")]):
            process = subprocess.Popen(program, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            _wait_for_library(process, "_rclpy_pybind11", 60.0)
            time.sleep(delay)
            process.send_signal(signal.SIGINT)
            interrupted.append(
                (
                    f"SIGINT {delay} s after rclpy loaded in {Path(program[0]).name}: exit 130 or 0, no traceback",
                    delay,
                    process,
                )
            )
    for label, _, process in interrupted:
        with campaign.case(label):
            _, err = _communicate_or_explain(process, 60.0)
            # On one line (the campaign keeps a failure's first): the traceback's end, which names it.
            assert "Traceback" not in err, (
                f"exit {process.returncode}, stderr ends: " + " | ".join(err.strip().splitlines()[-5:])[-400:]
            )
            if process.returncode == 130:
                lines = [line for line in err.splitlines() if line.strip()]
                # One line in the message: the campaign keeps the first line of a failure only.
                assert lines == [
                    f"{Path(cast('list[str]', process.args)[0]).name}: interrupted (SIGINT) before it ran"
                ], f"{len(lines)} lines on stderr: " + " | ".join(lines)[-600:]
            else:
                assert process.returncode == 0, f"exit {process.returncode}: {err[-300:]}"
    for cut in (0.5, 0.9):
        with campaign.case(
            f"a closed bag whose MCAP file was cut at {cut:.0%}: analyze names --reindex, which recovers every whole "
            "chunk"
        ):
            bag, sent = _chunked_bag(tmp_path / f"cut_{round(cut * 100)}", chunks=10, per_chunk=100)
            file = next(bag.glob("*.mcap"))
            data = file.read_bytes()
            file.write_bytes(data[: round(len(data) * cut)])
            analyzed = subprocess.run(
                [str(BIN / "stepclimb-analyze"), str(bag)], capture_output=True, text=True, timeout=120
            )
            assert analyzed.returncode == 2 and "--reindex" in analyzed.stderr, analyzed.stderr[-300:]
            recovered = subprocess.run([*record, "--reindex", str(bag)], capture_output=True, text=True, timeout=120)
            assert recovered.returncode == 0, recovered.stderr[-300:]
            found = bag_velocities(bag)
            assert found == sent[: len(found)], "the recovered messages are not the first ones written"
            assert len(found) >= 100 * int(cut * 10 - 1), (
                f"{len(found)} of {len(sent)} recovered from a file cut at {cut:.0%}"
            )
            assert (bag / "metadata.yaml.damaged").exists() and next(bag.glob("*.unclosed"), None) is not None, (
                "the damaged files were not kept"
            )
    campaign.finish()


def _communicate_or_explain(process: subprocess.Popen, timeout: float) -> tuple[str, str]:
    """``process.communicate``; if it has not ended within ``timeout`` s, fail with what it was
    doing (its threads and their kernel wait channels) and whether a second SIGINT ends it: a
    first one that did not end it was lost somewhere."""
    try:
        return process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        tasks = Path(f"/proc/{process.pid}/task")
        threads = (
            sorted(
                f"{(t / 'comm').read_text().strip()}@{(t / 'wchan').read_text().strip() or '-'}"
                for t in tasks.iterdir()
            )
            if tasks.exists()
            else []
        )
        process.send_signal(signal.SIGINT)
        try:
            _, err = process.communicate(timeout=20)
            second = f"a second SIGINT ended it: exit {process.returncode}, stderr {err[-300:]!r}"
        except subprocess.TimeoutExpired:
            process.kill()
            process.communicate()
            second = "a second SIGINT did not end it either (killed)"
        pytest.fail(f"still running {timeout:g} s after the SIGINT; threads {threads[:12]} ({len(threads)}); {second}")


def _wait_for_library(process: subprocess.Popen, library: str, timeout: float) -> None:
    """Until ``library`` is mapped in ``process`` (Linux's /proc/PID/maps)."""
    deadline = time.monotonic() + timeout
    maps = Path(f"/proc/{process.pid}/maps")
    while time.monotonic() < deadline and process.poll() is None:
        try:
            if library in maps.read_text():
                return
        except OSError:
            pass
        time.sleep(0.002)
    pytest.fail(f"{process.args!r}: {library} not loaded within {timeout} s (exit {process.poll()})")


def _chunked_bag(path, chunks: int, per_chunk: int):
    """A closed MCAP bag of ``chunks`` chunks (a checkpoint closes each), and the velocities written."""
    from stepclimb_ros.bags.recording import BagWriter

    with BagWriter(path) as bag:
        sent = write_numbered_references(bag, chunks * per_chunk, checkpoint_every=per_chunk)
    return path, sent
