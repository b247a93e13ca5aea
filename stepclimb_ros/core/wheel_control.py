"""The wheel driver's logic without ROS or a bus: references and feedback in, commands out.

The node (``stepclimb_ros.nodes.wheel_driver_node``) owns the timers, the bus and the messages;
everything that decides what a motor is told lives here, so every fail-safe rule is tested
directly. The rules:

* **Start, and after any stop:** zero torque, disabled, until every wheel has fresh feedback with
  no fault *and* a reference arrives that is newer than the stop. A setpoint left in a motor
  driver, or an old ``wheel_reference``, never moves the vehicle.
* **No reference for** ``reference_timeout``: the references ramp to zero at
  ``stop_deceleration``, then every wheel is disabled.
* **A wheel's feedback older than** ``feedback_timeout``, **or a fault bit:** that wheel is
  disabled; with ``fault_stops_all`` (default) every wheel goes to zero torque, disabled. Recovery
  only after the fault clears and a new reference arrives.
* **Bus lost, or a stranger on ``wheel_reference``** (:meth:`WheelDriverCore.block`): like a
  fault of every wheel, for as long as it lasts; then a new reference is needed.
* **A non-finite value** (reference, feedback or controller output) is refused and counted; it
  never becomes a command.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NoReturn

from stepclimb_ros.core.can_protocol import CAN_LINK, COUNTER_MODULO, WheelCommand, frame_id_settings
from stepclimb_ros.core.errors import CommandError, ControlConfigError
from stepclimb_ros.core.pid import GAINS, PidController, PidGains, coordinate_torques
from stepclimb_ros.core.settings import (
    FUTURE_STAMP_TOLERANCE,
    MAX_MESSAGE_ENTRIES,
    Schema,
    Setting,
    brief,
    input_source,
)

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from stepclimb_ros.core.can_protocol import WheelFeedback


class DriverState(str, enum.Enum):
    WAITING = "waiting"
    """Disabled, zero torque, waiting for fresh feedback from every wheel and a new reference."""
    RUNNING = "running"
    STOPPING = "stopping"
    """Reference timed out: ramping to zero, then WAITING."""
    FAULT = "fault"
    """A wheel fault, stale feedback or the bus: disabled until it clears and a new reference comes."""


SETTINGS = Schema(
    Setting("control_rate", 200.0, "control loop rate", "Hz", (1.0, 500.0), read_only=True),
    Setting("reference_timeout", 0.25, "time without wheel_reference before the wheels ramp to zero", "s", (0.01, 5.0)),
    Setting("feedback_timeout", 0.05, "time without a wheel's feedback before it is a fault", "s", (0.005, 1.0)),
    Setting(
        "stop_deceleration",
        20.0,
        "deceleration of the ramp to zero after a reference timeout",
        "rad/s^2",
        (0.1, 1000.0),
    ),
    Setting("fault_stops_all", True, "a fault of one wheel stops all wheels"),
    Setting(
        "max_wheel_speed",
        25.0,
        "a wheel_reference faster than this is refused and the wheels ramp to zero",
        "rad/s",
        (1.0, 200.0),
    ),
    Setting(
        "max_torque_spread",
        0.0,
        "how far a driving wheel's torque may be from the driving wheels' median (traction coordination); 0 = off",
        "N m",
        (0.0, 30.0),
    ),  # fmt: skip
    *input_source(
        "reference_source",
        "accept_foreign_references",
        "reference_node",
        "wheel_reference is obeyed (accepting others: a mux, a test rig)",
        "every wheel is held at zero with ERROR",
    ),
)
"""The wheel-driver core's settings (``wheel_driver_node``'s parameters, with the gains and the CAN link)."""


def node_settings(wheel_names: Sequence[str]) -> Schema:
    """Every setting of ``wheel_driver_node``: the CAN link and frame ids, the core, each wheel's gains."""
    return (
        CAN_LINK
        + frame_id_settings(wheel_names)
        + SETTINGS
        + Schema.each(GAINS, (f"gains.{wheel}" for wheel in wheel_names))
    )


