"""What the reference node decides each control period, ROS-free.

Inputs are the latest body-twist command and the latest joint state, each with the time it was
received (s, one monotonic clock). Each period :meth:`ReferenceController.step`:

1. takes the command as the target, or zero when it is older than ``cmd_vel_timeout``;
2. clamps the target to the velocity limits and moves the applied twist toward it no faster than
   the acceleration limits (the same limits slow a timed-out command to zero);
3. derives the wheel references (Eqs. 13-18) from the applied twist and the joint state; with
   no joint state younger than ``joint_state_timeout`` it applies the policy: ``stop`` (every
   reference zero) or ``fixed`` (the fixed reference, which needs no joint state).

Units: linear velocity m/s, yaw rate rad/s, linear acceleration m/s^2, yaw acceleration rad/s^2.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NoReturn

from stepclimb_ros.core import front_path
from stepclimb_ros.core.errors import CommandError, SettingError
from stepclimb_ros.core.front_path import FrontRowPath
from stepclimb_ros.core.kinematics import BodyTwist
from stepclimb_ros.core.reference import BodyVelocity, Mode, ReferenceGenerator, parse_choice
from stepclimb_ros.core.settings import FUTURE_STAMP_TOLERANCE, MAX_MESSAGE_ENTRIES, Schema, Setting, input_source

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from stepclimb_ros.core.reference import WheelReferences
    from stepclimb_ros.core.vehicle import Vehicle


class StalePolicy(str, enum.Enum):
    """What the wheels get when the joint state is too old."""

    STOP = "stop"
    FIXED = "fixed"

    @classmethod
    def parse(cls, value: str) -> StalePolicy:
        return parse_choice(cls, "joint_state_policy", value)


SETTINGS = Schema(
    Setting(
        "mode",
        Mode.CONFIGURATION.value,
        "which reference the wheels get: configuration (Eqs. 13-18) or fixed (the paper's baseline)",
        choices=tuple(m.value for m in Mode),
    ),
    Setting(
        "body_velocity",
        BodyVelocity.FRONT_PATH.value,
        "wheel 4's velocity for the configuration reference: row_median (estimated from the configuration), eq13 (the "
        "paper: horizontal), odometry (odom's, where faster than the command) or front_path (row_median, and on a rise "
        "the front row has climbed the direction of its path there, placed by odom's distance)",
        choices=tuple(b.value for b in BodyVelocity),
    ),  # fmt: skip
    Setting("cmd_vel_stamped", False, "cmd_vel is TwistStamped (true) or Twist (false)", read_only=True),
    Setting("control_rate", 100.0, "wheel_reference rate", "Hz", (1.0, 500.0), read_only=True),
    Setting("cmd_vel_timeout", 0.5, "time without cmd_vel before the references go to zero", "s", (0.01, 10.0)),
    Setting(
        "joint_state_timeout",
        0.1,
        "time without a complete joint_states before joint_state_policy applies",
        "s",
        (0.005, 10.0),
    ),
    Setting(
        "joint_state_policy",
        StalePolicy.STOP.value,
        "with stale joint states: stop (zero references) or fixed (the fixed reference)",
        choices=tuple(p.value for p in StalePolicy),
    ),  # fmt: skip
    Setting(
        "command_deadband",
        0.001,
        "a cmd_vel component smaller than this is zero, so sensor noise cannot turn the wheels of a stopped vehicle",
        "m/s or rad/s",
        (0.0, 0.1),
    ),
    Setting(
        "max_joint_rate",
        10.0,
        "a joint_states rate beyond this is implausible: the message is refused and the joint state is stale at once",
        "rad/s",
        (0.1, 100.0),
    ),
    Setting("max_linear_velocity", 0.5, "limit on |vx| and |vy| each", "m/s", (0.01, 5.0)),
    Setting("max_angular_velocity", 1.0, "limit on |wz|", "rad/s", (0.01, 10.0)),
    Setting("max_linear_acceleration", 1.0, "acceleration limit on vx and vy", "m/s^2", (0.01, 50.0)),
    Setting("max_angular_acceleration", 2.0, "acceleration limit on wz", "rad/s^2", (0.01, 100.0)),
    *input_source(
        "joint_state_source",
        "accept_foreign_joint_states",
        "joint_state_node",
        "joint_states are used",
        "every reference is zero with ERROR",
    ),
    *input_source(
        "odometry_source",
        "accept_foreign_odometry",
        "joint_state_node",
        "odom is used (body_velocity: odometry or front_path)",
        "wheel 4's velocity comes from the row_median estimate, with WARN",
    ),  # fmt: skip
    *front_path.SETTINGS,
)
"""The reference controller's settings (``reference_node``'s parameters)."""


@dataclass(frozen=True)
class TwistLimits:
    max_linear: float = SETTINGS.number("max_linear_velocity")
    """``abs(vx)`` and ``abs(vy)`` each, m/s."""
    max_angular: float = SETTINGS.number("max_angular_velocity")
    """``abs(wz)``, rad/s."""
    max_linear_acceleration: float = SETTINGS.number("max_linear_acceleration")
    """m/s^2 on vx and vy each."""
    max_angular_acceleration: float = SETTINGS.number("max_angular_acceleration")
    """rad/s^2."""

    def __post_init__(self) -> None:
        for name in ("max_linear", "max_angular", "max_linear_acceleration", "max_angular_acceleration"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise CommandError(f"{name} = {value!r}: expected a positive finite number")


@dataclass(frozen=True)
class ControllerConfig:
    mode: Mode = Mode.CONFIGURATION
    body_velocity: BodyVelocity = BodyVelocity.FRONT_PATH
    """How the configuration reference finds wheel 4's velocity (:class:`BodyVelocity`)."""
    cmd_vel_timeout: float = SETTINGS.number("cmd_vel_timeout")
    joint_state_timeout: float = SETTINGS.number("joint_state_timeout")
    policy: StalePolicy = StalePolicy.STOP
    limits: TwistLimits = field(default_factory=TwistLimits)
    command_deadband: float = SETTINGS.number("command_deadband")
    max_joint_rate: float = SETTINGS.number("max_joint_rate")
    front_path_tolerance: float = SETTINGS.number("front_path_tolerance")
    front_path_min_rise: float = SETTINGS.number("front_path_min_rise")

    @classmethod
    def from_settings(cls, values: Mapping[str, Any]) -> ControllerConfig:
        """:class:`ControllerConfig` from :data:`SETTINGS` values (defaults where left out). Settings
        that contradict each other are refused: a timeout shorter than two control periods would make
        the references flap between zero and moving at every late sample."""
        v = SETTINGS.values(values)
        least = 2.0 / float(v["control_rate"])
        for name in ("joint_state_timeout", "cmd_vel_timeout"):
            if float(v[name]) < least:
                raise SettingError(
                    f"{name} = {v[name]} s is shorter than two control periods (2 / control_rate = {least:g} s): "
                    "the references would flap between zero and moving"
                )
        return cls(
            mode=Mode.parse(str(v["mode"])),
            body_velocity=BodyVelocity.parse(str(v["body_velocity"])),
            cmd_vel_timeout=float(v["cmd_vel_timeout"]),
            joint_state_timeout=float(v["joint_state_timeout"]),
            policy=StalePolicy.parse(str(v["joint_state_policy"])),
            command_deadband=float(v["command_deadband"]),
            max_joint_rate=float(v["max_joint_rate"]),
            front_path_tolerance=float(v["front_path_tolerance"]),
            front_path_min_rise=float(v["front_path_min_rise"]),
            limits=TwistLimits(
                max_linear=float(v["max_linear_velocity"]),
                max_angular=float(v["max_angular_velocity"]),
                max_linear_acceleration=float(v["max_linear_acceleration"]),
                max_angular_acceleration=float(v["max_angular_acceleration"]),
            ),
        )


