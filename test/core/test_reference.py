"""Eqs. (13)-(18), the fixed baseline and the holonomic generalisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from stepclimb_ros.core.errors import ControlConfigError, JointInputError
from stepclimb_ros.core.kinematics import BodyTwist
from stepclimb_ros.core.reference import BodyVelocity, Mode, ReferenceGenerator

V0 = 0.25
R = 0.066
FORWARD = ["wheel_1", "wheel_3", "wheel_4", "wheel_5", "wheel_7"]
SIDEWAYS = ["wheel_2", "wheel_6"]


@pytest.fixture(scope="module")
def generator(vehicle):
    return ReferenceGenerator(vehicle)


def index(generator, names):
    return [generator.vehicle.wheel_names.index(n) for n in names]


def limits_strategy(vehicle, roll: bool = True):
    """Joint angles within the limits; ``roll=False`` keeps both links unrolled, where Eqs. (16)-(17)
    hold literally (a rolled carrier tilts the wheel's axle, which the printed equations ignore)."""
    return st.tuples(
        *[st.floats(j.lower, j.upper) if roll or not j.name.endswith("roll") else st.just(0.0) for j in vehicle.joints]
    )


def test_flat_ground_rest_links_is_the_plain_kinematic_reference(generator) -> None:
    result = generator.compute(BodyTwist(V0), np.zeros(4), np.zeros(4))
    assert result.c == 1.0
    np.testing.assert_allclose(result.omega[index(generator, FORWARD)], V0 / R)
    np.testing.assert_allclose(result.omega[index(generator, SIDEWAYS)], 0.0, atol=1e-15)
    np.testing.assert_allclose(result.alpha, 0.0, atol=1e-15)
    fixed = generator.compute(BodyTwist(V0), np.zeros(4), np.zeros(4), Mode.FIXED)
    np.testing.assert_allclose(result.omega, fixed.omega, atol=1e-15)


def test_eq14_eq15_the_fastest_wheel_sets_c(generator) -> None:
    """A rising front link makes wheels 5 and 7 faster than V0: c = |V0| / |v_7| and no scaled
    wheel is faster than |V0|."""
    angles, rates = np.array([0.2, 0.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0, 0.0])
    result = generator.compute(BodyTwist(V0), angles, rates)
    speeds = np.linalg.norm(result.velocity, axis=1)
    c_i = np.where(speeds > V0, V0 / speeds, 1.0)  # Eq. (14)
    assert result.c == pytest.approx(c_i.min()) and result.c < 1.0
    np.testing.assert_allclose(result.scaled_velocity, result.c * result.velocity)  # Eq. (15)
    assert np.linalg.norm(result.scaled_velocity, axis=1).max() == pytest.approx(V0)


@settings(max_examples=200, deadline=None)
@given(data=st.data(), v0=st.floats(-1.0, 1.0).filter(lambda v: abs(v) > 1e-3))
def test_eq16_to_eq18_forward_command(generator, data, v0) -> None:
    """For the forward wheels on unrolled links: Eq. (18) zeroes the rotated y component and Eq. (17)
    is the x one plus sigma_z, recomputed here literally from the published form."""
    angles = np.array(data.draw(limits_strategy(generator.vehicle, roll=False)))
    rates = np.array(data.draw(st.tuples(*[st.floats(-2, 2)] * 4)))
    result = generator.compute(BodyTwist(v0), angles, rates)
    motion = generator.model.wheel_motion(np.array([v0, 0, 0]), np.zeros(3), angles, rates)
    for i in index(generator, FORWARD):
        vx, vy, _ = result.scaled_velocity[i]
        a = result.alpha[i]
        assert math.sin(a) * vx + math.cos(a) * vy == pytest.approx(0.0, abs=1e-12)  # Eq. (18)
        rotated = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]) @ [vx, vy]  # Eq. (16)
        assert rotated[1] == pytest.approx(0.0, abs=1e-12)
        expected = (math.cos(a) * vx - math.sin(a) * vy) / R + motion.rotation[i][2]  # Eq. (17)
        assert result.omega[i] == pytest.approx(expected, abs=1e-12)
        # The wheel turns the way it travels along the command; a wheel that rises while it moves
        # back more slowly than it rises climbs a wall ahead of it (a slope up to 3 pi / 4).
        along = vx * math.copysign(1.0, v0)
        travels_forward = along + max(vy, 0.0) >= 0.0
        assert abs(a) <= (3 * math.pi / 4 if vy > 0 else math.pi / 2) + 1e-12
        turning = result.omega[i] - motion.rotation[i][2]
        assert (
            math.copysign(1.0, turning) == (1.0 if travels_forward else -1.0) * math.copysign(1.0, v0)
            or abs(turning) < 1e-12
        )


