"""wheel_driver_node: ``wheel_reference`` -> per-wheel PID -> CAN torque commands; feedback -> ``wheel_states``.

A thin adapter over :class:`stepclimb_ros.core.wheel_control.WheelDriverCore`, which holds every
fail-safe rule. This node owns the bus (python-can, interface from parameters), the control timer,
parameters, diagnostics, and the zero-torque frames on every way out.

The receive path never blocks the executor: python-can's Notifier thread appends frames to a
bounded deque, and the control timer drains it. Commands are sent by the timer itself, never with
the bus's kernel-side periodic sending, so a hung process stops commanding and the motor drivers'
watchdog takes over. A received frame with one of the wheels' command ids comes from another
sender (a bus does not hand a sender its own frames): every wheel is held at zero while they
come (:meth:`~stepclimb_ros.core.wheel_control.WheelDriverCore.on_foreign_command`).
"""

from __future__ import annotations

from typing import Any

from sensor_msgs.msg import JointState

from stepclimb_ros.core.can_protocol import WheelFeedback, wheel_protocol
from stepclimb_ros.core.errors import CommandError
from stepclimb_ros.core.wheel_control import WheelDriverConfig, WheelDriverCore, node_settings
from stepclimb_ros.nodes import inputs
from stepclimb_ros.nodes.can_io import CanLink
from stepclimb_ros.nodes.clock import ClockWatchdog, PeriodTimer
from stepclimb_ros.nodes.process import run_node
from stepclimb_ros.nodes.settings_node import SettingsNode
from stepclimb_ros.share import dbc_path

ZERO_REPEATS = 3
"""Zero torque and disable to every wheel this many times: one lost frame must not matter."""


