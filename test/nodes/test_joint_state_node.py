"""joint_state_node with real rclpy: sensor frames on a virtual CAN bus in, joint_states out."""

from __future__ import annotations

import contextlib
import math
import re
import time
import uuid
from typing import TYPE_CHECKING, Any

import can
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from graph_tools import spin_until, statuses, value
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState

from stepclimb_ros.core.can_protocol import MotorProtocol
from stepclimb_ros.nodes.joint_state_node import JointStateNode

if TYPE_CHECKING:
    from collections.abc import Iterator

pytestmark = pytest.mark.graph
DIAGNOSTICS = "joint_state_node: joints"


class SensorBoard:
    """The test's sensor board: joint-sensor frames on the virtual channel, as the DBC describes."""

    def __init__(self, channel: str, dbc) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.protocol = MotorProtocol(dbc, {}, {})
        self.angles = {"front_pitch": 0.0, "front_roll": 0.0, "rear_pitch": 0.0, "rear_roll": 0.0}
        self.front_silent = False
        self.time = 0.0

    def send(self) -> None:
        self.time += 0.01
        messages = ["RearTiltSensor"] if self.front_silent else ["FrontJointSensors", "RearTiltSensor"]
        for message in messages:
            self.send_frame(message)

    def send_frame(self, message: str) -> None:
        frame_id, data = self.protocol.encode_joint_sample(message, self.angles)
        self.bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))


@pytest.fixture
def rig(ros, params_path):
    yield from _rig(params_path)


@pytest.fixture(params=["single", "events"])
def arrival_rig(ros, params_path, request):
    """Under rclpy's SingleThreadedExecutor and under the EventsExecutor stepclimb-bringup spins
    (which has no guard conditions: the arrival is a task handed to the executor)."""
    executor = SingleThreadedExecutor if request.param == "single" else EventsExecutor
    yield from _rig(params_path, *_on_arrival(1.0), executor_factory=executor)


@pytest.fixture
def fast_arrival_rig(ros, params_path):
    # 20 Hz: the bound of a period and a half is 75 ms, so the test sees many messages in a second.
    yield from _rig(params_path, *_on_arrival(20.0), Parameter("imu_source", value="imu_driver"))


def _on_arrival(rate: float) -> list[Parameter]:
    """``publish_on: arrival`` at ``rate``; a reading and an IMU sample stay valid for a second
    (a test waits 0.2 s between the parts of one)."""
    return [
        Parameter("publish_on", value="arrival"),
        Parameter("publish_rate", value=rate),
        Parameter("sensor_timeout", value=1.0),
        Parameter("imu_timeout", value=1.0),
    ]


def _rig(params_path, *overrides: Parameter, executor_factory: Any = SingleThreadedExecutor):
    channel = f"joints-{uuid.uuid4().hex[:8]}"
    board = SensorBoard(channel, params_path.parent / "stepclimb.dbc")
    given = [
        Parameter("can_interface", value="virtual"),
        Parameter("can_channel", value=channel),
        Parameter("sensor_timeout", value=0.1),
        *overrides,
    ]
    node = JointStateNode(parameter_overrides=list({p.name: p for p in given}.values()))
    helper = Node("joint_listener")
    states: list[JointState] = []
    diagnostics: list[DiagnosticArray] = []
    helper.create_subscription(JointState, "joint_states", states.append, 50)
    helper.create_subscription(DiagnosticArray, "diagnostics", diagnostics.append, 10)
    executor = executor_factory()
    executor.add_node(node)
    executor.add_node(helper)
    yield node, board, executor, states, diagnostics
    executor.shutdown()
    node.destroy_node()
    helper.destroy_node()
    board.bus.shutdown()


def test_frames_in_calibrated_angles_and_rates_out(rig) -> None:
    node, board, executor, states, _ = rig

    def climb() -> None:  # the front link rises at 0.5 rad/s from 0.1 rad
        board.angles["front_pitch"] = 0.1 + 0.5 * board.time
        board.angles["rear_pitch"] = -0.05
        board.send()

    spin_until(executor, lambda: len(states) > 40, 5.0, "40 joint_states", every=climb)
    last = states[-1]
    by_name = dict(zip(last.name, zip(last.position, last.velocity)))
    assert set(by_name) == {"front_pitch", "front_roll", "rear_pitch", "rear_roll"}
    angle, rate = by_name["front_pitch"]
    assert angle == pytest.approx(board.angles["front_pitch"], abs=0.02)  # frames quantise to 0.1 mrad
    # The filter runs on receive times; the test's send jitter shows as rate noise.
    assert rate == pytest.approx(0.5, rel=0.25)
    assert by_name["rear_pitch"][0] == pytest.approx(-0.05, abs=1e-3)
    stamps = [s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in states[-10:]]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))  # stamps are sample times: they advance


