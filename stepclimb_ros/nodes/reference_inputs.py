"""reference_node's inputs besides ``joint_states``: ``cmd_vel``, and ``odom`` for wheel 4's velocity.

``cmd_vel`` (:class:`CommandInput`) is geometry_msgs/Twist, or TwistStamped when ``cmd_vel_stamped``
is true. Jazzy's teleop tools disagree about which (teleop_twist_keyboard publishes Twist unless its
``stamped`` parameter is set; nav2 Jazzy publishes TwistStamped when ``enable_stamped_cmd_vel`` is
set): a publisher of the other type never matches, so the node looks for one once a second and
warns once, naming the parameter to flip.

``odom`` (:class:`OdometryInput`) is joint_state_node's nav_msgs/Odometry. It is subscribed only
while ``body_velocity`` is ``odometry`` (every message is a callback, and the publisher computes
odom only for a listener), used while younger than ``joint_state_timeout``, and refused while a
stranger publishes it; in each case the reference falls back to the ``row_median`` estimate and
:meth:`OdometryInput.problem` says why, for diagnostics.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry

from stepclimb_ros.core.errors import CommandError
from stepclimb_ros.nodes.inputs import (
    CONTROL_SUBSCRIPTION_QOS,
    PublisherTypeWatch,
    SourceGuard,
    StallWatch,
    stamp_age,
    stamp_fresh,
    unstamped,
)

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.node import Node

    from stepclimb_ros.core.reference_control import ReferenceController
    from stepclimb_ros.nodes.clock import NodeTime

TWIST_TYPES = {False: "geometry_msgs/msg/Twist", True: "geometry_msgs/msg/TwistStamped"}
FALLBACK = ": wheel 4's velocity from the row_median estimate"


class CommandInput:
    """``cmd_vel`` into the controller, judged by its header stamp. One without (a Twist, a zero
    stamp) that comes out of the queue in the burst after the node stood still is backlog
    (:class:`StallWatch`, shared with the node's other callbacks) and refused: it waited while the
    node could not run. ``on_command`` runs after every command the controller took."""

    def __init__(
        self,
        node: Node,
        time: NodeTime,
        controller: ReferenceController,
        stall_watch: StallWatch,
        stamped: bool,
        on_command: Callable[[], None],
    ) -> None:
        self.node, self.time, self.controller, self.stall_watch = node, time, controller, stall_watch
        self.stamped, self.on_command = stamped, on_command
        self.type_name = TWIST_TYPES[self.stamped]
        self.type_watch = PublisherTypeWatch(
            node, "cmd_vel", self.type_name, TWIST_TYPES[not self.stamped],
            f"cmd_vel_stamped:={'false' if self.stamped else 'true'}",
        )  # fmt: skip
        message_type = TwistStamped if self.stamped else Twist
        node.create_subscription(message_type, "cmd_vel", self._on_cmd_vel, CONTROL_SUBSCRIPTION_QOS)

    def _on_cmd_vel(self, message: Twist | TwistStamped) -> None:
        self.stall_watch.ran(self.controller.config.cmd_vel_timeout)
        stamped = isinstance(message, TwistStamped) and not unstamped(message.header.stamp)
        twist = message.twist if isinstance(message, TwistStamped) else message
        try:
            if not stamped and self.stall_watch.backlog():
                self.controller.refuse_backlog(self.stall_watch.stall)
            age = stamp_age(self.node, message.header.stamp) if stamped else 0.0
            self.controller.on_command(twist.linear.x, twist.linear.y, twist.angular.z, self.time.now(), age)
        except CommandError as exc:
            self.node.get_logger().warn(f"cmd_vel rejected: {exc}", throttle_duration_sec=2.0)
            return
        self.on_command()

    def type_status(self) -> str:
        """For diagnostics: the type taken, and whether a publisher of another type is on the topic."""
        self.type_watch.check()
        return self.type_name + (" (a publisher of the other type is on the topic)" if self.type_watch.problem else "")


class OdometryInput:
    """Wheel 4's velocity from ``odom`` into the controller, while ``body_velocity`` is odometry."""

    def __init__(self, node: Node, time: NodeTime, controller: ReferenceController) -> None:
        self.node, self.time, self.controller = node, time, controller
        self.sources = SourceGuard(node, "odom", "odometry_source", "accept_foreign_odometry", FALLBACK)
        self._time = -math.inf
        self._subscription: Any = None
        self.follow()

    @property
    def wanted(self) -> bool:
        return self.controller.config.body_velocity.needs_odometry

    def follow(self) -> None:
        """Subscribe ``odom`` while ``body_velocity`` is odometry, and only then (called again
        whenever the parameters change)."""
        if self.wanted and self._subscription is None:
            self._subscription = self.node.create_subscription(
                Odometry, "odom", self._on_odometry, CONTROL_SUBSCRIPTION_QOS
            )
        elif not self.wanted and self._subscription is not None:
            self.node.destroy_subscription(self._subscription)
            self._subscription = None

    def _on_odometry(self, message: Odometry) -> None:
        """``frame_4`` on REP-103 axes back to frame {4}: x forward, y up, z right."""
        self.sources.on_message()
        if self.sources.reason:
            return  # a stranger publishes odom: the row_median estimate, and diagnostics say so
        age = stamp_age(self.node, message.header.stamp)
        if not stamp_fresh(age, self.controller.config.joint_state_timeout):
            return  # stale: the row_median estimate, and diagnostics say so
        linear, measured = message.twist.twist.linear, self.time.now() - age
        try:
            self.controller.on_body_velocity((linear.x, linear.z, -linear.y), measured)
        except CommandError as exc:
            self.node.get_logger().warn(f"odom refused: {exc}", throttle_duration_sec=2.0)
            return
        self._time = measured

    def problem(self) -> str:
        """Why wheel 4's velocity does not come from ``odom`` now ("" when it does or is not asked)."""
        if not self.wanted:
            return ""
        self.sources.check()  # at diagnostics time: a stranger gone is noticed here
        if self.sources.reason:
            return self.sources.reason
        age = self.time.now() - self._time
        if age <= self.controller.config.joint_state_timeout:
            return ""
        return ("no odom yet" if math.isinf(age) else f"odom {age:.3f} s old") + FALLBACK
