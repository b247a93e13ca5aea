"""The climb loop: flat-ground sanity, determinism, bisection and sweep bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from stepclimb_ros.core.errors import SimulationConfigError
from stepclimb_ros.core.metrics import slip_ratio
from stepclimb_ros.core.reference import Mode
from stepclimb_ros.sim.config import SimulationConfig, Step
from stepclimb_ros.sim.experiment import V0, run_climb, run_pair
from stepclimb_ros.sim.perturbation import Perturbation
from stepclimb_ros.sim.plant import phased, reading_ages
from stepclimb_ros.sim.study import (
    ARMS,
    Arm,
    bisect_max_step,
    ensemble_draws,
    lowest_friction_both_climb,
    summarise,
    sweep_points,
)

FLAT = SimulationConfig(steps=(Step(0.3, 0.0),))


@pytest.fixture(scope="module")
def flat_runs(vehicle):
    return run_pair(vehicle, FLAT, time_limit=2.5)


def _cruise(result):
    data = result.record.arrays()
    return data, data["time"] > 1.2  # after the 0.3 s settle and the acceleration ramp


def test_on_flat_ground_the_references_agree(flat_runs, vehicle) -> None:
    fixed, fixed_cruise = _cruise(flat_runs[Mode.FIXED])
    configuration, cruise = _cruise(flat_runs[Mode.CONFIGURATION])
    forward = [i for i, w in enumerate(vehicle.wheels) if w.drive_direction[0] > 0.5]
    difference = np.abs(configuration["omega_ref"][cruise][:, forward] - fixed["omega_ref"][fixed_cruise][:, forward])
    # Only sensor noise through the rate filter separates them: 0.1 rad/s is 2.6 % of V0 / r.
    assert difference.mean() < 0.1
    assert fixed["omega_ref"][fixed_cruise][:, forward] == pytest.approx(V0 / vehicle.wheel_radius)


def test_on_flat_ground_slip_is_near_zero(flat_runs, vehicle) -> None:
    forward = [i for i, w in enumerate(vehicle.wheels) if w.drive_direction[0] > 0.5]
    for result in flat_runs.values():
        data, cruise = _cruise(result)
        slip = slip_ratio(
            vehicle.wheel_radius, data["omega"][cruise][:, forward], data["path_speed"][cruise][:, forward]
        )
        assert np.abs(slip).mean() < 0.01
        assert data["omega"][cruise][:, forward].mean() == pytest.approx(V0 / vehicle.wheel_radius, rel=0.05)
        assert data["in_contact"][cruise].all()


def test_a_run_is_deterministic_for_its_seed(vehicle) -> None:
    first = run_climb(vehicle, FLAT, Mode.CONFIGURATION, time_limit=1.0).record.arrays()
    again = run_climb(vehicle, FLAT, Mode.CONFIGURATION, time_limit=1.0).record.arrays()
    other = run_climb(vehicle, FLAT.replace(seed=7), Mode.CONFIGURATION, time_limit=1.0).record.arrays()
    assert np.array_equal(first["omega"], again["omega"]) and np.array_equal(first["omega_ref"], again["omega_ref"])
    assert not np.array_equal(first["omega_ref"], other["omega_ref"])  # the seed drives the sensor noise


def test_a_step_down_from_a_platform(vehicle) -> None:
    """A negative step height starts the vehicle on a platform and drops it to the floor; the run
    ends with every wheel resting on the floor past the edge."""
    down = SimulationConfig(steps=(Step(0.3, -0.065),))
    assert down.start_height == pytest.approx(0.065)
    result = run_climb(vehicle, down, Mode.CONFIGURATION)
    assert result.climbed and result.reason == "climbed"
    centres = result.record.arrays()["centre"]
    assert centres[0, :, 2].min() == pytest.approx(0.065 + vehicle.wheel_radius, abs=0.003)  # on the platform
    assert centres[-1, :, 2].max() == pytest.approx(vehicle.wheel_radius, abs=0.003)  # on the floor
    assert result.phase[0] < result.phase[1] and result.samples > 0


def test_ground_truth_rates_match_the_encoders_when_rolling(vehicle) -> None:
    """Cruising on the flat, every forward wheel's true no-slip rate (true state) equals what its
    encoder reads, and the back's true joint rates are near zero."""
    from stepclimb_ros.core.metrics import no_slip_rate

    seen = []

    def observe(now, world, estimates, output) -> None:
        if now > 1.2:
            true = world.true_motion()
            seen.append(
                (no_slip_rate(vehicle.wheel_radius, true.velocity, true.carrier_rotation, true.axle, true.normal), true)
            )

    run_climb(vehicle, FLAT, Mode.FIXED, time_limit=2.0, observer=observe)
    forward = [i for i, w in enumerate(vehicle.wheels) if w.drive_direction[0] > 0.5]
    for rates, true in seen:
        assert true.in_contact.all()
        np.testing.assert_allclose(rates[forward], true.encoder[forward], atol=0.05)
        assert np.abs(true.joint_rates).max() < 0.05 and np.abs(true.velocity[:, 1]).max() < 0.01
    assert len(seen) > 50