@dataclass(frozen=True)
class WheelDriverConfig:
    wheels: tuple[str, ...]
    gains: Mapping[str, PidGains]
    reference_timeout: float = SETTINGS.number("reference_timeout")
    feedback_timeout: float = SETTINGS.number("feedback_timeout")
    stop_deceleration: float = SETTINGS.number("stop_deceleration")
    """rad/s^2 at which references ramp to zero after a reference timeout."""
    fault_stops_all: bool = SETTINGS.flag("fault_stops_all")
    max_torque_spread: float = math.inf
    """N m; see :func:`stepclimb_ros.core.pid.coordinate_torques`."""
    max_wheel_speed: float = SETTINGS.number("max_wheel_speed")
    """rad/s: the plausibility bound of a reference."""
    control_period: float = 1.0 / SETTINGS.number("control_rate")
    """s: the nominal control period; a period longer than ``OVERRUN_FACTOR`` times it is an overrun."""

    @classmethod
    def from_settings(
        cls,
        wheels: Sequence[str],
        values: Mapping[str, Any],
        gains: Mapping[str, PidGains] | None = None,
        torque_limit: float = math.inf,
    ) -> WheelDriverConfig:
        """From :func:`node_settings` values (the node's timer runs at ``control_rate``); a spread
        of 0 is off. ``gains``: each wheel's ``gains.<wheel>.*`` values unless given. Raises
        :class:`ControlConfigError` for a wheel's torque limit above ``torque_limit`` (N m, what
        the command frame carries)."""
        if gains is None:
            gains = {wheel: PidGains.of_wheel(values, wheel) for wheel in wheels}
        for wheel, gain in gains.items():
            if gain.output_limit > torque_limit:
                raise ControlConfigError(
                    f"gains.{wheel}.torque_limit = {gain.output_limit} exceeds the frame's {torque_limit} N m"
                )
        checked = SETTINGS.values(values)
        spread = float(checked["max_torque_spread"])
        return cls(
            wheels=tuple(wheels), gains=dict(gains), reference_timeout=float(checked["reference_timeout"]),
            feedback_timeout=float(checked["feedback_timeout"]), stop_deceleration=float(checked["stop_deceleration"]),
            fault_stops_all=bool(checked["fault_stops_all"]), max_torque_spread=spread or math.inf,
            max_wheel_speed=float(checked["max_wheel_speed"]), control_period=1.0 / float(checked["control_rate"]),
        )  # fmt: skip

    def __post_init__(self) -> None:
        if set(self.gains) != set(self.wheels):
            raise ControlConfigError(f"gains are given for {sorted(self.gains)} but the wheels are {list(self.wheels)}")
        for name in (
            "reference_timeout",
            "feedback_timeout",
            "stop_deceleration",
            "max_torque_spread",
            "control_period",
        ):
            value = getattr(self, name)
            if not value > 0 or math.isnan(value):
                raise ControlConfigError(f"{name} = {value!r}: must be > 0")


@dataclass
class WheelStatus:
    reference: float = 0.0
    measured_velocity: float = math.nan
    measured_position: float = math.nan
    torque: float = 0.0
    enabled: bool = False
    feedback_time: float | None = None
    faults: frozenset[str] = frozenset()
    fault_reason: str = ""


@dataclass
class Counters:
    references_accepted: int = 0
    references_rejected: int = 0
    feedback_frames: int = 0
    feedback_rejected: int = 0
    non_finite_outputs: int = 0
    faults: int = 0
    last_rejection: str = ""
    periods: deque[float] = field(default_factory=lambda: deque(maxlen=2000))
    overruns: int = 0
    """Control periods longer than OVERRUN_FACTOR times the nominal one (a starved loop)."""
    worst_period: float = 0.0
    """s: the longest control period seen."""
    overruns_reported: int = 0
    foreign_commands: int = 0
    """Frames with one of the wheels' command ids that this driver did not send."""

    def overruns_since_report(self) -> str:
        """For a report once a second: the overruns since the last call ("" if none), so a
        starved loop is a WARN while it lasts, not forever."""
        new, self.overruns_reported = self.overruns - self.overruns_reported, self.overruns
        if not new:
            return ""
        return f"{new} control periods overran since the last report (worst period {1e3 * self.worst_period:.3f} ms)"