def test_calibration_parameters_apply_and_bad_ones_are_refused(rig) -> None:
    node, board, executor, states, _ = rig
    result = node.set_parameters([Parameter("calibration.rear_pitch.sign", value=0)])[0]
    assert not result.successful and "calibration.rear_pitch.sign = 0" in result.reason
    result = node.set_parameters([Parameter("calibration.rear_pitch.gain", value=500.0)])[0]
    assert not result.successful  # outside the descriptor's range
    assert node.set_parameters(
        [Parameter("calibration.rear_pitch.offset", value=0.1), Parameter("calibration.rear_pitch.sign", value=-1)]
    )[0].successful
    board.angles["rear_pitch"] = 0.3
    states.clear()
    spin_until(executor, lambda: len(states) > 5, 5.0, "joint_states", every=board.send)
    rear = dict(zip(states[-1].name, states[-1].position))["rear_pitch"]
    assert rear == pytest.approx(-0.2, abs=1e-3)  # -1 * (0.3 - 0.1)


def test_out_of_range_reading_is_left_out_and_reported(rig) -> None:
    node, board, executor, states, diagnostics = rig
    board.angles["front_pitch"] = 1.4  # the joint's range is [-1.0, 1.0]
    spin_until(executor, lambda: len(states) > 5, 5.0, "joint_states", every=board.send)
    assert all("front_pitch" not in s.name for s in states)
    spin_until(
        executor,
        lambda: any(s.level == DiagnosticStatus.ERROR for s in statuses(diagnostics, DIAGNOSTICS)),
        3.0,
        "an ERROR",
        every=board.send,
    )
    error = [s for s in statuses(diagnostics, DIAGNOSTICS) if s.level == DiagnosticStatus.ERROR][-1]
    assert "front_pitch = 1.4000 rad" in error.message and "outside its range [-1.0, 1.0]" in error.message
    assert value(error, "front_pitch").startswith("out_of_range")


def test_silent_sensor_is_reported_and_not_published(rig) -> None:
    node, board, executor, states, diagnostics = rig
    spin_until(executor, lambda: len(states) > 5, 5.0, "joint_states", every=board.send)
    board.front_silent = True
    spin_until(
        executor,
        lambda: any("silent" in s.message for s in statuses(diagnostics, DIAGNOSTICS)),
        4.0,
        "silent reported",
        every=board.send,
    )
    states.clear()
    spin_until(executor, lambda: len(states) > 5, 5.0, "joint_states", every=board.send)
    assert all(set(s.name) == {"rear_pitch", "rear_roll"} for s in states)
    error = [s for s in statuses(diagnostics, DIAGNOSTICS) if "silent" in s.message][-1]
    assert error.level == DiagnosticStatus.ERROR and value(error, "front_roll").startswith("silent")


def test_nan_reading_is_reported(rig, params_path) -> None:
    node, board, executor, states, diagnostics = rig
    # A frame cannot carry NaN, so feed the estimator as a source would: the same path the node uses.
    assert node.estimator.update(0.0, {"rear_roll": math.nan}) == ["rear_roll reading = nan is not a number"]
    spin_until(
        executor,
        lambda: any("not a number" in s.message for s in statuses(diagnostics, DIAGNOSTICS)),
        3.0,
        "NaN reported",
    )


def _until_diagnostic(executor, diagnostics, key: str, start: str, every) -> None:
    """Spin (calling ``every``) until a diagnostics status of the node has ``key`` starting with ``start``."""
    spin_until(
        executor,
        lambda: any(value(s, key).startswith(start) for s in statuses(diagnostics, DIAGNOSTICS)),
        5.0,
        f"{key} {start} on diagnostics",
        every=every,
    )


