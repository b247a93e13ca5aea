"""reference_node: ``cmd_vel`` + ``joint_states`` -> ``wheel_reference`` (omega_i, Eqs. 13-18).

A thin adapter over :class:`stepclimb_ros.core.reference_control.ReferenceController`: it owns
the subscriptions, the control timer, parameters and diagnostics. ``wheel_reference`` is a
sensor_msgs/JointState with ``name`` the wheels and ``velocity`` omega_i (rad/s).

``cmd_vel`` and ``odom`` (wheel 4's measured velocity, with ``body_velocity: odometry``) come in
through :mod:`stepclimb_ros.nodes.reference_inputs`, which says how each is judged.
"""

from __future__ import annotations

import math
from typing import Any

from sensor_msgs.msg import JointState

from stepclimb_ros.core.reference_control import SETTINGS, ControllerConfig, ReferenceController
from stepclimb_ros.nodes.clock import ClockWatchdog
from stepclimb_ros.nodes.inputs import CONTROL_SUBSCRIPTION_QOS, STATE_QOS, SourceGuard, StallWatch, stamp_age
from stepclimb_ros.nodes.process import run_node
from stepclimb_ros.nodes.reference_inputs import CommandInput, OdometryInput
from stepclimb_ros.nodes.settings_node import SettingsNode

ZERO_REPEATS = 3


class ReferenceNode(SettingsNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("reference_node", lambda _: SETTINGS, **kwargs)
        self.control_rate = float(self.values["control_rate"])
        self.controller = ReferenceController(self.vehicle, self.check_values(self.values), self.time.now())
        self._step_error = ""
        self._last_step = -math.inf
        self._last_output: Any = None
        self.stall_watch = StallWatch()
        self.sources = SourceGuard(
            self, "joint_states", "joint_state_source", "accept_foreign_joint_states", "",
            on_strangers=self.controller.hold, on_clear=self.controller.release,
        )  # fmt: skip
        self.publisher = self.create_publisher(JointState, "wheel_reference", STATE_QOS)
        stamped = bool(self.values["cmd_vel_stamped"])
        self.commands = CommandInput(self, self.time, self.controller, self.stall_watch, stamped, self._control_step)
        self.create_subscription(JointState, "joint_states", self._on_joint_states, CONTROL_SUBSCRIPTION_QOS)
        self.odometry = OdometryInput(self, self.time, self.controller)
        # Computed when an input arrives (the latency of a timer would be half its period on
        # average); the timer keeps timeouts and ramps going when inputs stop or are slow.
        self.create_timer(1.0 / self.control_rate, self._on_timer)
        self.create_timer(1.0, self._publish_diagnostics)
        self.clock_watchdog = ClockWatchdog(self, self._on_clock_stalled)
        self.get_logger().info(
            f"{self.config.mode.value} references for {list(self.vehicle.wheel_names)} at {self.control_rate:g} Hz; "
            f"cmd_vel is {self.commands.type_name}"
        )

    @property
    def config(self) -> ControllerConfig:
        """The controller's settings, as the parameters last set them."""
        return self.controller.config

    def check_values(self, values: dict[str, Any]) -> ControllerConfig:
        return ControllerConfig.from_settings(values)

    def apply_values(self, values: dict[str, Any], changed: list[Any]) -> None:
        self.controller.config = self.check_values(values)
        self.odometry.follow()
        self.sources.check()

    # -- callbacks ------------------------------------------------------------------------------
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

    def _ran(self) -> None:
        """Called first in every callback (:class:`StallWatch`: a stall is longer than ``cmd_vel_timeout``)."""
        self.stall_watch.ran(self.config.cmd_vel_timeout)

    def _on_timer(self) -> None:
        """A step unless an input gave one within the last period and a half: the timer is for
        inputs that stop or come late. With joint_states at the control rate, a threshold under
        one period made the timer step as well whenever it fired just before the input (in the
        simulated graph's lockstep, at the same instant, every tick: 180 references a second for
        100 joint states); half a period of slack keeps it out of that race."""
        self._ran()
        if self.time.now() - self._last_step >= 1.5 / self.control_rate:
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
        message = JointState(name=list(self.vehicle.wheel_names), velocity=[float(w) for w in omega])
        message.header.stamp = self.get_clock().now().to_msg()
        self.publisher.publish(message)

    def _on_clock_stalled(self, reason: str, report: bool) -> None:
        """The simulated clock stands: forget the command, hold zero references, and say so."""
        self.controller.stop()
        self._publish_references([0.0] * len(self.vehicle.wheel_names))
        if report:
            self.get_logger().error(reason)
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        values = {"cmd_vel_type": self.commands.type_status()}
        self.sources.check()  # a stranger gone is noticed here (no message says so)
        # Nothing computed yet (a stopped clock): the state as it is, the controller untouched.
        output = self._last_output if self._last_output is not None else self.controller.preview(self.time.now())
        level, message = self.controller.summary(output)
        if self._step_error or self.clock_watchdog.stalled:
            level = "error"
        values = {**self.controller.status(output), **self.clock_watchdog.status(), **values}
        problems = [self._step_error, self.commands.type_watch.problem, self.clock_watchdog.reason]
        problems += [self.sources.accepted_report(), self.odometry.problem(), self.odometry.sources.accepted_report()]
        self.report(level, "reference", message, values, problems)

    def stop_outputs(self) -> None:
        """Zero references, several times (best-effort subscribers may drop one); the control
        timer publishes nothing after this."""
        self.controller.stop()
        for _ in range(ZERO_REPEATS):
            self._publish_references([0.0] * len(self.vehicle.wheel_names))


def main(args: list[str] | None = None) -> int:
    return run_node(ReferenceNode, args, "reference_node", __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
