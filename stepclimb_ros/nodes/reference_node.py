"""reference_node: ``cmd_vel`` + ``joint_states`` -> ``wheel_reference`` (omega_i, Eqs. 13-18).

A thin adapter over :class:`stepclimb_ros.core.reference_control.ReferenceController`: it owns
the subscriptions, the control timer, parameters and diagnostics. ``wheel_reference`` is a
sensor_msgs/JointState with ``name`` the wheels and ``velocity`` omega_i (rad/s).

``cmd_vel`` is geometry_msgs/Twist, or TwistStamped when ``cmd_vel_stamped`` is true. Jazzy's
teleop tools disagree about which (teleop_twist_keyboard publishes Twist unless its ``stamped``
parameter is set; nav2 Jazzy publishes TwistStamped when ``enable_stamped_cmd_vel`` is set): a
publisher of the other type never matches, so the node looks for one once a second and warns
once, naming the parameter to flip.

With ``body_velocity: odometry`` wheel 4's velocity comes from ``odom`` (joint_state_node's
nav_msgs/Odometry) while it is younger than ``joint_state_timeout``, as a lower bound on the
command's speed (:func:`stepclimb_ros.core.reference_control.ReferenceController.step`); without a
fresh one the ``row_median`` estimate, and diagnostics WARN.
"""

from __future__ import annotations

import math
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState

from stepclimb_ros.core.errors import CommandError, StepclimbError
from stepclimb_ros.core.reference import BodyVelocity
from stepclimb_ros.core.reference_control import SETTINGS, ControllerConfig, ReferenceController
from stepclimb_ros.nodes.clock import ClockWatchdog, NodeTime, refuse_sim_time_change
from stepclimb_ros.nodes.diagnostics import create_diagnostics_publisher, publish_status
from stepclimb_ros.nodes.inputs import (
    CONTROL_SUBSCRIPTION_QOS,
    STATE_QOS,
    SourceGuard,
    StallWatch,
    publisher_type_problem,
    stamp_age,
    stamp_fresh,
    unstamped,
)
from stepclimb_ros.nodes.parameters import check_settings, current_settings, declare_settings, declare_vehicle
from stepclimb_ros.nodes.process import run_node

TWIST_TYPES = {False: "geometry_msgs/msg/Twist", True: "geometry_msgs/msg/TwistStamped"}
ZERO_REPEATS = 3


class ReferenceNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("reference_node", **kwargs)
        self.vehicle = declare_vehicle(self)
        values = declare_settings(self, SETTINGS)
        self.stamped = bool(values["cmd_vel_stamped"])
        self.control_rate = float(values["control_rate"])
        self.time = NodeTime(self)
        self.controller = ReferenceController(self.vehicle, ControllerConfig.from_settings(values), self.time.now())
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._type_warned = False
        self._type_problem = ""
        self._step_error = ""
        self._last_step = -math.inf
        self._last_output: Any = None
        self._stopped = False
        self.stall_watch = StallWatch()
        self.sources = SourceGuard(
            self, "joint_states", "joint_state_source", "accept_foreign_joint_states", "",
            on_strangers=self.controller.hold, on_clear=self.controller.release,
        )  # fmt: skip
        self.publisher = self.create_publisher(JointState, "wheel_reference", STATE_QOS)
        self.diagnostics_publisher = create_diagnostics_publisher(self)
        self.create_subscription(
            TwistStamped if self.stamped else Twist, "cmd_vel", self._on_cmd_vel, CONTROL_SUBSCRIPTION_QOS
        )
        self.create_subscription(JointState, "joint_states", self._on_joint_states, CONTROL_SUBSCRIPTION_QOS)
        self._odometry_time = -math.inf
        self.odometry_sources = SourceGuard(
            self,
            "odom",
            "odometry_source",
            "accept_foreign_odometry",
            ": wheel 4's velocity from the row_median estimate",
        )
        self._odometry_subscription: Any = None
        self._follow_odometry()
        # Computed when an input arrives (the latency of a timer would be half its period on
        # average); the timer keeps timeouts and ramps going when inputs stop or are slow.
        self.create_timer(1.0 / self.control_rate, self._on_timer)
        self.create_timer(1.0, self._publish_diagnostics)
        self.clock_watchdog = ClockWatchdog(self, self._on_clock_stalled)
        self.get_logger().info(
            f"{self.config.mode.value} references for {list(self.vehicle.wheel_names)} at {self.control_rate:g} Hz; "
            f"cmd_vel is {TWIST_TYPES[self.stamped]}"
        )

    @property
    def config(self) -> ControllerConfig:
        """The controller's settings, as the parameters last set them."""
        return self.controller.config

    # -- parameters -----------------------------------------------------------------------------
    def _validate_parameters(self, parameters: list[Any]) -> SetParametersResult:
        """Each value in its range, and the new set together with the rest consistent."""
        refused = refuse_sim_time_change(self, parameters)
        if refused is not None:
            return refused
        result = check_settings(SETTINGS, parameters)
        if result.successful:
            try:
                ControllerConfig.from_settings(
                    {**current_settings(self, SETTINGS), **{p.name: p.value for p in parameters}}
                )
            except StepclimbError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return result

    def _apply_parameters(self, parameters: list[Any]) -> None:
        """Rebuild the controller's settings from every parameter's current value (checked on set)."""
        self.controller.config = ControllerConfig.from_settings(current_settings(self, SETTINGS))
        self._follow_odometry()
        self.sources.check()
        for parameter in parameters:
            self.get_logger().info(f"{parameter.name} -> {parameter.value}")

    # -- callbacks ------------------------------------------------------------------------------
    def _on_cmd_vel(self, message: Twist | TwistStamped) -> None:
        """A command, judged by its header stamp; one without (a Twist, a zero stamp) that comes
        out of the queue in the burst after this node stood still is backlog (:class:`StallWatch`)
        and refused: it waited while the node could not run."""
        self._ran()
        stamped = isinstance(message, TwistStamped) and not unstamped(message.header.stamp)
        if not stamped and self.stall_watch.backlog():
            try:
                self.controller.refuse_backlog(self.stall_watch.stall)
            except CommandError as exc:
                self.get_logger().warn(f"cmd_vel rejected: {exc}", throttle_duration_sec=2.0)
            return
        age = stamp_age(self, message.header.stamp) if stamped else 0.0
        twist = message.twist if isinstance(message, TwistStamped) else message
        try:
            self.controller.on_command(twist.linear.x, twist.linear.y, twist.angular.z, self.time.now(), age)
        except CommandError as exc:
            self.get_logger().warn(f"cmd_vel rejected: {exc}", throttle_duration_sec=2.0)
            return
        self._control_step()

    def _on_joint_states(self, message: JointState) -> None:
        """A step for every joint state, used or not: a refused one makes the joint state stale at
        once, so its zero references go out now, not at whatever input comes next (the next good
        sample would hide them). A stranger on joint_states holds every reference at zero."""
        self._ran()
        self.sources.on_message()
        self.controller.on_joint_message(
            message.name, message.position, message.velocity, self.time.now(), stamp_age(self, message.header.stamp)
        )
        self._control_step()

    def _follow_odometry(self) -> None:
        """Subscribe ``odom`` while ``body_velocity`` is odometry, and only then: every message is a
        callback, and the publisher computes odom only for a listener."""
        wanted = self.config.body_velocity is BodyVelocity.ODOMETRY
        if wanted and self._odometry_subscription is None:
            self._odometry_subscription = self.create_subscription(
                Odometry, "odom", self._on_odometry, CONTROL_SUBSCRIPTION_QOS
            )
        elif not wanted and self._odometry_subscription is not None:
            self.destroy_subscription(self._odometry_subscription)
            self._odometry_subscription = None

    def _on_odometry(self, message: Odometry) -> None:
        """Wheel 4's measured velocity, for ``body_velocity: odometry`` (``frame_4`` on REP-103 axes
        back to frame {4}: x forward, y up, z right); subscribed only with ``body_velocity: odometry``."""
        self.odometry_sources.on_message()
        if self.odometry_sources.reason:
            return  # a stranger publishes odom: the row_median estimate, and diagnostics say so
        age = stamp_age(self, message.header.stamp)
        if not stamp_fresh(age, self.config.joint_state_timeout):
            return  # stale: the row_median estimate, and diagnostics say so
        linear, measured = message.twist.twist.linear, self.time.now() - age
        try:
            self.controller.on_body_velocity((linear.x, linear.z, -linear.y), measured)
        except CommandError as exc:
            self.get_logger().warn(f"odom refused: {exc}", throttle_duration_sec=2.0)
            return
        self._odometry_time = measured

    def _odometry_problem(self) -> str:
        if self.config.body_velocity is not BodyVelocity.ODOMETRY:
            return ""
        self.odometry_sources.check()  # at diagnostics time: a stranger gone is noticed here
        if self.odometry_sources.reason:
            return self.odometry_sources.reason
        age = self.time.now() - self._odometry_time
        if age <= self.config.joint_state_timeout:
            return ""
        return (
            "no odom yet" if math.isinf(age) else f"odom {age:.3f} s old"
        ) + ": wheel 4's velocity from the row_median estimate"

    def _ran(self) -> None:
        """Called first in every callback (:class:`StallWatch`: a stall is longer than ``cmd_vel_timeout``)."""
        self.stall_watch.ran(self.config.cmd_vel_timeout)

    def _on_timer(self) -> None:
        """A step unless an input already gave one within the last period."""
        self._ran()
        if self.time.now() - self._last_step >= 0.9 / self.control_rate:
            self._control_step()

    def _control_step(self) -> None:
        self._last_step = self.time.now()
        if self._stopped or self.clock_watchdog.stalled:
            return
        try:
            output = self.controller.step(self.time.now())
        except Exception as exc:  # no exception in the control loop may end the node: zero, report, go on
            self.controller.stop()
            self._step_error = f"control step failed, references zeroed: {type(exc).__name__}: {exc}"
            self.get_logger().error(self._step_error, throttle_duration_sec=2.0)
            self._publish_references([0.0] * len(self.vehicle.wheel_names))
            return
        self._step_error = ""
        self._last_output = output
        self._publish_references(list(output.references.omega))

    def _publish_references(self, omega: list[float]) -> None:
        message = JointState()
        message.header.stamp = self.get_clock().now().to_msg()
        message.name = list(self.vehicle.wheel_names)
        message.velocity = [float(w) for w in omega]
        self.publisher.publish(message)

    def _check_cmd_vel_type(self) -> None:
        """Publishers of another type on cmd_vel, as they are now: a new set is logged once, and
        the report clears when they have gone."""
        switch = f"cmd_vel_stamped:={'false' if self.stamped else 'true'}"
        found = publisher_type_problem(
            self, "cmd_vel", TWIST_TYPES[self.stamped], TWIST_TYPES[not self.stamped], switch
        )
        if found is None:
            if self._type_problem:
                self.get_logger().info(f"cmd_vel: no publisher of another type any more ({self._type_problem})")
            self._type_warned, self._type_problem = False, ""
            return
        problem, advice = found
        if problem != self._type_problem:
            self.get_logger().warn(f"{problem}: no command will arrive from it; {advice}.")
        self._type_warned, self._type_problem = True, problem

    def _on_clock_stalled(self, reason: str, report: bool) -> None:
        """The simulated clock stands: forget the command, hold zero references, and say so."""
        self.controller.stop()
        self._publish_references([0.0] * len(self.vehicle.wheel_names))
        if report:
            self.get_logger().error(reason)
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        self._check_cmd_vel_type()
        self.sources.check()  # a stranger gone is noticed here (no message says so)
        output = self._last_output
        if output is None:
            output = self.controller.preview(
                self.time.now()
            )  # nothing computed yet (a stopped clock): the state as it is, the controller untouched
        level, message = self.controller.summary(output)
        problems = [
            p
            for p in (
                self._step_error,
                self._type_problem,
                self.clock_watchdog.reason,
                self.sources.accepted_report(),
                self._odometry_problem(),
                self.odometry_sources.accepted_report(),
            )
            if p
        ]
        if self._step_error or self.clock_watchdog.stalled:
            level = "error"
        elif problems and level == "ok":
            level = "warn"
        message += "".join(f"; {p}" for p in problems)
        values = self.controller.status(output)
        values.update(self.clock_watchdog.status())
        values["cmd_vel_type"] = TWIST_TYPES[self.stamped] + (
            " (a publisher of the other type is on the topic)" if self._type_warned else ""
        )
        publish_status(self, self.diagnostics_publisher, level, "reference", message, "", values)

    # -- safe stop ------------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Publish zero references (several times: best-effort subscribers may drop one) and stop
        the control timer's output; idempotent."""
        if self._stopped:
            return
        self._stopped = True
        self.controller.stop()
        for _ in range(ZERO_REPEATS):
            self._publish_references([0.0] * len(self.vehicle.wheel_names))

    def destroy_node(self) -> None:
        self.shutdown()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(ReferenceNode, args, "reference_node", __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
