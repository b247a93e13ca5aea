"""joint_state_node: passive-joint sensors -> calibrated, validated, filtered ``joint_states``.

A thin adapter over :class:`stepclimb_ros.core.joint_estimation.JointStateEstimator`. The source
(parameter ``source``: ``can`` on the robot, ``sim`` in the simulator) is polled by the publish
timer, and with ``publish_on: arrival`` also as each sensor frame and each ``imu`` message
arrives (a task the source's thread hands the node's executor), so a message goes out as soon
as every joint has a new reading (:class:`~stepclimb_ros.core.joint_estimation.PublicationRule`),
at the sensing's latency from its readings whatever the sensor board's clock. Each publish
carries only the joints whose last reading was valid and recent, with ``position`` the filtered
angle (rad) and ``velocity`` the estimated rate (rad/s); the stamp is the time of the newest
sample in it. A joint that is out of range, not a number or silent is left
out and reported on ``diagnostics`` as ERROR.

With an IMU driver publishing ``imu`` (sensor_msgs/Imu, REP-145, mounted with the back's axes),
the back's two joints come from the IMU fusion (:mod:`stepclimb_ros.core.attitude`) while its
messages are fresh; without one the tilt sensor gives them, as on the paper's vehicle. An IMU
that was seen and went silent, or sent a sample that is not finite, is a WARN on diagnostics,
and the tilt sensor takes over.

From ``wheel_states`` (the wheel driver's encoder speeds) and the joint state it publishes
``odom`` (nav_msgs/Odometry, :mod:`stepclimb_ros.core.odometry`): frame ``odom`` to ``frame_4``
(the URDF's ground-aligned frame at wheel 4's axle), the twist of wheel 4 in ``frame_4`` on REP-103
axes and its integrated pose, as diff_drive_controller publishes it. Without fresh wheel states
(``wheel_state_timeout``) no ``odom`` is published, and diagnostics say so; ``wheel_states`` is
subscribed only while ``odom`` has a listener (checked once a second).
"""

from __future__ import annotations

import math
from typing import Any

from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from sensor_msgs.msg import Imu, JointState

from stepclimb_ros.core import attitude, velocity_fusion
from stepclimb_ros.core.attitude import AttitudeStatus, ImuSample
from stepclimb_ros.core.errors import JointInputError, StepclimbError
from stepclimb_ros.core.joint_estimation import (
    JointCalibration,
    JointStateEstimator,
    JointStatus,
    PublicationRule,
    node_settings,
)
from stepclimb_ros.core.odometry import WheelOdometry, rep103
from stepclimb_ros.core.settings import MAX_MESSAGE_ENTRIES
from stepclimb_ros.core.velocity_fusion import VelocityFusion
from stepclimb_ros.nodes.clock import ClockWatchdog, PeriodTimer
from stepclimb_ros.nodes.inputs import CONTROL_SUBSCRIPTION_QOS, STATE_QOS, SourceGuard, stamp_age, stamp_fresh
from stepclimb_ros.nodes.joint_sources import JointSource, make_source
from stepclimb_ros.nodes.process import run_node
from stepclimb_ros.nodes.settings_node import SettingsNode
from stepclimb_ros.share import dbc_path


