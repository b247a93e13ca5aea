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

import dataclasses
import math
import statistics
import time
from collections import deque
from pathlib import Path
from typing import Any

import can
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState

from stepclimb_ros.core.can_protocol import MotorProtocol, WheelCommand, WheelFeedback, default_ids
from stepclimb_ros.core.errors import CommandError, FrameEncodeError, StepclimbError
from stepclimb_ros.core.pid import PidGains
from stepclimb_ros.core.vehicle import default_params_path
from stepclimb_ros.core.wheel_control import DriverState, WheelDriverConfig, WheelDriverCore
from stepclimb_ros.nodes.can_io import OPEN_ERRORS, BoundedListener, close_bus, open_bus
from stepclimb_ros.nodes.common import CONTROL_SUBSCRIPTION_QOS, STATE_QOS, create_diagnostics_publisher, declare, describe, publish_status, run_node

DEFAULT_WHEELS = [f"wheel_{i}" for i in range(1, 8)]
GAIN_RANGES = {
    "kp": (0.0, 50.0, 0.4, "proportional gain (N m per rad/s)"),
    "ki": (0.0, 500.0, 4.0, "integral gain (N m per rad)"),
    "kd": (0.0, 5.0, 0.0, "derivative gain on the measurement (N m per rad/s^2)"),
    "kff": (0.0, 5.0, 0.01, "feed-forward (N m per rad/s of reference)"),
    "torque_limit": (0.01, 30.0, 8.0, "torque limit (N m)"),
}
BACKOFF_START, BACKOFF_MAX = 0.1, 5.0


class WheelDriverNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("wheel_driver_node", **kwargs)
        self.can_interface = declare(self, "can_interface", "socketcan", describe("python-can interface", read_only=True))
        self.can_channel = declare(self, "can_channel", "can0", describe("python-can channel", read_only=True))
        self.can_bitrate = declare(self, "can_bitrate", 0, describe("bit/s where the interface takes one; 0 = the interface's setting", int_range=(0, 8_000_000), read_only=True))
        self.dbc_file = declare(self, "dbc_file", "", describe("DBC file of the motor drivers; empty = the package's config/stepclimb.dbc", read_only=True))
        self.wheel_names = list(declare(self, "wheels", DEFAULT_WHEELS, describe("wheel joint names, in command-id order", read_only=True)))
        command_ids = declare(self, "command_ids", list(default_ids(tuple(self.wheel_names), 0x100).values()), describe("command frame id per wheel", read_only=True))
        feedback_ids = declare(self, "feedback_ids", list(default_ids(tuple(self.wheel_names), 0x180).values()), describe("feedback frame id per wheel", read_only=True))
        self.control_rate = declare(self, "control_rate", 200.0, describe("control loop rate (Hz)", float_range=(1.0, 500.0), read_only=True))
        reference_timeout = declare(self, "reference_timeout", 0.25, describe("s without wheel_reference before ramping to zero", float_range=(0.01, 5.0)))
        feedback_timeout = declare(self, "feedback_timeout", 0.05, describe("s without a wheel's feedback before it is a fault", float_range=(0.005, 1.0)))
        stop_deceleration = declare(self, "stop_deceleration", 20.0, describe("rad/s^2 of the ramp to zero after a reference timeout", float_range=(0.1, 1000.0)))
        fault_stops_all = declare(self, "fault_stops_all", True, describe("a fault of one wheel stops all wheels"))
        spread = declare(self, "max_torque_spread", 0.0, describe("N m a wheel's torque may differ from the median (traction coordination); 0 = off", float_range=(0.0, 30.0)))
        gains: dict[str, PidGains] = {}
        for wheel in self.wheel_names:
            values = {}
            for key, (low, high, default, text) in GAIN_RANGES.items():
                values[key] = declare(self, f"gains.{wheel}.{key}", default, describe(f"{wheel}: {text}", float_range=(low, high)))
            gains[wheel] = _gains(values)
        if len(command_ids) != len(self.wheel_names) or len(feedback_ids) != len(self.wheel_names):
            raise StepclimbError(f"command_ids {list(command_ids)} and feedback_ids {list(feedback_ids)} need one id per wheel {self.wheel_names}")
        dbc = Path(self.dbc_file) if self.dbc_file else default_params_path().parent / "stepclimb.dbc"
        self.protocol = MotorProtocol(dbc, dict(zip(self.wheel_names, command_ids)), dict(zip(self.wheel_names, feedback_ids)))
        for wheel, gain in gains.items():
            if gain.output_limit > self.protocol.torque_limit:
                raise StepclimbError(f"gains.{wheel}.torque_limit = {gain.output_limit} exceeds the frame's {self.protocol.torque_limit} N m")
        config = WheelDriverConfig(
            wheels=tuple(self.wheel_names), gains=gains, reference_timeout=reference_timeout, feedback_timeout=feedback_timeout,
            stop_deceleration=stop_deceleration, fault_stops_all=fault_stops_all, max_torque_spread=spread or math.inf,
        )  # fmt: skip
        self.core = WheelDriverCore(config, time.monotonic())
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._listener = BoundedListener()
        self._bus_error = ""
        self._reopen_at = 0.0
        self._backoff = BACKOFF_START
        self._frames_sent = 0
        self._send_errors = 0
        self._decode_errors = 0
        self._last_decode_error = ""
        self._cycle_cpu: deque[float] = deque(maxlen=2000)
        self._shut_down = False
        self._open_bus()

        self.state_publisher = self.create_publisher(JointState, "wheel_states", STATE_QOS)
        self.diagnostics_publisher = create_diagnostics_publisher(self)
        self.create_subscription(JointState, "wheel_reference", self._on_reference, CONTROL_SUBSCRIPTION_QOS)
        self.timer = self.create_timer(1.0 / self.control_rate, self._control_step)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"{self.can_interface}:{self.can_channel} at {self.control_rate:g} Hz for {self.wheel_names}; disabled until feedback and a reference arrive"
        )

    @property
    def config(self) -> WheelDriverConfig:
        """The core's settings, as the parameters last set them."""
        return self.core.config

    # -- parameters -----------------------------------------------------------------------------
    def _validate_parameters(self, parameters: list[Any]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name.endswith(".torque_limit") and parameter.value > self.protocol.torque_limit:
                return SetParametersResult(successful=False, reason=f"{parameter.name} = {parameter.value} exceeds the frame's {self.protocol.torque_limit} N m")
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Any]) -> None:
        for parameter in parameters:
            name = parameter.name
            if name.startswith("gains."):
                wheel = name.split(".")[1]
                values = {g: self.get_parameter(f"gains.{wheel}.{g}").value for g in GAIN_RANGES}
                self.core.set_gains(wheel, _gains(values))
            elif name in ("reference_timeout", "feedback_timeout", "stop_deceleration", "fault_stops_all", "max_torque_spread"):
                value = parameter.value
                if name == "max_torque_spread":
                    value = value or math.inf
                self.core.config = dataclasses.replace(self.core.config, **{name: value})

    # -- bus ------------------------------------------------------------------------------------
    def _open_bus(self) -> None:
        try:
            self.bus, self._notifier, self._listener = open_bus(self.can_interface, self.can_channel, self.can_bitrate)
        except OPEN_ERRORS as exc:
            self._bus_failed(f"cannot open {self.can_interface}:{self.can_channel}: {exc}")
            return
        self._bus_error = ""
        self._backoff = BACKOFF_START
        self.core.bus_restored()

    @property
    def malformed_frames(self) -> int:
        """Frames with one of our ids that did not decode, over every bus this node opened."""
        return self._decode_errors + self._listener.decode_errors

    def _close_bus(self) -> None:
        # Keep the rejection count across reopenings (each bus gets a new listener).
        self._decode_errors += self._listener.decode_errors
        self._last_decode_error = self._listener.last_decode_error or self._last_decode_error
        self._listener.decode_errors, self._listener.last_decode_error = 0, ""
        close_bus(self.bus, self._notifier)
        self.bus, self._notifier = None, None

    def _bus_failed(self, reason: str) -> None:
        self._close_bus()
        self._bus_error = reason
        self.core.bus_lost(reason)
        self._reopen_at = time.monotonic() + self._backoff
        self.get_logger().error(f"{reason}; retrying in {self._backoff:.1f} s", throttle_duration_sec=5.0)
        self._backoff = min(BACKOFF_MAX, self._backoff * 2)

    def _send(self, commands: list[Any]) -> None:
        if self.bus is None:
            return
        for command in commands:
            try:
                frame_id, data = self.protocol.encode_command(command)
            except FrameEncodeError as exc:  # the core never produces these; belt and braces
                self.get_logger().error(str(exc))
                frame_id, data = self.protocol.encode_command(WheelCommand(command.wheel, 0.0, False, command.counter))
            try:
                self.bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False), timeout=0.005)
                self._frames_sent += 1
            except (can.CanError, OSError) as exc:
                self._send_errors += 1
                self._bus_failed(f"send to {self.can_interface}:{self.can_channel} failed: {exc}")
                return

    # -- callbacks ------------------------------------------------------------------------------
    def _on_reference(self, message: JointState) -> None:
        try:
            self.core.on_reference_lists(message.name, message.velocity, time.monotonic())
        except CommandError as exc:
            self.get_logger().warn(f"rejected: {exc}", throttle_duration_sec=2.0)

    def _control_step(self) -> None:
        start = time.process_time()
        try:
            now = time.monotonic()
            if self.bus is None and now >= self._reopen_at and not self._shut_down:
                self._open_bus()
            if self._listener.error is not None and self.bus is not None:
                error, self._listener.error = self._listener.error, None
                self._bus_failed(f"receive failed: {error}")
            for received, decoded in self._listener.decode_pending(self.protocol):
                if isinstance(decoded, WheelFeedback):
                    self.core.on_feedback(decoded, received)
            commands = self.core.step(now)
            self._send(commands)
            self._publish_states()
        except Exception:
            # Zero on the bus before anything else, then let the exception end the node.
            self.emergency_stop()
            raise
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

    def _publish_diagnostics(self) -> None:
        core = self.core
        level = {DriverState.RUNNING: "ok", DriverState.WAITING: "ok", DriverState.STOPPING: "warn", DriverState.FAULT: "error"}[core.state]
        periods = sorted(core.counters.periods)
        values = {
            "state": core.state.value,
            "reason": core.state_reason,
            "bus": f"{self.can_interface}:{self.can_channel} " + ("open" if self.bus is not None else f"down ({self._bus_error})"),
            "frames_sent": self._frames_sent,
            "send_errors": self._send_errors,
            "feedback_frames": core.counters.feedback_frames,
            "frames_rejected": self.malformed_frames + core.counters.feedback_rejected,
            "last_frame_rejection": self._listener.last_decode_error or self._last_decode_error,
            "rx_queue_dropped": self._listener.dropped,
            "references_accepted": core.counters.references_accepted,
            "references_rejected": core.counters.references_rejected,
            "last_reference_rejection": core.counters.last_rejection,
            "non_finite_outputs": core.counters.non_finite_outputs,
            "faults": core.counters.faults,
            "loop_period_p50_ms": f"{1e3 * statistics.median(periods):.3f}" if periods else "n/a",
            "loop_period_p99_ms": f"{1e3 * periods[int(0.99 * (len(periods) - 1))]:.3f}" if periods else "n/a",
            "loop_cpu_mean_us": f"{1e6 * statistics.fmean(self._cycle_cpu):.1f}" if self._cycle_cpu else "n/a",
        }
        for wheel in self.wheel_names:
            status = core.wheels[wheel]
            values[wheel] = (
                f"ref {status.reference:.3f} rad/s, measured {status.measured_velocity:.3f} rad/s, torque {status.torque:.3f} N m, "
                f"{'enabled' if status.enabled else 'disabled'}{', ' + status.fault_reason if status.fault_reason else ''}"
            )
        publish_status(
            self, self.diagnostics_publisher, level, "wheels", _status_message(core.state.value, core.state_reason), f"{self.can_interface}:{self.can_channel}", values
        )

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
        self._close_bus()

    def destroy_node(self) -> None:
        self.shutdown()
        super().destroy_node()


def _status_message(state: str, reason: str) -> str:
    """``state: reason``, or the state alone where the reason only repeats it."""
    return state if reason in ("", state) else f"{state}: {reason}"


def _gains(values: dict[str, float]) -> PidGains:
    return PidGains(kp=values["kp"], ki=values["ki"], kd=values["kd"], kff=values["kff"], output_limit=values["torque_limit"])


def main(args: list[str] | None = None) -> int:
    return run_node(WheelDriverNode, args, "wheel_driver_node", __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