def test_bisection_finds_the_threshold() -> None:
    calls: list[float] = []

    def climbs(height: float) -> bool:
        calls.append(height)
        return height <= 0.1234

    assert bisect_max_step(climbs, 0.0, 0.25, 0.001) == pytest.approx(0.1234, abs=0.001)
    assert len(calls) <= 10
    assert bisect_max_step(lambda h: True, 0.0, 0.25) == 0.25


def test_sweep_points_run_every_arm_on_the_same_draws() -> None:
    draws = ensemble_draws(4, 3, wheels=7)
    points = sweep_points([0.8, 1.0], [0.05], [8.0], draws)
    assert len(points) == 2 * len(ARMS) * 3
    by_cell: dict[tuple[float, int], set[object]] = {}
    for point in points:
        by_cell.setdefault((point.friction, point.draw.index), set()).add(point.draw)
    assert all(len(cell) == 1 for cell in by_cell.values())  # one draw, whatever the arm
    assert [d.seed for d in draws] == [4, 5, 6] and len({d.perturbation for d in draws}) == 3


def test_symmetric_draws_have_no_perturbation() -> None:
    draws = ensemble_draws(2, 3, wheels=7, symmetric=True)
    assert all(d.perturbation.symmetric for d in draws) and [d.seed for d in draws] == [2, 3, 4]
    with pytest.raises(SimulationConfigError, match="repeats = 0"):
        ensemble_draws(2, 0, wheels=7)


def _outcome(point, climbed: bool, slip: float) -> dict:
    figures = {group: slip for group in ("front", "middle", "rear", "average")}
    return {
        "point": point,
        "draw": point.draw.index,
        "climbed": climbed,
        "slip": figures,
        "encoder_slip": dict(figures),
        "rotation_error": dict(figures),
        "sliding_speed": dict(figures),
        "stopped_s": 0.5,
        "max_torque_nm": 3.0,
    }


