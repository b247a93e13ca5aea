"""Eqs. (1)-(12) as rigid-body motion: checked against numerical differentiation of the wheel positions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stepclimb_ros.core.errors import CommandError, JointInputError
from stepclimb_ros.core.kinematics import BodyTwist, JointVector, KinematicModel
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.vehicle import Vehicle

angles_st = st.lists(st.floats(-0.8, 0.8), min_size=4, max_size=4)
rates_st = st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4)


def _vehicle_with_roll_offset(params_path, b: float) -> Vehicle:
    parameters = load_params_file(params_path)
    parameters["vehicle.front.roll_axis_height"] = b  # the root link (the back) turns about wheel 4: its b is 0
    return Vehicle.from_parameters(parameters)


@settings(max_examples=200, deadline=None)
@given(angles=angles_st, rates=rates_st, vx=st.floats(-1, 1), vy=st.floats(-1, 1), wz=st.floats(-2, 2))
def test_velocity_is_the_time_derivative_of_position(params_path, angles, rates, vx, vy, wz) -> None:
    """v_i = V + Omega × p_i + d p_i / dt: the truth that Eq. (1) states, for every wheel."""
    model = KinematicModel(_vehicle_with_roll_offset(params_path, 0.03))
    twist = BodyTwist(vx, vy, wz)
    angles_a, rates_a = np.array(angles), np.array(rates)
    step = 1e-6
    derivative = (
        model.wheel_positions(angles_a + step * rates_a) - model.wheel_positions(angles_a - step * rates_a)
    ) / (2 * step)
    positions = model.wheel_positions(angles_a)
    expected = twist.linear + np.cross(twist.angular, positions) + derivative
    motion = model.wheel_motion(twist.linear, twist.angular, angles_a, rates_a)
    np.testing.assert_allclose(motion.velocity, expected, atol=1e-7)


def _rotation(theta: float, gamma: float) -> np.ndarray:
    ct, st_, cg, sg = math.cos(theta), math.sin(theta), math.cos(gamma), math.sin(gamma)
    return np.array([[ct, -st_, 0], [st_, ct, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, cg, -sg], [0, sg, cg]])


def _orientations(angles) -> dict[str, np.ndarray]:
    """The tree written out: the back's attitude in frame {4}, the front link's composed onto it."""
    back = _rotation(angles[2], angles[3])  # rear_pitch, rear_roll: tilt sensors
    return {"rear": back, "front": back @ _rotation(angles[0], angles[1])}


@settings(max_examples=100, deadline=None)
@given(angles=angles_st, rates=rates_st)
def test_rotation_vector_is_the_carrier_angular_velocity(vehicle, angles, rates) -> None:
    """sigma from the composed rotation: [sigma]x = dA/dt A^T, A_back = Rz(theta2) Rx(gamma2) and
    A_front = A_back Rz(theta1) Rx(gamma1); the body wheels turn with the back."""
    model = KinematicModel(vehicle)
    motion = model.wheel_motion(np.zeros(3), np.zeros(3), np.array(angles), np.array(rates))
    step = 1e-6
    plus = _orientations(np.array(angles) + step * np.array(rates))
    minus = _orientations(np.array(angles) - step * np.array(rates))
    now = _orientations(np.array(angles))
    index = {name: i for i, name in enumerate(vehicle.wheel_names)}
    for link, wheels in (
        ("front", ("wheel_5", "wheel_7")),
        ("rear", ("wheel_1", "wheel_2", "wheel_3", "wheel_4", "wheel_6")),
    ):
        skew = (plus[link] - minus[link]) / (2 * step) @ now[link].T
        expected = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
        for wheel in wheels:
            np.testing.assert_allclose(motion.rotation[index[wheel]], expected, atol=1e-7)
            axle = now[link] @ np.cross([0.0, 1.0, 0.0], vehicle.wheel(wheel).drive_direction)
            np.testing.assert_allclose(motion.axle[index[wheel]], axle, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(angles=angles_st)
def test_positions_compose_the_tree(vehicle, angles) -> None:
    """Front wheels at A_back (J + A_rel (p - J)) with b = 0; body and rear wheels at A_back p."""
    positions = KinematicModel(vehicle).wheel_positions(np.array(angles))
    orientations = _orientations(np.array(angles))
    joint = np.array(vehicle.link("front").joint_position)
    for i, wheel in enumerate(vehicle.wheels):
        p = np.array(wheel.position)
        back = orientations["rear"]
        expected = back @ (joint + _rotation(angles[0], angles[1]) @ (p - joint)) if wheel.link == "front" else back @ p
        np.testing.assert_allclose(positions[i], expected, atol=1e-12)


def test_eq1_chain_body_wheels_move_with_the_back(vehicle) -> None:
    """Eq. (1) on the back: v_6 = v_4 + sigma_4 × P_6^4, sigma_4 = Omega plus the back's tilt rate."""
    model = KinematicModel(vehicle)
    twist = BodyTwist(0.2, 0.1, 0.5)
    angles, rates = np.array([0.1, 0.0, 0.2, -0.1]), np.array([0.4, -0.2, 0.1, 0.3])
    motion = model.wheel_motion(twist.linear, twist.angular, angles, rates)
    positions = model.wheel_positions(angles)
    index = vehicle.wheel_names.index
    sigma_4 = motion.rotation[index("wheel_4")]
    assert sigma_4[2] == pytest.approx(0.1)  # theta2_dot: wheel 4 turns with the back (Eq. 2's sigma_z)
    for name in ("wheel_2", "wheel_6", "wheel_1", "wheel_3"):
        p = positions[index(name)]
        np.testing.assert_allclose(
            motion.velocity[index(name)], motion.velocity[index("wheel_4")] + np.cross(sigma_4, p), atol=1e-15
        )
        np.testing.assert_allclose(motion.rotation[index(name)], sigma_4)
    np.testing.assert_allclose(motion.velocity[index("wheel_4")], twist.linear)


