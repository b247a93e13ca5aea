"""The DBC-described protocol: golden bytes, round trips over the field ranges, refusal of bad frames."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from stepclimb_ros.core.can_protocol import JointSample, MotorProtocol, WheelCommand, WheelFeedback, default_ids
from stepclimb_ros.core.errors import FrameDecodeError, FrameEncodeError, ProtocolError

WHEELS = tuple(f"wheel_{i}" for i in range(1, 8))


@pytest.fixture(scope="module")
def protocol(params_path):
    return MotorProtocol(params_path.parent / "stepclimb.dbc", default_ids(WHEELS, 0x100), default_ids(WHEELS, 0x180))


# Golden frames: the bytes a firmware engineer can check their driver against (config/PROTOCOL.md).
GOLDEN_COMMANDS = [
    (WheelCommand("wheel_1", 1.5, True, 3), 0x101, "dc050103"),
    (WheelCommand("wheel_4", -2.0, True, 15), 0x104, "30f8010f"),
    (WheelCommand("wheel_7", 0.0, False, 0), 0x107, "00000000"),
]
GOLDEN_FEEDBACK = [
    (WheelFeedback("wheel_2", -3.2, 12.5, True, frozenset({"watchdog"}), 9), 0x182, "80f348e801000909"),
    (WheelFeedback("wheel_5", 0.0, 0.0, False, frozenset(), 0), 0x185, "0000000000000000"),
]


@pytest.mark.parametrize(("command", "frame_id", "payload"), GOLDEN_COMMANDS)
def test_command_golden_bytes(protocol, command, frame_id, payload) -> None:
    assert protocol.encode_command(command) == (frame_id, bytes.fromhex(payload))
    assert protocol.decode_command(frame_id, bytes.fromhex(payload)) == command


@pytest.mark.parametrize(("feedback", "frame_id", "payload"), GOLDEN_FEEDBACK)
def test_feedback_golden_bytes(protocol, feedback, frame_id, payload) -> None:
    assert protocol.encode_feedback(feedback) == (frame_id, bytes.fromhex(payload))
    assert protocol.decode(frame_id, bytes.fromhex(payload)) == feedback


def test_joint_sensor_golden_bytes(protocol) -> None:
    frame_id, data = protocol.encode_joint_sample("FrontJointSensors", {"front_pitch": 0.3, "front_roll": -0.05})
    assert (frame_id, data.hex()) == (0x300, "b80b0cfe")
    assert protocol.decode(frame_id, data) == JointSample({"front_pitch": 0.3, "front_roll": -0.05})


@given(
    wheel=st.sampled_from(WHEELS), torque=st.integers(-30000, 30000), enable=st.booleans(), counter=st.integers(0, 15)
)
def test_command_round_trip(protocol, wheel, torque, enable, counter) -> None:
    command = WheelCommand(wheel, torque / 1000.0, enable, counter)
    frame_id, data = protocol.encode_command(command)
    decoded = protocol.decode_command(frame_id, data)
    assert decoded.wheel == wheel and decoded.enable == enable and decoded.counter == counter
    assert decoded.torque == pytest.approx(command.torque, abs=1e-9)


@given(
    wheel=st.sampled_from(WHEELS),
    velocity=st.integers(-32767, 32767),
    position=st.integers(-(2**31), 2**31 - 1),
    faults=st.frozensets(st.sampled_from(["overcurrent", "overtemperature", "watchdog", "encoder"])),
    counter=st.integers(0, 15),
)
def test_feedback_round_trip(protocol, wheel, velocity, position, faults, counter) -> None:
    feedback = WheelFeedback(wheel, velocity / 1000.0, position / 10000.0, bool(counter % 2), faults, counter)
    decoded = protocol.decode(*protocol.encode_feedback(feedback))
    assert isinstance(decoded, WheelFeedback)
    assert decoded.velocity == pytest.approx(feedback.velocity, abs=1e-9)
    assert decoded.position == pytest.approx(feedback.position, abs=1e-9)
    assert (decoded.faults, decoded.counter, decoded.enabled) == (faults, counter, feedback.enabled)


@pytest.mark.parametrize(
    ("torque", "message"),
    [
        (math.nan, "not finite, never sent"),
        (math.inf, "not finite"),
        (30.5, "outside the frame's range"),
        (-31.0, "outside"),
    ],
)
def test_bad_torque_never_becomes_a_frame(protocol, torque, message) -> None:
    with pytest.raises(FrameEncodeError, match=message):
        protocol.encode_command(WheelCommand("wheel_3", torque, True, 0))


@pytest.mark.parametrize(
    ("frame_id", "payload", "message"),
    [
        (0x181, "0102", "has 2 data bytes, expected 8"),
        (0x181, "00000000000000000000", "has 10 data bytes"),
        (0x300, "ff7f", "has 2 data bytes, expected 4"),
        (0x101, "ff7f0000", "TorqueCommand = 32.767 outside"),
    ],
)
def test_malformed_frames_are_refused(protocol, frame_id, payload, message) -> None:
    decode = protocol.decode_command if frame_id == 0x101 else protocol.decode
    with pytest.raises(FrameDecodeError, match=message):
        decode(frame_id, bytes.fromhex(payload))


def test_foreign_ids_are_ignored_not_errors(protocol) -> None:
    assert protocol.decode(0x101, bytes(4)) is None  # our own command frame, seen on the bus
    assert protocol.decode(0x555, bytes(8)) is None
    with pytest.raises(FrameDecodeError, match="not a wheel command id"):
        protocol.decode_command(0x555, bytes(4))


def test_id_plans_are_validated(params_path) -> None:
    dbc = params_path.parent / "stepclimb.dbc"
    with pytest.raises(ProtocolError, match="not unique"):
        MotorProtocol(dbc, {"wheel_1": 0x101, "wheel_2": 0x101}, {"wheel_1": 0x181, "wheel_2": 0x182})
    with pytest.raises(ProtocolError, match="not a standard 11-bit"):
        MotorProtocol(dbc, {"wheel_1": 0x901}, {"wheel_1": 0x181})
    with pytest.raises(ProtocolError, match="cannot load DBC"):
        MotorProtocol(params_path.parent / "missing.dbc", {"wheel_1": 0x101}, {"wheel_1": 0x181})