def test_summary_pairs_the_draws_and_finds_the_lowest_friction() -> None:
    points = sweep_points([0.8, 1.0], [0.05], [8.0], ensemble_draws(0, 3, wheels=7), (Arm.FIXED, Arm.CONFIGURATION))
    # Fixed slips 0.10, 0.20, 0.30 on draws 0-2; configuration 0.02 less on each: a paired
    # difference of exactly -0.02 although the unpaired spreads overlap.
    outcomes = [
        _outcome(
            p,
            p.friction > 0.9 or p.arm is Arm.FIXED,
            0.1 * (p.draw.index + 1) - (0.02 if p.arm is Arm.CONFIGURATION else 0.0),
        )
        for p in points
    ]
    rows = summarise(outcomes)
    by_key = {(r["friction"], r["mode"]): r for r in rows}
    assert by_key[(0.8, "configuration")]["success_rate"] == 0.0 and by_key[(0.8, "fixed")]["success_rate"] == 1.0
    assert by_key[(1.0, "fixed")]["slip_mean"] == pytest.approx(0.2) and by_key[(1.0, "fixed")][
        "slip_std"
    ] == pytest.approx(0.1)
    difference = by_key[(1.0, "configuration")]["difference_from_fixed"]["slip"]["average"]
    assert difference["mean"] == pytest.approx(-0.02) and difference["count"] == 3
    assert difference["high"] == pytest.approx(-0.02)  # no spread: the interval is the point
    assert (
        by_key[(0.8, "configuration")]["difference_from_fixed"]["slip"]["average"]["count"] == 0
    )  # nothing climbed both
    assert by_key[(1.0, "fixed")]["difference_from_fixed"] is None
    assert lowest_friction_both_climb(rows, 0.05) == 1.0
    assert lowest_friction_both_climb(rows, 0.09) is None


def test_calibration_keeps_the_settings_that_reproduce_the_fixed_baseline() -> None:
    """Three frictions of the fixed reference alone: only the middle one slips 25.7 +- 4 % at
    65 mm, climbs 72 mm and not 80 mm in at least half the draws."""
    from stepclimb_ros.sim.calibration import CalibrationTarget, candidates

    target = CalibrationTarget()
    climbs = {0.9: (0.4, 0.0, 0.0), 1.0: (1.0, 0.6, 0.2), 1.1: (1.0, 1.0, 1.0)}  # success at 65, 72, 80 mm
    slips = {0.9: 0.40, 1.0: 0.27, 1.1: 0.08}
    points = sweep_points(list(climbs), list(target.heights), [8.0], ensemble_draws(0, 5, wheels=7), (Arm.FIXED,))
    outcomes = [
        _outcome(
            p,
            p.draw.index < round(5 * climbs[p.friction][target.heights.index(p.height)]),
            slips[p.friction] + 0.01 * p.draw.index,
        )
        for p in points
    ]
    found = candidates(summarise(outcomes), target)
    assert [entry["friction"] for entry in found][0] == 1.0 and found[0]["meets"]
    assert found[0]["success"] == {0.065: 1.0, 0.072: 0.6, 0.08: 0.2}
    assert found[0]["encoder_slip"]["mean"] == pytest.approx(0.29)  # 0.27 + 0.01 k over draws k = 0-4
    assert not any(entry["meets"] for entry in found[1:])
    assert {entry["friction"]: entry["meets_max_step"] for entry in found} == {0.9: False, 1.0: True, 1.1: False}


def test_a_reference_the_driver_refuses_ramps_the_wheels_down_as_on_the_robot(vehicle) -> None:
    """The wheel driver refuses references beyond its max_wheel_speed (3 rad/s here, below V0 / r):
    the run goes on and counts them; the wheels follow the command's ramp up to 3 rad/s (accepted),
    then ramp to zero, as wheel_driver_node does."""
    from stepclimb_ros.share import default_params_path
    from stepclimb_ros.sim.experiment import load_node_settings

    settings = load_node_settings(default_params_path())
    settings["wheel_driver_node"] = {**settings["wheel_driver_node"], "max_wheel_speed": 3.0}
    result = run_climb(vehicle, FLAT, Mode.FIXED, time_limit=1.5, node_settings=settings)
    assert result.rejected_references > 50 and "max_wheel_speed = 3" in result.last_rejection
    omega = np.abs(result.record.arrays()["omega"])
    assert omega.max() < 3.5 and omega[-1].max() < 1.0