def test_fixed_mode_ignores_the_configuration(generator) -> None:
    angles, rates = np.array([0.4, 0.1, -0.2, 0.05]), np.array([1.0, 0.3, -0.5, 0.1])
    result = generator.compute(BodyTwist(V0), angles, rates, Mode.FIXED)
    np.testing.assert_allclose(result.omega[index(generator, FORWARD)], V0 / R)
    assert result.c == 1.0 and result.mode is Mode.FIXED
    configured = generator.compute(BodyTwist(V0), angles, rates, Mode.CONFIGURATION)
    assert not np.allclose(configured.omega, result.omega)


def test_sideways_command_drives_the_side_wheels(generator) -> None:
    result = generator.compute(BodyTwist(0.0, 0.2), np.zeros(4), np.zeros(4))
    np.testing.assert_allclose(result.omega[index(generator, SIDEWAYS)], 0.2 / R)
    np.testing.assert_allclose(result.omega[index(generator, FORWARD)], 0.0, atol=1e-15)


def test_yaw_command_turns_right_wheels_forward(generator) -> None:
    wz = 0.5
    result = generator.compute(BodyTwist(0.0, 0.0, wz), np.zeros(4), np.zeros(4))
    for name in ("wheel_3", "wheel_7"):  # right side, z = +0.15
        assert result.omega[generator.vehicle.wheel_names.index(name)] == pytest.approx(wz * 0.15 / R)
    for name in ("wheel_1", "wheel_5"):
        assert result.omega[generator.vehicle.wheel_names.index(name)] == pytest.approx(-wz * 0.15 / R)
    assert result.omega[generator.vehicle.wheel_names.index("wheel_4")] == pytest.approx(0.0, abs=1e-15)


def test_zero_command_gives_zero_references_even_with_joint_rates(generator) -> None:
    result = generator.compute(BodyTwist(0.0), np.array([0.3, 0, 0, 0]), np.array([0.5, 0.2, 0.1, 0.0]))
    assert result.c == 1.0
    np.testing.assert_array_equal(result.omega, 0.0)


@settings(max_examples=200, deadline=None)
@given(data=st.data(), v0=st.floats(0.01, 1.0))
def test_twist_generalisation_reduces_to_eqs_13_18_for_a_forward_command(generator, data, v0) -> None:
    """The published derivation, written out literally with V0 (Eq. 13) on unrolled links: identical
    to the generalised code."""
    angles = np.array(data.draw(limits_strategy(generator.vehicle, roll=False)))
    rates = np.array(data.draw(st.tuples(*[st.floats(-2, 2)] * 4)))
    result = generator.compute(BodyTwist(v0, 0.0, 0.0), angles, rates, body_velocity=BodyVelocity.EQ13)
    motion = generator.model.wheel_motion(np.array([v0, 0.0, 0.0]), np.zeros(3), angles, rates)  # Eq. (13)
    speeds = np.linalg.norm(motion.velocity, axis=1)
    c = min(1.0 if s <= v0 else v0 / s for s in speeds)  # Eq. (14), c = min c_i
    out = c * motion.velocity  # Eq. (15)
    for i in index(generator, FORWARD):
        alpha = math.atan2(-out[i][1], out[i][0])  # Eq. (18), forward travel
        omega = (math.cos(alpha) * out[i][0] - math.sin(alpha) * out[i][1]) / R + motion.rotation[i][2]  # Eq. (17)
        if out[i][0] > 0:
            assert result.alpha[i] == pytest.approx(alpha, abs=1e-12)
            assert result.omega[i] == pytest.approx(omega, abs=1e-12)
    assert result.c == pytest.approx(c, abs=1e-15)


twist_st = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-2, 2)).filter(lambda t: max(map(abs, t)) > 1e-3)