@contextlib.contextmanager
def _imu_driver(executor) -> Iterator[tuple[Node, Any]]:
    """An IMU driver's node, ``imu_driver``, and its ``imu`` publisher, spun by ``executor`` while in use."""
    imu_node = Node("imu_driver")
    publisher = imu_node.create_publisher(Imu, "imu", 10)
    executor.add_node(imu_node)
    try:
        yield imu_node, publisher
    finally:
        executor.remove_node(imu_node)
        imu_node.destroy_node()


def _until_warn(executor, diagnostics, text: str, every) -> None:
    """Spin (calling ``every``) until a WARN of the node's says ``text``."""
    spin_until(
        executor,
        lambda: any(s.level == DiagnosticStatus.WARN and text in s.message for s in statuses(diagnostics, DIAGNOSTICS)),
        5.0,
        f"a WARN saying {text!r}",
        every=every,
    )


def _imu_message(node: Node, pitch: float, pitch_rate: float, angular_x: float = 0.0) -> Imu:
    """A level-heading IMU on the back pitched ``pitch`` (nose up), turning nose up at ``pitch_rate``."""
    message = Imu()
    message.header.stamp = node.get_clock().now().to_msg()
    message.header.frame_id = "base_link"
    message.angular_velocity.x, message.angular_velocity.y = angular_x, -pitch_rate  # nose up is about body -y
    message.linear_acceleration.x, message.linear_acceleration.z = 9.80665 * math.sin(pitch), 9.80665 * math.cos(pitch)
    return message


def test_the_back_joints_come_from_the_imu_and_back_from_the_tilt_sensor(rig) -> None:
    """An IMU on ``imu`` gives rear_pitch (angle and the gyro's rate) over the tilt sensor's; when
    it goes silent, diagnostics WARN and the tilt sensor gives it again; a sample that is not a
    number is refused and named."""
    node, board, executor, states, diagnostics = rig
    assert node.set_parameters([Parameter("imu_source", value="imu_driver")])[
        0
    ].successful  # none is expected by default
    with _imu_driver(executor) as (imu_node, publisher):
        board.angles["rear_pitch"] = 0.05  # the tilt sensor's reading

        def both() -> None:
            board.send()
            publisher.publish(_imu_message(imu_node, 0.2, 0.0))

        def rear_pitch() -> tuple[float, float]:
            last = states[-1]
            position, velocity = dict(zip(last.name, last.position)), dict(zip(last.name, last.velocity))
            return position["rear_pitch"], velocity["rear_pitch"]

        spin_until(
            executor,
            lambda: bool(states) and abs(rear_pitch()[0] - 0.2) < 0.005,
            5.0,
            "rear_pitch from the imu (0.2 rad)",
            every=both,
        )
        _until_diagnostic(executor, diagnostics, "imu", "ok", both)
        spin_until(
            executor,
            lambda: abs(rear_pitch()[0] - 0.05) < 0.005,
            5.0,
            "rear_pitch from the tilt sensor again",
            every=board.send,
        )
        _until_warn(executor, diagnostics, "imu silent", board.send)

        def refused() -> bool:
            return any(
                value(s, "imu_samples_refused") != "0" and "nan" in value(s, "last_imu_refusal")
                for s in statuses(diagnostics, DIAGNOSTICS)
            )

        def send() -> None:
            board.send()
            publisher.publish(_imu_message(imu_node, 0.2, 0.0, angular_x=math.nan))

        spin_until(executor, refused, 5.0, "the NaN imu sample refused and named", every=send)


def test_odom_from_wheel_states(rig, vehicle) -> None:
    """wheel_states at V / r on the forward wheels and the joints level give odom at V along
    frame_4's x; without wheel_states no odom, and diagnostics say why."""
    node, board, executor, states, diagnostics = rig
    driver = Node("wheel_driver_node")
    wheel_states = driver.create_publisher(JointState, "wheel_states", 10)
    odometry: list[Odometry] = []
    driver.create_subscription(Odometry, "odom", odometry.append, 10)
    executor.add_node(driver)
    speeds = [0.2 / vehicle.wheel_radius if abs(w.drive_direction[0]) > 0.5 else 0.0 for w in vehicle.wheels]
    try:
        spin_until(
            executor,
            lambda: any("no wheel_states yet" in value(s, "odom") for s in statuses(diagnostics, DIAGNOSTICS)),
            5.0,
            "odom's reason on diagnostics",
            every=board.send,
        )
        assert not odometry

        def both() -> None:
            board.send()
            message = JointState(name=list(vehicle.wheel_names), velocity=speeds)
            message.header.stamp = driver.get_clock().now().to_msg()
            wheel_states.publish(message)

        spin_until(executor, lambda: len(odometry) > 5, 5.0, "odom", every=both)
        last = odometry[-1]
        assert (last.header.frame_id, last.child_frame_id) == ("odom", "frame_4")
        assert last.twist.twist.linear.x == pytest.approx(0.2, abs=1e-3)
        assert last.twist.twist.linear.z == pytest.approx(0.0, abs=1e-3)
        assert last.pose.pose.position.x > 0.0
        assert last.pose.covariance[35] > 1e3  # no IMU: the heading is not known
    finally:
        executor.remove_node(driver)
        driver.destroy_node()


