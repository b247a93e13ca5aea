"""``ground_truth_node``: the simulator's ground truth on ``ground_truth/wheels`` and
``ground_truth/odometry`` (:mod:`stepclimb_ros.core.ground_truth`), at 100 Hz, with
``stepclimb-bringup --sim``: what a bag of a simulated run needs for slip (Eq. 19), and the wheel
centres for RViz or Foxglove. Built with the running :class:`SimulationSession` handed to it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2, PointField

from stepclimb_ros.core.ground_truth import BODY_FRAME, FLOAT64, FRAME, ODOMETRY_TOPIC, POINT_STEP, WHEELS_TOPIC, field_offsets
from stepclimb_ros.nodes.common import STATE_QOS

if TYPE_CHECKING:
    from stepclimb_ros.sim.session import SimulationSession

RATE = 100.0
"""Hz: the joint_states rate, and the experiment runner's sample rate."""


class GroundTruthNode(Node):
    def __init__(self, session: SimulationSession, **kwargs: Any) -> None:
        super().__init__("ground_truth_node", **kwargs)
        self.session = session
        self.wheels = self.create_publisher(PointCloud2, WHEELS_TOPIC, STATE_QOS)
        self.odometry = self.create_publisher(Odometry, ODOMETRY_TOPIC, STATE_QOS)
        self._fields = [PointField(name=name, offset=offset, datatype=FLOAT64, count=1) for name, offset in field_offsets()]
        self.create_timer(1.0 / RATE, self._publish)

    def _publish(self) -> None:
        truth, position, orientation, linear = self.session.ground_truth()
        stamp = self.get_clock().now().to_msg()
        cloud = PointCloud2(height=1, width=len(truth.torque), fields=self._fields, is_bigendian=False, point_step=POINT_STEP,
                            row_step=POINT_STEP * len(truth.torque), is_dense=True)  # fmt: skip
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
