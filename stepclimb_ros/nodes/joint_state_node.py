"""joint_state_node: passive-joint sensors -> calibrated, validated, filtered ``joint_states``.

A thin adapter over :class:`stepclimb_ros.core.joint_estimation.JointStateEstimator`. The source
(parameter ``source``: ``can`` on the robot, ``sim`` in the simulator) is polled by the publish
timer. Each publish carries only the joints whose last reading was valid and recent, with
``position`` the filtered angle (rad) and ``velocity`` the estimated rate (rad/s); the stamp is
the time of the newest sample in it. A joint that is out of range, not a number or silent is left
out and reported on ``diagnostics`` as ERROR.
"""

from __future__ import annotations

import math
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState

from stepclimb_ros.core.can_protocol import dbc_path
from stepclimb_ros.core.errors import JointInputError
from stepclimb_ros.core.joint_estimation import JointCalibration, JointStateEstimator, JointStatus, node_settings
from stepclimb_ros.nodes.clock import ClockWatchdog, NodeTime, refuse_sim_time_change
from stepclimb_ros.nodes.common import STATE_QOS, check_settings, create_diagnostics_publisher, current_settings, declare_settings, declare_vehicle, publish_status, run_node
from stepclimb_ros.nodes.joint_sources import JointSource, make_source


class JointStateNode(Node):
    def __init__(self, source: JointSource | None = None, **kwargs: Any) -> None:
        """``source``: a joint source object to read instead of building one from ``source`` (the
        simulation's, handed over by ``stepclimb-bringup --sim``)."""
        super().__init__("joint_state_node", **kwargs)
        self.vehicle = declare_vehicle(self)
        self.schema = node_settings(self.vehicle.joint_names)
        values = declare_settings(self, self.schema)
        self.publish_rate = float(values["publish_rate"])
        calibration = {joint: _calibration(joint, values) for joint in self.vehicle.joint_names}
        self.estimator = JointStateEstimator(self.vehicle.joints, calibration, float(values["rate_filter_bandwidth"]), float(values["sensor_timeout"]))
        dbc = dbc_path(values["dbc_file"])
        self.time = NodeTime(self)
        self.source = source if source is not None else make_source(
            str(values["source"]), interface=values["can_interface"], channel=values["can_channel"], bitrate=values["can_bitrate"], dbc=dbc, clock=self.time.now
        )
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._published_time = -math.inf
        self._published = 0
        self.publisher = self.create_publisher(JointState, "joint_states", STATE_QOS)
        self.diagnostics_publisher = create_diagnostics_publisher(self)
        self.create_timer(1.0 / self.publish_rate, self._publish)
        self.create_timer(1.0, self._publish_diagnostics)
        self.clock_watchdog = ClockWatchdog(self, self._on_clock_stalled)
        self.get_logger().info(f"joints {list(self.vehicle.joint_names)} from {self.source.description} at {self.publish_rate:g} Hz")
        self._bus_state = ""
        self._log_bus_state()

    # -- parameters -----------------------------------------------------------------------------
    def _validate_parameters(self, parameters: list[Any]) -> SetParametersResult:
        refused = refuse_sim_time_change(self, parameters)
        if refused is not None:
            return refused
        result = check_settings(self.schema, parameters)
        for parameter in parameters:
            if result.successful and parameter.name.startswith("calibration.") and parameter.name.endswith(".sign") and parameter.value not in (-1, 1):
                return SetParametersResult(successful=False, reason=f"{parameter.name} = {parameter.value}: expected -1 or 1")
        return result

    def _apply_parameters(self, parameters: list[Any]) -> None:
        for parameter in parameters:
            if parameter.name.startswith("calibration."):
                joint = parameter.name.split(".")[1]
                self.estimator.set_calibration(joint, _calibration(joint, current_settings(self, self.schema)))
            elif parameter.name == "rate_filter_bandwidth":
                self.estimator.set_bandwidth(parameter.value)
            elif parameter.name == "sensor_timeout":
                self.estimator.sensor_timeout = parameter.value

    # -- publishing -----------------------------------------------------------------------------
    def _publish(self) -> None:
        for sample in self.source.poll():
            for problem in self.estimator.update(sample.time, sample.values):
                self.get_logger().error(f"not published: {problem}", throttle_duration_sec=2.0)
        now = self.time.now()
        valid = [e for e in self.estimator.estimates(now) if e.status is JointStatus.OK]
        if not valid:
            return
        newest = max(e.time for e in valid)
        if newest <= self._published_time:
            return  # nothing new since the last message
        self._published_time = newest
        message = JointState()
        message.header.stamp = (self.get_clock().now() - Duration(seconds=now - newest)).to_msg()
        message.name = [e.name for e in valid]
        message.position = [e.angle for e in valid]
        message.velocity = [e.rate for e in valid]
        self.publisher.publish(message)
        self._published += 1

    def _on_clock_stalled(self, reason: str, report: bool) -> None:
        if report:
            self.get_logger().error(reason)
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        estimates = self.estimator.estimates(self.time.now())
        bad = [e for e in estimates if e.status is not JointStatus.OK]
        if self.clock_watchdog.stalled:
            level, summary = "error", self.clock_watchdog.reason
        elif not bad:
            level, summary = "ok", "all joints valid"
        elif all(e.status is JointStatus.WAITING for e in bad):
            level, summary = "warn", f"waiting for {[e.name for e in bad]}"
        else:
            level, summary = "error", "; ".join(e.detail for e in bad)
        values: dict[str, Any] = {
            e.name: f"{e.status.value}: {e.angle:.4f} rad, {e.rate:.4f} rad/s" if e.status is JointStatus.OK else f"{e.status.value}: {e.detail}"
            for e in estimates
        }
        values.update(self.source.health())
        values.update(self.clock_watchdog.status())
        self._log_bus_state()
        values.update(
            samples_accepted=self.estimator.samples_accepted, samples_rejected=self.estimator.samples_rejected,
            last_rejection=self.estimator.last_rejection, messages_published=self._published,
        )  # fmt: skip
        publish_status(self, self.diagnostics_publisher, level, "joints", summary, self.source.description, values)

    def _log_bus_state(self) -> None:
        """An ERROR when the sensor bus goes down (a missing ``can0`` at start included), INFO when it
        is back: the same rule as the wheel driver's."""
        state = str(self.source.health().get("bus", "open"))
        if state != self._bus_state:
            if state.startswith("down"):
                self.get_logger().error(f"{self.source.description}: {state}; retrying")
            elif self._bus_state:
                self.get_logger().info(f"{self.source.description}: bus open again")
            self._bus_state = state

    def shutdown(self) -> None:
        self.source.shutdown()

    def destroy_node(self) -> None:
        self.shutdown()
        super().destroy_node()


def _calibration(joint: str, values: dict[str, Any]) -> JointCalibration:
    """The joint's calibration from its ``calibration.<joint>.*`` settings."""
    key = f"calibration.{joint}"
    try:
        return JointCalibration(offset=values[f"{key}.offset"], gain=values[f"{key}.gain"], sign=values[f"{key}.sign"])
    except JointInputError as exc:
        raise JointInputError(f"calibration.{joint}: {exc}") from None


def main(args: list[str] | None = None) -> int:
    return run_node(JointStateNode, args, "joint_state_node", __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
