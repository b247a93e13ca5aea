"""The motor-driver and joint-sensor CAN protocol, described by a DBC file and coded with cantools.

The frame layouts live in ``config/stepclimb.dbc``; which frame id belongs to which wheel comes
from parameters, so another motor driver is a new DBC and new ids, not new code. The DBC messages
are looked up once, at construction, and compiled into per-frame code where their layout allows
(:mod:`stepclimb_ros.core.frame_codec`: the same bytes and values as cantools, 2.5-4 times
faster); cantools codes the rest. The protocol is specified for firmware authors in
``config/PROTOCOL.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import cantools

from stepclimb_ros.core.errors import FrameDecodeError, FrameEncodeError, ProtocolError
from stepclimb_ros.core.frame_codec import CompiledMessage, NotCompilable, OutOfRange
from stepclimb_ros.core.settings import Schema, Setting

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

COMMAND_MESSAGE = "WheelCommand"
FEEDBACK_MESSAGE = "WheelFeedback"
COUNTER_MODULO = 16
FAULT_SIGNALS = {
    "FaultOvercurrent": "overcurrent",
    "FaultOvertemperature": "overtemperature",
    "FaultWatchdog": "watchdog",
    "FaultEncoder": "encoder",
}
# Joint sensor frames: DBC message -> ((signal, joint name), ...)
JOINT_SENSOR_SIGNALS = {
    "FrontJointSensors": (("FrontPitch", "front_pitch"), ("FrontRoll", "front_roll")),
    "RearTiltSensor": (("RearPitch", "rear_pitch"), ("RearRoll", "rear_roll")),
}


@dataclass(frozen=True)
class WheelCommand:
    wheel: str
    torque: float
    """N m at the wheel."""
    enable: bool
    counter: int


@dataclass(frozen=True)
class WheelFeedback:
    wheel: str
    velocity: float
    """rad/s, positive along the drive direction."""
    position: float
    """rad."""
    enabled: bool
    faults: frozenset[str]
    counter: int


@dataclass(frozen=True)
class JointSample:
    """Raw joint readings from one sensor frame, before calibration (rad)."""

    angles: dict[str, float]


COMMAND_BASE, FEEDBACK_BASE = 0x100, 0x180
CAN_LINK = Schema(
    Setting(
        "can_interface", "socketcan", "python-can interface (socketcan on the robot; virtual in tests)", read_only=True
    ),
    Setting("can_channel", "can0", "python-can channel", read_only=True),
    Setting(
        "can_bitrate",
        0,
        "bit rate where the interface takes one; 0 = the interface's own setting",
        "bit/s",
        (0, 8_000_000),
        read_only=True,
    ),
    Setting("dbc_file", "", "DBC file of the frames; empty = the package's config/stepclimb.dbc", read_only=True),
)
"""A node's CAN link (both CAN nodes)."""


def default_ids(wheel_names: Sequence[str], base: int) -> dict[str, int]:
    """``base + 1 + k`` for the k-th wheel of the description: the default id plan (command 0x100,
    feedback 0x180; wheel_1 .. wheel_7 get 0x101 .. 0x107 and 0x181 .. 0x187)."""
    return {name: base + 1 + index for index, name in enumerate(wheel_names)}


def wheel_protocol(
    dbc: Path, wheel_names: Sequence[str], command_ids: Sequence[int], feedback_ids: Sequence[int]
) -> MotorProtocol:
    """The drives' protocol from the DBC at ``dbc``, with one command and one feedback id per wheel,
    in the description's order."""
    if len(command_ids) != len(wheel_names) or len(feedback_ids) != len(wheel_names):
        raise ProtocolError(
            f"command_ids {list(command_ids)} and feedback_ids {list(feedback_ids)} need one id per wheel "
            f"{list(wheel_names)}"
        )
    return MotorProtocol(dbc, dict(zip(wheel_names, command_ids)), dict(zip(wheel_names, feedback_ids)))


def frame_id_settings(wheel_names: Sequence[str]) -> Schema:
    """The wheel driver's frame ids, one per wheel in the description's order, defaults from :func:`default_ids`."""
    return Schema(
        Setting(
            "command_ids",
            list(default_ids(wheel_names, COMMAND_BASE).values()),
            f"command frame id per wheel, in the order {list(wheel_names)}",
            "",
            (0, 0x7FF),
            read_only=True,
        ),
        Setting(
            "feedback_ids",
            list(default_ids(wheel_names, FEEDBACK_BASE).values()),
            f"feedback frame id per wheel, in the order {list(wheel_names)}",
            "",
            (0, 0x7FF),
            read_only=True,
        ),
    )


