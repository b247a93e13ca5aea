"""The paper's closed forms for the prototype (Eqs. 7-12) as an oracle for the general model.

Where the printed equations are rigid-body motion the two agree exactly; every place where they
are not is a test below that states the difference and shows, by numerical differentiation of the
wheel positions, that the general model is the one that matches the geometry.

Mapping of the paper's symbols onto the description: R1 = longitudinal offset of the link's axles
from its joint (front +0.195 m; the back tilts about the middle axle, so R1 = -0.215 m in Eqs. 8-9), R2 = lateral
offset of the wheel (wheels 7 and 3 at z = +R2, wheels 5 and 1 at z = -R2), b = roll_axis_height.
Eqs. 7 and 10 are for a level back (theta2 = gamma2 = 0), which is how these tests set it; with the
back tilted the front link's motion composes onto the back's (test_kinematics.py). The back is the
root link and turns about wheel 4's axle, so for Eqs. 8-9 b is 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stepclimb_ros.core.kinematics import KinematicModel
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.vehicle import Vehicle

R2 = 0.15
V0 = 0.25


def eq7(v0, theta, gamma, theta_dot, gamma_dot, r1, r2, b):
    """Eq. (7) (wheel 7) and, with theta2/gamma2, Eq. (9) (wheel 3)."""
    s, c, sg, cg = math.sin(theta), math.cos(theta), math.sin(gamma), math.cos(gamma)
    return np.array(
        [
            v0 + theta_dot * (-r1 * s + r2 * c * sg - b * c * (1 - cg)),
            theta_dot * (r1 * c - r2 * s * sg + b * s * (1 - cg)) - gamma_dot * (r2 * cg - b * sg),
            -gamma_dot * (r2 * c * sg - b * c * (1 - cg)),
        ]
    )


def eq10(v0, theta, gamma, theta_dot, gamma_dot, r1, r2, b):
    """Eq. (10) (wheel 5) and, with theta2/gamma2, Eq. (8) (wheel 1)."""
    s, c, sg, cg = math.sin(theta), math.cos(theta), math.sin(gamma), math.cos(gamma)
    return np.array(
        [
            v0 - theta_dot * (r1 * s + r2 * c * sg - b * c * (1 - cg)),
            theta_dot * (r1 * c + r2 * s * sg - b * s * (1 - cg)) + gamma_dot * (r2 * cg - b * sg),
            gamma_dot * (r2 * c * sg - b * c * (1 - cg)),
        ]
    )


def eq11(theta_dot: float, gamma_dot: float) -> np.ndarray:
    """Eqs. (11)-(12): the link rotation vector as printed."""
    return np.array([gamma_dot, 0.0, theta_dot])


# (wheel, paper formula, link, R1)
WHEELS = [
    ("wheel_7", eq7, "front", 0.195),
    ("wheel_5", eq10, "front", 0.195),
    ("wheel_3", eq7, "rear", -0.215),
    ("wheel_1", eq10, "rear", -0.215),
]


def model_with_b(params_path, b: float, link: str = "front") -> tuple[Vehicle, KinematicModel, float]:
    """The prototype with the front link's roll axis ``b`` above its joint, and the ``b`` that
    holds for ``link``: the back is the root link, which turns about wheel 4's axle, so its b is 0."""
    parameters = load_params_file(params_path)
    parameters["vehicle.front.roll_axis_height"] = b
    vehicle = Vehicle.from_parameters(parameters)
    return vehicle, KinematicModel(vehicle), vehicle.link(link).roll_axis_height


def general(vehicle, model, wheel, link, theta, gamma, theta_dot, gamma_dot):
    angles, rates = np.zeros(4), np.zeros(4)
    pitch = vehicle.joint_names.index(vehicle.link(link).pitch_joint)
    roll = vehicle.joint_names.index(vehicle.link(link).roll_joint)
    angles[pitch], angles[roll], rates[pitch], rates[roll] = theta, gamma, theta_dot, gamma_dot
    motion = model.wheel_motion(np.array([V0, 0, 0]), np.zeros(3), angles, rates)
    i = vehicle.wheel_names.index(wheel)
    return motion.velocity[i], motion.rotation[i], angles, rates


def numerical_velocity(vehicle, model, wheel, angles, rates) -> np.ndarray:
    step = 1e-6
    i = vehicle.wheel_names.index(wheel)
    derivative = (model.wheel_positions(angles + step * rates) - model.wheel_positions(angles - step * rates)) / (
        2 * step
    )
    return np.array([V0, 0, 0]) + derivative[i]


angle = st.floats(-0.8, 0.8)
rate = st.floats(-3.0, 3.0)
roll_offset = st.floats(-0.05, 0.05)