def test_rest_configuration_positions_are_the_description(vehicle) -> None:
    model = KinematicModel(vehicle)
    np.testing.assert_allclose(model.wheel_positions(np.zeros(4)), vehicle.rest_positions(), atol=1e-15)


def test_pitching_the_front_link_lifts_the_front_wheels(vehicle) -> None:
    model = KinematicModel(vehicle)
    theta = math.asin(0.065 / 0.195)  # the front row on top of the paper's 0.065 m step
    positions = model.wheel_positions(np.array([theta, 0.0, 0.0, 0.0]))
    for name in ("wheel_5", "wheel_7"):
        assert positions[vehicle.wheel_names.index(name)][1] == pytest.approx(0.065)


def test_body_twist_maps_rep103_into_frame_4() -> None:
    twist = BodyTwist(0.3, 0.2, 0.5)
    np.testing.assert_allclose(twist.linear, [0.3, 0.0, -0.2])  # left (REP-103 +y) is -z in {4}
    np.testing.assert_allclose(twist.angular, [0.0, 0.5, 0.0])  # yaw about up, y in {4}


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), "fast"])
def test_non_finite_twist_is_refused(bad) -> None:
    with pytest.raises(CommandError, match="body twist vx"):
        BodyTwist(bad)


def test_joint_vector_names_the_bad_joint(vehicle) -> None:
    joints = JointVector(vehicle)
    angles, rates = joints.from_mapping({"front_pitch": 0.2}, {"rear_roll": -0.1})
    assert angles.tolist() == [0.2, 0.0, 0.0, 0.0] and rates.tolist() == [0.0, 0.0, 0.0, -0.1]
    with pytest.raises(JointInputError, match="unknown joint 'front_yaw'"):
        joints.from_mapping({"front_yaw": 0.1}, {})
    with pytest.raises(JointInputError, match="joint 'front_pitch' rate = nan"):
        joints.from_mapping({}, {"front_pitch": float("nan")})
