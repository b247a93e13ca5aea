"""What a run never controls, drawn and applied: the start pose, each wheel's grip, the load; and
the oracle that feeds the configuration reference the simulator's truth."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from stepclimb_ros.core.errors import SimulationConfigError, SimulationInputError
from stepclimb_ros.core.reference import Mode
from stepclimb_ros.sim.config import SimulationConfig, Step
from stepclimb_ros.sim.experiment import V0, run_climb
from stepclimb_ros.sim.oracle import OracleVelocity, ground_direction
from stepclimb_ros.sim.perturbation import SYMMETRIC, Perturbation, PerturbationRanges, draw_perturbations
from stepclimb_ros.sim.world import World

FLAT = SimulationConfig(steps=(Step(0.3, 0.0),))


def test_draws_are_seeded_within_their_ranges_and_keep_their_order() -> None:
    ranges = PerturbationRanges()
    ten = draw_perturbations(3, 10, wheels=7)
    assert draw_perturbations(3, 4, wheels=7) == ten[:4]  # draw k does not depend on the count
    assert draw_perturbations(4, 4, wheels=7) != ten[:4]
    for draw in ten:
        assert (
            abs(draw.yaw) <= ranges.yaw
            and abs(draw.longitudinal) <= ranges.longitudinal
            and abs(draw.lateral) <= ranges.lateral
        )
        assert len(draw.friction_scale) == 7 and all(abs(f - 1.0) <= ranges.friction for f in draw.friction_scale)
        assert abs(draw.mass_scale - 1.0) <= ranges.mass and all(
            abs(c) <= ranges.centre_of_mass for c in draw.centre_of_mass
        )
        assert not draw.symmetric
    # Ten draws spread over their ranges: left and right, early and late.
    assert min(d.yaw for d in ten) < 0.0 < max(d.yaw for d in ten)
    assert SYMMETRIC.symmetric and draw_perturbations(3, 0, wheels=7) == []


def test_a_drawn_sensing_phase_leaves_the_rest_of_each_draw_as_it_was() -> None:
    """``sensing_phase`` draws from a stream of its own: the draws' poses, grips and loads are the
    ones drawn without it, and only the phases are added, spread over each period."""
    plain = draw_perturbations(3, 10, wheels=7)
    phased = draw_perturbations(3, 10, wheels=7, ranges=PerturbationRanges(sensing_phase=True))
    assert [dataclasses.replace(d, sensing_phase=None) for d in phased] == plain
    assert all(d.sensing_phase is None and "sensing_phase_fraction" not in d.summary() for d in plain)
    fractions = np.array([d.sensing_phase for d in phased])
    assert fractions.shape == (10, 2) and np.all((fractions >= 0.0) & (fractions < 1.0))
    assert fractions.min(axis=0).max() < 0.3 and fractions.max(axis=0).min() > 0.7  # spread, board and IMU alike
    assert phased[0].summary()["sensing_phase_fraction"] == fractions[0].tolist()


@pytest.mark.parametrize(
    ("changes", "message"),
    [({"yaw": -0.1}, "yaw = -0.1"), ({"friction": 1.0}, "friction 1.0"), ({"mass": math.nan}, "mass = nan")],
)
def test_bad_ranges_name_the_value(changes, message) -> None:
    with pytest.raises(SimulationConfigError, match=message):
        PerturbationRanges(**changes)


def test_the_world_applies_every_part_of_a_draw(vehicle) -> None:
    symmetric = World(vehicle, FLAT)
    grip = tuple(1.0 + 0.01 * i for i in range(len(vehicle.wheels)))
    draw = Perturbation(
        yaw=0.004,
        longitudinal=0.03,
        lateral=-0.015,
        friction_scale=grip,
        mass_scale=1.05,
        centre_of_mass=(0.01, -0.005),
    )
    world = World(vehicle, FLAT, perturbation=draw)
    position, _ = world.body_pose()
    base, _ = symmetric.body_pose()
    assert position[0] - base[0] == pytest.approx(0.03) and position[1] - base[1] == pytest.approx(-0.015)
    w, _, _, z = world.body_orientation()
    assert 2.0 * math.atan2(z, w) == pytest.approx(0.004)
    body = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, "body")
    own = symmetric.model.body_mass[body]
    assert world.total_mass() - symmetric.total_mass() == pytest.approx(0.05 * own)
    assert world.model.body_ipos[body][:2] - symmetric.model.body_ipos[body][:2] == pytest.approx([0.01, -0.005])
    world.step(np.zeros(len(vehicle.wheels)))  # the friction of every pair is set before the first step
    for index, wheel in enumerate(vehicle.wheels):
        pair = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_PAIR, f"{wheel.name}:floor")
        assert world.model.pair_friction[pair, 0] == pytest.approx(grip[index] * FLAT.floor_friction)


def test_a_grip_per_wheel_needs_one_factor_per_wheel(vehicle) -> None:
    with pytest.raises(SimulationInputError, match=r"friction_scale \[1.0, 1.0\]: expected one factor per wheel"):
        World(vehicle, FLAT, perturbation=Perturbation(friction_scale=(1.0, 1.0)))


@pytest.mark.parametrize(
    ("normal", "expected"),
    [
        ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),
        ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
        ((-0.6, 0.8, 0.0), (0.8, 0.6, 0.0)),
        ((0.0, 0.0, 0.0), None),
    ],
    ids=["flat", "wall", "slope", "no-contact"],
)
def test_the_oracle_goes_along_the_true_ground(normal, expected) -> None:
    direction = ground_direction(np.array(normal), np.array([1.0, 0.0, 0.0]))
    assert (direction is None) if expected is None else direction == pytest.approx(expected)


def test_on_flat_ground_the_oracle_commands_what_the_fixed_reference_does(vehicle) -> None:
    """The ground is flat under wheel 4 and the links are at rest: V0 / r on every forward wheel,
    without the sensors' noise the sensed configuration reference carries."""
    result = run_climb(vehicle, FLAT, Mode.CONFIGURATION, time_limit=2.0, oracle=OracleVelocity.GROUND)
    data = result.record.arrays()
    cruise = data["time"] > 1.2
    forward = [i for i, w in enumerate(vehicle.wheels) if w.drive_direction[0] > 0.5]
    assert data["omega_ref"][cruise][:, forward] == pytest.approx(V0 / vehicle.wheel_radius, abs=0.02)