def test_link_rates_from_imu_is_set_at_run_time(rig) -> None:
    """The setting reaches the estimator (its effect is test/core/test_attitude.py's); a value
    that is not a boolean is refused, naming it."""
    node = rig[0]
    assert node.estimator.link_rates_from_imu is False  # off by default
    assert node.set_parameters([Parameter("link_rates_from_imu", value=True)])[0].successful
    assert node.estimator.link_rates_from_imu is True
    result = node.set_parameters([Parameter("link_rates_from_imu", value="yes")])[0]
    assert not result.successful and node.estimator.link_rates_from_imu is True


def test_rate_filter_gate_set_at_run_time_follows_a_joint_that_stops_dead(rig) -> None:
    """``rate_filter_gate`` at run time: a front link turning at 1 rad/s that stops dead reads
    0 rad/s from the first samples after the stop (the filter alone took 26 frames to get under
    1e-6), and diagnostics count the restarts; a negative gate is refused, naming it."""
    node, board, executor, states, diagnostics = rig
    refused = node.set_parameters([Parameter("rate_filter_gate", value=-0.001)])[0]
    assert not refused.successful and "rate_filter_gate" in refused.reason
    assert node.set_parameters([Parameter("rate_filter_gate", value=0.004)])[0].successful
    assert node.estimator.filters["front_pitch"].gate == 0.004
    held = []

    def turn_then_stop() -> None:
        if board.time < 0.4:
            board.angles["front_pitch"] = 0.1 + board.time  # 10 mrad a frame: every frame beyond the gate at first
        else:
            held.append(board.time)
        board.send()

    def front_rate() -> float:
        return dict(zip(states[-1].name, states[-1].velocity))["front_pitch"] if states else math.nan

    spin_until(executor, lambda: len(held) > 0 and abs(front_rate()) < 1e-6, 5.0, "a rate of 0", every=turn_then_stop)
    assert len(held) <= 5  # the stop's frame, and the time a joint_states takes to come
    spin_until(
        executor,
        lambda: any(int(value(s, "rate_filter_restarts")) >= 1 for s in statuses(diagnostics, DIAGNOSTICS)),
        5.0,
        "diagnostics counting a restart",
        every=board.send,
    )


def test_velocity_fusion_set_at_run_time_fuses_the_imu_into_odom(rig, vehicle) -> None:
    """``velocity_fusion:=true`` at run time: odom's twist is the fusion's, with its variance, and
    diagnostics say it runs; a fusion setting out of range is refused."""
    node, board, executor, states, diagnostics = rig
    assert node.odometry.fusion is None  # off by default
    refused = node.set_parameters([Parameter("fusion_gate", value=0.0)])[0]
    assert not refused.successful and "fusion_gate" in refused.reason
    results = node.set_parameters(
        [Parameter("imu_source", value="imu_driver"), Parameter("velocity_fusion", value=True)]
    )
    assert all(result.successful for result in results) and node.odometry.fusion is not None
    imu_node = Node("imu_driver")
    imu = imu_node.create_publisher(Imu, "imu", 10)
    driver = Node("wheel_driver_node")
    wheel_states = driver.create_publisher(JointState, "wheel_states", 10)
    odometry: list[Odometry] = []
    driver.create_subscription(Odometry, "odom", odometry.append, 10)
    for helper in (imu_node, driver):
        executor.add_node(helper)
    speeds = [0.2 / vehicle.wheel_radius if abs(w.drive_direction[0]) > 0.5 else 0.0 for w in vehicle.wheels]

    def all_three() -> None:
        board.send()
        imu.publish(_imu_message(imu_node, 0.0, 0.0))
        message = JointState(name=list(vehicle.wheel_names), velocity=speeds)
        message.header.stamp = driver.get_clock().now().to_msg()
        wheel_states.publish(message)

    try:
        spin_until(
            executor,
            lambda: bool(odometry) and odometry[-1].twist.covariance[0] > 0.0,
            5.0,
            "odom with the fusion's variance",
            every=all_three,
        )
        assert odometry[-1].twist.twist.linear.x == pytest.approx(0.2, abs=5e-3)
        _until_diagnostic(executor, diagnostics, "velocity_fusion", "running", all_three)
    finally:
        for helper in (imu_node, driver):
            executor.remove_node(helper)
            helper.destroy_node()