def test_velocity_fusion_in_the_params_reaches_the_climbs_odometry(vehicle, params_path) -> None:
    """``velocity_fusion: true`` in joint_state_node's settings: the run's odometry takes the IMU's
    samples, and ``body_velocity: odometry`` commands what the fused velocity says where wheel 4
    goes faster than the command, as the node would."""
    from stepclimb_ros.core.reference import BodyVelocity
    from stepclimb_ros.sim.experiment import load_node_settings

    settings = load_node_settings(params_path)
    fused = {**settings, "joint_state_node": {**settings["joint_state_node"], "velocity_fusion": True}}
    runs = [
        run_climb(
            vehicle, SimulationConfig(), Mode.CONFIGURATION, body_velocity=BodyVelocity.ODOMETRY, time_limit=3.5,
            node_settings=node_settings,
        ).record.arrays()
        for node_settings in (settings, fused)
    ]  # fmt: skip
    # The same draw (a run is deterministic for its seed): only the odometry's velocity differs.
    assert np.array_equal(runs[0]["time"], runs[1]["time"])
    assert not np.array_equal(runs[0]["omega_ref"], runs[1]["omega_ref"])


def tick_ages(
    vehicle, config: SimulationConfig, perturbation: Perturbation | None = None, node_settings=None
) -> list[tuple[float, float]]:
    """At every reference tick after 0.1 s of a 0.5 s run: how long before it the board's reading
    was delivered (its readings are stamped on arrival) and the newest IMU sample taken."""
    ages: list[tuple[float, float]] = []

    class Watch:
        imu_time = float("nan")

        def on_imu(self, sample) -> None:
            self.imu_time = sample.time

        def __call__(self, now, world, estimates, output) -> None:
            if now > 0.1:
                # estimates[0]: front_pitch, a potentiometer's (the back's joints are the IMU's).
                ages.append((now - estimates[0].time, now - self.imu_time))

    run_climb(
        vehicle,
        config,
        Mode.FIXED,
        time_limit=0.5,
        observer=Watch(),
        perturbation=perturbation,
        node_settings=node_settings,
    )
    assert 39 <= len(ages) <= 41  # a tick (or a reading) every 10 ms from 0.1 s to the end at 0.5 s
    return ages


@pytest.mark.parametrize(
    ("sensor_phase", "imu_phase", "joint_age", "imu_age"), [(0.0, 0.0, 0.008, 0.01), (0.002, 0.005, 0.0, 0.005)]
)
def test_the_sensors_phase_sets_how_old_a_reference_tick_finds_them(
    vehicle, sensor_phase, imu_phase, joint_age, imu_age
) -> None:
    """The joint state was delivered ``joint_age`` before every tick and the newest IMU sample
    taken ``imu_age`` before it: at phase 0 each arrived its latency after the tick before; read
    its latency before each tick, it is delivered at the tick itself."""
    config = FLAT.replace(sensor_latency=0.002, imu_latency=0.005, sensor_phase=sensor_phase, imu_phase=imu_phase)
    ages = tick_ages(vehicle, config)
    # What stepclimb-experiment prints of it (reading_ages): the reading's age, latency included.
    assert reading_ages(config, 100.0) == {
        "sensor board": pytest.approx((joint_age + 0.002,) * 2),
        "imu": pytest.approx((imu_age,) * 2),
    }
    assert all(joints == pytest.approx(joint_age, abs=1e-9) for joints, _ in ages)
    assert all(imu == pytest.approx(imu_age, abs=1e-9) for _, imu in ages)


def test_a_draws_sensing_phase_samples_as_the_phases_would(vehicle) -> None:
    """A draw's phases, fractions of each period (``--sensing-phase drawn``), move the sampling
    as ``sensor_phase`` and ``imu_phase`` do: a quarter and 55 % of 10 ms are 2 and 5 ms, whole
    steps, so the joint state arrives at the tick and the IMU sample is 5 ms old. Over every
    phase, the ages printed for drawn phases span each sensor's latency to a period later."""
    config = FLAT.replace(sensor_latency=0.002, imu_latency=0.005)
    ages = tick_ages(vehicle, config, Perturbation(sensing_phase=(0.25, 0.55)))
    assert all(joints == pytest.approx(0.0, abs=1e-9) for joints, _ in ages)
    assert all(imu == pytest.approx(0.005, abs=1e-9) for _, imu in ages)
    assert phased(config, (0.25, 0.55)) == config.replace(sensor_phase=0.002, imu_phase=0.005)
    assert reading_ages(config, 100.0, any_phase=True) == {
        "sensor board": pytest.approx((0.002, 0.011)),
        "imu": pytest.approx((0.005, 0.014)),
    }
    with pytest.raises(SimulationConfigError, match=r"sensing phase fractions \[0.5, 1.0\]: expected each in \[0, 1\)"):
        phased(config, (0.5, 1.0))