class Condition(str, enum.Enum):
    """Why the references are what they are (reported on diagnostics)."""

    RUNNING = "running"
    NO_COMMAND = "no command"
    COMMAND_TIMEOUT = "command timed out"
    JOINTS_STALE_STOP = "joint state stale: stopped"
    JOINTS_STALE_FIXED = "joint state stale: fixed reference"
    HELD = "held at zero"


@dataclass(frozen=True)
class ControlOutput:
    references: WheelReferences
    applied: BodyTwist
    """The twist after limits, m/s and rad/s."""
    condition: Condition
    command_age: float
    """s since the last accepted command (inf before the first)."""
    joint_age: float


def _approach(current: float, target: float, step: float) -> float:
    return current + max(-step, min(step, target - current))


def _at_least(velocity: tuple[float, float, float], command: float) -> tuple[float, float, float] | None:
    """``body_velocity: odometry``: the measured velocity where wheel 4 goes the commanded way
    faster than the command ``vx``; None (the ``row_median`` estimate, at the command's speed)
    where it is slower or goes against the command. Following a measured stop would never start
    again (at rest the measured speed is 0, and so would every reference be), and following a
    measured reversal would drive it (doc/results.md, "The method's bound"). Slower, the
    measurement's direction is not taken either: the encoders' odometry is along the row median's
    direction anyway, and the IMU's fused velocity of a vehicle stopped at a wall points anywhere
    (taking it: 62 % of 40 draws climbed 90 mm at friction 1.2, against 78 %; doc/results.md)."""
    norm = math.sqrt(sum(v * v for v in velocity))
    if norm < abs(command) or velocity[0] * command <= 0.0:
        return None
    return velocity