class JointStateNode(SettingsNode):
    def __init__(self, source: JointSource | None = None, **kwargs: Any) -> None:
        """``source``: a joint source object to read instead of building one from ``source`` (the
        simulation's, handed over by ``stepclimb-bringup --sim``)."""
        super().__init__("joint_state_node", lambda vehicle: node_settings(vehicle.joint_names), **kwargs)
        values = self.values
        self.publish_rate = float(values["publish_rate"])
        self.estimator = JointStateEstimator.from_settings(self.vehicle, values, self.check_values(values))
        dbc = dbc_path(values["dbc_file"])
        self.source = (
            source
            if source is not None
            else make_source(
                str(values["source"]),
                interface=values["can_interface"],
                channel=values["can_channel"],
                bitrate=values["can_bitrate"],
                dbc=dbc,
                clock=self.time.now,
            )
        )

        self.publication = PublicationRule(str(values["publish_on"]), 1.0 / self.publish_rate)
        self._counted = (0, 0)
        """The publication's (messages, by_bound) at the last diagnostics."""
        self._published = 0
        self.publisher = self.create_publisher(JointState, "joint_states", STATE_QOS)
        self.input_sources = {
            topic: SourceGuard(self, topic, f"{key}_source", f"accept_foreign_{topic}", consequence)
            for topic, key, consequence in (
                ("imu", "imu", ": the back's joints from the tilt sensor"),
                ("wheel_states", "wheel_state", ": no odom"),
            )
        }
        self.create_subscription(Imu, "imu", self._on_imu, CONTROL_SUBSCRIPTION_QOS)
        self.odometry = WheelOdometry(self.vehicle, VelocityFusion.from_settings(self.vehicle, values))
        self.odometry_publisher = self.create_publisher(Odometry, "odom", STATE_QOS)
        self._wheel_subscription: Any = None
        """``wheel_states``, subscribed only while ``odom`` has a listener (:meth:`_follow_odom_listeners`)."""
        self.wheel_state_timeout = float(values["wheel_state_timeout"])
        self._wheel_speeds: dict[str, float] = {}
        self._wheel_time = -math.inf
        self._odometry_published = 0
        self._odometry_problem = "nobody subscribes odom"
        self._imu_refused = 0
        self._imu_problem = ""
        self.period_timer = PeriodTimer(self, 1.0 / self.publish_rate, self._publish)
        if self.publication.on_arrival:
            notify = getattr(self.source, "notify_arrival", None)
            if notify is None:
                raise StepclimbError(
                    f"publish_on = 'arrival': the source {self.source.description} cannot say when a reading arrives; "
                    "publish_on: timer polls it"
                )
            notify(self._on_reading_arrived)
        self._handled = getattr(self.source, "handled", None)
        """The simulated source's report of each publish decision (the lockstep waits on it)."""
        self.create_timer(1.0, self._publish_diagnostics)
        self.clock_watchdog = ClockWatchdog(self, self._on_clock_stalled)
        when = (
            f"as readings arrive (at most {1.5 / self.publish_rate:g} s apart with new ones)"
            if self.publication.on_arrival
            else f"at {self.publish_rate:g} Hz"
        )
        self.get_logger().info(f"joints {list(self.vehicle.joint_names)} from {self.source.description} {when}")
        self._bus_state = ""
        self._log_bus_state()

    # -- parameters -----------------------------------------------------------------------------
    def check_values(self, values: dict[str, Any]) -> dict[str, JointCalibration]:
        """Every joint's calibration (a sign other than -1 or 1 is refused, naming the joint)."""
        return {joint: _calibration(joint, values) for joint in self.vehicle.joint_names}

    def apply_values(self, values: dict[str, Any], changed: list[Any]) -> None:
        for parameter in changed:
            if parameter.name.startswith("calibration."):
                joint = parameter.name.split(".")[1]
                self.estimator.set_calibration(joint, _calibration(joint, values))
            elif parameter.name == "rate_filter_bandwidth":
                self.estimator.set_bandwidth(parameter.value)
            elif parameter.name == "rate_filter_gate":
                self.estimator.set_gate(parameter.value)
            elif parameter.name == "link_rates_from_imu":
                self.estimator.link_rates_from_imu = parameter.value
            elif parameter.name == "sensor_timeout":
                self.estimator.sensor_timeout = parameter.value
            elif parameter.name == "wheel_state_timeout":
                self.wheel_state_timeout = parameter.value
            elif parameter.name in attitude.SETTINGS and self.estimator.attitude is not None:
                self.estimator.attitude.configure(**{parameter.name: parameter.value})
        if any(p.name in velocity_fusion.SETTINGS or p.name == "imu_timeout" for p in changed):
            # A new filter, once for the whole change (its state restarts): its noises are in the
            # covariance it has built.
            self.odometry.fusion = VelocityFusion.from_settings(self.vehicle, values)

    # -- the IMU -------------------------------------------------------------------------------
    def _on_reading_arrived(self) -> None:
        """From the source's thread (python-can's Notifier, or the simulation's): :meth:`_publish`
        as a task of the node's executor. Not a guard condition: rclpy's EventsExecutor, which
        stepclimb-bringup spins, has none ("Guard conditions not supported"); ``create_task`` is
        thread-safe in both executors."""
        executor = self.executor
        if executor is not None:
            executor.create_task(self._publish)

    def _on_imu(self, message: Imu) -> None:
        try:
            if self._take_imu(message) and self.publication.on_arrival:
                self._publish()
        finally:  # the simulator's lockstep waits until every sample it sent is taken
            taken = getattr(self.source, "imu_taken", None)
            if taken is not None:
                taken(message.header.stamp.sec + message.header.stamp.nanosec * 1e-9)

    def _take_imu(self, message: Imu) -> bool:
        """Whether the sample was used."""
        self.input_sources["imu"].on_message()
        if self.input_sources["imu"].reason:
            self._refuse_imu(self.input_sources["imu"].reason)
            return False
        age = stamp_age(self, message.header.stamp)
        timeout = self.estimator.attitude.timeout if self.estimator.attitude is not None else 0.0
        if not stamp_fresh(age, timeout):
            self._refuse_imu(
                f"imu stamp {message.header.stamp.sec}.{message.header.stamp.nanosec:09d} is {age:.3f} s old (at most "
                f"imu_timeout = {timeout} s, and not in the future)"
            )
            return False
        w, a = message.angular_velocity, message.linear_acceleration
        sample = ImuSample(self.time.now() - age, (w.x, w.y, w.z), (a.x, a.y, a.z))
        problem = self.estimator.update_imu(sample)
        if problem:
            self._refuse_imu(problem)
            return False
        self.odometry.update_imu(sample)
        return True

    # -- odometry --------------------------------------------------------------------------------
    def _follow_odom_listeners(self) -> None:
        """Subscribe ``wheel_states`` (200 Hz of callbacks) only while someone listens to ``odom``,
        checked once a second: otherwise the odometry has no use, and the simulated graph's
        joint_state_node would parse every wheel state for nothing."""
        listened = self.odometry_publisher.get_subscription_count() > 0
        if listened and self._wheel_subscription is None:
            self._wheel_subscription = self.create_subscription(
                JointState, "wheel_states", self._on_wheel_states, CONTROL_SUBSCRIPTION_QOS
            )
            self._odometry_problem = "no wheel_states yet"
        elif not listened and self._wheel_subscription is not None:
            self.destroy_subscription(self._wheel_subscription)
            self._wheel_subscription, self._wheel_time = None, -math.inf
        if not listened:
            self._odometry_problem = "nobody subscribes odom"

    def _on_wheel_states(self, message: JointState) -> None:
        self.input_sources["wheel_states"].on_message()
        if self.input_sources["wheel_states"].reason:
            self._odometry_problem = self.input_sources["wheel_states"].reason
            return
        if max(len(message.name), len(message.velocity)) > MAX_MESSAGE_ENTRIES:
            self._odometry_problem = (
                f"wheel_states with {len(message.name)} names: at most {MAX_MESSAGE_ENTRIES}, refused unread"
            )
            return
        age = stamp_age(self, message.header.stamp)
        if not stamp_fresh(age, self.wheel_state_timeout):
            self._odometry_problem = (
                f"wheel_states stamped {age:.3f} s ago (at most wheel_state_timeout = {self.wheel_state_timeout} s)"
            )
            return
        speeds = dict(zip(message.name, message.velocity))
        missing = [name for name in self.vehicle.wheel_names if not math.isfinite(speeds.get(name, math.nan))]
        if missing:
            self._odometry_problem = f"wheel_states without a finite velocity for {missing}"
            return
        self._wheel_speeds, self._wheel_time = speeds, self.time.now() - age

    def _publish_odometry(self, estimates: list[Any], now: float) -> None:
        if self._wheel_subscription is None:
            return  # nobody listens: no reference evaluation for it (the simulated graph's CPU)
        if now - self._wheel_time > self.wheel_state_timeout:
            if self._wheel_time > -math.inf:
                self._odometry_problem = f"wheel_states silent for {now - self._wheel_time:.3f} s"
            return
        imu = self.estimator.imu_attitude(now)
        yaw_rate = imu.yaw_rate if imu is not None and imu.status is AttitudeStatus.OK else None
        estimate = self.odometry.update(
            self._wheel_time,
            [self._wheel_speeds[name] for name in self.vehicle.wheel_names],
            [e.angle for e in estimates],
            [e.rate for e in estimates],
            yaw_rate,
        )
        message = Odometry(child_frame_id="frame_4")
        message.header.frame_id = "odom"
        message.header.stamp = (self.get_clock().now() - Duration(seconds=now - estimate.time)).to_msg()
        pose, twist = message.pose, message.twist
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = estimate.position
        pose.pose.orientation.w, pose.pose.orientation.z = math.cos(estimate.yaw / 2.0), math.sin(estimate.yaw / 2.0)
        # Unknown heading (no IMU): a yaw variance that says so, as robot_localization reads it.
        pose.covariance[35] = 0.01 if estimate.heading_known else 1e6
        twist.twist.linear.x, twist.twist.linear.y, twist.twist.linear.z = rep103(estimate.velocity)
        if estimate.velocity_variance is not None:  # the fusion's: frame {4}'s x, z (right) and y (up)
            variance_x, variance_up, variance_right = estimate.velocity_variance
            twist.covariance[0], twist.covariance[7], twist.covariance[14] = variance_x, variance_right, variance_up
        if yaw_rate is not None:
            twist.twist.angular.z = yaw_rate
        self.odometry_publisher.publish(message)
        self._odometry_published += 1
        self._odometry_problem = ""

    def _refuse_imu(self, problem: str) -> None:
        self._imu_refused += 1
        self._imu_problem = problem
        self.get_logger().warn(f"imu refused: {problem}", throttle_duration_sec=2.0)

    # -- publishing -----------------------------------------------------------------------------
    def _publish(self) -> None:
        """Poll the source and publish when :attr:`publication` says so: at each timer tick, and
        on arrival at each sensor frame and ``imu`` sample as well."""
        published = None
        try:
            published = self._poll_and_publish()
        finally:
            if self._handled is not None:
                self._handled(published)

    def _poll_and_publish(self) -> float | None:
        """:meth:`_publish`'s work; the newest sample time of the joint state published, or None."""
        for sample in self.source.poll():
            for problem in self.estimator.update(sample.time, sample.values):
                self.get_logger().error(f"not published: {problem}", throttle_duration_sec=2.0)
        now = self.time.now()
        valid = [e for e in self.estimator.estimates(now) if e.status is JointStatus.OK]
        if not valid or not self.publication.due(valid, now):
            return None  # nothing new since the last message (on arrival: not every joint yet)
        self.publication.published(valid, now)
        newest = max(e.time for e in valid)
        message = JointState()
        message.header.stamp = (self.get_clock().now() - Duration(seconds=now - newest)).to_msg()
        message.name = [e.name for e in valid]
        message.position = [e.angle for e in valid]
        message.velocity = [e.rate for e in valid]
        self.publisher.publish(message)
        self._published += 1
        if len(valid) == len(self.vehicle.joints):
            self._publish_odometry(valid, now)
        return newest

    def _on_clock_stalled(self, reason: str, report: bool) -> None:
        if report:
            self.get_logger().error(reason)
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        self._follow_odom_listeners()
        for guard in self.input_sources.values():
            guard.check()  # a stranger gone is noticed here (no message says so)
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
        imu = self.estimator.imu_attitude(self.time.now())
        warnings = (
            [f"{imu.detail}; the back's joints from the tilt sensor"]
            if imu is not None and imu.status in (AttitudeStatus.SILENT, AttitudeStatus.REJECTED)
            else []
        )
        warnings += [
            guard.reason for guard in self.input_sources.values() if guard.reason
        ]  # a stranger is named even when it is why the IMU is silent
        warnings += [report for report in (guard.accepted_report() for guard in self.input_sources.values()) if report]
        publication = self.publication
        messages, by_bound = publication.messages - self._counted[0], publication.by_bound - self._counted[1]
        self._counted = (publication.messages, publication.by_bound)
        if publication.on_arrival and messages >= 2 and 2 * by_bound > messages:
            # Most messages waited the bound: on arrival, the rate fell to 2/3 of publish_rate.
            warnings.append(
                f"publish_on arrival: {by_bound} of {messages} joint_states since the last report went out by the "
                f"bound of a period and a half, the last with {publication.last_bound}; is the imu stamped on "
                "another clock than the board's frames?"
            )
        if warnings and level == "ok":
            level, summary = "warn", "; ".join(warnings)
        values: dict[str, Any] = {
            e.name: f"{e.status.value}: {e.angle:.4f} rad, {e.rate:.4f} rad/s"
            if e.status is JointStatus.OK
            else f"{e.status.value}: {e.detail}"
            for e in estimates
        }
        values.update(self.source.health())
        if imu is not None:
            values["imu"] = (
                f"ok: pitch {imu.pitch:.4f} rad, roll {imu.roll:.4f} "
                f"rad{', accelerometer ignored (impact)' if imu.accelerometer_ignored else ''}"
                if imu.status is AttitudeStatus.OK
                else f"{imu.status.value}: {imu.detail}"
            )
            values.update(imu_samples_refused=self._imu_refused, last_imu_refusal=self._imu_problem)
        values["odom"] = f"{self._odometry_published} published" + (
            f"; not now: {self._odometry_problem}" if self._odometry_problem else ""
        )
        fusion = self.odometry.fusion
        if fusion is not None:
            values["velocity_fusion"] = (
                f"{'running' if fusion.running else 'waiting for an imu sample at rest and a wheel_states'}; "
                f"{fusion.outliers} odometry outliers, {fusion.restarts} restarts"
            )
        values.update(self.clock_watchdog.status())
        values.update(self.period_timer.status())
        self._log_bus_state()
        values.update(
            samples_accepted=self.estimator.samples_accepted, samples_rejected=self.estimator.samples_rejected,
            last_rejection=self.estimator.last_rejection, messages_published=self._published,
            publish_on=publication.status(),
            rate_filter_restarts=self.estimator.restarts,
        )  # fmt: skip
        self.report(level, "joints", summary, values, hardware_id=self.source.description)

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

    def stop_outputs(self) -> None:
        self.source.shutdown()


def _calibration(joint: str, values: dict[str, Any]) -> JointCalibration:
    """The joint's calibration from its ``calibration.<joint>.*`` settings."""
    key = f"calibration.{joint}"
    try:
        return JointCalibration(offset=values[f"{key}.offset"], gain=values[f"{key}.gain"], sign=values[f"{key}.sign"])
    except JointInputError as exc:
        # "calibration sign = 0: ..." names the parameter: calibration.<joint>.sign
        raise JointInputError(str(exc).replace("calibration ", f"{key}.", 1)) from None


def main(args: list[str] | None = None) -> int:
    return run_node(JointStateNode, args, "joint_state_node", __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
