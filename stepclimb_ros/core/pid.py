"""Per-wheel velocity PID: omega reference and measurement in, torque out.

``u = kff * omega_ref + kp * e + I - kd * d(omega_measured)/dt``, with

* derivative on the measurement (a reference step does not kick the motor), low-pass filtered
  with time constant ``derivative_tau`` (s);
* output clamped to ``±output_limit`` (N m);
* anti-windup by conditional integration: the integral stops growing while the output is
  saturated in the direction the error pushes, and is itself bounded to ``±output_limit``;
* traction coordination (the paper's driver "coordinates the output traction", its ref. 17):
  :func:`coordinate_torques` keeps every wheel that drives along the motion within ``max_spread``
  N m of those wheels' median torque, so one stalled or slipping wheel cannot run away from the
  others. A wheel whose reference is near zero (a sideways wheel on a straight run, at about
  0 N m) is neither counted nor clamped: counting it would pull the median, and so the wheels
  at a wall, toward zero.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from stepclimb_ros.core.errors import ControlConfigError
from stepclimb_ros.core.settings import Schema, Setting

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence


@dataclass(frozen=True)
class PidGains:
    kp: float
    """N m per rad/s of error."""
    ki: float
    """N m per rad of integrated error."""
    kd: float
    """N m per rad/s^2."""
    kff: float
    """Feed-forward, N m per rad/s of reference (viscous friction)."""
    output_limit: float
    """Torque limit (N m)."""
    derivative_tau: float = 0.01
    """Derivative filter time constant (s)."""

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "kff", "output_limit", "derivative_tau"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ControlConfigError(f"PID {name} = {value!r}: expected a finite number >= 0")
        if self.output_limit <= 0:
            raise ControlConfigError(f"PID output_limit = {self.output_limit!r}: must be > 0")

    @classmethod
    def from_settings(cls, values: Mapping[str, Any]) -> PidGains:
        """From :data:`GAINS` values (``torque_limit`` is the output limit; defaults where left out)."""
        checked = GAINS.values(values)
        return cls(
            kp=float(checked["kp"]),
            ki=float(checked["ki"]),
            kd=float(checked["kd"]),
            kff=float(checked["kff"]),
            output_limit=float(checked["torque_limit"]),
        )

    @classmethod
    def of_wheel(cls, values: Mapping[str, Any], wheel: str) -> PidGains:
        """One wheel's, from the wheel driver's settings (``gains.<wheel>.<name>``; defaults where left out)."""
        prefix = f"gains.{wheel}."
        return cls.from_settings({key[len(prefix) :]: value for key, value in values.items() if key.startswith(prefix)})


GAINS = Schema(
    Setting("kp", 0.4, "proportional gain", "N m per rad/s", (0.0, 50.0)),
    Setting("ki", 4.0, "integral gain", "N m per rad", (0.0, 500.0)),
    Setting("kd", 0.0, "derivative gain on the measured speed", "N m per rad/s^2", (0.0, 5.0)),
    Setting("kff", 0.01, "feed-forward on the reference", "N m per rad/s", (0.0, 5.0)),
    Setting(
        "torque_limit", 8.0, "the PID's output limit: the most torque the wheel driver commands", "N m", (0.01, 30.0)
    ),
)
"""One wheel's gains; the wheel driver has them under ``gains.<wheel>.``, the experiment runner reads the same."""


class PidController:
    """One wheel's velocity loop. Call :meth:`update` at the control rate."""

    def __init__(self, gains: PidGains) -> None:
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self._previous_measurement: float | None = None
        self._derivative = 0.0

    def update(self, reference: float, measurement: float, dt: float) -> float:
        """Torque command (N m) for this period. ``dt`` in seconds, > 0."""
        if not dt > 0.0:
            raise ControlConfigError(f"PID dt = {dt!r}: must be > 0")
        g = self.gains
        error = reference - measurement
        if self._previous_measurement is None:
            self._previous_measurement = measurement
        raw_derivative = (measurement - self._previous_measurement) / dt
        self._previous_measurement = measurement
        self._derivative += dt / (g.derivative_tau + dt) * (raw_derivative - self._derivative)
        unclamped_without_i = g.kff * reference + g.kp * error - g.kd * self._derivative
        candidate = self.integral + g.ki * error * dt
        saturated_high = unclamped_without_i + candidate > g.output_limit and error > 0
        saturated_low = unclamped_without_i + candidate < -g.output_limit and error < 0
        if not (saturated_high or saturated_low):
            self.integral = max(-g.output_limit, min(g.output_limit, candidate))
        output = unclamped_without_i + self.integral
        return max(-g.output_limit, min(g.output_limit, output))


DRIVING_REFERENCE = 0.5
"""rad/s: a wheel whose reference's magnitude is above this drives along the motion (about 3 cm/s at the rim)."""


def coordinate_torques(
    torques: Sequence[float], max_spread: float, references: Sequence[float] | None = None
) -> list[float]:
    """Clamp the torques of the driving wheels (``abs(reference) > DRIVING_REFERENCE``; all wheels
    without ``references``) into their ``median ± max_spread``; ``max_spread = inf`` leaves them alone."""
    if not torques or math.isinf(max_spread):
        return list(torques)
    driving = [i for i in range(len(torques)) if references is None or abs(references[i]) > DRIVING_REFERENCE]
    if not driving:
        return list(torques)
    centre = statistics.median(torques[i] for i in driving)
    chosen = set(driving)
    return [max(centre - max_spread, min(centre + max_spread, t)) if i in chosen else t for i, t in enumerate(torques)]