def _clamp(value: float, bound: float) -> float:
    return max(-bound, min(bound, value))


class ReferenceController:
    """Command timeout, limits, stale-joint policy, then :class:`ReferenceGenerator`."""

    def __init__(self, vehicle: Vehicle, config: ControllerConfig, now: float) -> None:
        self.generator = ReferenceGenerator(vehicle)
        self.front_path = FrontRowPath(vehicle, config.front_path_tolerance, config.front_path_min_rise)
        """``body_velocity: front_path``'s memory, fed by :meth:`on_joints`."""
        self.config = config
        self._joint_count = len(vehicle.joints)
        self._command: BodyTwist | None = None
        self._command_time = -math.inf
        self._angles: list[float] = [0.0] * self._joint_count
        self._rates: list[float] = [0.0] * self._joint_count
        self._joint_time = -math.inf
        self._applied = BodyTwist(0.0)
        self._last_step = now
        self._joint_index = {name: i for i, name in enumerate(vehicle.joint_names)}
        self._joints = vehicle.joints
        self.joint_states_incomplete = 0
        self.joint_states_refused = 0
        self.joint_refusal = ""
        """Why the last joint state was refused as implausible (empty after a good one)."""
        self.last_joint_refusal = ""
        """The latest refusal, kept after good joint states follow (diagnostics, 1 Hz, shows it)."""
        self.commands_accepted = 0
        self.commands_rejected = 0
        self.last_rejection = ""
        self.held = ""
        """Why every reference is held at zero (a stranger on joint_states); empty when not."""
        self._measured_velocity: tuple[float, float, float] | None = None
        self._measured_time = -math.inf
        self._path_direction: tuple[float, float] | None = None

    @property
    def config(self) -> ControllerConfig:
        return self._config

    @config.setter
    def config(self, config: ControllerConfig) -> None:
        """The node sets it again on every parameter change: the front path's settings follow."""
        self._config = config
        self.front_path.tolerance, self.front_path.min_rise = config.front_path_tolerance, config.front_path_min_rise

    def on_command(self, vx: float, vy: float, wz: float, received: float, stamp_age: float = 0.0) -> None:
        """A ``cmd_vel``: REP-103 vx, vy (m/s), wz (rad/s). ``stamp_age`` is now minus the header
        stamp for a stamped command (s). Raises :class:`CommandError` naming the value for a
        non-finite or stale command, which is then ignored: the previous command keeps ageing."""
        try:
            band = self.config.command_deadband
            twist = BodyTwist(*(0.0 if abs(float(x)) < band else float(x) for x in (vx, vy, wz)))
            if not stamp_age <= self.config.cmd_vel_timeout:  # also catches a NaN age
                raise CommandError(
                    f"cmd_vel stamped {stamp_age:.3f} s ago is older than cmd_vel_timeout = "
                    f"{self.config.cmd_vel_timeout} s"
                )
            if stamp_age < -FUTURE_STAMP_TOLERANCE:
                raise CommandError(
                    f"cmd_vel stamped {-stamp_age:.3f} s in the future (more than {FUTURE_STAMP_TOLERANCE} s ahead of "
                    "this clock)"
                )
        except CommandError as exc:
            self.commands_rejected += 1
            self.last_rejection = str(exc)
            raise
        self._command, self._command_time = twist, received
        self.commands_accepted += 1

    def refuse_backlog(self, stall: float) -> NoReturn:
        """A command without a stamp that waited in the queue while the node stood still for
        ``stall`` s of wall time: refused and counted like a stale one (:class:`CommandError`)."""
        self.commands_rejected += 1
        self.last_rejection = (
            f"cmd_vel from the queue after this node stood still for {stall:.3f} s (more than "
            f"cmd_vel_timeout = {self.config.cmd_vel_timeout} s): backlog, refused as stale"
        )
        raise CommandError(self.last_rejection)

    def on_joints(self, angles: Sequence[float], rates: Sequence[float], received: float) -> None:
        """A complete joint state in the vehicle's joint order (rad, rad/s)."""
        if len(angles) != self._joint_count or len(rates) != self._joint_count:
            raise CommandError(
                f"joint state needs {self._joint_count} angles and rates, got {len(angles)} and {len(rates)}"
            )
        self._angles, self._rates, self._joint_time = [float(a) for a in angles], [float(r) for r in rates], received
        if self.config.body_velocity is BodyVelocity.FRONT_PATH:
            self._follow_path(received)

    def _follow_path(self, now: float) -> None:
        """``body_velocity: front_path``: the path advanced by the odometry's forward speed, and
        wheel 4's direction on it for the steps until the next joint state. Cleared where the
        distance or the path cannot be trusted: no fresh ``odom``, or the vehicle turning, moving
        sideways or backwards (:mod:`stepclimb_ros.core.front_path`); a stop keeps it, so a
        teleop may pause in front of a step."""
        path, config, applied = self.front_path, self.config, self._applied
        fresh = now - self._measured_time <= config.joint_state_timeout
        if self._measured_velocity is None or not fresh or applied.vx < 0.0 or applied.vy or applied.wz:
            path.clear()
            self._path_direction = None
            return
        self._path_direction = path.update(now, self._angles, self._measured_velocity[0])

    def on_body_velocity(self, velocity: Sequence[float] | None, received: float) -> None:
        """A measurement of wheel 4's velocity ``^4 v_4`` (m/s, frame {4}): while it is younger
        than ``joint_state_timeout``, the configuration reference starts from it (Eq. 13 turned
        into a measurement) instead of the ``body_velocity`` estimate. None: no measurement now,
        the estimate from the next step on."""
        if velocity is None:
            self._measured_velocity, self._measured_time = None, -math.inf
            return
        values = tuple(float(v) for v in velocity)
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise CommandError(f"body velocity {list(velocity)}: expected three finite numbers (m/s, frame {{4}})")
        self._measured_velocity, self._measured_time = (values[0], values[1], values[2]), received

    def on_joint_message(
        self,
        names: Sequence[str],
        positions: Sequence[float],
        velocities: Sequence[float],
        received: float,
        stamp_age: float = 0.0,
    ) -> bool:
        """A ``joint_states`` message as its lists: used only when it carries every joint once, with
        a finite angle and rate (``joint_state_node`` leaves an invalid joint out). False, and
        counted in ``joint_states_incomplete``, when it is not. ``stamp_age`` is now minus the
        header stamp (0 for a zero stamp): a sample older than ``joint_state_timeout`` (time going
        backwards, a queue that waited) or from the future is refused as implausible."""
        if not stamp_age <= self.config.joint_state_timeout or stamp_age < -FUTURE_STAMP_TOLERANCE:
            when = (
                f"{stamp_age:.3f} s ago, older than joint_state_timeout = {self.config.joint_state_timeout} s"
                if not stamp_age < 0
                else f"{-stamp_age:.3f} s in the future"
            )
            self._refuse_joints(f"joint_states stamped {when}")
            return False
        if max(len(names), len(positions), len(velocities)) > MAX_MESSAGE_ENTRIES:
            self._refuse_joints(
                f"joint_states with {len(names)} names, {len(positions)} positions and {len(velocities)} velocities: "
                f"at most {MAX_MESSAGE_ENTRIES}, refused unread"
            )
            return False
        index = self._joint_index
        angles = [math.nan] * self._joint_count
        rates = [math.nan] * self._joint_count
        seen: set[str] = set()
        for i, name in enumerate(names):
            slot = index.get(name)
            if slot is None:
                continue
            if name in seen or i >= len(positions):
                self.joint_states_incomplete += 1  # a joint twice, or without its angle
                return False
            seen.add(name)
            angles[slot] = positions[i]
            rates[slot] = velocities[i] if i < len(velocities) else math.nan
        if not all(math.isfinite(v) for v in angles + rates):
            self.joint_states_incomplete += 1
            return False
        problem = self._implausible(angles, rates)
        if problem:
            self._refuse_joints(problem)
            return False
        self.joint_refusal = ""
        self.on_joints(angles, rates, received)
        return True

    def _refuse_joints(self, problem: str) -> None:
        """Refused, and the joint state is stale at once: the policy applies from the next step."""
        self.joint_states_refused += 1
        self.joint_refusal = self.last_joint_refusal = problem
        self._joint_time = -math.inf

    def _implausible(self, angles: Sequence[float], rates: Sequence[float]) -> str:
        """Why a complete joint state cannot be the vehicle's (outside a joint's limits, faster than
        ``max_joint_rate``), or empty."""
        for joint, angle, rate in zip(self._joints, angles, rates):
            if not joint.lower <= angle <= joint.upper:
                return f"joint_states {joint.name} = {angle!r} rad is outside its limits [{joint.lower}, {joint.upper}]"
            if abs(rate) > self.config.max_joint_rate:
                return (
                    f"joint_states {joint.name} rate = {rate!r} rad/s is beyond max_joint_rate = "
                    f"{self.config.max_joint_rate:g} rad/s"
                )
        return ""

    def summary(self, output: ControlOutput) -> tuple[str, str]:
        """The level (ok or error) and the message ``diagnostics`` reports for a step: a timed-out
        command is idle, not a fault; a refused joint state is an error with its value."""
        condition = output.condition
        level = "ok" if condition in (Condition.RUNNING, Condition.NO_COMMAND, Condition.COMMAND_TIMEOUT) else "error"
        state = (
            f"idle (no cmd_vel for {output.command_age:.1f} s)"
            if condition is Condition.COMMAND_TIMEOUT
            else condition.value
        )
        if self.joint_refusal:
            level, state = "error", f"{state}; {self.joint_refusal}"
        if self.held:
            level, state = "error", f"{state}: {self.held}"
        references = output.references
        return level, f"{references.mode.value}, c = {references.c:.3f}: {state}"

    def status(self, output: ControlOutput) -> dict[str, str]:
        """What ``diagnostics`` reports of a control step, as strings."""
        references = output.references
        values = {
            "mode": references.mode.value,
            "configured_mode": self.config.mode.value,
            "body_velocity": self.config.body_velocity.value,
            "c": f"{references.c:.4f}",
            "condition": output.condition.value,
            "applied_twist": f"vx {output.applied.vx:.3f} m/s, vy {output.applied.vy:.3f} m/s, wz "
            f"{output.applied.wz:.3f} rad/s",
            "cmd_vel_age_s": f"{output.command_age:.3f}",
            "joint_state_age_s": f"{output.joint_age:.3f}",
            "joint_state_policy": self.config.policy.value,
            "commands_accepted": str(self.commands_accepted),
            "commands_rejected": str(self.commands_rejected),
            "last_rejection": self.last_rejection,
            "incomplete_joint_states": str(self.joint_states_incomplete),
            "refused_joint_states": str(self.joint_states_refused),
            "last_joint_refusal": self.last_joint_refusal,
        }
        values.update({name: f"{omega:.4f} rad/s" for name, omega in references.omega_by_name().items()})
        return values

    def hold(self, reason: str) -> None:
        """Every reference zero, whatever the inputs, until :meth:`release`; the twist restarts
        from rest after it."""
        self.held = reason

    def release(self) -> None:
        self.held = ""

    def stop(self) -> None:
        """Forget the command and the applied twist: the next step gives zero references."""
        self._command = None
        self._command_time = -math.inf
        self._applied = BodyTwist(0.0)

    def preview(self, now: float) -> ControlOutput:
        """What :meth:`step` would give at ``now``, the controller left as it was (the ramp's
        twist and its clock): a report must not advance the control."""
        saved = (self._last_step, self._applied)
        try:
            return self.step(now)
        finally:
            self._last_step, self._applied = saved

    def step(self, now: float) -> ControlOutput:
        config = self.config
        limits = config.limits
        dt = max(0.0, now - self._last_step)
        self._last_step = now
        command_age = now - self._command_time
        if self._command is None:
            target, condition = BodyTwist(0.0), Condition.NO_COMMAND
        elif command_age > config.cmd_vel_timeout:
            target, condition = BodyTwist(0.0), Condition.COMMAND_TIMEOUT
        else:
            target, condition = self._command, Condition.RUNNING
        applied = self._applied
        linear_step, angular_step = limits.max_linear_acceleration * dt, limits.max_angular_acceleration * dt
        self._applied = applied = BodyTwist(
            _approach(applied.vx, _clamp(target.vx, limits.max_linear), linear_step),
            _approach(applied.vy, _clamp(target.vy, limits.max_linear), linear_step),
            _approach(applied.wz, _clamp(target.wz, limits.max_angular), angular_step),
        )
        joint_age = now - self._joint_time
        mode = config.mode
        twist = applied
        if self.held:
            twist, condition = BodyTwist(0.0), Condition.HELD
            self._applied = twist
        elif mode is Mode.CONFIGURATION and joint_age > config.joint_state_timeout:
            if config.policy is StalePolicy.STOP:
                twist, condition = BodyTwist(0.0), Condition.JOINTS_STALE_STOP
                self._applied = twist  # restart from rest when the joints come back
            else:
                mode, condition = Mode.FIXED, Condition.JOINTS_STALE_FIXED
        measured = self._measured_velocity if now - self._measured_time <= config.joint_state_timeout else None
        if config.body_velocity is BodyVelocity.FRONT_PATH:
            # odom only places the path; the speed stays the command's (Eq. 13's |V0|).
            direction = self._path_direction if joint_age <= config.joint_state_timeout else None
            measured = None
            if direction is not None and twist.vx > 0.0 and not (twist.vy or twist.wz):
                measured = (twist.vx * direction[0], twist.vx * direction[1], 0.0)
        elif measured is not None and config.body_velocity is BodyVelocity.ODOMETRY:
            measured = _at_least(measured, twist.vx)
        references = self.generator.compute(twist, self._angles, self._rates, mode, config.body_velocity, measured)
        return ControlOutput(references, twist, condition, command_age, joint_age)