def _spin_for(executor, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)


def test_on_arrival_a_reading_goes_out_once_every_joint_has_it(arrival_rig) -> None:
    """``publish_on: arrival``, its timer stopped (only an arrival can publish): a reading goes out
    as its last frame arrives, and the front frame alone is not one; with the IMU giving the back's
    joints, the board's whole reading waits for the IMU's sample, and goes out with it."""
    node, board, executor, states, _ = arrival_rig
    node.period_timer.timer.cancel()
    board.send()
    spin_until(executor, lambda: len(states) == 1, 5.0, "the first reading's joint_states")
    assert sorted(states[0].name) == ["front_pitch", "front_roll", "rear_pitch", "rear_roll"]
    board.angles["front_pitch"] = 0.3
    board.send_frame("FrontJointSensors")
    _spin_for(executor, 0.2)
    assert len(states) == 1  # the back's frame of this reading is not in yet
    board.send_frame("RearTiltSensor")
    spin_until(executor, lambda: len(states) == 2, 5.0, "the reading's joint_states once its back frame is in")
    assert dict(zip(states[1].name, states[1].position))["front_pitch"] > 0.01  # the filter took the 0.3 rad

    assert node.set_parameters([Parameter("imu_source", value="imu_driver")])[0].successful
    with _imu_driver(executor) as (imu_node, publisher):

        def both() -> None:
            board.send()
            publisher.publish(_imu_message(imu_node, 0.2, 0.0))

        spin_until(
            executor,
            lambda: abs(dict(zip(states[-1].name, states[-1].position))["rear_pitch"] - 0.2) < 0.005,
            5.0,
            "rear_pitch from the imu (0.2 rad)",
            every=both,
        )
        _spin_for(executor, 0.05)  # every frame and sample sent so far taken
        count = len(states)
        board.send()
        _spin_for(executor, 0.2)
        assert len(states) == count  # the board's reading waits for the IMU's sample
        publisher.publish(_imu_message(imu_node, 0.2, 0.0))
        spin_until(executor, lambda: len(states) == count + 1, 5.0, "the reading with the IMU's sample")


def test_on_arrival_an_imu_stamped_on_another_clock_is_a_warn_that_says_so(fast_arrival_rig) -> None:
    """IMU samples stamped 0.2 s behind the board's frames never pair with them (half a period is
    25 ms at 20 Hz): every message waits the bound of a period and a half, and diagnostics WARN,
    naming how far apart the readings were; the messages still go out."""
    node, board, executor, states, diagnostics = fast_arrival_rig
    with _imu_driver(executor) as (imu_node, publisher):

        def both() -> None:
            board.send()
            message = _imu_message(imu_node, 0.2, 0.0)
            stamp = message.header.stamp
            stamp.sec -= 1 if stamp.nanosec < 200_000_000 else 0
            stamp.nanosec = (stamp.nanosec - 200_000_000) % 1_000_000_000
            publisher.publish(message)

        _until_warn(executor, diagnostics, "went out by the bound of a period and a half", both)
        warn = [s for s in statuses(diagnostics, DIAGNOSTICS) if s.level == DiagnosticStatus.WARN][-1]
        # 0.2 s, less the time between a board frame and the IMU sample sent after it (0.189 once).
        apart = re.search(r"its readings taken (\d\.\d+) s apart", warn.message)
        assert apart is not None and 0.15 <= float(apart.group(1)) <= 0.25, warn.message
        assert "is the imu stamped on another clock" in warn.message and len(states) > 5
        assert value(warn, "publish_on").startswith("arrival: ")
