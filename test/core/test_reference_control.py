"""Command timeout, limits and the stale-joint policy of the reference node's core."""

from __future__ import annotations

import math

import pytest

from stepclimb_ros.core.errors import CommandError, ControlConfigError
from stepclimb_ros.core.reference import Mode
from stepclimb_ros.core.reference_control import (
    Condition,
    ControllerConfig,
    ReferenceController,
    StalePolicy,
    TwistLimits,
)

CLIMBING = ([0.35, 0.0, 0.0, 0.0], [0.8, 0.0, 0.0, 0.0])


def _controller(vehicle, **changes) -> ReferenceController:
    return ReferenceController(vehicle, ControllerConfig(**changes), now=0.0)


def _run_to(controller: ReferenceController, end: float, joints: bool = True, period: float = 0.01):
    output = None
    t = controller._last_step
    while t < end - 1e-9:
        t += period
        if joints:
            controller.on_joints(*CLIMBING, received=t)
        output = controller.step(t)
    return output


def test_steady_command_gives_the_generator_reference(vehicle) -> None:
    controller = _controller(vehicle)
    controller.on_command(0.25, 0.0, 0.0, received=0.0)
    for k in range(1, 40):
        controller.on_command(0.25, 0.0, 0.0, received=k * 0.01)
        output = _run_to(controller, k * 0.01 + 0.01)
    expected = controller.generator.compute(output.applied, *CLIMBING, Mode.CONFIGURATION)
    assert output.condition is Condition.RUNNING
    assert output.applied.vx == pytest.approx(0.25)
    assert list(output.references.omega) == pytest.approx(list(expected.omega))
    assert output.references.omega_by_name()["wheel_5"] != pytest.approx(
        0.25 / vehicle.wheel_radius
    )  # the configuration counts


def test_acceleration_limit_ramps_the_twist(vehicle) -> None:
    controller = _controller(vehicle, limits=TwistLimits(max_linear_acceleration=1.0))
    controller.on_command(0.25, 0.0, 0.0, received=0.0)
    assert _run_to(controller, 0.1).applied.vx == pytest.approx(0.1)  # 1 m/s^2 for 0.1 s


def test_velocity_limit_clamps(vehicle) -> None:
    controller = _controller(
        vehicle,
        limits=TwistLimits(max_linear=0.3, max_angular=0.5, max_linear_acceleration=50, max_angular_acceleration=50),
    )
    for k in range(20):
        controller.on_command(2.0, -2.0, 3.0, received=k * 0.01)
        output = _run_to(controller, (k + 1) * 0.01)
    assert (output.applied.vx, output.applied.vy, output.applied.wz) == pytest.approx((0.3, -0.3, 0.5))


def test_command_timeout_brings_zero(vehicle) -> None:
    controller = _controller(vehicle, cmd_vel_timeout=0.5)
    controller.on_command(0.25, 0.0, 0.0, received=0.0)
    assert _run_to(controller, 0.45).condition is Condition.RUNNING
    output = _run_to(controller, 0.8)  # timed out at 0.5 s, then 0.25 s of 1 m/s^2 deceleration
    assert output.condition is Condition.COMMAND_TIMEOUT
    assert output.applied.is_zero
    assert not any(output.references.omega)


@pytest.mark.parametrize("bad", [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf)])
def test_non_finite_command_is_rejected_and_named(vehicle, bad) -> None:
    controller = _controller(vehicle)
    controller.on_command(0.2, 0.0, 0.0, received=0.0)
    with pytest.raises(CommandError, match=r"(nan|inf)"):
        controller.on_command(bad[0], bad[1], bad[2], received=0.01)
    assert controller.commands_rejected == 1 and "expected a finite number" in controller.last_rejection
    assert _run_to(controller, 0.3).applied.vx > 0.0  # the previous command still holds


def test_stale_stamped_command_is_rejected(vehicle) -> None:
    controller = _controller(vehicle, cmd_vel_timeout=0.5)
    with pytest.raises(CommandError, match=r"stamped 0.700 s ago .* cmd_vel_timeout = 0.5"):
        controller.on_command(0.2, 0.0, 0.0, received=0.0, stamp_age=0.7)
    assert _run_to(controller, 0.2).condition is Condition.NO_COMMAND