def test_fed_the_true_velocity_the_references_follow_the_wheels(vehicle) -> None:
    """``true``: wheel 4's true velocity vector makes every reference the wheel's own no-slip rate,
    which on flat ground is the encoder speed (the oracle module says why that is no controller)."""
    result = run_climb(vehicle, FLAT, Mode.CONFIGURATION, time_limit=2.0, oracle=OracleVelocity.TRUE)
    data = result.record.arrays()
    moving = data["time"] > 0.6
    forward = [i for i, w in enumerate(vehicle.wheels) if w.drive_direction[0] > 0.5]
    assert np.abs(data["omega_ref"][moving][:, forward] - data["omega"][moving][:, forward]).mean() < 0.05


def _truth(normal, velocity, contact=True):
    from stepclimb_ros.sim.world import TrueMotion

    one = np.zeros((1, 3))
    return TrueMotion(
        np.zeros(2),
        np.zeros(2),
        0.0,
        np.array([velocity]),
        one,
        one,
        np.array([normal]),
        np.array([contact]),
        np.zeros(1),
        np.zeros(1),
    )


def test_over_a_convex_edge_or_in_the_air_the_oracle_gives_nothing() -> None:
    """A normal leaning forward (wheel 4 rolling off an edge), level, or no contact: the
    controller keeps its estimate; at a wall wheel 4 goes up at V0, on a rising slope along it."""
    from stepclimb_ros.sim.oracle import oracle_body_velocity

    assert oracle_body_velocity(_truth((0.6, 0.8, 0.0), (0.2, -0.1, 0.05)), 0, V0, OracleVelocity.GROUND) is None
    assert (
        oracle_body_velocity(_truth((0.0, 0.0, 0.0), (0.2, -0.1, 0.0), contact=False), 0, V0, OracleVelocity.GROUND)
        is None
    )
    up_the_wall = oracle_body_velocity(_truth((-1.0, 0.0, 0.0), (0.0, 0.0, 0.0)), 0, V0, OracleVelocity.GROUND)
    assert up_the_wall == pytest.approx([0.0, V0, 0.0])  # stalled at a wall: up it, at V0
    assert oracle_body_velocity(
        _truth((-0.6, 0.8, 0.0), (0.0, 0.0, 0.0)), 0, V0, OracleVelocity.GROUND
    ) == pytest.approx([0.8 * V0, 0.6 * V0, 0.0])
    assert oracle_body_velocity(_truth((0.0, 1.0, 0.0), (0.25, 0.0, 0.0)), 0, V0, OracleVelocity.GROUND) is None
    assert oracle_body_velocity(
        _truth((0.6, 0.8, 0.0), (0.2, -0.1, 0.05)), 0, V0, OracleVelocity.TRUE
    ) == pytest.approx([0.2, -0.1, 0.05])


def test_the_oracle_descends_a_step(vehicle) -> None:
    """Draw 1 down a 0.065 m step: with the ground's direction given on the flat and at the edge,
    the back, pitching off the edge, was driven 40 degrees nose-down and never finished; with the
    estimate there it descends."""
    from stepclimb_ros.sim.study import Arm, ensemble_draws, run_arm

    result = run_arm(
        vehicle, SimulationConfig(steps=(Step(0.3, -0.065),)), Arm.ORACLE, ensemble_draws(0, 2, len(vehicle.wheels))[1]
    )
    assert result.climbed and not result.chassis_contact