OVERRUN_FACTOR = 1.5
"""A control period longer than this many nominal periods is an overrun (a missed tick, at least)."""
COMMANDER = "commander"
"""The kind of block (:meth:`WheelDriverCore.block`) another commander on the bus holds."""
COMMANDER_HOLD = 1.0
"""s without another sender's command frame before the wheels may run again: 200 of this
driver's periods, long enough that a second driver's zero frames (every period while it holds)
keep both held for as long as both run."""
OSCILLATION_TORQUE = 0.5
"""N m: a torque sign counts for the oscillation check only beyond this (noise about zero at
standstill is not an oscillation)."""
OSCILLATION_WINDOW = 1.0
"""s over which a wheel's torque sign flips are counted."""
OSCILLATION_FLIPS = 45
"""Flips within the window at which a wheel's loop is reported as oscillating (WARN). Measured in
the experiment loop (doc/wheel_driver.md): at the default gains the most in any 1 s of 24
runs (fixed and configuration, 65 and 90 mm, six draws) was 34, in a stall's chatter at a wall;
kp 50 with ki 500 on flat ground flipped 68-69 times. 45 lies between, with a third of margin
each way."""


def percentile_ms(samples: Sequence[float], fraction: float) -> str:
    """The ``fraction`` quantile of ``samples`` (s) in ms to the microsecond, or n/a."""
    if not samples:
        return "n/a"
    ordered = sorted(samples)
    return f"{1e3 * ordered[int(fraction * (len(ordered) - 1))]:.3f}"