@settings(max_examples=100, deadline=None)
@given(theta=angle, theta_dot=rate, b=roll_offset)
@pytest.mark.parametrize(("wheel", "paper", "link", "r1"), WHEELS)
def test_agree_exactly_without_roll(params_path, wheel, paper, link, r1, theta, theta_dot, b) -> None:
    """gamma = gamma_dot = 0: Eqs. (7)-(10) are exact in every component, for any pitch and b."""
    vehicle, model, b = model_with_b(params_path, b, link)
    ours, sigma, _, _ = general(vehicle, model, wheel, link, theta, 0.0, theta_dot, 0.0)
    np.testing.assert_allclose(ours, paper(V0, theta, 0.0, theta_dot, 0.0, r1, R2, b), atol=1e-12)
    np.testing.assert_allclose(sigma, eq11(theta_dot, 0.0), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(gamma=angle, theta_dot=rate, gamma_dot=rate)
@pytest.mark.parametrize(("wheel", "paper", "link", "r1"), WHEELS)
def test_agree_exactly_at_zero_pitch_with_the_roll_axis_through_the_joint(
    params_path, wheel, paper, link, r1, gamma, theta_dot, gamma_dot
) -> None:
    """theta = 0 and b = 0 (the prototype's description): exact for any roll and any rates."""
    vehicle, model, _ = model_with_b(params_path, 0.0)
    ours, sigma, _, _ = general(vehicle, model, wheel, link, 0.0, gamma, theta_dot, gamma_dot)
    np.testing.assert_allclose(ours, paper(V0, 0.0, gamma, theta_dot, gamma_dot, r1, R2, 0.0), atol=1e-12)
    np.testing.assert_allclose(sigma, eq11(theta_dot, gamma_dot), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(theta=angle, gamma_dot=rate)
def test_difference_eq11_roll_axis_turns_with_the_pitch(vehicle, theta, gamma_dot) -> None:
    """Eqs. (11)-(12) print sigma = (gamma_dot, 0, theta_dot); the roll axis is pitched by theta, so
    sigma = (gamma_dot cos theta, gamma_dot sin theta, theta_dot). The z component, the one Eq. (17)
    uses, is theta_dot in both."""
    model = KinematicModel(vehicle)
    _, sigma, _, _ = general(vehicle, model, "wheel_7", "front", theta, 0.0, 0.7, gamma_dot)
    np.testing.assert_allclose(
        sigma - eq11(0.7, gamma_dot), [gamma_dot * (math.cos(theta) - 1), gamma_dot * math.sin(theta), 0], atol=1e-12
    )
    assert sigma[2] == pytest.approx(eq11(0.7, gamma_dot)[2])


@settings(max_examples=100, deadline=None)
@given(gamma=angle, theta_dot=rate, gamma_dot=rate, b=roll_offset)
@pytest.mark.parametrize(("wheel", "paper", "link", "r1"), [WHEELS[0], WHEELS[2]])
def test_difference_eq7_eq9_z_misses_the_roll_axis_offset(
    params_path, wheel, paper, link, r1, gamma, theta_dot, gamma_dot, b
) -> None:
    """Eqs. (7) and (9) take sigma × P about the pitch joint, but the roll axis lies b above it: at
    theta = 0 x and y agree and z lacks -gamma_dot b. The general model is d/dt of the position."""
    vehicle, model, b = model_with_b(params_path, b, link)
    ours, _, angles, rates = general(vehicle, model, wheel, link, 0.0, gamma, theta_dot, gamma_dot)
    printed = paper(V0, 0.0, gamma, theta_dot, gamma_dot, r1, R2, b)
    np.testing.assert_allclose(ours - printed, [0.0, 0.0, -gamma_dot * b], atol=1e-12)
    np.testing.assert_allclose(ours, numerical_velocity(vehicle, model, wheel, angles, rates), atol=1e-7)


@settings(max_examples=100, deadline=None)
@given(gamma=angle, theta_dot=rate, b=roll_offset)
@pytest.mark.parametrize(("wheel", "paper", "link", "r1"), [WHEELS[1], WHEELS[3]])
def test_difference_eq8_eq10_carry_b_with_the_mirrored_sign(
    params_path, wheel, paper, link, r1, gamma, theta_dot, b
) -> None:
    """Wheels 5 and 1 are the mirror images of 7 and 3 across the centre line; a mirror keeps the
    roll axis height, yet Eqs. (8) and (10) flip the sign of every b term. With b = 0 they agree."""
    vehicle, model, b = model_with_b(params_path, b, link)
    ours, _, angles, rates = general(vehicle, model, wheel, link, 0.0, gamma, theta_dot, 0.0)
    printed = paper(V0, 0.0, gamma, theta_dot, 0.0, r1, R2, b)
    np.testing.assert_allclose(ours[0] - printed[0], -2 * theta_dot * b * (1 - math.cos(gamma)), atol=1e-12)
    np.testing.assert_allclose(ours, numerical_velocity(vehicle, model, wheel, angles, rates), atol=1e-7)


@pytest.mark.parametrize(("wheel", "paper", "link", "r1"), WHEELS)
def test_difference_pitch_and_roll_together_is_first_order_in_the_angles(params_path, wheel, paper, link, r1) -> None:
    """With both joints deflected (b = 0) the printed equations drift from rigid-body motion by an
    amount proportional to the angles (from Eq. 11's unpitched roll axis and the sign of the
    theta-gamma coupling in the y rows), so they are a small-angle form: the ratio stays bounded
    as the angles shrink and the difference vanishes at zero."""
    vehicle, model, _ = model_with_b(params_path, 0.0)
    ratios = []
    for scale in (1e-1, 1e-2, 1e-3, 1e-4):
        ours, _, angles, rates = general(vehicle, model, wheel, link, 0.5 * scale, -0.8 * scale, 1.2, -0.9)
        printed = paper(V0, 0.5 * scale, -0.8 * scale, 1.2, -0.9, r1, R2, 0.0)
        np.testing.assert_allclose(ours, numerical_velocity(vehicle, model, wheel, angles, rates), atol=1e-7)
        ratios.append(float(np.linalg.norm(ours - printed)) / scale)
    assert ratios[0] > 1e-3, "at 0.1 rad the printed equations differ measurably"
    assert max(ratios) < 2.0 * (abs(r1) + R2) * 2.1
    assert ratios[-1] == pytest.approx(ratios[-2], rel=0.05)