@settings(max_examples=300, deadline=None)
@given(data=st.data(), twist=twist_st)
def test_properties_over_configurations_and_commands(generator, data, twist) -> None:
    angles = np.array(data.draw(limits_strategy(generator.vehicle)))
    rates = np.array(data.draw(st.tuples(*[st.floats(-3, 3)] * 4)))
    command = BodyTwist(*twist)
    result = generator.compute(command, angles, rates)
    assert np.isfinite(result.omega).all() and np.isfinite(result.alpha).all()
    assert 0.0 < result.c <= 1.0
    bound = np.linalg.norm(generator.nominal_velocity(command), axis=1).max()
    assert np.linalg.norm(result.scaled_velocity, axis=1).max() <= bound * (1 + 1e-12)


@settings(max_examples=200, deadline=None)
@given(data=st.data(), v0=st.floats(0.05, 1.0))
def test_forward_command_no_wheel_faster_than_v0_and_continuous_in_rates(generator, data, v0) -> None:
    angles = np.array(data.draw(limits_strategy(generator.vehicle)))
    rates = np.array(data.draw(st.tuples(*[st.floats(-3, 3)] * 4)))
    result = generator.compute(BodyTwist(v0), angles, rates)
    assert np.linalg.norm(result.scaled_velocity, axis=1).max() <= v0 * (1 + 1e-12)
    # Continuity: a small change of the rates moves omega by a proportionally small amount, except
    # where a wheel's drive speed crosses zero (there the wheel reverses, by construction).
    drive = result.scaled_velocity[:, 0]
    assume(np.abs(drive[index(generator, FORWARD)]).min() > 1e-3)
    # Nor where a wheel's rim runs nearly across its motion (its axle near the estimated ground's
    # normal): the drive divides by |t|^2 (t = e x n, the rim's direction), and the reference grows
    # without bound. Hypothesis found one,
    # the back pitched 1.08 rad and rolled 0.30: wheel 2 at -105 rad/s for V0 / r = 4.1, moved
    # 1.05e-3 rad/s by a 1e-6 rad/s nudge.
    assume(np.abs(result.omega_unscaled).max() < 20.0 * v0 / generator.vehicle.wheel_radius)
    delta = np.array(data.draw(st.tuples(*[st.floats(-1e-6, 1e-6)] * 4)))
    nudged = generator.compute(BodyTwist(v0), angles, rates + delta)
    assert np.abs(nudged.omega - result.omega).max() <= 1e3 * max(np.abs(delta).max(), 1e-12)


@pytest.mark.parametrize(
    ("angles", "rates", "message"),
    [
        ([0.1, float("nan"), 0, 0], [0, 0, 0, 0], "front_roll': nan"),
        ([0, 0, 0, 0], [0, 0, float("inf"), 0], "rear_pitch': inf"),
        ([0, 0, 0], [0, 0, 0, 0], "expected 4 joint angles"),
    ],
)
def test_bad_joint_input_never_becomes_a_reference(generator, angles, rates, message) -> None:
    with pytest.raises(JointInputError, match=message):
        generator.compute(BodyTwist(V0), angles, rates)
    with pytest.raises(JointInputError, match=message):
        generator.unit_motion(angles, rates, range(7))


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_unit_motion_is_the_reference_at_1_m_s_to_the_bit(generator, data) -> None:
    """The odometry's shortcut: the same velocities, sigma terms and direction as a whole
    configuration update for a 1 m/s forward command, bit for bit, over the joints' whole range."""
    angles = list(data.draw(limits_strategy(generator.vehicle)))
    rates = data.draw(st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4))
    wheels = list(range(len(generator.vehicle.wheels)))
    direction, rows = generator.unit_motion(angles, rates, wheels)
    whole = generator.compute(BodyTwist(1.0), angles, rates)
    assert direction == whole.body_velocity
    assert rows == [(vx, vy, vz, sigma) for vx, vy, vz, _, _, sigma in whole.rows]


