"""The MuJoCo model against the vehicle description, at rest, and the friction emulation."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from stepclimb_ros.core.errors import SimulationConfigError
from stepclimb_ros.core.kinematics import KinematicModel
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.sim.config import SimulationConfig, Step
from stepclimb_ros.sim.model import WORLD_FROM_4, build_mjcf
from stepclimb_ros.sim.world import World

FLAT = SimulationConfig(steps=(Step(0.3, 0.0),))


def test_masses_and_dimensions_match_the_description(vehicle) -> None:
    world = World(vehicle, FLAT)
    assert world.total_mass() == pytest.approx(
        vehicle.body_mass + sum(link.mass for link in vehicle.links)
    )  # 21.6 kg, Table 1
    model = world.model
    for wheel in vehicle.wheels:
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, wheel.name)
        assert model.geom_size[geom][0] == vehicle.wheel_radius
        assert model.body_mass[model.geom_bodyid[geom]] == pytest.approx(vehicle.wheel_mass)
    front = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "front")
    assert model.body_mass[front] == pytest.approx(7.8 - 2 * vehicle.wheel_mass)
    # The back (body + rear link) weighs Table 1's 13.8 kg with its five wheels.
    assert world.total_mass() - 7.8 == pytest.approx(13.8)


@pytest.mark.parametrize("angles", [(0.3, 0.0), (0.0, 0.2), (0.3, 0.2), (-0.2, -0.1)])
def test_wheel_positions_follow_the_core_kinematics(vehicle, angles) -> None:
    """Front link deflected in the simulator and in the core: the same wheel positions in frame {4}."""
    world = World(vehicle, FLAT)
    data = world.data
    for name, angle in zip(("front_pitch", "front_roll"), angles):
        data.qpos[world._joint_qpos[name]] = angle
    mujoco.mj_forward(world.model, data)
    body = world._body
    rotation, origin = data.xmat[body].reshape(3, 3), data.xpos[body]
    simulated = np.array([WORLD_FROM_4.T @ (rotation.T @ (data.xpos[b] - origin)) for b in world._wheel_bodies])
    expected = KinematicModel(vehicle).wheel_positions([angles[0], angles[1], 0.0, 0.0])
    assert np.abs(simulated - expected).max() < 1e-9
    assert world.joint_angles()["front_pitch"] == pytest.approx(angles[0])


def test_at_rest_on_flat_ground(vehicle) -> None:
    world = World(vehicle, FLAT)
    for _ in range(1000):
        world.step(np.zeros(len(vehicle.wheels)))
    state = world.wheel_state()
    assert all(abs(a) < 1e-3 for a in world.joint_angles().values())
    assert np.abs(state.speed).max() < 0.01
    assert state.in_contact.all() and not state.slipping.any()
    position, pitch = world.body_pose()
    assert position[2] == pytest.approx(vehicle.wheel_radius, abs=1e-3)
    assert abs(pitch) < 1e-3


def test_a_slipping_wheel_switches_to_dynamic_friction(vehicle) -> None:
    world = World(vehicle, FLAT.replace(floor_friction=0.3, dynamic_friction_ratio=0.25 / 0.3))
    index = vehicle.wheel_names.index("wheel_4")
    torques = np.zeros(len(vehicle.wheels))
    torques[index] = 3.0  # beyond what 0.3 of its load holds
    slipping = 0
    own = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_PAIR, "wheel_4:floor")
    other = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_PAIR, "wheel_1:floor")
    for _ in range(300):
        was_slipping = world.wheel_state().slipping[index]
        world.step(torques)
        expected = 0.25 if was_slipping else 0.3
        assert world.model.pair_friction[own, 0] == pytest.approx(expected)
        slipping += was_slipping
    assert 10 < slipping < 300  # both branches of the rule were taken
    assert world.model.pair_friction[other, 0] == pytest.approx(0.3)  # a rolling wheel keeps the static value


def test_steps_and_friction_come_from_the_params_file(params_path) -> None:
    parameters = load_params_file(params_path)
    config = SimulationConfig.from_parameters(parameters)
    assert config.steps == (Step(0.3, 0.065),)
    staircase = SimulationConfig.from_parameters(
        {**parameters, "simulation.step_heights": [0.05, 0.05], "simulation.step_distances": [0.3, 0.6]}
    )
    assert staircase.total_height == pytest.approx(0.10)


def test_mjcf_has_explicit_pairs_with_separate_step_friction(vehicle) -> None:
    text = build_mjcf(vehicle, SimulationConfig(floor_friction=0.5, step_friction=0.9))
    assert 'name="wheel_4:floor" geom1="wheel_4" geom2="floor" condim="3" friction="0.5 0.5' in text
    assert 'name="wheel_4:step_1" geom1="wheel_4" geom2="step_1" condim="3" friction="0.9 0.9' in text
    assert 'solref="0.004 1"/>' in text  # contact_time_constant and contact_damping_ratio
    assert 'solref="0.01 0.8"/>' in build_mjcf(
        vehicle, SimulationConfig(contact_time_constant=0.01, contact_damping_ratio=0.8)
    )


def test_a_profile_sets_its_settings_over_the_params_files() -> None:
    from stepclimb_ros.sim.config import DEFAULT_PROFILE, PROFILES, with_profile

    base = SimulationConfig(floor_friction=0.7)
    assert with_profile(base, DEFAULT_PROFILE) == base  # the default profile is the params file as it is
    for name, profile in PROFILES.items():
        configured = with_profile(base, name)
        assert all(getattr(configured, key) == value for key, value in profile.settings.items())
    with pytest.raises(SimulationConfigError, match=r"profile 'moon': expected one of \['nominal'"):
        with_profile(base, "moon")


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"floor_friction": -0.1}, "simulation.floor_friction = -0.1"),
        ({"timestep": 0.05}, "simulation.timestep = 0.05"),
        ({"dynamic_friction_ratio": 1.5}, "simulation.dynamic_friction_ratio = 1.5"),
        ({"steps": (Step(0.3, 0.9),)}, r"simulation.step_heights\[0\] = 0.9"),
        ({"motor_inertia": math.nan}, "simulation.motor_inertia = nan"),
        ({"contact_time_constant": 0.001}, r"simulation.contact_time_constant = 0.001: at least two time steps"),
        ({"contact_damping_ratio": 0.0}, "simulation.contact_damping_ratio = 0.0"),
    ],
)
def test_bad_settings_are_named(changes, message) -> None:
    with pytest.raises(SimulationConfigError, match=message):
        SimulationConfig(**changes)


def test_bad_params_file_entries_are_named(params_path) -> None:
    parameters = load_params_file(params_path)
    with pytest.raises(SimulationConfigError, match="need one distance per height"):
        SimulationConfig.from_parameters({**parameters, "simulation.step_heights": [0.05, 0.05]})
    with pytest.raises(SimulationConfigError, match="simulation.seed = 'x'"):
        SimulationConfig.from_parameters({**parameters, "simulation.seed": "x"})


def test_a_wheel_on_a_step_edge_gets_the_edge_friction(vehicle) -> None:
    """Driven into a 0.065 m step: while a front wheel's contact with the step leans from vertical
    (the corner) its pair gets ``edge_friction``; on the flat it has the floor's coefficient."""
    config = SimulationConfig(steps=(Step(0.1, 0.065),), floor_friction=0.3, step_friction=0.3, edge_friction=4.0)
    world = World(vehicle, config)
    forward = np.array([1.5 if w.drive_direction[0] > 0.5 else 0.0 for w in vehicle.wheels])
    index = vehicle.wheel_names.index("wheel_5")
    pair = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_PAIR, "wheel_5:step_1")
    floor = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_PAIR, "wheel_5:floor")
    on_edge = []
    for _ in range(1500):
        leaning = bool(world.true_motion().in_contact[index]) and abs(world.true_motion().normal[index][1]) < math.cos(
            math.radians(20.0)
        )
        world.step(forward)
        if leaning:
            on_edge.append(float(world.model.pair_friction[pair, 0]))
        assert world.model.pair_friction[floor, 0] in (pytest.approx(0.3), pytest.approx(0.25))
    ratio = config.dynamic_friction_ratio
    assert on_edge and all(value in (pytest.approx(4.0), pytest.approx(4.0 * ratio)) for value in on_edge)
    assert SimulationConfig(step_friction=0.7).edge_static == 0.7  # without edge_friction: as the step


