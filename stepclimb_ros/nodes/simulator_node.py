"""``simulator``: the simulated vehicle's node under ``stepclimb-bringup --sim``. It owns the clock.

* ``/clock`` (rosgraph_msgs/Clock): simulated time after each physics step that ends a clock
  period (the period every timer of the graph is a multiple of, 5 ms with the defaults;
  :meth:`stepclimb_ros.sim.lockstep.Lockstep.expect`), as Gazebo publishes it; every node of the
  simulated graph runs with ``use_sim_time``.
* ``ground_truth/wheels`` and ``ground_truth/odometry`` (:mod:`stepclimb_ros.core.ground_truth`)
  at 100 Hz of simulated time while anything subscribes to either (a recorder, RViz), stamped with
  the instant of the physics state they carry: what a bag of a simulated run needs for slip
  (Eq. 19), and the wheel centres for RViz or Foxglove.
* ``imu`` (sensor_msgs/Imu) where ``simulation.imu_rate`` is set: the back's emulated IMU, as an
  IMU driver publishes it (REP-145, frame ``base_link``, stamped with its measurement time); the
  joint-state node takes it as it would a real one's.
* ``/diagnostics`` once a second of wall time: simulated and wall time, the real-time factor asked
  for and achieved, and the lockstep's waits (see :mod:`stepclimb_ros.sim.lockstep`).

It watches ``wheel_states``, ``joint_states`` and ``wheel_reference`` and tells the simulation's
lockstep what the graph has done, so the physics waits for the nodes and not for the wall clock.
Built with the running simulation handed to it (anything that has the :class:`Simulation`
shape); it imports nothing of the simulator.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING, Any, Protocol

from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import Imu, JointState, PointCloud2, PointField

from stepclimb_ros.core.ground_truth import (
    BODY_FRAME,
    FLOAT64,
    FRAME,
    ODOMETRY_TOPIC,
    POINT_STEP,
    WHEELS_TOPIC,
    field_offsets,
)
from stepclimb_ros.nodes.diagnostics import create_diagnostics_publisher, publish_status
from stepclimb_ros.nodes.inputs import CONTROL_SUBSCRIPTION_QOS, STATE_QOS

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping

    import numpy as np
    from numpy.typing import NDArray

    from stepclimb_ros.core.attitude import ImuSample
    from stepclimb_ros.core.ground_truth import WheelTruth

GROUND_TRUTH_RATE = 100.0
"""Hz of simulated time: the joint_states rate, and the experiment runner's sample rate."""
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
"""What rclpy's TimeSource subscribes with; a reliable publisher matches it."""


class Lockstep(Protocol):
    def driver_ran(self, stamp: float) -> None: ...
    def joint_states_published(self, stamp: float) -> None: ...
    def reference_published(self, stamp: float) -> None: ...