def test_stale_joints_stop_by_default(vehicle) -> None:
    controller = _controller(vehicle, joint_state_timeout=0.1)
    controller.on_command(0.25, 0.0, 0.0, received=0.0)
    output = _run_to(controller, 0.3, joints=False)
    assert output.condition is Condition.JOINTS_STALE_STOP
    assert not any(output.references.omega)


def test_stale_joints_fall_back_to_fixed(vehicle) -> None:
    controller = _controller(vehicle, joint_state_timeout=0.1, policy=StalePolicy.FIXED)
    for k in range(30):
        controller.on_command(0.25, 0.0, 0.0, received=k * 0.01)
        output = _run_to(controller, (k + 1) * 0.01, joints=False)
    assert output.condition is Condition.JOINTS_STALE_FIXED
    assert output.references.mode is Mode.FIXED
    assert output.references.omega_by_name()["wheel_5"] == pytest.approx(0.25 / vehicle.wheel_radius)


def test_fixed_mode_needs_no_joints(vehicle) -> None:
    controller = _controller(vehicle, mode=Mode.FIXED)
    controller.on_command(0.1, 0.0, 0.0, received=0.0)
    assert _run_to(controller, 0.3, joints=False).condition is Condition.RUNNING


def test_bad_policy_and_limits_are_named() -> None:
    with pytest.raises(ControlConfigError, match="joint_state_policy = 'halt'"):
        StalePolicy.parse("halt")
    with pytest.raises(CommandError, match="max_linear = 0"):
        TwistLimits(max_linear=0.0)


def test_a_joint_state_message_is_used_only_when_complete_and_unambiguous(vehicle) -> None:
    controller = ReferenceController(vehicle, ControllerConfig(), now=0.0)
    names = list(vehicle.joint_names)
    assert controller.on_joint_message(names, [0.1, 0.0, 0.2, 0.0], [0.0] * 4, 0.0)
    assert not controller.on_joint_message(names[:3], [0.1, 0.0, 0.2], [0.0] * 3, 0.0)  # one missing
    assert not controller.on_joint_message(
        [*names, "front_pitch"], [0.1, 0.0, 0.2, 0.0, 0.5], [0.0] * 5, 0.0
    )  # a duplicate
    assert not controller.on_joint_message(names, [0.1, float("nan"), 0.2, 0.0], [0.0] * 4, 0.0)
    assert not controller.on_joint_message(names, [0.1, 0.0, 0.2], [0.0] * 4, 0.0)  # fewer angles than names
    assert controller.joint_states_incomplete == 4
    status = controller.status(controller.step(0.01))
    assert status["incomplete_joint_states"] == "4" and status["body_velocity"] == "front_path"


def test_implausible_joint_states_are_refused_and_stop_the_wheels_at_once(vehicle) -> None:
    """A joint rate of 1e308 (finite: it used to overflow the core and end the bringup) or an angle
    beyond a joint's limits: refused with the value, and the wheels stop at the next step."""
    controller = ReferenceController(vehicle, ControllerConfig(), now=0.0)
    names = list(vehicle.joint_names)
    controller.on_command(0.25, 0.0, 0.0, 0.45)
    assert controller.on_joint_message(names, [0.1, 0.0, 0.2, 0.0], [0.0] * 4, 0.45)
    moving = controller.step(0.5)
    assert any(moving.references.omega)
    assert not controller.on_joint_message(names, [0.1, 0.0, 0.2, 0.0], [1e308, 1e308, 0.0, 0.0], 0.5)
    assert "front_pitch rate = 1e+308 rad/s is beyond max_joint_rate = 10 rad/s" in controller.joint_refusal
    stopped = controller.step(0.51)
    assert stopped.condition is Condition.JOINTS_STALE_STOP and not any(stopped.references.omega)
    assert not controller.on_joint_message(names, [5.0, 0.0, 0.2, 0.0], [0.0] * 4, 0.52)
    assert "front_pitch = 5.0 rad is outside its limits [-1.0, 1.0]" in controller.joint_refusal
    assert controller.joint_states_refused == 2
    assert controller.on_joint_message(names, [0.1, 0.0, 0.2, 0.0], [0.0] * 4, 0.53) and controller.joint_refusal == ""