def test_a_level_front_link_on_a_pitching_back_moves_with_its_joint_point(generator) -> None:
    """The back pitches up at 0.5 rad/s and the front link pitches down relative to it as fast:
    the front link stays level in the world, so wheels 5 and 7 translate with their joint point and
    get no sigma term (frame {4} is ground-aligned; the front link hangs from the back)."""
    angles, rates = np.array([-0.3, 0.0, 0.3, 0.0]), np.array([-0.5, 0.0, 0.5, 0.0])
    vehicle = generator.vehicle
    joint = np.array(vehicle.link("front").joint_position)
    for method in BodyVelocity:
        result = generator.compute(BodyTwist(V0), angles, rates, body_velocity=method)
        motion = generator.model.wheel_motion(np.array(result.body_velocity), np.zeros(3), angles, rates)
        back_sigma = motion.rotation[vehicle.wheel_names.index("wheel_4")]
        attitude = np.array(
            [[math.cos(0.3), -math.sin(0.3), 0.0], [math.sin(0.3), math.cos(0.3), 0.0], [0.0, 0.0, 1.0]]
        )
        joint_velocity = np.array(result.body_velocity) + np.cross(back_sigma, attitude @ joint)
        for name in ("wheel_5", "wheel_7"):
            i = vehicle.wheel_names.index(name)
            np.testing.assert_allclose(motion.rotation[i], 0.0, atol=1e-15)
            np.testing.assert_allclose(result.velocity[i], joint_velocity, atol=1e-15)
            assert result.omega_unscaled[i] == pytest.approx(
                math.copysign(np.linalg.norm(joint_velocity[:2]), joint_velocity[0]) / R
            )


def test_row_median_finds_wheel_4_climbing_while_the_other_rows_roll_flat(generator) -> None:
    """Wheel 4 climbs at (V0, w) while the front and rear rows stay on their flats (the middle row
    at the wall): Eq. (13) says wheel 4 moves horizontally, the row median finds its direction and
    the references then equal the rows' true rolling rates."""
    vehicle = generator.vehicle
    w, theta2, theta1 = 0.2, 0.15, -0.1
    # Rear row horizontal: w + theta2_dot * p_x(rear) = 0, with p_x = -0.215 cos(theta2).
    theta2_dot = w / (0.215 * math.cos(theta2))
    # Front row horizontal: solve the front pitch rate by linearity in it.
    angles = np.array([theta1, 0.0, theta2, 0.0])

    def front_vy(theta1_dot: float) -> float:
        motion = generator.model.wheel_motion(
            np.array([V0, w, 0.0]), np.zeros(3), angles, np.array([theta1_dot, 0.0, theta2_dot, 0.0])
        )
        return float(motion.velocity[vehicle.wheel_names.index("wheel_5")][1])

    theta1_dot = -front_vy(0.0) / (front_vy(1.0) - front_vy(0.0))
    rates = np.array([theta1_dot, 0.0, theta2_dot, 0.0])
    estimated = generator.compute(BodyTwist(V0), angles, rates, body_velocity=BodyVelocity.ROW_MEDIAN)
    direction = np.array(estimated.body_velocity) / np.linalg.norm(estimated.body_velocity)
    np.testing.assert_allclose(direction, np.array([V0, w, 0.0]) / math.hypot(V0, w), atol=1e-12)
    assert np.linalg.norm(estimated.body_velocity) == pytest.approx(V0)
    paper = generator.compute(BodyTwist(V0), angles, rates, body_velocity=BodyVelocity.EQ13)
    assert paper.body_velocity == (V0, 0.0, 0.0)
    true = generator.compute(BodyTwist(V0), angles, rates, reference_velocity=[V0, w, 0.0])
    for name in ("wheel_1", "wheel_3", "wheel_5", "wheel_7"):  # rolling on the flat at their horizontal speed
        i = vehicle.wheel_names.index(name)
        motion = generator.model.wheel_motion(np.array([V0, w, 0.0]), np.zeros(3), angles, rates)
        assert motion.velocity[i][1] == pytest.approx(0.0, abs=1e-12)
        assert true.omega_unscaled[i] == pytest.approx(motion.velocity[i][0] / R + motion.rotation[i][2], abs=1e-12)
    assert (
        abs(
            paper.omega_unscaled[vehicle.wheel_names.index("wheel_5")]
            - true.omega_unscaled[vehicle.wheel_names.index("wheel_5")]
        )
        > 0.5
    )


def test_row_median_is_eq13_at_rest_links(generator) -> None:
    result = generator.compute(BodyTwist(V0, 0.1, 0.3), np.array([0.2, 0.1, -0.1, 0.05]), np.zeros(4))
    assert result.body_velocity == pytest.approx((V0, 0.0, -0.1))


def test_body_velocity_parse_names_the_value() -> None:
    assert BodyVelocity.parse("eq13") is BodyVelocity.EQ13
    with pytest.raises(ControlConfigError, match="body_velocity = 'guess'"):
        BodyVelocity.parse("guess")


def test_mode_parse_names_the_value() -> None:
    assert Mode.parse("fixed") is Mode.FIXED
    with pytest.raises(ControlConfigError, match="mode = 'fast'"):
        Mode.parse("fast")