def test_a_step_down_starts_on_a_platform(vehicle) -> None:
    config = SimulationConfig(steps=(Step(0.3, -0.05), Step(0.4, -0.03)))
    assert config.start_height == pytest.approx(0.08)
    world = World(vehicle, config)
    for _ in range(300):
        world.step(np.zeros(len(vehicle.wheels)))
    assert world.wheel_centres()[:, 2] == pytest.approx(0.08 + vehicle.wheel_radius, abs=2e-3)
    with pytest.raises(SimulationConfigError, match=r"step_heights\[0\] = -0.6"):
        SimulationConfig(steps=(Step(0.3, -0.6),))


def test_an_unknown_simulation_setting_is_refused_by_name() -> None:
    with pytest.raises(SimulationConfigError, match=r"unknown simulation settings \['simulation.torque_limit'\]"):
        SimulationConfig.from_parameters({"simulation.torque_limit": 8.0})


def test_an_inclinometer_reads_gravity_and_the_backs_acceleration(vehicle) -> None:
    """``tilt_bandwidth`` > 0: the tilt joints read the angles of the specific force at the back.
    At rest that is the true attitude; accelerating forward at a, the pitch reads about atan(a / g)
    nose up (an accelerometer cannot tell the two apart), what a real inclinometer does at a wall."""
    world = World(vehicle, SimulationConfig(steps=(Step(0.3, 0.0),), tilt_bandwidth=18.0))
    ideal = World(vehicle, SimulationConfig(steps=(Step(0.3, 0.0),), tilt_bandwidth=0.0))
    for _ in range(400):
        world.step(np.zeros(len(vehicle.wheels)))
        ideal.step(np.zeros(len(vehicle.wheels)))
    pitch_joint = next(j.name for j in vehicle.joints if j.sensor == "tilt" and "pitch" in j.name)
    assert world.sensed_angles()[pitch_joint] == pytest.approx(world.joint_angles()[pitch_joint], abs=1e-3)
    assert ideal.sensed_angles() == ideal.joint_angles()  # without a bandwidth: the true attitude
    forward = np.array([2.0 if w.drive_direction[0] > 0.5 else 0.0 for w in vehicle.wheels])
    speeds = []
    for _ in range(150):
        world.step(forward)
        speeds.append(float(world.body_velocity()[0]))
    acceleration = (speeds[-1] - speeds[-51]) / (50 * world.config.timestep)
    assert acceleration > 0.5  # m/s^2: the reading below is not noise
    error = world.sensed_angles()[pitch_joint] - world.joint_angles()[pitch_joint]
    assert error == pytest.approx(math.atan2(acceleration, 9.81), rel=0.3)