class WheelDriverNode(SettingsNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("wheel_driver_node", lambda vehicle: node_settings(list(vehicle.wheel_names)), **kwargs)
        self.wheel_names = list(self.vehicle.wheel_names)  # the description's wheels, in its order
        values, self.control_rate = self.values, float(self.values["control_rate"])
        self.protocol = wheel_protocol(
            dbc_path(values["dbc_file"]), self.wheel_names, values["command_ids"], values["feedback_ids"]
        )
        self.core = WheelDriverCore(self.check_values(values), self.time.now())
        self.sources = inputs.SourceGuard(
            self, "wheel_reference", "reference_source", "accept_foreign_references", ": every wheel held at zero",
            on_strangers=lambda why: self.core.block("strangers", why), on_clear=lambda: self.core.unblock("strangers"),
        )  # fmt: skip
        self.link = CanLink(
            str(values["can_interface"]), str(values["can_channel"]), int(values["can_bitrate"]),
            on_lost=self._bus_lost, on_restored=self.core.bus_restored, clock=self.time.now, watch_commands=True,
        )  # fmt: skip
        self.state_publisher = self.create_publisher(JointState, "wheel_states", inputs.STATE_QOS)
        self.create_subscription(JointState, "wheel_reference", self._on_reference, inputs.CONTROL_SUBSCRIPTION_QOS)
        self.stall_watch = inputs.StallWatch()
        self.period_timer = PeriodTimer(self, 1.0 / self.control_rate, self._control_step)
        self.create_timer(1.0, self._publish_diagnostics)
        self.clock_watchdog = ClockWatchdog(self, self._on_clock_stalled)
        self.get_logger().info(
            f"{self.link.description} at {self.control_rate:g} Hz for {self.wheel_names}; disabled until feedback "
            "and a reference arrive"
        )

    def check_values(self, values: dict[str, Any]) -> WheelDriverConfig:
        """The core's settings; no wheel's torque limit above what the command frame carries."""
        return WheelDriverConfig.from_settings(self.wheel_names, values, torque_limit=self.protocol.torque_limit)

    def apply_values(self, values: dict[str, Any], changed: list[Any]) -> None:
        config = self.check_values(values)
        for wheel in {p.name.split(".")[1] for p in changed if p.name.startswith("gains.")}:
            self.core.set_gains(wheel, config.gains[wheel])  # the PIDs keep their integrators
        self.core.config = config
        self.sources.check()

    def _bus_lost(self, reason: str, retry_in: float) -> None:
        self.core.bus_lost(reason)
        self.get_logger().error(f"{reason}; retrying in {retry_in:.1f} s", throttle_duration_sec=5.0)

    # -- callbacks ------------------------------------------------------------------------------
    def _on_reference(self, message: JointState) -> None:
        """A reference, judged by its stamp; one without a stamp that comes out of the queue
        just after this node stood still is backlog (:class:`~stepclimb_ros.nodes.inputs.StallWatch`) and refused."""
        self.stall_watch.ran(self.core.config.reference_timeout)
        self.sources.on_message()  # a stranger on wheel_reference holds every wheel at zero
        try:
            if inputs.unstamped(message.header.stamp) and self.stall_watch.backlog():
                self.core.refuse_backlog(self.stall_watch.stall)
            age = inputs.stamp_age(self, message.header.stamp)
            self.core.on_reference_lists(message.name, message.velocity, self.time.now(), age)
        except CommandError as exc:
            self.get_logger().warn(f"rejected: {exc}", throttle_duration_sec=2.0)

    def _control_step(self) -> None:
        self.stall_watch.ran(self.core.config.reference_timeout)
        try:
            now = self.time.now()
            for received, decoded in self.link.poll(self.protocol):
                if isinstance(decoded, WheelFeedback):
                    self.core.on_feedback(decoded, received)
            for received, wheel, frame_id in self.link.take_foreign_commands():
                if self.core.on_foreign_command(wheel, frame_id, received):
                    self.get_logger().error(f"{self.link.description}: {self.core.blocked}")
            self.link.send_commands(self.protocol, self.core.step(now), self.get_logger().error)
            self._publish_states()
        except Exception as exc:  # no exception in the control loop may end the node
            # Zero on the bus before anything else, then a fault until a new reference comes.
            self.emergency_stop()
            reason = f"control step failed: {type(exc).__name__}: {exc}"
            self.core.fault(reason)
            self.get_logger().error(f"{reason}; wheels zeroed and disabled", throttle_duration_sec=2.0)

    def _publish_states(self) -> None:
        wheels = [self.core.wheels[w] for w in self.wheel_names]
        message = JointState(name=self.wheel_names, position=[w.measured_position for w in wheels])
        message.velocity, message.effort = [w.measured_velocity for w in wheels], [w.torque for w in wheels]
        message.header.stamp = self.get_clock().now().to_msg()
        self.state_publisher.publish(message)

    def _on_clock_stalled(self, reason: str, report: bool) -> None:
        """The simulated clock stands, and with it the control timer: zero torque and disable
        frames on every check; once, a fault (a new reference is needed once it moves) and a report."""
        self.emergency_stop()
        if report:
            self.core.fault(reason)
            self.get_logger().error(reason)
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        self.sources.check()  # a stranger gone is noticed here (no message says so)
        level, message, values = self.core.status()
        values.update(**self.clock_watchdog.status(), **self.period_timer.status())
        values.update({k: str(v) for k, v in self.link.health().items()})
        problems = [self.sources.accepted_report(), self.core.counters.overruns_since_report()]
        self.report(level, "wheels", message, values, problems, self.link.description)

    # -- safe stop ------------------------------------------------------------------------------
    def emergency_stop(self) -> None:
        """Zero torque and disable to every wheel, ZERO_REPEATS times."""
        for _ in range(ZERO_REPEATS):
            self.link.send_commands(self.protocol, self.core.zero_commands(), self.get_logger().error)

    def stop_outputs(self) -> None:
        """Zero frames, then close the bus."""
        self.emergency_stop()
        self.link.shutdown()


def main(args: list[str] | None = None) -> int:
    return run_node(WheelDriverNode, args, "wheel_driver_node", __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
