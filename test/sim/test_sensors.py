"""The emulated sensor board: the potentiometers' track, the board's and the IMU's latency."""

from __future__ import annotations

import numpy as np
import pytest

from stepclimb_ros.core.can_protocol import MotorProtocol, default_ids
from stepclimb_ros.share import dbc_path
from stepclimb_ros.sim.config import SimulationConfig
from stepclimb_ros.sim.sensors import ImuEmulator, SensorEmulator


def _board(vehicle, **settings) -> SensorEmulator:
    names = vehicle.wheel_names
    protocol = MotorProtocol(dbc_path(None), default_ids(names, 0x100), default_ids(names, 0x180))
    return SensorEmulator(vehicle, SimulationConfig(**settings), protocol)


def _quiet(**settings):
    return {
        "potentiometer_noise": 0.0,
        "potentiometer_resolution": 0.0,
        "tilt_noise": 0.0,
        "tilt_resolution": 0.0,
        **settings,
    }


def test_a_potentiometer_track_is_within_its_linearity_and_zero_at_the_joints_zero(vehicle) -> None:
    """The Bourns 3382's +-2 % of 330 degrees: no error at the zero it was mounted at, within
    the data sheet's bound everywhere, and not the same curve for every joint or every seed."""
    potentiometers = [j.name for j in vehicle.joints if j.sensor != "tilt"]
    config = SimulationConfig()
    bound = config.potentiometer_linearity * config.potentiometer_span
    curves = []
    for seed in range(8):
        board = _board(vehicle, **_quiet(seed=seed))
        for name in potentiometers:
            assert board.track_error(name, 0.0) == pytest.approx(0.0, abs=1e-15)
            errors = [board.track_error(name, angle) for angle in np.linspace(-1.0, 1.0, 41)]
            assert max(abs(e) for e in errors) <= bound
            curves.append(errors)
        tilt = next(j.name for j in vehicle.joints if j.sensor == "tilt")
        assert board.track_error(tilt, 0.5) == 0.0  # the inclinometer has no track
    assert len({round(c[-1], 9) for c in curves}) == len(curves)
    assert max(abs(c[-1]) for c in curves) > 0.005  # rad at 1 rad: the curve is there to be seen
    flat = _board(vehicle, **_quiet(potentiometer_linearity=0.0))
    assert all(flat.track_error(name, 0.7) == 0.0 for name in potentiometers)


def test_the_track_draws_leave_the_noise_as_it_was(vehicle) -> None:
    """The track's curves come from a generator of their own: the noise a seed gives is the same
    with and without them."""
    angles = {j.name: 0.0 for j in vehicle.joints}
    with_track = _board(vehicle, seed=3)
    without = _board(vehicle, seed=3, potentiometer_linearity=0.0)
    assert [with_track.read(angles) for _ in range(5)] == [without.read(angles) for _ in range(5)]


def test_the_board_delivers_each_reading_its_latency_after_it_is_taken(vehicle) -> None:
    """A reading taken at t arrives at the first call at or after t + sensor_latency, once."""
    board = _board(vehicle, **_quiet(sensor_latency=0.002, potentiometer_linearity=0.0))
    angles = {j.name: 0.1 for j in vehicle.joints}
    assert board.measure(0.0, angles) == []
    assert board.pending
    assert board.measure(0.001, None) == []
    delivered = board.measure(0.002, None)
    assert delivered and all(sample[name] == pytest.approx(0.1, abs=2e-4) for sample in delivered for name in sample)
    assert not board.pending and board.measure(0.003, None) == []
    at_once = _board(vehicle, **_quiet(sensor_latency=0.0))
    assert at_once.measure(0.0, angles) and not at_once.pending


def test_the_imu_holds_its_samples_and_keeps_the_time_they_were_taken() -> None:
    imu = ImuEmulator(
        SimulationConfig(
            imu_rate=100.0, imu_latency=0.005, gyro_noise_density=0.0, gyro_offset=0.0, accelerometer_noise_density=0.0
        )
    )
    reading = (np.array([0.0, 0.2, 0.0]), np.array([0.0, 0.0, 9.81]))
    assert imu.measure(0.0, reading) == []
    assert imu.measure(0.004, None) == []
    (sample,) = imu.measure(0.005, None)
    assert sample.time == 0.0 and sample.angular_velocity[1] == pytest.approx(0.2)
    assert not imu.pending


@pytest.mark.parametrize(
    "name, value", [("sensor_latency", -0.001), ("potentiometer_linearity", float("nan")), ("potentiometer_span", 0.0)]
)
def test_bad_sensor_settings_are_named(name, value) -> None:
    from stepclimb_ros.core.errors import SimulationConfigError

    with pytest.raises(SimulationConfigError, match=name):
        SimulationConfig(**{name: value})


def test_an_imu_sample_is_the_mean_over_its_period_as_a_filtering_part_gives() -> None:
    """The steps between two samples are averaged, so a 1 ms impact spike counts for its share of
    the period and no more."""
    imu = ImuEmulator(
        SimulationConfig(
            imu_rate=100.0, imu_latency=0.0, gyro_noise_density=0.0, gyro_offset=0.0, accelerometer_noise_density=0.0
        )
    )
    assert imu.active and imu.period_mean() is None
    for step in range(10):
        force = np.array([50.0 if step == 3 else 0.0, 0.0, 9.81])  # one step's spike
        imu.accumulate((np.array([0.0, 0.1 * step, 0.0]), force))
    mean = imu.period_mean()
    assert mean is not None
    gyro, force = mean
    assert force[0] == pytest.approx(5.0) and force[2] == pytest.approx(9.81) and gyro[1] == pytest.approx(0.45)
    assert imu.period_mean() is None  # a fresh start
    assert not ImuEmulator(SimulationConfig(imu_rate=0.0)).active


def test_the_simulated_imu_integrates_to_the_velocity_change(vehicle) -> None:
    """Over a drive with impacts, the samples' accelerations sum to the change of the IMU site's
    velocity (sampled at single steps they were off by a factor of 2.3 once)."""
    import mujoco

    from stepclimb_ros.sim.model import TILT_SITE
    from stepclimb_ros.sim.world import World

    world = World(vehicle, SimulationConfig())
    imu = ImuEmulator(world.config)
    site = world.model.site(TILT_SITE).id

    def site_velocity() -> np.ndarray:
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(world.model, world.data, mujoco.mjtObj.mjOBJ_SITE, site, velocity, 0)
        return velocity[3:].copy()

    forward = np.array([4.0 if w.drive_direction[0] > 0.5 else 0.0 for w in vehicle.wheels])
    start, integral = site_velocity(), np.zeros(3)
    for step in range(1, 1501):
        world.step(forward)
        imu.accumulate(world.imu_reading())
        if step % 10 == 0:
            mean = imu.period_mean()
            assert mean is not None
            _, force = mean
            integral += (world.data.site_xmat[site].reshape(3, 3) @ force - np.array([0.0, 0.0, 9.81])) * 0.01
    change = site_velocity() - start
    assert np.linalg.norm(change) > 1.0  # m/s: the drive hit the step and went on
    assert np.linalg.norm(integral - change) < 0.1 * np.linalg.norm(change)