@pytest.mark.parametrize(
    ("age", "said"),
    [
        (10.0, "stamped 10.000 s ago, older than joint_state_timeout = 0.1 s"),
        (-1e6, "stamped 1000000.000 s in the future"),
        (math.nan, "older than"),
    ],
)
def test_joint_states_stamped_long_ago_or_in_the_future_are_refused(vehicle, age, said) -> None:
    """Time going backwards (a source restarted, a foreign node) or a sample queued for seconds is
    not the vehicle's configuration now: refused, and the wheels stop at the next step."""
    controller = ReferenceController(vehicle, ControllerConfig(), now=0.0)
    names = list(vehicle.joint_names)
    controller.on_command(0.25, 0.0, 0.0, 0.45)
    assert controller.on_joint_message(names, [0.1, 0.0, 0.2, 0.0], [0.0] * 4, 0.45, stamp_age=0.02)
    assert not controller.on_joint_message(names, [0.1, 0.0, 0.2, 0.0], [0.0] * 4, 0.5, stamp_age=age)
    assert said in controller.joint_refusal
    assert not any(controller.step(0.51).references.omega)


def test_a_command_below_the_deadband_is_zero(vehicle) -> None:
    """cmd_vel vx = 1e-6 must not turn the wheels from sensor noise (it drove them at 0.14 rad/s)."""
    controller = ReferenceController(vehicle, ControllerConfig(), now=0.0)
    controller.on_command(1e-6, -1e-6, 1e-6, 0.0)
    controller.on_joints([0.1, 0.0, 0.2, 0.0], [0.3, 0.1, -0.2, 0.1], 0.0)
    output = controller.step(0.1)
    assert output.applied.is_zero and not any(output.references.omega)


def test_the_core_never_returns_a_non_finite_reference_for_finite_input(vehicle) -> None:
    from stepclimb_ros.core.errors import JointInputError
    from stepclimb_ros.core.kinematics import BodyTwist
    from stepclimb_ros.core.reference import ReferenceGenerator

    with pytest.raises(JointInputError, match="overflow"):
        ReferenceGenerator(vehicle).compute(BodyTwist(0.25), [0.1, 0.0, 0.2, 0.0], [1e308, 1e308, 0.0, 0.0])


def test_a_cmd_vel_stamped_in_the_future_is_refused(vehicle) -> None:
    controller = ReferenceController(vehicle, ControllerConfig(), now=0.0)
    with pytest.raises(CommandError, match="in the future"):
        controller.on_command(0.2, 0.0, 0.0, 0.0, stamp_age=-1e6)
    assert controller.commands_rejected == 1


def test_a_preview_leaves_the_ramp_where_it_was(vehicle) -> None:
    """Diagnostics preview the output; the next step ramps from where the last step left it."""
    from stepclimb_ros.core.reference_control import SETTINGS, ControllerConfig, ReferenceController

    previewed = ReferenceController(vehicle, ControllerConfig.from_settings(SETTINGS.values({})), now=0.0)
    plain = ReferenceController(vehicle, ControllerConfig.from_settings(SETTINGS.values({})), now=0.0)
    for controller in (previewed, plain):
        controller.on_command(0.25, 0.0, 0.0, 0.0)
        controller.on_joints([0.0] * len(vehicle.joints), [0.0] * len(vehicle.joints), 0.0)
    first = previewed.preview(0.1)
    assert first.applied.vx > 0.0
    assert previewed.step(0.05).applied.vx == plain.step(0.05).applied.vx  # as if no preview had run


def test_the_front_paths_settings_follow_a_new_config(vehicle) -> None:
    """reference_node sets the config again on every parameter change: the path's window and rise
    must change with it, not only in a new controller."""
    import dataclasses

    controller = _controller(vehicle)
    assert controller.front_path.tolerance == controller.config.front_path_tolerance
    controller.config = dataclasses.replace(controller.config, front_path_tolerance=0.07, front_path_min_rise=0.02)
    assert (controller.front_path.tolerance, controller.front_path.min_rise) == (0.07, 0.02)