@pytest.mark.parametrize("fractions", [(0.0, 0.0), (0.25, 0.55), (0.75, 0.1)])
def test_on_arrival_with_the_imu_on_the_boards_clock_every_phase_reads_the_sensing_at_its_latency(
    vehicle, fractions
) -> None:
    """``publish_on: arrival`` and ``imu_on_board_clock``: whatever the board's phase, the
    reference steps as the IMU's sample of each reading arrives, 5 ms after both were taken (the
    board's frame delivered 3 ms before, at its 2 ms latency), once per reading; what
    stepclimb-experiment prints says so. On the IMU's own clock the board's age follows the two
    phases."""
    config = FLAT.replace(sensor_latency=0.002, imu_latency=0.005, imu_on_board_clock=True)
    arrival = {"joint_state_node": {"publish_on": "arrival"}}
    ages = tick_ages(vehicle, config, Perturbation(sensing_phase=fractions), node_settings=arrival)
    assert all(joints == pytest.approx(0.003, abs=1e-9) for joints, _ in ages)
    assert all(imu == pytest.approx(0.005, abs=1e-9) for _, imu in ages)
    five = {"sensor board": pytest.approx((0.005, 0.005)), "imu": pytest.approx((0.005, 0.005))}
    assert reading_ages(config, 100.0, on_arrival=True) == five
    assert reading_ages(config, 100.0, any_phase=True, on_arrival=True) == five
    own = config.replace(imu_on_board_clock=False, sensor_phase=0.002)  # the board's reading 8 ms after the IMU's
    assert reading_ages(own, 100.0, on_arrival=True) == {
        "sensor board": pytest.approx((0.007, 0.007)),  # published with the IMU's next sample
        "imu": pytest.approx((0.005, 0.005)),
    }
    assert reading_ages(own, 100.0, any_phase=True, on_arrival=True) == {
        "sensor board": pytest.approx((0.002, 0.011)),
        "imu": pytest.approx((0.005, 0.005)),
    }
    ages = tick_ages(vehicle, own, node_settings=arrival)
    assert all(joints == pytest.approx(0.005, abs=1e-9) and imu == pytest.approx(0.005) for joints, imu in ages)


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"imu_on_board_clock": 1}, r"simulation.imu_on_board_clock = 1: expected true or false"),
        (
            {"imu_on_board_clock": True, "imu_rate": 150.0},
            r"imu_on_board_clock with imu_rate = 150 Hz: expected the sensor board's sensor_rate \(100 Hz\) or a "
            "whole multiple",
        ),
        ({"imu_on_board_clock": True, "imu_rate": 0.0}, r"imu_on_board_clock with imu_rate = 0 Hz"),
        ({"imu_on_board_clock": True, "imu_phase": 0.003}, r"simulation.imu_phase = 0.003: expected 0 with"),
        (
            {"sensor_phase": 0.01},
            r"simulation.sensor_phase = 0.01: expected 0 .. below one period of the sensor board \(0.01 s at 100 Hz\)",
        ),
        ({"imu_phase": -0.001}, "simulation.imu_phase"),
        ({"imu_phase": 0.002, "imu_rate": 0.0}, r"simulation.imu_phase = 0.002: .*there is no IMU"),
    ],
)
def test_a_phase_outside_its_period_is_named(settings, message) -> None:
    with pytest.raises(SimulationConfigError, match=message):
        SimulationConfig(**settings)
