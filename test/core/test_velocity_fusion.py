"""The IMU fused with the encoders' odometry (core/velocity_fusion.py), on synthetic motions whose
IMU readings are worked out from the motion itself: the back's pitch and wheel 4's path."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pytest

from stepclimb_ros.core.attitude import GRAVITY, ImuSample
from stepclimb_ros.core.errors import SettingError
from stepclimb_ros.core.odometry import WheelOdometry
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.vehicle import Vehicle
from stepclimb_ros.core.velocity_fusion import SETTINGS, VelocityFusion
from stepclimb_ros.share import default_params_path

if TYPE_CHECKING:
    from collections.abc import Callable

RATE = 100.0
SUBSTEPS = 10
"""Each sample is the mean over its period of this many instants, as a MEMS IMU filters before
it decimates (and as the simulator's emulator does)."""


@pytest.fixture(scope="module")
def vehicle() -> Vehicle:
    return Vehicle.from_parameters(load_params_file(default_params_path()))


def _pitch_matrix(pitch: float) -> np.ndarray:
    """IMU axes (x forward, y left, z up) to the world, nose up by ``pitch`` about -y."""
    c, s = math.cos(pitch), math.sin(pitch)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


class Motion:
    """A planar motion: wheel 4's axle at ``axle(t)`` (world x forward, z up) and the back
    pitched by ``pitch(t)`` about it; the IMU at the chassis centre."""

    def __init__(
        self,
        vehicle: Vehicle,
        axle: Callable[[float], np.ndarray],
        pitch: Callable[[float], float],
        gyro_offset: float = 0.0,
    ) -> None:
        x, y, z = vehicle.chassis.centre  # frame {4}: x forward, y up, z right
        self.site = np.array([x, -z, y])
        self.axle, self.pitch, self.gyro_offset = axle, pitch, gyro_offset

    def site_position(self, t: float) -> np.ndarray:
        return self.axle(t) + _pitch_matrix(self.pitch(t)) @ self.site

    def axle_velocity(self, t: float, h: float = 1e-5) -> np.ndarray:
        return (self.axle(t + h) - self.axle(t - h)) / (2 * h)

    def reading(self, t: float, h: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
        """Angular velocity and specific force in the IMU's axes at ``t``, by central differences."""
        acceleration = (self.site_position(t + h) - 2 * self.site_position(t) + self.site_position(t - h)) / (h * h)
        rotation = _pitch_matrix(self.pitch(t))
        pitch_rate = (self.pitch(t + h) - self.pitch(t - h)) / (2 * h)
        gyro = np.array([0.0, -pitch_rate + self.gyro_offset, 0.0])
        return gyro, rotation.T @ (acceleration + np.array([0.0, 0.0, GRAVITY]))

    def sample(self, stamp: float) -> ImuSample:
        """The mean over the period ending at ``stamp``."""
        readings = [self.reading(stamp - (k + 0.5) / (RATE * SUBSTEPS)) for k in range(SUBSTEPS)]
        gx, gy, gz = (float(v) for v in np.mean([r[0] for r in readings], axis=0))
        fx, fy, fz = (float(v) for v in np.mean([r[1] for r in readings], axis=0))
        return ImuSample(stamp, (gx, gy, gz), (fx, fy, fz))


def _drive(
    fusion: VelocityFusion, motion: Motion, odometry: Callable[[float], np.ndarray], seconds: float
) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """Per sample: its stamp, the fused velocity of wheel 4 (frame {4}: x forward, y up, z right)
    and the true one, the odometry's velocity given after each sample."""
    rows = []
    for k in range(int(seconds * RATE) + 1):
        t = k / RATE
        fusion.predict(motion.sample(t))
        fusion.correct(list(map(float, odometry(t))))
        estimate = fusion.estimate()
        if estimate is not None:
            true = motion.axle_velocity(t)
            rows.append((t, np.array(estimate.velocity), np.array([true[0], true[2], -true[1]])))
    return rows


def test_the_imu_rides_through_a_burst_the_encoders_read_wrong(vehicle) -> None:
    """Wheel 4 drives at 0.25 m/s; for 0.2 s the encoders read 0.1 m/s low (the rear wheels held
    back as a row tops a wall). The gyro has a 1 deg/s offset the fusion was not told of."""
    motion = Motion(vehicle, lambda t: np.array([0.25 * t, 0.0, 0.0]), lambda t: 0.0, math.radians(1.0))
    fusion = VelocityFusion(vehicle)
    rows = _drive(fusion, motion, lambda t: np.array([0.15 if 1.0 <= t < 1.2 else 0.25, 0.0, 0.0]), 2.5)
    burst = [abs(fused[0] - true[0]) for t, fused, true in rows if 1.0 <= t < 1.2]
    assert max(burst) < 0.02, max(burst)  # the encoders: 0.1 off
    assert fusion.outliers >= len(burst) - 1  # each reading of the burst was taken as one
    assert max(abs(fused[0] - true[0]) for t, fused, true in rows if t >= 1.7) < 0.005
    assert max(abs(fused[1]) + abs(fused[2]) for _, fused, _ in rows) < 0.01


def test_encoders_that_stay_off_are_followed_after_outlier_time(vehicle) -> None:
    """The same 0.1 m/s, for good: after ``outlier_time`` the IMU is taken to be what drifted, and
    the fused velocity goes to the encoders'."""
    motion = Motion(vehicle, lambda t: np.array([0.25 * t, 0.0, 0.0]), lambda t: 0.0)
    fusion = VelocityFusion(vehicle)
    rows = _drive(fusion, motion, lambda t: np.array([0.15 if t >= 1.0 else 0.25, 0.0, 0.0]), 2.5)
    assert max(abs(fused[0] - 0.25) for t, fused, _ in rows if 1.0 <= t < 1.2) < 0.02
    assert max(abs(fused[0] - 0.15) for t, fused, _ in rows if t >= 2.0) < 0.01


def test_encoders_that_drift_off_smoothly_are_followed(vehicle) -> None:
    """Not an outlier: encoders drifting off at 0.1 m/s per second (wheel 4 at 0.25 m/s all along)
    are trailed by at most 0.1 s (measured when this was written: 0.064 s) and then followed, the
    difference taken for the IMU's offsets: what the fusion cannot tell from a drifting IMU."""
    motion = Motion(vehicle, lambda t: np.array([0.25 * t, 0.0, 0.0]), lambda t: 0.0)
    fusion = VelocityFusion(vehicle)

    def drifting(t: float) -> float:
        return 0.25 + (0.1 * (t - 1.0) if t > 1.0 else 0.0)

    rows = _drive(fusion, motion, lambda t: np.array([drifting(t), 0.0, 0.0]), 2.5)
    assert fusion.outliers == 0
    assert max((drifting(t) - fused[0]) / 0.1 for t, fused, _ in rows if t > 1.0) < 0.1
    assert max(abs(drifting(t) - fused[0]) for t, fused, _ in rows if t > 2.0) < 0.005


def test_pitching_about_wheel_4_is_not_wheel_4_moving(vehicle) -> None:
    """The back rocks 0.2 rad at 1 Hz about wheel 4's axle, which stays put: the IMU moves at up to
    0.24 m/s, and the fused velocity of wheel 4 stays near zero (the lever arm is taken out)."""
    motion = Motion(vehicle, lambda t: np.zeros(3), lambda t: 0.2 * math.sin(2.0 * math.pi * t))
    site_speed = max(
        float(np.linalg.norm((motion.site_position(t + 1e-5) - motion.site_position(t - 1e-5)) / 2e-5))
        for t in np.linspace(0.0, 1.0, 101)
    )
    assert site_speed > 0.2
    rows = _drive(VelocityFusion(vehicle), motion, lambda t: np.zeros(3), 2.0)
    assert max(float(np.linalg.norm(fused)) for _, fused, _ in rows) < 0.03


@pytest.mark.parametrize("name", [s.name for s in SETTINGS if s.range is not None])
@pytest.mark.parametrize("end", [0, 1])
def test_the_covariance_stays_positive_at_either_end_of_every_setting(vehicle, name, end) -> None:
    """Noisy samples, 0.2 s of them before the first odometry velocity (which once left the cross
    terms they built in an indefinite covariance: the velocity ran to 5 m/s), then the burst."""
    keyword = name.removeprefix("fusion_")
    bounds = SETTINGS[name].range
    assert bounds is not None
    fusion = VelocityFusion(vehicle, **{keyword: bounds[end]})
    motion = Motion(vehicle, lambda t: np.array([0.25 * max(t - 0.2, 0.0), 0.0, 0.0]), lambda t: 0.0, 0.01)
    rng = np.random.default_rng(0)
    lowest, fastest = math.inf, 0.0
    for k in range(200):
        t = k / RATE
        sample = motion.sample(t)
        gx, gy, gz = np.add(sample.angular_velocity, rng.normal(0.0, 0.01, 3))
        fx, fy, fz = np.add(sample.linear_acceleration, rng.normal(0.0, 0.1, 3))
        fusion.predict(ImuSample(t, (float(gx), float(gy), float(gz)), (float(fx), float(fy), float(fz))))
        if t >= 0.2:
            fusion.correct([0.15 if 1.0 <= t < 1.2 else (0.25 if t > 0.2 else 0.0), 0.0, 0.0])
            estimate = fusion.estimate()
            assert estimate is not None
            fastest = max(fastest, float(np.linalg.norm(estimate.velocity)))
        covariance = fusion.covariance
        lowest = min(lowest, float(np.linalg.eigvalsh(covariance).min()) / float(np.abs(covariance).max()))
    assert lowest > -1e-9
    assert fastest < 0.5


def test_it_starts_at_rest_and_restarts_after_a_bad_or_late_sample(vehicle) -> None:
    fusion = VelocityFusion(vehicle)
    fusion.predict(ImuSample(0.0, (0.0, 0.0, 0.0), (4.0, 0.0, 8.0)))  # not at rest: no attitude from it
    fusion.correct([0.1, 0.0, 0.0])
    assert not fusion.running and fusion.estimate() is None
    fusion.predict(ImuSample(0.01, (0.0, 0.0, 0.0), (0.0, 0.0, GRAVITY)))
    fusion.correct([0.1, 0.0, 0.0])
    assert fusion.running
    assert fusion.estimate().velocity == pytest.approx((0.1, 0.0, 0.0), abs=1e-9)
    fusion.predict(ImuSample(0.02, (math.nan, 0.0, 0.0), (0.0, 0.0, GRAVITY)))
    assert not fusion.running and fusion.restarts == 1
    fusion.predict(ImuSample(0.03, (0.0, 0.0, 0.0), (0.0, 0.0, GRAVITY)))
    fusion.correct([0.0, 0.0, 0.0])
    assert fusion.running
    fusion.predict(ImuSample(0.03 + 2 * fusion.imu_timeout, (0.0, 0.0, 0.0), (0.0, 0.0, GRAVITY)))
    assert not fusion.running and fusion.restarts == 2  # a gap: restarted, at that sample's attitude
    fusion.correct([0.0, 0.0, 0.0])
    assert fusion.running


def test_a_setting_out_of_range_is_refused_by_name(vehicle) -> None:
    with pytest.raises(SettingError, match="fusion_gate"):
        VelocityFusion(vehicle, gate=0.0)
    with pytest.raises(SettingError, match="fusion_odometry_noise"):
        VelocityFusion(vehicle, odometry_noise=-1.0)


def test_the_odometry_falls_back_to_the_encoders_when_the_imu_goes_silent(vehicle) -> None:
    zeros = [0.0] * len(vehicle.joints)
    speeds = [0.0] * len(vehicle.wheels)
    odometry = WheelOdometry(vehicle, VelocityFusion(vehicle))
    odometry.update_imu(ImuSample(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, GRAVITY)))
    assert odometry.update(0.0, speeds, zeros, zeros).fused
    late = odometry.update(1.0, speeds, zeros, zeros)  # nothing from the IMU for 1 s
    assert not late.fused and late.velocity == late.encoder_velocity and late.velocity_variance is None
    assert not WheelOdometry(vehicle).update(0.0, speeds, zeros, zeros).fused
