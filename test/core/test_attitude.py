"""The back's attitude from an IMU (core/attitude.py): start, correction, impacts, offset, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stepclimb_ros.core.attitude import (
    GRAVITY,
    AttitudeEstimator,
    AttitudeStatus,
    ImuSample,
    frame4_rates,
    pitch_and_roll,
)
from stepclimb_ros.core.attitude import (
    SETTINGS as ATTITUDE_SETTINGS,
)
from stepclimb_ros.core.joint_estimation import SETTINGS as JOINT_SETTINGS
from stepclimb_ros.core.joint_estimation import JointStateEstimator, JointStatus
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.vehicle import Vehicle
from stepclimb_ros.share import default_params_path

DT = 0.01  # 100 Hz


def _force(pitch: float, roll: float = 0.0, forward: float = 0.0) -> tuple[float, float, float]:
    """Specific force in the body frame of a back pitched (nose up) and rolled, plus ``forward``
    m/s^2 of its own acceleration along its x."""
    return (
        GRAVITY * math.sin(pitch) + forward,
        GRAVITY * math.cos(pitch) * math.sin(roll),
        GRAVITY * math.cos(pitch) * math.cos(roll),
    )


def _rotation(pitch: float, roll: float) -> np.ndarray:
    cp, sp, cr, sr = math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
    about_y = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])  # nose up: -pitch about y
    about_x = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return about_y @ about_x


def test_pitch_and_roll_of_a_rotation() -> None:
    pitch, roll = pitch_and_roll(_rotation(0.3, -0.1))
    assert pitch == pytest.approx(0.3, abs=1e-12)
    assert roll == pytest.approx(-0.1, abs=1e-12)


def test_frame4_rates_of_a_pitching_back() -> None:
    rotation = _rotation(0.2, 0.0)
    # 0.5 rad/s nose up is about the world's -y (frame {4}'s z points right).
    pitch_rate, roll_rate, yaw_rate = frame4_rates(rotation, np.array([0.0, -0.5, 0.0]))
    assert (pitch_rate, roll_rate, yaw_rate) == pytest.approx((0.5, 0.0, 0.0), abs=1e-12)


def test_starts_at_the_accelerometer_attitude_without_a_ramp() -> None:
    estimator = AttitudeEstimator()
    assert estimator.attitude(0.0).status is AttitudeStatus.NONE
    for i in range(50):
        estimator.update(ImuSample(i * DT, (0.0, 0.0, 0.0), _force(0.2, 0.05)))
    attitude = estimator.attitude(49 * DT)
    assert attitude.status is AttitudeStatus.OK
    assert attitude.pitch == pytest.approx(0.2, abs=1e-4)
    assert attitude.roll == pytest.approx(0.05, abs=1e-4)


def test_no_start_while_the_force_is_not_gravity() -> None:
    estimator = AttitudeEstimator()
    estimator.update(ImuSample(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.1)))  # falling: no attitude to start from
    assert estimator.attitude(0.0).status is AttitudeStatus.NONE
    estimator.update(ImuSample(DT, (0.0, 0.0, 0.0), _force(-0.1)))
    assert estimator.attitude(DT).pitch == pytest.approx(-0.1, abs=1e-4)


def test_accelerometer_correction_time_constant() -> None:
    """Started level, then held at 10 degrees with no gyro rate: 63 % of the way after about 2 s
    at gain 0.5 (the docstring's figure)."""
    estimator = AttitudeEstimator()
    estimator.update(ImuSample(0.0, (0.0, 0.0, 0.0), _force(0.0)))
    tilt = math.radians(8.0)  # below the 10 degree rejection
    crossed = None
    for i in range(1, 600):
        estimator.update(ImuSample(i * DT, (0.0, 0.0, 0.0), _force(tilt)))
        if crossed is None and estimator.attitude(i * DT).pitch >= (1.0 - math.exp(-1.0)) * tilt:
            crossed = i * DT
    assert crossed is not None and 1.5 < crossed < 2.5


def test_rides_through_an_impact_that_fools_an_inclinometer() -> None:
    """A pitch swing (0.3 rad, 0.5 Hz) with a 0.2 s, 6 m/s^2 deceleration along the back (a wall):
    the inclinometer's angle (of the specific force) is off by more than 0.5 rad, the fused pitch
    by less than 10 mrad, and the rate is the gyro's."""
    estimator = AttitudeEstimator()
    worst_fused = worst_inclinometer = worst_rate = 0.0
    for i in range(400):
        t = i * DT
        pitch = 0.3 * math.sin(math.pi * t)
        rate = 0.3 * math.pi * math.cos(math.pi * t)
        impact = -6.0 if 2.0 <= t < 2.2 else 0.0
        force = _force(pitch, forward=impact)
        estimator.update(ImuSample(t, (0.0, -rate, 0.0), force))  # nose up is about body -y
        attitude = estimator.attitude(t)
        worst_fused = max(worst_fused, abs(attitude.pitch - pitch))
        worst_rate = max(worst_rate, abs(attitude.pitch_rate - rate))
        worst_inclinometer = max(worst_inclinometer, abs(math.atan2(force[0], math.hypot(force[1], force[2])) - pitch))
    assert worst_inclinometer > 0.5
    assert worst_fused < 0.01
    assert worst_rate < 1e-3


def test_gyro_offset_is_estimated_at_rest() -> None:
    offset = math.radians(1.0)  # a MEMS gyro's typical zero-rate offset
    estimator = AttitudeEstimator(gyro_bias_period=1.0)
    for i in range(3000):  # 30 s still: Fusion's offset filter has a time constant of about 8 s
        estimator.update(ImuSample(i * DT, (offset, -offset, offset), _force(0.0)))
    attitude = estimator.attitude(2999 * DT)
    assert estimator.gyro_offset == pytest.approx([offset, -offset, offset], abs=math.radians(0.1))
    assert abs(attitude.pitch_rate) < math.radians(0.1)
    assert abs(attitude.roll_rate) < math.radians(0.1)


def test_a_sample_that_is_not_finite_is_refused_and_restarts() -> None:
    estimator = AttitudeEstimator()
    estimator.update(ImuSample(0.0, (0.0, 0.0, 0.0), _force(0.1)))
    problem = estimator.update(ImuSample(DT, (math.nan, 0.0, 0.0), _force(0.1)))
    assert "nan" in problem and "not three finite numbers" in problem
    attitude = estimator.attitude(DT)
    assert attitude.status is AttitudeStatus.REJECTED and attitude.detail == problem
    assert estimator.samples_rejected == 1
    estimator.update(ImuSample(2 * DT, (0.0, 0.0, 0.0), _force(-0.2)))
    assert estimator.attitude(2 * DT).pitch == pytest.approx(-0.2, abs=1e-4)  # started again


def test_silent_after_the_timeout() -> None:
    estimator = AttitudeEstimator(timeout=0.05)
    estimator.update(ImuSample(0.0, (0.0, 0.0, 0.0), _force(0.0)))
    assert estimator.attitude(0.05).status is AttitudeStatus.OK
    silent = estimator.attitude(0.051)
    assert silent.status is AttitudeStatus.SILENT and "silent" in silent.detail


def test_settings_are_checked_by_name() -> None:
    estimator = AttitudeEstimator()
    with pytest.raises(Exception, match="attitude_gain"):
        estimator.configure(attitude_gain=-1.0)
    estimator.configure(attitude_gain=1.0, imu_timeout=0.2)
    assert estimator.gain == 1.0 and estimator.timeout == 0.2


def test_the_back_joints_come_from_the_imu_while_it_is_fresh() -> None:
    vehicle = Vehicle.from_parameters(load_params_file(default_params_path()))
    back = vehicle.root_link
    estimator = JointStateEstimator(
        vehicle.joints, attitude=AttitudeEstimator(timeout=0.05), back=(back.pitch_joint, back.roll_joint)
    )
    tilt = {name: 0.05 for name in vehicle.joint_names}  # the tilt sensor and the potentiometers say 0.05
    estimator.update(0.0, tilt)
    estimator.update_imu(ImuSample(0.0, (0.0, -0.3, 0.0), _force(0.1)))
    by_name = {e.name: e for e in estimator.estimates(0.01)}
    assert by_name[back.pitch_joint].angle == pytest.approx(0.1, abs=4e-3)  # one period of the gyro integrated: 3 mrad
    assert by_name[back.pitch_joint].rate == pytest.approx(0.3, abs=1e-3)
    assert all(
        by_name[name].angle == 0.05 for name in vehicle.joint_names if name not in (back.pitch_joint, back.roll_joint)
    )
    estimator.update(0.1, tilt)  # the IMU went silent: the tilt sensor again
    after = {e.name: e for e in estimator.estimates(0.1)}
    assert after[back.pitch_joint].status is JointStatus.OK and after[back.pitch_joint].angle == pytest.approx(0.05)
    imu = estimator.imu_attitude(0.1)
    assert imu is not None and imu.status is AttitudeStatus.SILENT


def _settings(link_rates_from_imu: bool) -> dict[str, object]:
    """joint_state_node's defaults (the attitude's among them) with ``link_rates_from_imu``."""
    return {**ATTITUDE_SETTINGS.values({}), **JOINT_SETTINGS.values({"link_rates_from_imu": link_rates_from_imu})}


def _swing(link_rates_from_imu: bool, imu_until: float = math.inf) -> tuple[list[float], list[float]]:
    """A back pitching 0.3 rad at 0.5 Hz under a front link that stays level (so theta1 is minus
    the back's pitch), 100 Hz from the potentiometers and the IMU until ``imu_until``: the front
    pitch's estimated and true rates after the first second."""
    vehicle = Vehicle.from_parameters(load_params_file(default_params_path()))
    estimator = JointStateEstimator.from_settings(vehicle, _settings(link_rates_from_imu))
    estimated, true = [], []
    for i in range(300):
        t = i * DT
        pitch, rate = 0.3 * math.sin(math.pi * t), 0.3 * math.pi * math.cos(math.pi * t)
        if t < imu_until:
            estimator.update_imu(ImuSample(t, (0.0, -rate, 0.0), _force(pitch)))  # nose up is about body -y
        estimator.update(t, {"front_pitch": -pitch, "front_roll": 0.0, "rear_pitch": pitch, "rear_roll": 0.0})
        front = next(e for e in estimator.estimates(t) if e.name == "front_pitch")
        if t >= 1.0:
            estimated.append(front.rate)
            true.append(-rate)
    return estimated, true


def _rms(a: list[float], b: list[float]) -> float:
    return float(np.sqrt(np.mean((np.array(a) - np.array(b)) ** 2)))


def test_the_front_links_rate_without_the_backs_lag() -> None:
    """link_rates_from_imu: the front link's rate is filtered in the ground frame, where it stands
    still, and the back's share is the gyro's: the filter's lag of the back's swing is gone
    (measured when this was written: 0.011 against 0.058 rad/s RMS; the rest is the fused pitch's
    own error). While the IMU is silent the rate is the potentiometer filter's, as with the
    setting off."""
    vehicle = Vehicle.from_parameters(load_params_file(default_params_path()))
    carried = JointStateEstimator.from_settings(vehicle, _settings(True)).carried
    assert carried == {"front_pitch": "rear_pitch", "front_roll": "rear_roll"}
    lagged = _rms(*_swing(False))
    assert lagged > 0.05  # the swing is fast enough for the filter's lag to show
    assert _rms(*_swing(True)) < 0.3 * lagged
    silent_after_one_second = _swing(True, imu_until=1.0)[0][20:]  # 0.2 s on: past the IMU's timeout
    assert silent_after_one_second == _swing(False)[0][20:]


def test_link_rates_from_imu_switched_on_at_run_time_starts_afresh() -> None:
    """Off, the ground filters take no samples (nothing to pay); switched on, they start afresh
    and the rate is the potentiometer filter's until they have run one time constant (16 ms at
    10 Hz), then the ground frame's; switched off, they are emptied, so no stale ground angle
    comes back when it is switched on again."""
    vehicle = Vehicle.from_parameters(load_params_file(default_params_path()))
    estimator = JointStateEstimator.from_settings(vehicle, _settings(False))

    def feed(i: int) -> tuple[float, float, float]:
        """Sample ``i`` of the swing under a level front link: the estimate's front pitch rate,
        its potentiometer filter's rate and the true rate."""
        t = i * DT
        pitch, rate = 0.3 * math.sin(math.pi * t), 0.3 * math.pi * math.cos(math.pi * t)
        estimator.update_imu(ImuSample(t, (0.0, -rate, 0.0), _force(pitch)))
        estimator.update(t, {"front_pitch": -pitch, "front_roll": 0.0, "rear_pitch": pitch, "rear_roll": 0.0})
        front = next(e for e in estimator.estimates(t) if e.name == "front_pitch")
        return front.rate, estimator.filters["front_pitch"].rate, -rate

    for i in range(100):
        feed(i)
    assert all(math.isnan(f.time) for f in estimator.ground_filters.values())
    estimator.link_rates_from_imu = True
    for i in (100, 101):  # the ground filter's first two samples: 10 ms of it
        rate, potentiometer, _ = feed(i)
        assert rate == potentiometer
    for i in range(102, 150):
        rate, potentiometer, true = feed(i)
    assert rate != potentiometer and abs(rate - true) < 0.3 * abs(potentiometer - true)
    estimator.link_rates_from_imu = False
    assert all(math.isnan(f.time) for f in estimator.ground_filters.values())