class MotorProtocol:
    """Encode wheel commands and decode feedback and joint-sensor frames."""

    def __init__(self, dbc_path: str | Path, command_ids: Mapping[str, int], feedback_ids: Mapping[str, int]) -> None:
        try:
            database = cantools.database.load_file(str(dbc_path))
        except (OSError, cantools.database.UnsupportedDatabaseFormatError) as exc:
            raise ProtocolError(f"cannot load DBC file {str(dbc_path)!r}: {exc}") from exc
        if not isinstance(database, cantools.database.can.Database):
            raise ProtocolError(f"{str(dbc_path)!r} is a {type(database).__name__}, not a CAN database (DBC)")
        self.database = database
        try:
            self._command = self.database.get_message_by_name(COMMAND_MESSAGE)
            self._feedback = self.database.get_message_by_name(FEEDBACK_MESSAGE)
        except KeyError as exc:
            raise ProtocolError(f"DBC file {str(dbc_path)!r} has no message {exc}") from exc
        if set(command_ids) != set(feedback_ids):
            raise ProtocolError(
                f"command ids {dict(command_ids)} and feedback ids {dict(feedback_ids)} name different wheels"
            )
        ids = list(command_ids.values()) + list(feedback_ids.values())
        for wheel, frame_id in list(command_ids.items()) + list(feedback_ids.items()):
            if not 0 <= frame_id <= 0x7FF:
                raise ProtocolError(f"wheel {wheel!r} frame id {frame_id:#x} is not a standard 11-bit CAN id")
        if len(set(ids)) != len(ids):
            raise ProtocolError(f"frame ids are not unique: command {dict(command_ids)}, feedback {dict(feedback_ids)}")
        self.command_ids = dict(command_ids)
        self.feedback_ids = dict(feedback_ids)
        self._wheel_by_feedback = {frame_id: wheel for wheel, frame_id in feedback_ids.items()}
        self._wheel_by_command = {frame_id: wheel for wheel, frame_id in command_ids.items()}
        self._torque_range = _signal_range(self._command, "TorqueCommand")
        self._position_range = _signal_range(self._feedback, "Position")
        self._sensors = {}
        for message_name, signals in JOINT_SENSOR_SIGNALS.items():
            try:
                message = self.database.get_message_by_name(message_name)
            except KeyError:
                continue  # a DBC for motor drivers only
            self._sensors[message.frame_id] = (message, signals)
        if set(self._sensors) & set(ids):
            raise ProtocolError(f"joint sensor ids {sorted(self._sensors)} collide with wheel ids")
        self._compiled: dict[str, CompiledMessage] = {}
        for message in [self._command, self._feedback, *(m for m, _ in self._sensors.values())]:
            try:
                self._compiled[message.name] = CompiledMessage(message)
            except NotCompilable:
                pass  # cantools codes it

    @property
    def sensor_ids(self) -> frozenset[int]:
        """The joint-sensor frames' ids (none for a DBC of motor drivers only)."""
        return frozenset(self._sensors)

    @property
    def torque_limit(self) -> float:
        """The largest absolute torque the command frame can carry (N m)."""
        return min(-self._torque_range[0], self._torque_range[1])

    @property
    def command_dlc(self) -> int:
        return int(self._command.length)

    def encode_command(self, command: WheelCommand) -> tuple[int, bytes]:
        """(frame id, payload). Raises :class:`FrameEncodeError` for a non-finite or out-of-range torque."""
        if command.wheel not in self.command_ids:
            raise FrameEncodeError(f"unknown wheel {command.wheel!r}; wheels are {sorted(self.command_ids)}")
        torque = command.torque
        if not math.isfinite(torque):
            raise FrameEncodeError(f"{command.wheel} torque = {torque!r}: not finite, never sent")
        low, high = self._torque_range
        if not low <= torque <= high:
            raise FrameEncodeError(f"{command.wheel} torque = {torque!r} N m outside the frame's range [{low}, {high}]")
        if not 0 <= command.counter < COUNTER_MODULO:
            raise FrameEncodeError(f"{command.wheel} counter = {command.counter!r}: expected 0-{COUNTER_MODULO - 1}")
        # Every value is range-checked above; cantools' strict check would repeat it at the cost of the encoding itself.
        values = {"TorqueCommand": torque, "Enable": int(command.enable), "Counter": command.counter}
        return self.command_ids[command.wheel], self._encode(self._command, values)

    def decode_command(self, frame_id: int, data: bytes) -> WheelCommand:
        """The motor driver's side (emulator, firmware tests)."""
        wheel = self._wheel_by_command.get(frame_id)
        if wheel is None:
            raise FrameDecodeError(f"frame id {frame_id:#x} is not a wheel command id")
        fields = self._decode(self._command, frame_id, data)
        return WheelCommand(wheel, float(fields["TorqueCommand"]), bool(fields["Enable"]), int(fields["Counter"]))

    def encode_feedback(self, feedback: WheelFeedback) -> tuple[int, bytes]:
        """The motor driver's side (emulator)."""
        values = {
            "Velocity": max(-32.767, min(32.767, feedback.velocity)),
            "Position": _wrap(feedback.position, *self._position_range),
            "Enabled": int(feedback.enabled),
            "Counter": feedback.counter % COUNTER_MODULO,
        }
        for signal, fault in FAULT_SIGNALS.items():
            values[signal] = int(fault in feedback.faults)
        try:
            data = self._encode(self._feedback, values)  # every value clamped, wrapped or 0/1 above
        except (cantools.database.EncodeError, ValueError) as exc:
            raise FrameEncodeError(f"{feedback.wheel} feedback {values}: {exc}") from exc
        return self.feedback_ids[feedback.wheel], data

    def command_wheel(self, frame_id: int) -> str | None:
        """The wheel whose command frame has id ``frame_id``; None for any other id."""
        return self._wheel_by_command.get(frame_id)

    def decode(self, frame_id: int, data: bytes) -> WheelFeedback | JointSample | None:
        """A received frame: wheel feedback, a joint-sensor sample, or None for ids we do not own
        (our own command frames, other nodes on the bus). Raises :class:`FrameDecodeError` for a
        frame with one of our ids that is malformed."""
        wheel = self._wheel_by_feedback.get(frame_id)
        if wheel is not None:
            fields = self._decode(self._feedback, frame_id, data)
            faults = frozenset(name for signal, name in FAULT_SIGNALS.items() if fields[signal])
            return WheelFeedback(
                wheel,
                float(fields["Velocity"]),
                float(fields["Position"]),
                bool(fields["Enabled"]),
                faults,
                int(fields["Counter"]),
            )
        sensor = self._sensors.get(frame_id)
        if sensor is not None:
            message, signals = sensor
            fields = self._decode(message, frame_id, data)
            return JointSample({joint: float(fields[signal]) for signal, joint in signals})
        return None

    def encode_joint_sample(self, message_name: str, angles: Mapping[str, float]) -> tuple[int, bytes]:
        """The sensor board's side (simulator): one joint-sensor frame."""
        message = self.database.get_message_by_name(message_name)
        signals = JOINT_SENSOR_SIGNALS[message_name]
        try:
            data = self._encode(message, {signal: angles[joint] for signal, joint in signals}, strict=True)
        except (cantools.database.EncodeError, ValueError, KeyError) as exc:
            raise FrameEncodeError(f"{message_name} {dict(angles)}: {exc}") from exc
        return message.frame_id, data

    def _encode(self, message: cantools.database.Message, values: Mapping[str, float], strict: bool = False) -> bytes:
        """``strict``: refuse a value outside its signal's range (cantools' EncodeError, or
        :class:`OutOfRange`, both ValueErrors)."""
        compiled = self._compiled.get(message.name)
        if compiled is not None:
            return compiled.encode(values, check=strict)
        return bytes(message.encode(dict(values), scaling=True, strict=strict))

    def _decode(self, message: cantools.database.Message, frame_id: int, data: bytes) -> dict[str, float]:
        if len(data) != message.length:
            raise FrameDecodeError(
                f"frame {frame_id:#x} ({message.name}) has {len(data)} data bytes, expected {message.length}: "
                f"{bytes(data).hex()}"
            )
        compiled = self._compiled.get(message.name)
        if compiled is not None:
            try:
                return compiled.decode(bytes(data))
            except OutOfRange as exc:
                raise FrameDecodeError(
                    f"frame {frame_id:#x} ({message.name}) {exc.signal} = {exc.value} outside [{exc.minimum}, "
                    f"{exc.maximum}]"
                ) from None
        try:
            # A plain (not multiplexed-container) message without choices decodes to numbers.
            fields = cast("Mapping[str, float]", message.decode(bytes(data), decode_choices=False, scaling=True))
        except (cantools.database.DecodeError, ValueError) as exc:
            raise FrameDecodeError(f"frame {frame_id:#x} ({message.name}) data {bytes(data).hex()}: {exc}") from exc
        for signal in message.signals:
            value = fields[signal.name]
            if (
                signal.minimum is not None
                and signal.maximum is not None
                and not signal.minimum <= value <= signal.maximum
            ):
                raise FrameDecodeError(
                    f"frame {frame_id:#x} ({message.name}) {signal.name} = {value} outside [{signal.minimum}, "
                    f"{signal.maximum}]"
                )
        return dict(fields)


def _signal_range(message: cantools.database.Message, signal_name: str) -> tuple[float, float]:
    signal = message.get_signal_by_name(signal_name)
    if signal.minimum is None or signal.maximum is None:
        raise ProtocolError(f"DBC signal {message.name}.{signal_name} needs a [min|max] range")
    return float(signal.minimum), float(signal.maximum)


def _wrap(value: float, low: float, high: float) -> float:
    """An angle that runs past the signal's range wraps around, as an encoder count does."""
    if low <= value <= high:
        return value
    return low + math.fmod(value - low, high - low) % (high - low)
