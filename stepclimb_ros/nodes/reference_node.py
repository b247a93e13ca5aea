"""reference_node: ``cmd_vel`` + ``joint_states`` -> ``wheel_reference`` (omega_i, Eqs. 13-18).

A thin adapter over :class:`stepclimb_ros.core.reference_control.ReferenceController`: it owns
the subscriptions, the control timer, parameters and diagnostics. ``wheel_reference`` is a
sensor_msgs/JointState with ``name`` the wheels and ``velocity`` omega_i (rad/s).

``cmd_vel`` is geometry_msgs/Twist, or TwistStamped when ``cmd_vel_stamped`` is true. Jazzy's
teleop tools disagree about which (teleop_twist_keyboard publishes Twist unless its ``stamped``
parameter is set; nav2 Jazzy publishes TwistStamped when ``enable_stamped_cmd_vel`` is set): a
publisher of the other type never matches, so the node looks for one once a second and warns
once, naming the parameter to flip.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState

from stepclimb_ros.core.errors import CommandError
from stepclimb_ros.core.reference import BodyVelocity, Mode
from stepclimb_ros.core.reference_control import Condition, ControllerConfig, ReferenceController, StalePolicy, TwistLimits
from stepclimb_ros.nodes.common import CONTROL_SUBSCRIPTION_QOS, STATE_QOS, create_diagnostics_publisher, declare, declare_vehicle, describe, publish_status, run_node

TWIST_TYPES = {False: "geometry_msgs/msg/Twist", True: "geometry_msgs/msg/TwistStamped"}
LIMITS = {
    "max_linear_velocity": ("max_linear", 0.5, "|vx| and |vy| limit (m/s)", (0.01, 5.0)),
    "max_angular_velocity": ("max_angular", 1.0, "|wz| limit (rad/s)", (0.01, 10.0)),
    "max_linear_acceleration": ("max_linear_acceleration", 1.0, "vx, vy acceleration limit (m/s^2)", (0.01, 50.0)),
    "max_angular_acceleration": ("max_angular_acceleration", 2.0, "wz acceleration limit (rad/s^2)", (0.01, 100.0)),
}
ZERO_REPEATS = 3


class ReferenceNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("reference_node", **kwargs)
        self.vehicle = declare_vehicle(self)
        mode = declare(self, "mode", Mode.CONFIGURATION.value, describe("configuration (Eqs. 13-18) or fixed (the paper's baseline); settable at run time"))
        body_velocity = declare(
            self, "body_velocity", BodyVelocity.ROW_MEDIAN.value,
            describe("wheel 4's velocity for the configuration reference: row_median (estimated from the configuration) or eq13 (the paper: horizontal); settable at run time"),
        )  # fmt: skip
        self.stamped = declare(self, "cmd_vel_stamped", False, describe("cmd_vel is TwistStamped (true) or Twist (false)", read_only=True))
        self.control_rate = declare(self, "control_rate", 100.0, describe("wheel_reference rate (Hz)", float_range=(1.0, 500.0), read_only=True))
        cmd_vel_timeout = declare(self, "cmd_vel_timeout", 0.5, describe("s without cmd_vel before the references go to zero", float_range=(0.01, 10.0)))
        joint_state_timeout = declare(self, "joint_state_timeout", 0.1, describe("s without a complete joint_states before the policy applies", float_range=(0.005, 10.0)))
        policy = declare(self, "joint_state_policy", StalePolicy.STOP.value, describe("with stale joint states: stop (zero references) or fixed (the fixed reference)"))
        limits = {field: declare(self, name, default, describe(text, float_range=bounds)) for name, (field, default, text, bounds) in LIMITS.items()}
        config = ControllerConfig(
            mode=Mode.parse(mode), body_velocity=BodyVelocity.parse(body_velocity), cmd_vel_timeout=cmd_vel_timeout, joint_state_timeout=joint_state_timeout,
            policy=StalePolicy.parse(policy), limits=TwistLimits(**limits),
        )  # fmt: skip
        self.controller = ReferenceController(self.vehicle, config, time.monotonic())
        self._joint_index = {name: i for i, name in enumerate(self.vehicle.joint_names)}
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._incomplete_joint_states = 0
        self._type_warned = False
        self._type_problem = ""
        self._last_output: Any = None
        self._stopped = False
        self.publisher = self.create_publisher(JointState, "wheel_reference", STATE_QOS)
        self.diagnostics_publisher = create_diagnostics_publisher(self)
        self.create_subscription(TwistStamped if self.stamped else Twist, "cmd_vel", self._on_cmd_vel, CONTROL_SUBSCRIPTION_QOS)
        self.create_subscription(JointState, "joint_states", self._on_joint_states, CONTROL_SUBSCRIPTION_QOS)
        self.create_timer(1.0 / self.control_rate, self._control_step)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(f"{self.config.mode.value} references for {list(self.vehicle.wheel_names)} at {self.control_rate:g} Hz; cmd_vel is {TWIST_TYPES[self.stamped]}")

    @property
    def config(self) -> ControllerConfig:
        """The controller's settings, as the parameters last set them."""
        return self.controller.config

    # -- parameters -----------------------------------------------------------------------------
    def _validate_parameters(self, parameters: list[Any]) -> SetParametersResult:
        for parameter in parameters:
            try:
                if parameter.name == "mode":
                    Mode.parse(parameter.value)
                elif parameter.name == "body_velocity":
                    BodyVelocity.parse(parameter.value)
                elif parameter.name == "joint_state_policy":
                    StalePolicy.parse(parameter.value)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Any]) -> None:
        config = self.config
        limits = {field: getattr(config.limits, field) for field, *_ in LIMITS.values()}
        changes: dict[str, Any] = {}
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            if name == "mode":
                changes["mode"] = Mode.parse(value)
                self.get_logger().info(f"mode -> {value}")
            elif name == "body_velocity":
                changes["body_velocity"] = BodyVelocity.parse(value)
                self.get_logger().info(f"body_velocity -> {value}")
            elif name == "joint_state_policy":
                changes["policy"] = StalePolicy.parse(value)
            elif name in ("cmd_vel_timeout", "joint_state_timeout"):
                changes[name] = value
            elif name in LIMITS:
                limits[LIMITS[name][0]] = value
        self.controller.config = dataclasses.replace(config, **changes, limits=TwistLimits(**limits))

    # -- callbacks ------------------------------------------------------------------------------
    def _on_cmd_vel(self, message: Twist | TwistStamped) -> None:
        now = time.monotonic()
        stamp_age = 0.0
        if isinstance(message, TwistStamped):
            stamp = Time.from_msg(message.header.stamp)
            # A zero stamp is "not stamped" (many tools leave it): judge it by arrival only.
            if stamp.nanoseconds:
                stamp_age = (self.get_clock().now() - stamp).nanoseconds * 1e-9
            message = message.twist
        try:
            self.controller.on_command(message.linear.x, message.linear.y, message.angular.z, now, stamp_age)
        except CommandError as exc:
            self.get_logger().warn(f"cmd_vel rejected: {exc}", throttle_duration_sec=2.0)

    def _on_joint_states(self, message: JointState) -> None:
        angles = [math.nan] * len(self._joint_index)
        rates = [math.nan] * len(self._joint_index)
        for i, name in enumerate(message.name):
            index = self._joint_index.get(name)
            if index is not None and i < len(message.position):
                angles[index] = message.position[i]
                rates[index] = message.velocity[i] if i < len(message.velocity) else math.nan
        if not all(math.isfinite(v) for v in angles + rates):
            # joint_state_node leaves invalid joints out; an incomplete state is not used.
            self._incomplete_joint_states += 1
            return
        self.controller.on_joints(angles, rates, time.monotonic())

    def _control_step(self) -> None:
        if self._stopped:
            return
        output = self.controller.step(time.monotonic())
        self._last_output = output
        self._publish_references(list(output.references.omega))

    def _publish_references(self, omega: list[float]) -> None:
        message = JointState()
        message.header.stamp = self.get_clock().now().to_msg()
        message.name = list(self.vehicle.wheel_names)
        message.velocity = [float(w) for w in omega]
        self.publisher.publish(message)

    def _check_cmd_vel_type(self) -> None:
        if self._type_warned:
            return
        expected = TWIST_TYPES[self.stamped]
        topic = self.resolve_topic_name("cmd_vel")
        others = sorted({info.topic_type for info in self.get_publishers_info_by_topic(topic)} - {expected})
        if others:
            self._type_warned = True
            self._type_problem = f"{topic} has a publisher of type {', '.join(others)}; this node takes {expected}"
            other_twist = TWIST_TYPES[not self.stamped]
            advice = (
                f"set the parameter cmd_vel_stamped:={'false' if self.stamped else 'true'} (or make the publisher send {expected})"
                if other_twist in others else f"make it publish {expected}"
            )
            self.get_logger().warn(f"{self._type_problem}: no command will arrive from it; {advice}.")

    def _publish_diagnostics(self) -> None:
        self._check_cmd_vel_type()
        output = self._last_output
        if output is None:
            return
        condition = output.condition
        # After a teleop stops the command times out: that is idle, not a fault.
        level = {Condition.RUNNING: "ok", Condition.NO_COMMAND: "ok", Condition.COMMAND_TIMEOUT: "ok"}.get(condition, "error")
        state = f"idle (no cmd_vel for {output.command_age:.1f} s)" if condition is Condition.COMMAND_TIMEOUT else condition.value
        if self._type_warned and level == "ok":
            level = "warn"
        references = output.references
        values = {
            "mode": references.mode.value,
            "configured_mode": self.config.mode.value,
            "c": f"{references.c:.4f}",
            "condition": condition.value,
            "applied_twist": f"vx {output.applied.vx:.3f} m/s, vy {output.applied.vy:.3f} m/s, wz {output.applied.wz:.3f} rad/s",
            "cmd_vel_age_s": f"{output.command_age:.3f}",
            "joint_state_age_s": f"{output.joint_age:.3f}",
            "joint_state_policy": self.config.policy.value,
            "cmd_vel_type": TWIST_TYPES[self.stamped] + (" (a publisher of the other type is on the topic)" if self._type_warned else ""),
            "commands_accepted": self.controller.commands_accepted,
            "commands_rejected": self.controller.commands_rejected,
            "last_rejection": self.controller.last_rejection,
            "incomplete_joint_states": self._incomplete_joint_states,
        }
        values.update({name: f"{omega:.4f} rad/s" for name, omega in references.omega_by_name().items()})
        message = f"{references.mode.value}, c = {references.c:.3f}: {state}" + (f"; {self._type_problem}" if self._type_warned else "")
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
