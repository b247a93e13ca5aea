"""wheel_driver_node: ``wheel_reference`` -> per-wheel PID -> CAN torque commands; feedback -> ``wheel_states``.

A thin adapter over :class:`stepclimb_ros.core.wheel_control.WheelDriverCore`, which holds every
fail-safe rule. This node owns the bus (python-can, interface from parameters), the control timer,
parameters, diagnostics, and the zero-torque frames on every way out.

The receive path never blocks the executor: python-can's Notifier thread appends frames to a
bounded deque, and the control timer drains it. Commands are sent by the timer itself, never with
the bus's kernel-side periodic sending, so a hung process stops commanding and the motor drivers'
watchdog takes over.
"""

from __future__ import annotations

import statistics
import time
from collections import deque
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState

from stepclimb_ros.core.can_protocol import WheelCommand, WheelFeedback, wheel_protocol
from stepclimb_ros.core.errors import CommandError, FrameEncodeError, StepclimbError
from stepclimb_ros.core.pid import PidGains
from stepclimb_ros.core.wheel_control import WheelDriverConfig, WheelDriverCore, node_settings
from stepclimb_ros.nodes.can_io import CanLink
from stepclimb_ros.nodes.clock import ClockWatchdog, NodeTime, PeriodTimer, refuse_sim_time_change
from stepclimb_ros.nodes.diagnostics import create_diagnostics_publisher, publish_status
from stepclimb_ros.nodes.inputs import (
    CONTROL_SUBSCRIPTION_QOS,
    STATE_QOS,
    SourceGuard,
    StallWatch,
    stamp_age,
    unstamped,
)
from stepclimb_ros.nodes.parameters import check_settings, current_settings, declare_settings, declare_vehicle
from stepclimb_ros.nodes.process import run_node


class WheelDriverNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("wheel_driver_node", **kwargs)
        vehicle = declare_vehicle(self)
        self.wheel_names = list(vehicle.wheel_names)  # the description's wheels, in its order
        self.schema = node_settings(self.wheel_names)
        values = declare_settings(self, self.schema)
        self.can_interface, self.can_channel = str(values["can_interface"]), str(values["can_channel"])
        self.can_bitrate, self.dbc_file = int(values["can_bitrate"]), str(values["dbc_file"])
        self.control_rate = float(values["control_rate"])
        self.protocol = wheel_protocol(self.dbc_file, self.wheel_names, values["command_ids"], values["feedback_ids"])
        gains = {wheel: PidGains.of_wheel(values, wheel) for wheel in self.wheel_names}
        for wheel, gain in gains.items():
            if gain.output_limit > self.protocol.torque_limit:
                raise StepclimbError(
                    f"gains.{wheel}.torque_limit = {gain.output_limit} exceeds the frame's "
                    f"{self.protocol.torque_limit} N m"
                )
        config = WheelDriverConfig.from_settings(self.wheel_names, gains, values)
        self.time = NodeTime(self)
        self.core = WheelDriverCore(config, self.time.now())
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._cycle_cpu: deque[float] = deque(maxlen=2000)
        self._shut_down = False
        self._overruns_reported = 0
        self.sources = SourceGuard(
            self,
            "wheel_reference",
            "reference_source",
            "accept_foreign_references",
            ": every wheel held at zero",
            on_strangers=lambda reason: self.core.block("strangers", reason),
            on_clear=lambda: self.core.unblock("strangers"),
        )
        self.link = CanLink(
            self.can_interface,
            self.can_channel,
            self.can_bitrate,
            on_lost=self._bus_lost,
            on_restored=self.core.bus_restored,
            clock=self.time.now,
        )

        self.state_publisher = self.create_publisher(JointState, "wheel_states", STATE_QOS)
        self.diagnostics_publisher = create_diagnostics_publisher(self)
        self.create_subscription(JointState, "wheel_reference", self._on_reference, CONTROL_SUBSCRIPTION_QOS)
        self.stall_watch = StallWatch()
        self.period_timer = PeriodTimer(self, 1.0 / self.control_rate, self._control_step)
        self.create_timer(1.0, self._publish_diagnostics)
        self.clock_watchdog = ClockWatchdog(self, self._on_clock_stalled)
        self.get_logger().info(
            f"{self.can_interface}:{self.can_channel} at {self.control_rate:g} Hz for {self.wheel_names}; disabled "
            "until feedback and a reference arrive"
        )

    @property
    def config(self) -> WheelDriverConfig:
        """The core's settings, as the parameters last set them."""
        return self.core.config

    # -- parameters -----------------------------------------------------------------------------
    def _validate_parameters(self, parameters: list[Any]) -> SetParametersResult:
        refused = refuse_sim_time_change(self, parameters)
        if refused is not None:
            return refused
        result = check_settings(self.schema, parameters)
        if not result.successful:
            return result
        for parameter in parameters:
            if parameter.name.endswith(".torque_limit") and parameter.value > self.protocol.torque_limit:
                return SetParametersResult(
                    successful=False,
                    reason=f"{parameter.name} = {parameter.value} exceeds the frame's {self.protocol.torque_limit} N m",
                )
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Any]) -> None:
        values = current_settings(self, self.schema)
        for parameter in parameters:
            if parameter.name.startswith("gains."):
                wheel = parameter.name.split(".")[1]
                self.core.set_gains(wheel, PidGains.of_wheel(values, wheel))
        self.core.config = WheelDriverConfig.from_settings(self.wheel_names, self.core.config.gains, values)
        self.sources.check()

    # -- bus ------------------------------------------------------------------------------------
    def _bus_lost(self, reason: str, retry_in: float) -> None:
        self.core.bus_lost(reason)
        self.get_logger().error(f"{reason}; retrying in {retry_in:.1f} s", throttle_duration_sec=5.0)

    def _send(self, commands: list[Any]) -> None:
        for command in commands:
            try:
                frame_id, data = self.protocol.encode_command(command)
            except FrameEncodeError as exc:  # the core never produces these; belt and braces
                self.get_logger().error(str(exc))
                frame_id, data = self.protocol.encode_command(WheelCommand(command.wheel, 0.0, False, command.counter))
            if not self.link.send(frame_id, data):
                return

    # -- callbacks ------------------------------------------------------------------------------
    def _on_reference(self, message: JointState) -> None:
        """A reference, judged by its stamp; one without a stamp that comes out of the queue
        just after this node stood still is backlog (:class:`StallWatch`) and refused."""
        self.stall_watch.ran(self.core.config.reference_timeout)
        self.sources.on_message()  # a stranger on wheel_reference holds every wheel at zero
        try:
            if unstamped(message.header.stamp) and self.stall_watch.backlog():
                self.core.refuse_backlog(self.stall_watch.stall)
            self.core.on_reference_lists(
                message.name, message.velocity, self.time.now(), stamp_age(self, message.header.stamp)
            )
        except CommandError as exc:
            self.get_logger().warn(f"rejected: {exc}", throttle_duration_sec=2.0)

    def _control_step(self) -> None:
        self.stall_watch.ran(self.core.config.reference_timeout)
        start = time.process_time()
        try:
            now = self.time.now()
            for received, decoded in self.link.poll(self.protocol):
                if isinstance(decoded, WheelFeedback):
                    self.core.on_feedback(decoded, received)
            commands = self.core.step(now)
            self._send(commands)
            self._publish_states()
        except Exception as exc:  # no exception in the control loop may end the node
            # Zero on the bus before anything else, then a fault until a new reference comes.
            self.emergency_stop()
            reason = f"control step failed: {type(exc).__name__}: {exc}"
            self.core.fault(reason)
            self.get_logger().error(f"{reason}; wheels zeroed and disabled", throttle_duration_sec=2.0)
        finally:
            self._cycle_cpu.append(time.process_time() - start)

    def _publish_states(self) -> None:
        message = JointState()
        message.header.stamp = self.get_clock().now().to_msg()
        message.name = self.wheel_names
        message.position = [self.core.wheels[w].measured_position for w in self.wheel_names]
        message.velocity = [self.core.wheels[w].measured_velocity for w in self.wheel_names]
        message.effort = [self.core.wheels[w].torque for w in self.wheel_names]
        self.state_publisher.publish(message)

    def _on_clock_stalled(self, reason: str, report: bool) -> None:
        """The simulated clock stands, and with it the control timer: a fault (a new reference is
        needed once it moves), zero torque and disable frames on every check, and a report."""
        if report:
            self.core.fault(reason)
            self.get_logger().error(reason)
        self.emergency_stop()
        if report:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        self.sources.check()  # a stranger gone is noticed here (no message says so)
        level, message, values = self.core.status()
        accepted = self.sources.accepted_report()
        if accepted:
            message += f"; {accepted}"
            level = "warn" if level == "ok" else level
        overruns = self.core.counters.overruns
        if overruns > self._overruns_reported:
            message += (
                f"; {overruns - self._overruns_reported} control periods overran since the last report (worst "
                f"period {values['loop_period_worst_ms']} ms)"
            )
            level = "warn" if level == "ok" else level
            self._overruns_reported = overruns
        values.update(self.clock_watchdog.status())
        values["timer_early_calls"] = str(self.period_timer.early_calls)
        values.update({k: str(v) for k, v in self.link.health().items()})
        values["loop_cpu_mean_us"] = f"{1e6 * statistics.fmean(self._cycle_cpu):.1f}" if self._cycle_cpu else "n/a"
        publish_status(self, self.diagnostics_publisher, level, "wheels", message, self.link.description, values)

    # -- safe stop ------------------------------------------------------------------------------
    def emergency_stop(self) -> None:
        """Zero torque and disable to every wheel, three times (one lost frame must not matter)."""
        for _ in range(3):
            self._send(self.core.zero_commands())

    def shutdown(self) -> None:
        """Zero frames, then close the bus; idempotent."""
        if self._shut_down:
            return
        self._shut_down = True
        self.emergency_stop()
        self.link.shutdown()

    def destroy_node(self) -> None:
        self.shutdown()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(WheelDriverNode, args, "wheel_driver_node", __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