class Simulation(Protocol):
    """What this node needs of the simulation (:class:`stepclimb_ros.sim.session.SimulationSession`)."""

    @property
    def lockstep(self) -> Lockstep: ...  # read-only here, so the session's own Lockstep class fits

    real_time_factor: float

    def start(self, on_step: Callable[[float], None] | None = None) -> None: ...
    def shutdown(self) -> None: ...
    def ground_truth(self) -> tuple[WheelTruth, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...
    def take_imu_samples(self) -> list[ImuSample]: ...
    def status(self) -> Mapping[str, Any]: ...


_CDR_STAMP = {0: struct.Struct(">iI"), 1: struct.Struct("<iI")}
"""A header's stamp (sec, nanosec) in plain CDR, big- and little-endian, by the encapsulation's
representation id; it comes first in the message, after the 4-byte encapsulation header."""


def stamp_of_serialized(data: bytes) -> float:
    """The header stamp (s) of a serialized JointState: read from the CDR bytes where the
    encapsulation is plain CDR (what Fast DDS sends), deserialized otherwise."""
    layout = _CDR_STAMP.get(data[1]) if len(data) >= 12 and data[0] == 0 else None
    if layout is None:
        stamp = deserialize_message(data, JointState).header.stamp
        return float(stamp.sec) + 1e-9 * float(stamp.nanosec)
    sec, nanosec = layout.unpack_from(data, 4)
    return float(sec) + 1e-9 * float(nanosec)


def _stamp_to(observe: Callable[[float], None]) -> Callable[[bytes], None]:
    """A raw subscription's callback handing the message's header stamp (s) to ``observe``. The
    lockstep needs the stamp alone, and building the whole message (seven names, three arrays) for
    it, 400 times a second, was most of this node's thread at standstill."""
    return lambda data: observe(stamp_of_serialized(data))


class SimulatorNode(Node):
    def __init__(self, session: Simulation, **kwargs: Any) -> None:
        super().__init__("simulator", **kwargs)
        self.session = session
        self.clock_publisher = self.create_publisher(ClockMessage, "/clock", CLOCK_QOS)
        self.wheels = self.create_publisher(PointCloud2, WHEELS_TOPIC, STATE_QOS)
        self.odometry = self.create_publisher(Odometry, ODOMETRY_TOPIC, STATE_QOS)
        self.imu = self.create_publisher(Imu, "imu", STATE_QOS)
        self.diagnostics_publisher = create_diagnostics_publisher(self)
        self._fields = [
            PointField(name=name, offset=offset, datatype=FLOAT64, count=1) for name, offset in field_offsets()
        ]
        self._truth_period_ns = round(1e9 / GROUND_TRUTH_RATE)
        self._next_truth_ns = 0
        lockstep = session.lockstep
        for topic, observe in (
            ("wheel_states", lockstep.driver_ran),
            ("joint_states", lockstep.joint_states_published),
            ("wheel_reference", lockstep.reference_published),
        ):
            self.create_subscription(JointState, topic, _stamp_to(observe), CONTROL_SUBSCRIPTION_QOS, raw=True)
        self._other_clocks = ""
        # Wall time: a slow or stalled simulation is exactly what this must still report.
        self.create_timer(1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def start(self) -> None:
        """Start the physics (the bringup calls it once every node of the graph is built, so every
        node's timers count from simulated time zero)."""
        self.session.start(on_step=self._on_step)

    def shutdown(self) -> None:
        """Stop the physics (and with it the clock) before this node's publishers go; idempotent."""
        self.session.shutdown()

    def destroy_node(self) -> None:
        self.shutdown()
        super().destroy_node()

    def _on_step(self, time: float) -> None:
        """From the simulation thread, between two physics steps: the clock, and the ground truth
        when due (a consistent snapshot: nothing steps meanwhile)."""
        nanoseconds = round(time * 1e9)
        message = ClockMessage()
        message.clock.sec, message.clock.nanosec = divmod(nanoseconds, 1_000_000_000)
        self.clock_publisher.publish(message)
        for sample in self.session.take_imu_samples():
            self._publish_imu(sample)
        if nanoseconds >= self._next_truth_ns:
            self._next_truth_ns = nanoseconds - nanoseconds % self._truth_period_ns + self._truth_period_ns
            if self.wheels.get_subscription_count() or self.odometry.get_subscription_count():
                self._publish_ground_truth(message.clock)  # for its listeners: 0.05 of a core at 100 Hz

    def _publish_imu(self, sample: ImuSample) -> None:
        imu = Imu()
        imu.header.frame_id = BODY_FRAME
        imu.header.stamp.sec, imu.header.stamp.nanosec = divmod(round(sample.time * 1e9), 1_000_000_000)
        imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = sample.angular_velocity
        imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = sample.linear_acceleration
        imu.orientation_covariance[0] = -1.0  # REP-145: no orientation estimate in this message
        self.imu.publish(imu)

    def _publish_ground_truth(self, stamp: Any) -> None:
        truth, position, orientation, linear = self.session.ground_truth()
        cloud = PointCloud2(
            height=1,
            width=len(truth.torque),
            fields=self._fields,
            is_bigendian=False,
            point_step=POINT_STEP,
            row_step=POINT_STEP * len(truth.torque),
            is_dense=True,
        )
        cloud.header.stamp, cloud.header.frame_id = stamp, FRAME
        cloud.data = truth.pack()
        self.wheels.publish(cloud)
        odometry = Odometry(child_frame_id=BODY_FRAME)
        odometry.header.stamp, odometry.header.frame_id = stamp, FRAME
        pose, twist = odometry.pose.pose, odometry.twist.twist
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
        pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z = (float(v) for v in orientation)
        twist.linear.x, twist.linear.y, twist.linear.z = (float(v) for v in linear)
        self.odometry.publish(odometry)

    def other_clocks(self) -> str:
        """Why another ``/clock`` publisher on this domain is a problem, naming it; "" for none.
        Two simulations on one ROS_DOMAIN_ID (two ``stepclimb-bringup --sim``, or a bag played
        with ``--clock``) drive every node's clock back and forth, and with the same node names
        neither graph can tell the other's topics from its own: the lockstep breaks and stamps are
        refused as stale or from the future. Nothing tells them apart but this count, which for
        this node alone is one."""
        publishers = self.get_publishers_info_by_topic("/clock")
        others = len(publishers) - 1
        if others <= 0:
            return ""
        names = sorted({f"{info.node_namespace.rstrip('/')}/{info.node_name}" for info in publishers})
        domain = self.context.get_domain_id()
        return (
            f"/clock has {others} other publisher(s) on ROS_DOMAIN_ID {domain} (their nodes {names}, this one "
            "included): another simulation, or a bag played with --clock; every node's clock follows both. Give "
            "each simulation its own ROS_DOMAIN_ID"
        )

    def _publish_diagnostics(self) -> None:
        status = dict(self.session.status())
        factor, asked = status["achieved_factor"], status["real_time_factor"]
        target = "as fast as possible" if asked == 0 else f"{asked:g}x asked"
        level = "error" if status["error"] else "ok"
        message = f"{status['sim_time_s']:.1f} s simulated, {factor:.2f}x real time ({target})"
        if status["error"]:
            message += f"; stopped by {status['error']}"
        clocks = self.other_clocks()
        if clocks != self._other_clocks:
            if clocks:
                self.get_logger().error(clocks)
            else:
                self.get_logger().info("/clock has no other publisher any more")
            self._other_clocks = clocks
        if clocks:
            level, message = "error", f"{message}; {clocks}"
        publish_status(self, self.diagnostics_publisher, level, "simulation", message, "mujoco", status)
