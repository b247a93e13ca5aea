"""Benchmark: one update of joint_state_node's state estimator for the 7-wheel prototype.

Per 10 ms of the robot: one sensor-board sample through calibration, range checks and the rate
filters; one IMU sample through imufusion's AHRS; the joint estimates; and the odometry from the
wheel speeds (two reference evaluations). Each part is timed alone and the whole together, beside
the fixed reference's update (the floor of a core call, as in bench_reference.py); and the whole
with ``velocity_fusion`` on (the IMU sample into the fusion too, the odometry through it).

With ``publish_on: arrival`` the node also asks its publication rule at each arrival (two per
reading here: the board's frames, then the IMU's sample, which completes it).

Target (issue 18): the whole update under 50 microseconds median. Prints figures; it asserts
nothing, because these machines are shared and noisy.

    make bench            # or: .venv/bin/python bench/bench_estimator.py
"""

from __future__ import annotations

import itertools
import math
import statistics
import time

from bench_reference import PARAMS
from results import entry, measure_together, record  # bench/ is on sys.path when run as a script

from stepclimb_ros.core.attitude import GRAVITY, ImuSample
from stepclimb_ros.core.joint_estimation import (
    SETTINGS,
    JointEstimate,
    JointStateEstimator,
    JointStatus,
    PublicationRule,
    node_settings,
)
from stepclimb_ros.core.kinematics import BodyTwist
from stepclimb_ros.core.odometry import WheelOdometry
from stepclimb_ros.core.reference import Mode, ReferenceGenerator
from stepclimb_ros.core.vehicle import load_vehicle
from stepclimb_ros.core.velocity_fusion import VelocityFusion


def main() -> None:
    vehicle = load_vehicle(PARAMS)
    estimator = JointStateEstimator.from_settings(vehicle, node_settings(vehicle.joint_names).defaults())
    odometry = WheelOdometry(vehicle)
    fused_odometry = WheelOdometry(vehicle, VelocityFusion(vehicle))
    fixed = ReferenceGenerator(vehicle)
    clock = itertools.count()
    raw = {"front_pitch": 0.2, "front_roll": 0.01, "rear_pitch": 0.05, "rear_roll": 0.0}
    speeds = [3.8 if abs(w.drive_direction[0]) > 0.5 else 0.0 for w in vehicle.wheels]
    force = (GRAVITY * math.sin(0.05), 0.0, GRAVITY * math.cos(0.05))

    def joints() -> None:
        estimator.update(next(clock) * 0.01, raw)

    def imu() -> None:
        estimator.update_imu(ImuSample(next(clock) * 0.01, (0.001, -0.2, 0.0), force))

    def estimates() -> None:
        estimator.estimates(next(clock) * 0.01)

    def wheel_odometry() -> None:
        odometry.update(next(clock) * 0.01, speeds, [0.2, 0.01, 0.05, 0.0], [0.5, 0.0, 0.1, 0.0])

    rule = PublicationRule("arrival", 0.01)

    def publication() -> None:  # publish_on: arrival, per reading: the board's frames, then the IMU's sample
        now = next(clock) * 0.01
        board = [JointEstimate(name, JointStatus.OK, 0.0, 0.0, now) for name in ("front_pitch", "front_roll")]
        back = [JointEstimate(name, JointStatus.OK, 0.0, 0.0, now - 0.002) for name in ("rear_pitch", "rear_roll")]
        previous = [JointEstimate(e.name, e.status, 0.0, 0.0, e.time - 0.01) for e in back]
        rule.due(board + previous, now)  # the board's frames in: the IMU's sample of that instant not yet
        if rule.due(board + back, now):
            rule.published(board + back, now)

    def whole() -> None:
        now = next(clock) * 0.01
        estimator.update(now, raw)
        estimator.update_imu(ImuSample(now, (0.001, -0.2, 0.0), force))
        valid = estimator.estimates(now)
        odometry.update(now, speeds, [e.angle for e in valid], [e.rate for e in valid])

    def whole_fused() -> None:
        now = next(clock) * 0.01
        estimator.update(now, raw)
        sample = ImuSample(now, (0.001, -0.2, 0.0), force)
        estimator.update_imu(sample)
        fused_odometry.update_imu(sample)
        valid = estimator.estimates(now)
        fused_odometry.update(now, speeds, [e.angle for e in valid], [e.rate for e in valid])

    cases = {
        "sensor-board sample": joints,
        "imu sample (imufusion)": imu,
        "joint estimates": estimates,
        "odometry": wheel_odometry,
        "whole update": whole,
        "whole, velocity_fusion": whole_fused,
        "publication rule (arrival)": publication,
    }
    print(
        f"state estimator, 7 wheels, {SETTINGS.number('publish_rate'):g} Hz node (microseconds per call, medians of "
        "batches)"
    )
    floor_case = "fixed reference (floor)"
    measured = measure_together(
        {**cases, floor_case: lambda: fixed.compute(BodyTwist(0.25), [0.0] * 4, [0.0] * 4, Mode.FIXED)}
    )  # the cases in turn, so that all see the machine alike
    floor = statistics.median(measured.pop(floor_case))
    medians = {}
    for name, samples in measured.items():
        samples.sort()
        medians[name] = statistics.median(samples)
        print(f"  {name:<26} median {medians[name]:6.2f}  p99 {samples[int(0.99 * (len(samples) - 1))]:6.2f}")
    print(f"  {floor_case:<26} median {floor:6.2f}")
    # The whole update's parts, each timed inside it: alone, "joint estimates" has no new sample
    # and works nothing out, while in the update every IMU sample makes it work out the attitude.
    parts = {"sensor-board sample": 0, "imu sample": 0, "joint estimates": 0, "odometry": 0}
    calls = 20_000
    for _ in range(calls):
        now = next(clock) * 0.01
        t0 = time.perf_counter_ns()
        estimator.update(now, raw)
        t1 = time.perf_counter_ns()
        estimator.update_imu(ImuSample(now, (0.001, -0.2, 0.0), force))
        t2 = time.perf_counter_ns()
        valid = estimator.estimates(now)
        t3 = time.perf_counter_ns()
        odometry.update(now, speeds, [e.angle for e in valid], [e.rate for e in valid])
        t4 = time.perf_counter_ns()
        for name, spent in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            parts[name] += spent
    print("  the whole update's parts, mean over 20,000 updates: " + ", ".join(
        f"{name} {spent / calls / 1000:.1f}" for name, spent in parts.items()
    ))  # fmt: skip
    print("target: whole update median < 50 us (velocity_fusion is off by default)")
    record([entry(f"estimator_update {name} median", median, "us", floor) for name, median in medians.items()])


if __name__ == "__main__":
    main()