class WheelDriverCore:
    """One instance per vehicle; not thread-safe (the node calls it from one executor thread)."""

    def __init__(self, config: WheelDriverConfig, now: float) -> None:
        self.config = config
        self.state = DriverState.WAITING
        self.refusal = ""
        """Why the last reference was refused as implausible (empty after a good one)."""
        self.counters = Counters()
        self.wheels = {name: WheelStatus() for name in config.wheels}
        self._pids = {name: PidController(config.gains[name]) for name in config.wheels}
        self._target: dict[str, float] = dict.fromkeys(config.wheels, 0.0)
        self._reference_time: float | None = None
        self._stopped_at = now
        self._counter = dict.fromkeys(config.wheels, 0)
        self._blocks: dict[str, str] = {}
        """What holds every wheel at zero for as long as it lasts (the lost bus, a stranger on
        wheel_reference, another commander on the bus), by kind."""
        self._last_step: float | None = None
        self._foreign_command_at = -math.inf
        self.state_reason = "starting: waiting for feedback from every wheel and a reference"
        self._torque_sign = dict.fromkeys(config.wheels, 0.0)
        self._flips: dict[str, deque[float]] = {name: deque() for name in config.wheels}
        self.most_flips = dict.fromkeys(config.wheels, 0)
        """Per wheel, the most torque sign flips seen within one window (diagnostics)."""

    # -- inputs ---------------------------------------------------------------------------------
    def on_reference(self, omegas: Mapping[str, float], now: float) -> None:
        """A ``wheel_reference``: omega per wheel (rad/s). Every wheel must be present and finite.

        Raises :class:`CommandError` naming the problem; the previous reference stays in force
        (and times out as usual).
        """
        missing = [w for w in self.config.wheels if w not in omegas]
        unknown = [w for w in omegas if w not in self.wheels]
        if missing or unknown:
            self._reject(
                f"wheel_reference must name every wheel {list(self.config.wheels)}: missing {brief(missing)}, unknown "
                f"{brief(unknown)}"
            )
        for name, value in omegas.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                self._reject(f"wheel_reference {name} = {value!r}: not a finite number")
            if abs(value) > self.config.max_wheel_speed:
                # Implausible, not just malformed: do not keep driving on the previous reference.
                self._reference_time = -math.inf
                self.refusal = (
                    f"wheel_reference {name} = {float(value)!r} rad/s is beyond max_wheel_speed = "
                    f"{self.config.max_wheel_speed:g} rad/s: ramping to zero"
                )
                self._reject(self.refusal)
        self.refusal = ""
        self.counters.references_accepted += 1
        self._target = {name: float(omegas[name]) for name in self.config.wheels}
        self._reference_time = now

    def on_reference_lists(
        self, names: Sequence[str], velocities: Sequence[float], now: float, stamp_age: float = 0.0
    ) -> None:
        """:meth:`on_reference` from a JointState's parallel ``name`` and ``velocity`` lists.
        ``stamp_age`` is now minus the message's header stamp (0 for an unstamped one): a
        reference older than ``reference_timeout`` (queued while this process was stopped, say)
        or stamped ahead of this clock is refused."""
        if not stamp_age <= self.config.reference_timeout:
            self._reject(
                f"wheel_reference stamped {stamp_age:.3f} s ago is older than reference_timeout = "
                f"{self.config.reference_timeout} s"
            )
        if stamp_age < -FUTURE_STAMP_TOLERANCE:
            self._reject(
                f"wheel_reference stamped {-stamp_age:.3f} s in the future (more than {FUTURE_STAMP_TOLERANCE} s ahead "
                "of this clock)"
            )
        if max(len(names), len(velocities)) > MAX_MESSAGE_ENTRIES:
            self._reject(
                f"wheel_reference with {len(names)} names and {len(velocities)} velocities: at most "
                f"{MAX_MESSAGE_ENTRIES}, refused unread"
            )
        if len(names) != len(velocities):
            self._reject(f"wheel_reference has {len(names)} names but {len(velocities)} velocities")
        if len(set(names)) != len(names):
            self._reject(f"wheel_reference names a wheel twice: {brief(names)}")
        self.on_reference(dict(zip(names, velocities)), now)

    def refuse_backlog(self, stall: float) -> NoReturn:
        """A reference without a stamp that waited in the queue while the node stood still for
        ``stall`` s of wall time: refused and counted like a stale one (:class:`CommandError`)."""
        self._reject(
            f"wheel_reference from the queue after this node stood still for {stall:.3f} s (more than "
            f"reference_timeout = {self.config.reference_timeout} s): backlog, refused as stale"
        )

    def _reject(self, reason: str) -> NoReturn:
        self.counters.references_rejected += 1
        self.counters.last_rejection = reason
        raise CommandError(reason)

    def on_feedback(self, feedback: WheelFeedback, now: float) -> None:
        status = self.wheels.get(feedback.wheel)
        if status is None:
            return
        if not (math.isfinite(feedback.velocity) and math.isfinite(feedback.position)):
            self.counters.feedback_rejected += 1
            self.counters.last_rejection = f"{feedback.wheel} feedback not finite: {feedback}"
            return
        self.counters.feedback_frames += 1
        status.measured_velocity = feedback.velocity
        status.measured_position = feedback.position
        status.feedback_time = now
        status.faults = feedback.faults

    def set_gains(self, wheel: str, gains: PidGains) -> None:
        """New gains for one wheel, from the next period on; the integral is kept."""
        self._pids[wheel].gains = gains

    def bus_lost(self, reason: str) -> None:
        self.block("bus", f"CAN bus: {reason}")

    def bus_restored(self) -> None:
        self.unblock("bus")

    def block(self, kind: str, reason: str) -> None:
        """Hold every wheel at zero, disabled, until :meth:`unblock` of ``kind`` (a fault of every
        wheel that lasts; after it, only a new reference starts them)."""
        if self._blocks.get(kind) != reason:
            self._blocks[kind] = reason
            self._enter_fault(reason)

    def unblock(self, kind: str) -> None:
        self._blocks.pop(kind, None)

    @property
    def blocked(self) -> str:
        """Why the wheels are held (empty when nothing holds them)."""
        return "; ".join(self._blocks.values())

    def on_foreign_command(self, wheel: str, frame_id: int, now: float) -> bool:
        """A frame with ``wheel``'s command id that this driver did not send (a bus does not hand a
        sender its own frames): another commander on the bus, a second wheel driver or a tool
        sending by hand. The drives would obey both, so every wheel is held at zero, disabled, until
        none has come for :data:`COMMANDER_HOLD` s; then only a new reference starts them. The
        other commander, if it is a wheel driver too, sees this one's zero frames and holds as
        well. Returns True when this frame started the hold (the node logs it)."""
        self.counters.foreign_commands += 1
        self._foreign_command_at = now
        if COMMANDER in self._blocks:
            return False
        self.block(
            COMMANDER,
            f"{wheel}'s command frame (id {frame_id:#05x}) came from another sender on the bus: two commanders "
            f"on one bus (a second wheel driver?); every wheel held at zero until none comes for {COMMANDER_HOLD:g} s",
        )
        return True

    def fault(self, reason: str) -> None:
        """A fault from outside the core (the node's control step failed): zero and disabled until
        a new reference arrives, as after any fault."""
        self._enter_fault(reason)

    # -- the control period ---------------------------------------------------------------------
    def step(self, now: float) -> list[WheelCommand]:
        """One control period: a command for every wheel (zero torque and disabled unless RUNNING or
        STOPPING)."""
        dt = (now - self._last_step) if self._last_step is not None else 0.0
        if self._last_step is not None:
            counters = self.counters
            counters.periods.append(dt)
            counters.worst_period = max(counters.worst_period, dt)
            if dt > OVERRUN_FACTOR * self.config.control_period:
                counters.overruns += 1
        self._last_step = now
        if COMMANDER in self._blocks and now - self._foreign_command_at > COMMANDER_HOLD:
            self.unblock(COMMANDER)
        unhealthy = self._unhealthy_wheels(now)
        reference_time = self._reference_time
        reference_fresh = reference_time is not None and now - reference_time <= self.config.reference_timeout
        new_reference = reference_time is not None and reference_fresh and reference_time > self._stopped_at

        if self.state in (DriverState.RUNNING, DriverState.STOPPING) and unhealthy:
            reasons = "; ".join(f"{w}: {r}" for w, r in unhealthy.items())
            self._enter_fault(reasons, unhealthy)
        if self.state in (DriverState.WAITING, DriverState.FAULT):
            if unhealthy or self._blocks:
                # Only a reference that arrives after every wheel is healthy again may restart them.
                self._stopped_at = max(self._stopped_at, now)
                new_reference = False
            if not unhealthy and not self._blocks and new_reference:
                self.state = DriverState.RUNNING
                self.state_reason = "running"
                for pid in self._pids.values():
                    pid.reset()
                for status in self.wheels.values():
                    status.fault_reason = ""
            elif (
                self.state is DriverState.FAULT
                and not self.config.fault_stops_all
                and not self._blocks
                and reference_fresh
            ):
                # fault_stops_all off: only the faulty wheels stay disabled; the rest run on.
                return self._run(now, dt, unhealthy, self._target)
            else:
                if self.state is DriverState.WAITING and unhealthy:
                    self.state_reason = "waiting for feedback: " + "; ".join(f"{w}: {r}" for w, r in unhealthy.items())
                return self._zero_all()
        if self.state is DriverState.RUNNING and not reference_fresh:
            self.state = DriverState.STOPPING
            self.state_reason = f"no wheel_reference for {self.config.reference_timeout} s: ramping to zero"
            self._ramp = {w: self.wheels[w].reference for w in self.config.wheels}
        if self.state is DriverState.STOPPING:
            if reference_fresh:
                self.state = DriverState.RUNNING
                self.state_reason = "running"
            else:
                step = self.config.stop_deceleration * dt
                self._ramp = {w: _towards_zero(v, step) for w, v in self._ramp.items()}
                if all(v == 0.0 for v in self._ramp.values()):
                    self._stop("reference timed out; ramp finished, wheels disabled")
                    return self._zero_all()
                return self._run(now, dt, {}, self._ramp)
        return self._run(now, dt, {}, self._target)

    def status(self) -> tuple[str, str, dict[str, str]]:
        """What ``diagnostics`` reports: level (ok, warn, error), message and values, as strings."""
        level = {
            DriverState.RUNNING: "ok",
            DriverState.WAITING: "ok",
            DriverState.STOPPING: "warn",
            DriverState.FAULT: "error",
        }[self.state]
        if self.refusal:
            level = "error"
        counters = self.counters
        values = {
            "state": self.state.value,
            "reason": self.state_reason,
            "feedback_frames": str(counters.feedback_frames),
            "feedback_rejected": str(counters.feedback_rejected),
            "references_accepted": str(counters.references_accepted),
            "references_rejected": str(counters.references_rejected),
            "last_reference_rejection": counters.last_rejection,
            "non_finite_outputs": str(counters.non_finite_outputs),
            "faults": str(counters.faults),
            "loop_period_p50_ms": percentile_ms(counters.periods, 0.5),
            "loop_period_p99_ms": percentile_ms(counters.periods, 0.99),
            "loop_period_worst_ms": f"{1e3 * counters.worst_period:.3f}",
            "loop_overruns": str(counters.overruns),
            "foreign_command_frames": str(counters.foreign_commands),
        }
        for wheel in self.config.wheels:
            status = self.wheels[wheel]
            values[wheel] = (
                f"ref {status.reference:.3f} rad/s, measured {status.measured_velocity:.3f} rad/s, torque "
                f"{status.torque:.3f} N m, "
                f"{'enabled' if status.enabled else 'disabled'}"
                f"{', ' + status.fault_reason if status.fault_reason else ''}"
            )
        values["most_torque_sign_flips_per_window"] = ", ".join(f"{w} {n}" for w, n in self.most_flips.items())
        # The state alone where the reason only repeats it.
        message = (
            self.state.value
            if self.state_reason in ("", self.state.value)
            else f"{self.state.value}: {self.state_reason}"
        )
        if self.refusal:
            message = f"{message}; {self.refusal}"
        oscillating = self.oscillating(self._last_step) if self._last_step is not None else {}
        if oscillating:
            level = "error" if level == "error" else "warn"
            message += "; " + ", ".join(
                f"{w} oscillates: {n} torque sign flips in {OSCILLATION_WINDOW:g} s (threshold {OSCILLATION_FLIPS}; "
                "lower its gains)"
                for w, n in oscillating.items()
            )
        return level, message, values

    def zero_commands(self) -> list[WheelCommand]:
        """Zero torque, disabled, for every wheel: what goes on the bus on every way out."""
        return self._zero_all()

    # -- internals ------------------------------------------------------------------------------
    def _run(
        self, now: float, dt: float, disabled: Mapping[str, str], targets: Mapping[str, float]
    ) -> list[WheelCommand]:
        active = [w for w in self.config.wheels if w not in disabled]
        # A starved loop (a period far longer than nominal: a frozen or CPU-starved process) must
        # not integrate the whole gap: one step of a 1 s gap at 3 rad/s of error would add 12 N m
        # (ki 4) to the integral, full torque on resume. The PID advances at most one overrun.
        loop_dt = min(dt, OVERRUN_FACTOR * self.config.control_period)
        raw = []
        for name in active:
            status = self.wheels[name]
            status.reference = targets[name]
            raw.append(self._pids[name].update(status.reference, status.measured_velocity, loop_dt) if dt > 0 else 0.0)
        references = [self.wheels[name].reference for name in active]
        torques = dict(zip(active, coordinate_torques(raw, self.config.max_torque_spread, references)))
        commands = []
        for name in self.config.wheels:
            torque = torques.get(name, 0.0)
            if not math.isfinite(torque):
                self.counters.non_finite_outputs += 1
                self.counters.last_rejection = f"{name} controller output {torque!r} not finite: zero sent"
                torque = 0.0
                self._pids[name].reset()
            commands.append(self._command(name, torque, name in torques))
            if name in torques:
                self._count_flip(name, torque, now)
        return commands

    def _count_flip(self, wheel: str, torque: float, now: float) -> None:
        """A sign change of a torque beyond OSCILLATION_TORQUE, kept for OSCILLATION_WINDOW."""
        if abs(torque) < OSCILLATION_TORQUE:
            return
        sign = math.copysign(1.0, torque)
        flips = self._flips[wheel]
        if self._torque_sign[wheel] and sign != self._torque_sign[wheel]:
            flips.append(now)
        self._torque_sign[wheel] = sign
        while flips and now - flips[0] > OSCILLATION_WINDOW:
            flips.popleft()
        self.most_flips[wheel] = max(self.most_flips[wheel], len(flips))

    def oscillating(self, now: float) -> dict[str, int]:
        """The wheels whose torque flipped sign at least OSCILLATION_FLIPS times within the last
        OSCILLATION_WINDOW, with the count: a loop that oscillates (gains too high)."""
        found = {}
        for wheel, flips in self._flips.items():
            recent = sum(1 for t in flips if now - t <= OSCILLATION_WINDOW)
            if recent >= OSCILLATION_FLIPS:
                found[wheel] = recent
        return found

    def _command(self, wheel: str, torque: float, enable: bool) -> WheelCommand:
        status = self.wheels[wheel]
        status.torque = torque if enable else 0.0
        status.enabled = enable
        counter = self._counter[wheel]
        self._counter[wheel] = (counter + 1) % COUNTER_MODULO
        return WheelCommand(wheel, status.torque, enable, counter)

    def _zero_all(self) -> list[WheelCommand]:
        return [self._command(name, 0.0, False) for name in self.config.wheels]

    def _unhealthy_wheels(self, now: float) -> dict[str, str]:
        unhealthy = {}
        for name, status in self.wheels.items():
            if status.feedback_time is None:
                unhealthy[name] = "no feedback yet"
            elif now - status.feedback_time > self.config.feedback_timeout:
                unhealthy[name] = f"feedback silent for {now - status.feedback_time:.3f} s"
            elif status.faults:
                unhealthy[name] = "fault " + ",".join(sorted(status.faults))
        return unhealthy

    def _enter_fault(self, reason: str, wheels: Mapping[str, str] | None = None) -> None:
        if self.state is not DriverState.FAULT:
            self.counters.faults += 1
        for name, why in (wheels or {}).items():
            self.wheels[name].fault_reason = why
        self.state = DriverState.FAULT
        self.state_reason = reason
        self._mark_stopped()

    def _stop(self, reason: str) -> None:
        self.state = DriverState.WAITING
        self.state_reason = reason
        self._mark_stopped()
        for pid in self._pids.values():
            pid.reset()

    def _mark_stopped(self) -> None:
        """From now on only a reference newer than this stop, and than any reference already
        received, may start the wheels again."""
        if self._last_step is not None:
            self._stopped_at = self._last_step
        if self._reference_time is not None:
            self._stopped_at = max(self._stopped_at, self._reference_time)


def _towards_zero(value: float, step: float) -> float:
    if abs(value) <= step:
        return 0.0
    return value - math.copysign(step, value)
