"""Hypothesis fuzzing of what arrives from outside: the CAN decoder and the handlers behind the
nodes' callbacks. Whatever comes in, the only exceptions are the package's own, and nothing
non-finite or beyond the limits reaches the wheels."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stepclimb_ros.core.can_protocol import MotorProtocol, WheelFeedback, default_ids
from stepclimb_ros.core.errors import CommandError, FrameDecodeError
from stepclimb_ros.core.pid import PidGains
from stepclimb_ros.core.reference_control import ControllerConfig, ReferenceController
from stepclimb_ros.core.wheel_control import WheelDriverConfig, WheelDriverCore

WHEELS = tuple(f"wheel_{i}" for i in range(1, 8))
anything = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**6), 10**6).map(float))


@settings(max_examples=300, deadline=None)
@given(frame_id=st.integers(0, 0x7FF), data=st.binary(max_size=8))
def test_the_decoder_refuses_garbage_with_its_own_error(params_path, frame_id, data) -> None:
    protocol = MotorProtocol(
        params_path.parent / "stepclimb.dbc", default_ids(WHEELS, 0x100), default_ids(WHEELS, 0x180)
    )
    try:
        decoded = protocol.decode(frame_id, data)
    except FrameDecodeError:
        return
    if isinstance(decoded, WheelFeedback):
        assert math.isfinite(decoded.velocity) and math.isfinite(decoded.position)


@settings(max_examples=200, deadline=None)
@given(
    names=st.lists(st.sampled_from(["front_pitch", "front_roll", "rear_pitch", "rear_roll", "other"]), max_size=6),
    positions=st.lists(anything, max_size=6),
    velocities=st.lists(anything, max_size=6),
    command=st.tuples(anything, anything, anything),
)
def test_joint_states_and_commands_never_make_a_non_finite_reference(
    vehicle, names, positions, velocities, command
) -> None:
    controller = ReferenceController(vehicle, ControllerConfig(), now=0.0)
    try:
        controller.on_command(command[0], command[1], command[2], 0.0)
    except CommandError:
        controller.on_command(0.2, 0.0, 0.0, 0.0)
    controller.on_joint_message(names, positions, velocities, 0.0)
    for now in (0.01, 0.05, 0.2):
        output = controller.step(now)
        assert np.isfinite(output.references.omega).all()
        assert np.abs(output.references.omega).max() < 50.0  # within reason for V0 <= 0.5 m/s and bounded joint rates


@settings(max_examples=200, deadline=None)
@given(
    names=st.lists(st.sampled_from([*WHEELS, "wheel_9"]), max_size=9),
    velocities=st.lists(anything, max_size=9),
    stamp_age=st.one_of(st.floats(-1e9, 1e9), st.just(0.0)),
)
def test_wheel_references_only_ever_give_finite_torques_within_the_limit(names, velocities, stamp_age) -> None:
    gains = PidGains.from_settings({})
    core = WheelDriverCore(WheelDriverConfig.from_settings(WHEELS, {}, dict.fromkeys(WHEELS, gains)), now=0.0)
    from stepclimb_ros.core.can_protocol import WheelFeedback

    for step in range(1, 20):
        now = step * 0.005
        for wheel in WHEELS:
            core.on_feedback(WheelFeedback(wheel, 0.0, 0.0, True, frozenset(), step % 16), now)
        try:
            core.on_reference_lists(names, velocities, now, stamp_age)
        except CommandError:
            pass
        for command in core.step(now):
            assert math.isfinite(command.torque) and abs(command.torque) <= gains.output_limit
