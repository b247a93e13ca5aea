"""Wheel 4's velocity from the encoders (core/odometry.py), and body_velocity: odometry in the controller."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stepclimb_ros.core.errors import JointInputError
from stepclimb_ros.core.kinematics import BodyTwist
from stepclimb_ros.core.odometry import WheelOdometry, rep103
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.reference import BodyVelocity, ReferenceGenerator
from stepclimb_ros.core.reference_control import SETTINGS as CONTROLLER
from stepclimb_ros.core.reference_control import ControllerConfig, ReferenceController
from stepclimb_ros.core.vehicle import Vehicle
from stepclimb_ros.share import default_params_path


@pytest.fixture(scope="module")
def vehicle() -> Vehicle:
    return Vehicle.from_parameters(load_params_file(default_params_path()))


def _climbing_state(vehicle: Vehicle) -> tuple[list[float], list[float]]:
    """A joint state mid-climb: the front link pitched up and rising, the back pitching."""
    angles = {"front_pitch": 0.3, "front_roll": 0.02, "rear_pitch": 0.1, "rear_roll": 0.0}
    rates = {"front_pitch": 0.8, "front_roll": 0.0, "rear_pitch": 0.2, "rear_roll": 0.0}
    return [angles[n] for n in vehicle.joint_names], [rates[n] for n in vehicle.joint_names]


def _encoders(vehicle: Vehicle, speed: float, angles: list[float], rates: list[float]) -> np.ndarray:
    """What the encoders read without slip when wheel 4 moves at ``speed`` along the row median's direction."""
    generator = ReferenceGenerator(vehicle)
    direction = np.array(generator.compute(BodyTwist(1.0), angles, rates).body_velocity)
    return generator.compute(
        BodyTwist(1.0), angles, rates, reference_velocity=(speed * direction).tolist()
    ).omega_unscaled


def test_recovers_the_speed_without_slip(vehicle) -> None:
    angles, rates = _climbing_state(vehicle)
    estimate = WheelOdometry(vehicle).update(0.0, _encoders(vehicle, 0.18, angles, rates).tolist(), angles, rates)
    # Exact but for the rolled links' axles, which are not quite across the motion (0.02 rad: 0.2 %).
    assert estimate.speed == pytest.approx(0.18, rel=5e-3)
    assert float(np.linalg.norm(estimate.velocity)) == pytest.approx(0.18, rel=5e-3)


def test_a_spinning_wheel_does_not_raise_the_speed(vehicle) -> None:
    angles, rates = _climbing_state(vehicle)
    speeds = _encoders(vehicle, 0.1, angles, rates)
    spinning = vehicle.wheel_names.index("wheel_4")
    speeds[spinning] += 10.0  # slips: its contact moves slower than its rim
    estimate = WheelOdometry(vehicle).update(0.0, speeds.tolist(), angles, rates)
    assert estimate.speed == pytest.approx(0.1, rel=5e-3)
    assert estimate.wheel != "wheel_4"


def test_backwards_and_at_rest(vehicle) -> None:
    zeros = [0.0] * len(vehicle.joints)
    odometry = WheelOdometry(vehicle)
    assert odometry.update(0.0, _encoders(vehicle, -0.2, zeros, zeros).tolist(), zeros, zeros).speed == pytest.approx(
        -0.2
    )
    assert odometry.update(0.1, [0.0] * len(vehicle.wheels), zeros, zeros).speed == pytest.approx(0.0)


def test_pose_integrates_along_the_heading(vehicle) -> None:
    zeros = [0.0] * len(vehicle.joints)
    speeds = _encoders(vehicle, 0.2, zeros, zeros).tolist()
    odometry = WheelOdometry(vehicle)
    for i in range(101):  # 1 s at 0.2 m/s, turning at 0.5 rad/s
        estimate = odometry.update(i * 0.01, speeds, zeros, zeros, yaw_rate=0.5)
    assert estimate.yaw == pytest.approx(0.5, abs=1e-9)
    # The arc of radius 0.4 m over 0.5 rad, integrated in 10 ms steps.
    assert estimate.position[0] == pytest.approx(0.4 * math.sin(0.5), abs=2e-3)
    assert estimate.position[1] == pytest.approx(0.4 * (1.0 - math.cos(0.5)), abs=2e-3)
    assert estimate.heading_known
    blind = WheelOdometry(vehicle)
    blind.update(0.0, speeds, zeros, zeros)
    assert not blind.update(0.01, speeds, zeros, zeros).heading_known  # no yaw rate: heading held, and said


def test_bad_wheel_speeds_are_named(vehicle) -> None:
    zeros = [0.0] * len(vehicle.joints)
    with pytest.raises(JointInputError, match="nan"):
        WheelOdometry(vehicle).update(0.0, [math.nan] * len(vehicle.wheels), zeros, zeros)
    with pytest.raises(JointInputError, match="expected 7"):
        WheelOdometry(vehicle).update(0.0, [0.0], zeros, zeros)


def test_rep103_axes() -> None:
    assert rep103((1.0, 2.0, 3.0)) == (1.0, -3.0, 2.0)  # {4}: x forward, y up, z right


@pytest.mark.parametrize(
    ("measured", "expected_speed"),
    [
        ((0.05, 0.0, 0.0), 0.2),
        ((0.01, 0.0, 0.05), 0.2),
        ((0.35, 0.05, 0.0), math.hypot(0.35, 0.05)),
        ((-0.3, 0.0, 0.0), 0.2),
    ],
    ids=[
        "slower: the command's speed",
        "slower and sideways: the estimate's direction",
        "faster: the measurement",
        "reversed: the estimate",
    ],
)
def test_controller_takes_odometry_as_a_lower_bound(vehicle, measured, expected_speed) -> None:
    config = dataclasses.replace(
        ControllerConfig.from_settings(CONTROLLER.defaults()), body_velocity=BodyVelocity.ODOMETRY
    )
    controller = ReferenceController(vehicle, config, now=0.0)
    zeros = [0.0] * len(vehicle.joints)
    for i in range(200):  # ramp to the command first
        now = i * 0.01
        controller.on_command(0.2, 0.0, 0.0, now)
        controller.on_joints(zeros, zeros, now)
        controller.on_body_velocity(list(measured), now)
        output = controller.step(now)
    assert output.applied.vx == pytest.approx(0.2)
    assert float(np.linalg.norm(output.references.body_velocity)) == pytest.approx(expected_speed, abs=1e-9)
    assert output.references.body_velocity[0] > 0.0  # never the measured reversal
    if float(np.linalg.norm(measured)) < 0.2:  # slower: the row median's direction (level joints: forward)
        assert output.references.body_velocity == pytest.approx((0.2, 0.0, 0.0), abs=1e-9)
