"""reference_node with real rclpy: cmd_vel and joint_states in, wheel_reference out."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from graph_tools import spin_until, statuses, value
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from stepclimb_ros.core.kinematics import BodyTwist
from stepclimb_ros.core.reference import Mode, ReferenceGenerator
from stepclimb_ros.nodes.reference_node import ReferenceNode

if TYPE_CHECKING:
    from rclpy.context import Context

pytestmark = pytest.mark.graph
JOINTS = ["front_pitch", "front_roll", "rear_pitch", "rear_roll"]
CLIMBING = ([0.35, 0.0, -0.1, 0.0], [0.8, 0.0, -0.2, 0.0])
DIAGNOSTICS = "reference_node: reference"


class Rig:
    def __init__(self, overrides: list[Parameter]) -> None:
        self.node = ReferenceNode(parameter_overrides=overrides)
        self.helper = Node("teleop")
        self.stamped = self.node.commands.stamped
        self.cmd = self.helper.create_publisher(TwistStamped if self.stamped else Twist, "cmd_vel", 10)
        self.sensors = Node("joint_state_node")  # the expected publisher of joint_states
        self.joints = self.sensors.create_publisher(JointState, "joint_states", 10)
        self.odom = self.sensors.create_publisher(Odometry, "odom", 10)
        self.references: list[JointState] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.helper.create_subscription(JointState, "wheel_reference", self.references.append, 50)
        self.helper.create_subscription(DiagnosticArray, "diagnostics", self.diagnostics.append, 10)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.executor.add_node(self.helper)
        self.executor.add_node(self.sensors)
        self.vx = 0.25
        self.send_joints = True
        self.send_odom = True
        """odom at rest, as joint_state_node publishes it (the default body_velocity places its path by it)."""

    def publish(self) -> None:
        twist = Twist()
        twist.linear.x = self.vx
        if self.stamped:
            message = TwistStamped()
            message.header.stamp = self.helper.get_clock().now().to_msg()
            message.twist = twist
            self.cmd.publish(message)
        else:
            self.cmd.publish(twist)
        if self.send_joints:
            self.joints.publish(JointState(name=JOINTS, position=CLIMBING[0], velocity=CLIMBING[1]))
        if self.send_odom:
            self.publish_odom()

    def publish_odom(self) -> None:
        message = Odometry(child_frame_id="frame_4")
        message.header.stamp = self.sensors.get_clock().now().to_msg()
        self.odom.publish(message)

    def omega(self) -> list[float]:
        return list(self.references[-1].velocity) if self.references else []

    def shutdown(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.helper.destroy_node()
        self.sensors.destroy_node()


@pytest.fixture
def rig(ros, request):
    rig = Rig(getattr(request, "param", []) + [Parameter("max_linear_acceleration", value=10.0)])
    yield rig
    rig.shutdown()


def _expected(vehicle, mode: Mode) -> list[float]:
    return list(ReferenceGenerator(vehicle).compute(BodyTwist(0.25), *CLIMBING, mode).omega)


def _close(actual: list[float], expected: list[float]) -> bool:
    return len(actual) == len(expected) and all(abs(a - e) < 1e-6 for a, e in zip(actual, expected))


@pytest.mark.parametrize(
    "rig", [[], [Parameter("cmd_vel_stamped", value=True)]], indirect=True, ids=["Twist", "TwistStamped"]
)
def test_command_and_joints_give_the_configuration_reference(rig, vehicle) -> None:
    expected = _expected(vehicle, Mode.CONFIGURATION)
    spin_until(
        rig.executor, lambda: _close(rig.omega(), expected), 5.0, f"wheel_reference {expected}", every=rig.publish
    )
    assert list(rig.references[-1].name) == list(vehicle.wheel_names)
    assert expected != _expected(vehicle, Mode.FIXED)  # the configuration matters for this state


def test_mode_switches_at_run_time_and_bad_values_are_refused(rig, vehicle) -> None:
    spin_until(
        rig.executor,
        lambda: _close(rig.omega(), _expected(vehicle, Mode.CONFIGURATION)),
        5.0,
        "configuration",
        every=rig.publish,
    )
    assert rig.node.set_parameters([Parameter("mode", value="fixed")])[0].successful
    spin_until(
        rig.executor, lambda: _close(rig.omega(), _expected(vehicle, Mode.FIXED)), 5.0, "fixed", every=rig.publish
    )
    refused = rig.node.set_parameters([Parameter("mode", value="config")])[0]
    assert not refused.successful and "mode = 'config'" in refused.reason
    assert not rig.node.set_parameters([Parameter("joint_state_policy", value="halt")])[0].successful
    assert not rig.node.set_parameters([Parameter("control_rate", value=50.0)])[0].successful  # read-only
    assert not rig.node.set_parameters([Parameter("cmd_vel_timeout", value=-1.0)])[0].successful  # out of range
    # In range, but shorter than two 100 Hz control periods: the references would flap.
    contradiction = rig.node.set_parameters([Parameter("joint_state_timeout", value=0.005)])[0]
    assert (
        not contradiction.successful
        and "joint_state_timeout = 0.005 s is shorter than two control periods" in contradiction.reason
    )
    assert rig.node.config.joint_state_timeout == 0.1
    spin_until(
        rig.executor,
        lambda: any(value(s, "mode") == "fixed" for s in statuses(rig.diagnostics, DIAGNOSTICS)),
        3.0,
        "mode on diagnostics",
        every=rig.publish,
    )
    status = statuses(rig.diagnostics, DIAGNOSTICS)[-1]
    assert float(value(status, "c")) == 1.0


def test_cmd_vel_timeout_zeroes_the_references(rig, vehicle) -> None:
    spin_until(
        rig.executor,
        lambda: _close(rig.omega(), _expected(vehicle, Mode.CONFIGURATION)),
        5.0,
        "moving",
        every=rig.publish,
    )

    def joints_only() -> None:  # and odom: what joint_state_node publishes, without a teleop
        rig.joints.publish(JointState(name=JOINTS, position=CLIMBING[0], velocity=CLIMBING[1]))
        rig.publish_odom()

    took = spin_until(
        rig.executor, lambda: rig.omega() and not any(rig.omega()), 3.0, "zero references", every=joints_only
    )
    assert took >= 0.45  # cmd_vel_timeout 0.5 s: not before

    # After a teleop stops, the node is idle: OK, not a warning that never clears.
    def idle() -> bool:
        found = statuses(rig.diagnostics, DIAGNOSTICS)
        return bool(found) and "idle (no cmd_vel for" in found[-1].message and found[-1].level == DiagnosticStatus.OK

    spin_until(rig.executor, idle, 3.0, "OK idle on diagnostics", every=joints_only)


@pytest.mark.parametrize(
    "rig", [[], [Parameter("joint_state_policy", value="fixed")]], indirect=True, ids=["stop", "fixed"]
)
def test_stale_joint_states_apply_the_policy(rig, vehicle) -> None:
    rig.send_joints = False
    policy = rig.node.config.policy.value
    expected = [0.0] * 7 if policy == "stop" else _expected(vehicle, Mode.FIXED)
    spin_until(rig.executor, lambda: _close(rig.omega(), expected), 5.0, f"{policy} references", every=rig.publish)
    spin_until(
        rig.executor,
        lambda: any(s.level == DiagnosticStatus.ERROR for s in statuses(rig.diagnostics, DIAGNOSTICS)),
        3.0,
        "ERROR",
        every=rig.publish,
    )
    assert "joint state stale" in statuses(rig.diagnostics, DIAGNOSTICS)[-1].message


def test_incomplete_joint_state_is_not_used(rig) -> None:
    rig.send_joints = False

    def partial() -> None:
        rig.publish()
        rig.joints.publish(JointState(name=JOINTS[:2], position=[0.1, 0.0], velocity=[0.0, 0.0]))

    spin_until(
        rig.executor, lambda: rig.node.controller.joint_states_incomplete > 5, 3.0, "incomplete counted", every=partial
    )
    assert not any(rig.omega())  # still stale: stopped


def test_non_finite_cmd_vel_is_rejected(rig) -> None:
    rig.vx = float("nan")
    spin_until(rig.executor, lambda: rig.node.controller.commands_rejected > 3, 3.0, "rejections", every=rig.publish)
    assert "vx = nan" in rig.node.controller.last_rejection
    assert not any(rig.omega())


@pytest.mark.parametrize(
    ("message_type", "seen"),
    [(TwistStamped, "geometry_msgs/msg/TwistStamped"), (String, "std_msgs/msg/String")],
    ids=["stamped", "string"],
)
def test_a_cmd_vel_publisher_of_another_type_is_reported_while_it_is_there(rig, message_type, seen) -> None:
    """Reported with its type while it publishes, a second one of yet another type as well, and
    the report cleared once both have gone (it once stayed WARN for ever, and only the first was
    ever named)."""
    # Another context is another DDS participant, as another process would be: one participant
    # refuses a second type on a topic it already has.
    contexts: list[Context] = []
    nodes: list[Node] = []
    second_type, second_seen = (
        (String, "std_msgs/msg/String")
        if message_type is TwistStamped
        else (TwistStamped, "geometry_msgs/msg/TwistStamped")
    )

    def publisher(kind):
        context = rclpy.Context()
        rclpy.init(context=context)
        contexts.append(context)
        node = Node(f"other_teleop_{len(nodes)}", context=context)
        nodes.append(node)
        return node.create_publisher(kind, "cmd_vel", 10)

    def last_status():
        found = statuses(rig.diagnostics, DIAGNOSTICS)
        return found[-1] if found else None

    try:
        first = publisher(message_type)

        def reported(*types: str) -> bool:
            status = last_status()
            return (
                status is not None
                and "other type" in value(status, "cmd_vel_type")
                and all(t in status.message for t in types)
            )

        spin_until(
            rig.executor,
            lambda: reported(seen),
            4.0,
            f"{seen} in the status message",
            every=lambda: first.publish(message_type()),
        )
        assert last_status().level >= DiagnosticStatus.WARN
        second = publisher(second_type)
        spin_until(
            rig.executor,
            lambda: reported(seen, second_seen),
            4.0,
            f"{seen} and {second_seen} in the status message",
            every=lambda: (first.publish(message_type()), second.publish(second_type())),
        )
    finally:
        for node in nodes:
            node.destroy_node()
        for context in contexts:
            rclpy.shutdown(context=context)
    spin_until(
        rig.executor,
        lambda: (
            (s := last_status()) is not None and "other type" not in value(s, "cmd_vel_type") and seen not in s.message
        ),
        5.0,
        "the report cleared once they left",
        every=rig.publish,
    )
    assert not rig.node.commands.type_watch.problem


def test_shutdown_publishes_zero(rig, vehicle) -> None:
    spin_until(
        rig.executor,
        lambda: _close(rig.omega(), _expected(vehicle, Mode.CONFIGURATION)),
        5.0,
        "moving",
        every=rig.publish,
    )
    rig.references.clear()
    rig.node.shutdown()
    # References computed before the shutdown may still be in flight; the last ones are zero.
    spin_until(
        rig.executor, lambda: sum(1 for m in rig.references if not any(m.velocity)) >= 3, 2.0, "three zero references"
    )
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        rig.executor.spin_once(timeout_sec=0.01)
    assert not any(rig.references[-1].velocity)


def test_a_joint_state_with_absurd_rates_stops_the_wheels_and_the_node_goes_on(rig, vehicle) -> None:
    """Two rates of 1e308 from a foreign node used to overflow the core and end the whole bringup.
    Now the message is refused: zero references, ERROR naming the value, and the node runs on."""
    spin_until(
        rig.executor,
        lambda: _close(rig.omega(), _expected(vehicle, Mode.CONFIGURATION)),
        5.0,
        "moving",
        every=rig.publish,
    )
    rig.send_joints = False

    def absurd() -> None:
        rig.publish()
        rig.joints.publish(JointState(name=JOINTS, position=CLIMBING[0], velocity=[1e308, 1e308, 0.0, 0.0]))

    spin_until(rig.executor, lambda: rig.omega() and not any(rig.omega()), 3.0, "zero references", every=absurd)

    def refused() -> bool:
        found = statuses(rig.diagnostics, DIAGNOSTICS)
        return (
            bool(found)
            and found[-1].level == DiagnosticStatus.ERROR
            and "rate = 1e+308 rad/s is beyond max_joint_rate" in found[-1].message
        )

    spin_until(rig.executor, refused, 3.0, "ERROR naming the rate", every=absurd)
    rig.send_joints = True
    spin_until(
        rig.executor,
        lambda: _close(rig.omega(), _expected(vehicle, Mode.CONFIGURATION)),
        5.0,
        "moving again",
        every=rig.publish,
    )


def test_a_foreign_joint_states_publisher_holds_every_reference_at_zero_until_it_leaves(rig, vehicle) -> None:
    """A node other than joint_state_source publishes joint_states, as a foreign node on the robot
    could: every reference is zero, ERROR names it (SROS2, config/sros2, is the lock on a robot;
    this is the belt), and once it is gone the references come back."""
    expected = _expected(vehicle, Mode.CONFIGURATION)
    spin_until(rig.executor, lambda: _close(rig.omega(), expected), 5.0, "moving references", every=rig.publish)
    intruder = rig.helper.create_publisher(JointState, "joint_states", 10)

    def intruder_publishes() -> None:
        rig.publish()
        intruder.publish(
            JointState(name=JOINTS, position=CLIMBING[0], velocity=CLIMBING[1])
        )  # plausible, and not its to send

    def named() -> bool:
        found = statuses(rig.diagnostics, DIAGNOSTICS)
        return (
            bool(found)
            and "joint_states also published by ['/teleop']" in found[-1].message
            and found[-1].level == DiagnosticStatus.ERROR
        )

    spin_until(rig.executor, named, 3.0, "ERROR naming the foreign publisher", every=intruder_publishes)
    count = len(rig.references)
    spin_until(
        rig.executor, lambda: len(rig.references) > count + 10, 3.0, "references meanwhile", every=intruder_publishes
    )
    assert all(not any(m.velocity) for m in rig.references[count:]), (
        "a non-zero reference while a stranger publishes joint_states"
    )
    rig.helper.destroy_publisher(intruder)
    spin_until(
        rig.executor,
        lambda: _close(rig.omega(), expected),
        5.0,
        "moving references once the stranger is gone",
        every=rig.publish,
    )


def test_accept_foreign_joint_states_lets_a_second_publisher_through_with_a_warning(rig, vehicle) -> None:
    assert rig.node.set_parameters([Parameter("accept_foreign_joint_states", value=True)])[0].successful
    intruder = rig.helper.create_publisher(JointState, "joint_states", 10)
    del intruder  # kept alive by the node; its existence on the graph is the point

    def warned() -> bool:
        found = statuses(rig.diagnostics, DIAGNOSTICS)
        return (
            bool(found)
            and "(accepted: accept_foreign_joint_states is true)" in found[-1].message
            and found[-1].level == DiagnosticStatus.WARN
        )

    spin_until(rig.executor, warned, 3.0, "WARN naming the accepted publisher", every=rig.publish)
    spin_until(
        rig.executor,
        lambda: _close(rig.omega(), _expected(vehicle, Mode.CONFIGURATION)),
        5.0,
        "moving references",
        every=rig.publish,
    )


def _zero_then_moving(references: list[JointState]) -> bool:
    moving = [any(m.velocity) for m in references]
    return False in moving and True in moving[moving.index(False) :]


def test_a_refused_joint_state_gives_zero_references_at_once(rig, vehicle) -> None:
    """A joint state refused as implausible makes the joint state stale at once: its zero
    references go out before the next good sample, even when that sample follows immediately
    (before, the zero waited for a timer step or a command that might never come between)."""
    expected = _expected(vehicle, Mode.CONFIGURATION)
    spin_until(rig.executor, lambda: _close(rig.omega(), expected), 5.0, "moving references", every=rig.publish)
    for label, message in (
        ("1e6 s in the future", JointState(name=JOINTS, position=CLIMBING[0], velocity=CLIMBING[1])),
        ("rate 1e3 rad/s", JointState(name=JOINTS, position=CLIMBING[0], velocity=[1e3, 0.0, 0.0, 0.0])),
    ):
        if label.endswith("future"):
            message.header.stamp.sec = rig.node.get_clock().now().to_msg().sec + 1_000_000
        # The node's 100 Hz timer answers in between, in any order with the two messages, and the
        # subscription is best effort: look for a zero followed by a moving reference (without the
        # fix the first zero would come only when the state went stale, 0.1 s after the good
        # sample, and nothing would move after it), up to three tries.
        for _ in range(3):
            good = JointState(name=JOINTS, position=CLIMBING[0], velocity=CLIMBING[1])
            rig.joints.publish(good)
            spin_until(
                rig.executor,
                lambda: _close(rig.omega(), expected),
                2.0,
                "moving references before the refused joint state",
                every=rig.publish,
            )
            count = len(rig.references)
            rig.joints.publish(message)
            rig.joints.publish(good)  # the good sample right after
            deadline = time.monotonic() + 0.5
            # Only cmd_vel meanwhile: more joint states on the best-effort, depth-5 subscription
            # could push the refused one out of its queue before the node reads it (a loaded run).
            rig.send_joints = False
            while time.monotonic() < deadline and not _zero_then_moving(rig.references[count:]):
                rig.publish()
                rig.executor.spin_once(timeout_sec=0.005)
            rig.send_joints = True
            if _zero_then_moving(rig.references[count:]):
                break
        else:
            pytest.fail(f"{label}: no zero reference between the refused and the good joint state in three tries")


@pytest.mark.parametrize("rig", [[Parameter("body_velocity", value="odometry")]], indirect=True)
def test_body_velocity_odometry_follows_odom_when_faster_and_warns_without_it(rig, vehicle) -> None:
    """No odom: the row_median estimate and a WARN; odom faster than the command: wheel 4's
    velocity from it (frame_4 on REP-103 axes)."""
    rig.send_odom = False
    spin_until(
        rig.executor,
        lambda: len(rig.omega()) == 7 and rig.omega() == pytest.approx(_expected(vehicle, Mode.CONFIGURATION)),
        5.0,
        "the row_median reference without odom",
        every=rig.publish,
    )
    spin_until(
        rig.executor,
        lambda: any(
            s.level == DiagnosticStatus.WARN and "no odom yet" in s.message
            for s in statuses(rig.diagnostics, DIAGNOSTICS)
        ),
        5.0,
        "a WARN that odom is missing",
        every=rig.publish,
    )
    odom = rig.sensors.create_publisher(Odometry, "odom", 10)
    expected = list(
        ReferenceGenerator(vehicle).compute(BodyTwist(0.25), *CLIMBING, reference_velocity=(0.4, 0.1, 0.0)).omega
    )

    def both() -> None:
        message = Odometry(child_frame_id="frame_4")
        message.header.stamp = rig.sensors.get_clock().now().to_msg()
        message.twist.twist.linear.x, message.twist.twist.linear.z = 0.4, 0.1  # forward and up
        odom.publish(message)
        rig.publish()

    spin_until(
        rig.executor,
        lambda: rig.omega() == pytest.approx(expected),
        5.0,
        "the reference from odom's velocity",
        every=both,
    )


@pytest.mark.parametrize("rig", [[Parameter("body_velocity", value="front_path")]], indirect=True)
def test_body_velocity_front_path_is_placed_by_odom_and_cleared_without_it(rig, vehicle) -> None:
    """odom's forward speed moves the front row's path memory (core/front_path.py); with no rise
    remembered the reference is the row median's, and when odom stops the memory is cleared and
    diagnostics warn."""
    rig.send_odom = False  # this test's own odom, then none
    odom = rig.sensors.create_publisher(Odometry, "odom", 10)

    def both() -> None:
        message = Odometry(child_frame_id="frame_4")
        message.header.stamp = rig.sensors.get_clock().now().to_msg()
        message.twist.twist.linear.x = 0.25
        odom.publish(message)
        rig.publish()

    path = rig.node.controller.front_path
    spin_until(rig.executor, lambda: path.distance > 0.05, 10.0, "the path's distance from odom", every=both)
    assert rig.omega() == pytest.approx(_expected(vehicle, Mode.CONFIGURATION))  # flat: the row median's
    assert len(path.points) >= 2
    spin_until(
        rig.executor,
        lambda: (
            not path.points
            and any(
                s.level == DiagnosticStatus.WARN and "odom" in s.message for s in statuses(rig.diagnostics, DIAGNOSTICS)
            )
        ),
        5.0,
        "the memory cleared and a WARN once odom stops",
        every=rig.publish,
    )
    assert rig.omega() == pytest.approx(_expected(vehicle, Mode.CONFIGURATION))


def test_an_integer_is_taken_for_a_floating_point_parameter(rig) -> None:
    """``ros2 param set /reference_node max_linear_acceleration 5`` sends an integer: taken as 5.0,
    range-checked as any double (it was refused as "expected Type.DOUBLE got Type.INTEGER")."""
    node = rig.node
    assert node.set_parameters([Parameter("max_linear_acceleration", Parameter.Type.INTEGER, 5)])[0].successful
    value = node.get_parameter("max_linear_acceleration")
    assert value.type_ == Parameter.Type.DOUBLE and value.value == 5.0
    assert node.config.limits.max_linear_acceleration == 5.0
    refused = node.set_parameters([Parameter("max_linear_acceleration", Parameter.Type.INTEGER, 500)])[0]
    assert not refused.successful and "max_linear_acceleration" in refused.reason
    assert not node.set_parameters([Parameter("mode", Parameter.Type.INTEGER, 1)])[
        0
    ].successful  # a string stays a string


def test_statuses_are_named_after_the_namespace_and_carry_a_hardware_id(ros) -> None:
    """Two robots on one /diagnostics are told apart (diagnostic_updater's use_fqn naming), and a
    software node says "none" for its hardware id, as diagnostic_updater asks."""
    node = ReferenceNode(namespace="robot1")
    listener = Node("diagnostics_listener")
    arrays: list[DiagnosticArray] = []
    listener.create_subscription(DiagnosticArray, "/diagnostics", arrays.append, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(listener)
    try:
        spin_until(
            executor,
            lambda: bool(statuses(arrays, "robot1/reference_node: reference")),
            5.0,
            "robot1/reference_node's status",
        )
        assert statuses(arrays, "robot1/reference_node: reference")[-1].hardware_id == "none"
    finally:
        executor.shutdown()
        node.destroy_node()
        listener.destroy_node()


@pytest.mark.parametrize(
    "rig",
    [[], [Parameter("cmd_vel_stamped", value=True)]],
    indirect=True,
    ids=["Twist", "TwistStamped with a zero stamp"],
)
def test_commands_that_queued_while_the_node_stood_are_refused_as_stale(rig, vehicle) -> None:
    """The backlog a node finds after standing still (SIGSTOP, a starved process) is refused: a
    teleop that stopped 0.9 s ago does not drive the wheels."""
    rig.vx = 0.0
    spin_until(
        rig.executor,
        lambda: bool(rig.references) and not any(rig.omega()),
        5.0,
        "zero references at standstill",
        every=rig.publish,
    )
    backlog = Twist()
    backlog.linear.x = 0.25
    for _ in range(5):  # the reader keeps 5 (CONTROL_SUBSCRIPTION_QOS): every one of them stale
        rig.cmd.publish(TwistStamped(twist=backlog) if rig.stamped else backlog)  # a zero stamp: judged as unstamped
        time.sleep(0.02)
    time.sleep(0.9)  # the node does not spin: the commands wait in its queue
    rejected = rig.node.controller.commands_rejected
    count = len(rig.references)

    def joints_only() -> None:
        rig.joints.publish(JointState(name=JOINTS, position=CLIMBING[0], velocity=CLIMBING[1]))

    spin_until(
        rig.executor,
        lambda: rig.node.controller.commands_rejected >= rejected + 5,
        2.0,
        "the 5 queued commands refused",
        every=joints_only,
    )
    assert "after this node stood still for" in rig.node.controller.last_rejection, rig.node.controller.last_rejection
    start = time.monotonic()
    spin_until(rig.executor, lambda: time.monotonic() - start > 0.3, 1.0, "0.3 s more", every=joints_only)
    moving = [list(m.velocity) for m in rig.references[count:] if any(m.velocity)]
    assert not moving, f"references from queued commands: {moving[:2]}"
    rig.vx = 0.25  # and a fresh command drives (TwistStamped carries its stamp from here)
    spin_until(rig.executor, lambda: any(rig.omega()), 3.0, "references from a fresh command", every=rig.publish)
    assert rig.node.controller.commands_rejected == rejected + 5, "a fresh command was refused as backlog"
