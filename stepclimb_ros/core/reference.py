"""Wheel control references: the configuration-based derivation (Eqs. 13-18) and the fixed baseline.

Configuration-based (Sec. 2.3), for a body twist and the measured joint angles and rates:

1. Eq. (13): the commanded twist is put on frame {4}; for a pure forward command that is
   ``^4 v_4x = V0``. Eqs. (7)-(12) (:mod:`stepclimb_ros.core.kinematics`) give every wheel's
   velocity ``^4 v_i`` and rotation vector ``^4 sigma_i``.
2. Eq. (14): ``c_i = |V0| / |^4 v_i|`` where ``|^4 v_i| > |V0|``, else 1; ``c = min c_i``.
3. Eq. (15): ``v_i_out = c ^4 v_i``: no wheel is asked to move faster than ``|V0|``.
4. Eq. (18): each wheel sees a slope ``alpha_i`` with ``sin(alpha) v_x + cos(alpha) v_y = 0``
   (its velocity has no component normal to the ground in its own frame, Eq. 6).
5. Eq. (17): ``omega_i = (cos(alpha) v_x - sin(alpha) v_y) / r + ^4 sigma_iz``. ``sigma`` is the
   measured rotation of what carries the wheel, so it is not scaled by ``c``.

Generalisation to the holonomic body twist (vx, vy, wz), documented and reducing exactly to the
above for ``vy = wz = 0``:

* ``|V0|`` in Eq. (14) becomes ``V_bound``, the largest wheel-centre speed the command asks for on
  flat ground at rest links, ``max_i |V + Omega × p_i|``; for a forward command every wheel's is
  ``|V0|``. A per-wheel bound would collapse ``c`` to 0 for a wheel near the turning centre.
* A wheel's "x" is its drive direction ``d_i`` and its axle ``a_i = d_i × y``, so Eq. (17)'s
  ``sigma_z`` is ``sigma · a_i``. For the paper's forward wheels ``d = x`` and ``a = z``.
* The slope of Eq. (18) lies along the wheel's horizontal direction of travel ``n_i`` (of the
  command at rest), so the vertical velocity counted against the drive direction is
  ``v_y (d_i · n_i)^2``: all of it for a wheel driving the way it travels (the paper's case), none
  of it for a wheel whose rollers carry the motion.
* A zero command gives zero references, ``c = 1``: Eq. (14) degenerates at ``V0 = 0`` (``c = 0``,
  leaving ``omega = sigma_z``), and a stopped vehicle must not drive its wheels from sensor noise.

Fixed (the paper's baseline, Sec. 3.1): every wheel from the command alone,
``omega_i = d_i · (V + Omega × p_i) / r`` at rest positions, whatever the configuration.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from stepclimb_ros.core.errors import JointInputError
from stepclimb_ros.core.kinematics import KinematicModel

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from stepclimb_ros.core.kinematics import BodyTwist
    from stepclimb_ros.core.vehicle import Vehicle

_UP = np.array([0.0, 1.0, 0.0])
ChoiceT = TypeVar("ChoiceT", bound=enum.Enum)


class Mode(str, enum.Enum):
    """Which reference the wheels get."""

    CONFIGURATION = "configuration"
    """Eqs. (13)-(18): from the measured configuration."""
    FIXED = "fixed"
    """The paper's baseline: from the command alone."""

    @classmethod
    def parse(cls, value: str) -> Mode:
        return parse_choice(cls, "mode", value)


def parse_choice(choices: type[ChoiceT], parameter: str, value: str) -> ChoiceT:
    """``value`` as a member of the string enum ``choices``; a ValueError names the parameter,
    the value and the choices otherwise."""
    try:
        return choices(value)
    except ValueError:
        raise ValueError(f"{parameter} = {value!r}: expected one of {[c.value for c in choices]}") from None


@dataclass(frozen=True)
class WheelReferences:
    """One reference update, rows in the vehicle's wheel order."""

    names: tuple[str, ...]
    mode: Mode
    c: float
    """Eq. (15) scaling coefficient, in (0, 1]."""
    velocity: NDArray[np.float64]
    """``^4 v_i`` before scaling, shape (wheels, 3), m/s."""
    scaled_velocity: NDArray[np.float64]
    """``v_i_out = c ^4 v_i`` (Eq. 15), shape (wheels, 3), m/s."""
    alpha: NDArray[np.float64]
    """Per-wheel slope angle from Eq. (18), rad."""
    omega: NDArray[np.float64]
    """Wheel rotation speed references from Eq. (17), rad/s, positive pushes along the drive direction."""

    def omega_by_name(self) -> dict[str, float]:
        return {name: float(w) for name, w in zip(self.names, self.omega)}


class ReferenceGenerator:
    """Turns a body twist and the measured joints into per-wheel omega references."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self.model = KinematicModel(vehicle)
        self._radius = vehicle.wheel_radius
        self._rest = vehicle.rest_positions()
        self._drive = vehicle.drive_directions()
        self._axle = np.cross(self._drive, _UP)
        self._joint_count = len(vehicle.joints)
        # Per wheel, everything the hot path reads: carrier, q, rest x and z, drive d, axle a.
        self._wheels = tuple(
            (carrier, q, float(p[0]), float(p[2]), tuple(map(float, d)), tuple(map(float, a)))
            for carrier, q, p, d, a in zip(self.model.carriers, self.model.offsets, self._rest, self._drive, self._axle)
        )

    def nominal_velocity(self, twist: BodyTwist) -> NDArray[np.float64]:
        """Wheel-centre velocities the command asks for at rest links, shape (wheels, 3)."""
        return np.array(self._nominal_rows(twist))

    def _nominal_rows(self, twist: BodyTwist) -> list[tuple[float, float, float]]:
        """V + Omega × p at rest, with Omega = (0, wz, 0) in frame {4}."""
        vx, vz, wy = twist.vx, -twist.vy, twist.wz
        return [(vx + wy * pz, 0.0, vz - wy * px) for _, _, px, pz, _, _ in self._wheels]

    def compute(
        self,
        twist: BodyTwist,
        angles: Sequence[float],
        rates: Sequence[float],
        mode: Mode = Mode.CONFIGURATION,
    ) -> WheelReferences:
        """References for every wheel. ``angles``/``rates`` follow ``vehicle.joint_names``.

        Raises :class:`JointInputError` when an angle or rate is not finite or there are not one
        per joint: a NaN must never become a wheel command.
        """
        angles = [float(a) for a in angles]
        rates = [float(r) for r in rates]
        if len(angles) != self._joint_count or len(rates) != self._joint_count:
            raise JointInputError(
                f"expected {self._joint_count} joint angles and rates for {list(self.vehicle.joint_names)}, "
                f"got {len(angles)} and {len(rates)}"
            )
        if not math.isfinite(math.fsum(angles) + math.fsum(rates)):
            names = self.vehicle.joint_names
            raise JointInputError(f"joint input is not finite: angles {dict(zip(names, angles))}, rates {dict(zip(names, rates))}")
        if mode is Mode.FIXED or twist.is_zero:
            return self._fixed(twist, mode)
        return self._configuration(twist, angles, rates)

    def _fixed(self, twist: BodyTwist, mode: Mode) -> WheelReferences:
        nominal = self._nominal_rows(twist)
        radius = self._radius
        omega = [(dx * nx + dz * nz) / radius for (nx, _, nz), (_, _, _, _, (dx, _, dz), _) in zip(nominal, self._wheels)]
        velocity = np.array(nominal)
        return WheelReferences(
            names=self.vehicle.wheel_names,
            mode=mode,
            c=1.0,
            velocity=velocity,
            scaled_velocity=velocity,
            alpha=np.zeros(len(nominal)),
            omega=np.array(omega),
        )

    def _configuration(self, twist: BodyTwist, angles: list[float], rates: list[float]) -> WheelReferences:
        vx, vz, wy = twist.vx, -twist.vy, twist.wz  # Eq. (13) on frame {4}
        carriers = self.model.carrier_motion((vx, 0.0, vz), (0.0, wy, 0.0), angles, rates)
        velocity = []
        per_wheel = []
        bound_sq = 0.0
        fastest_sq = 0.0
        for carrier, (qx, qy, qz), px, pz, (dx, dy, dz), (ax, ay, az) in self._wheels:
            m, c, (sx, sy, sz) = carriers[carrier]
            v0 = m[0] * qx + m[1] * qy + m[2] * qz + c[0]
            v1 = m[3] * qx + m[4] * qy + m[5] * qz + c[1]
            v2 = m[6] * qx + m[7] * qy + m[8] * qz + c[2]
            velocity.append((v0, v1, v2))
            fastest_sq = max(fastest_sq, v0 * v0 + v1 * v1 + v2 * v2)
            # The command at rest links: V + Omega × p with Omega = (0, wy, 0).
            nx, nz = vx + wy * pz, vz - wy * px
            nominal_sq = nx * nx + nz * nz
            bound_sq = max(bound_sq, nominal_sq)
            alignment_sq = (dx * nx + dz * nz) ** 2 / nominal_sq if nominal_sq > 0.0 else 0.0
            drive = dx * v0 + dy * v1 + dz * v2
            per_wheel.append((drive, v1 * alignment_sq, ax * sx + ay * sy + az * sz))
        # Eq. (14) and c = min c_i: only the fastest wheel can set it.
        c = math.sqrt(bound_sq / fastest_sq) if fastest_sq > bound_sq else 1.0
        alpha = []
        omega = []
        radius = self._radius
        for drive, climb, spin in per_wheel:
            sign = -1.0 if drive < 0.0 else 1.0
            a = math.atan2(-sign * climb, sign * drive)  # Eq. (18); scaling by c > 0 leaves it
            alpha.append(a)
            # Eq. (17) on the scaled velocity (Eq. 15); sigma is measured, so it is not scaled.
            omega.append(c * (math.cos(a) * drive - math.sin(a) * climb) / radius + spin)
        unscaled = np.array(velocity)
        return WheelReferences(
            names=self.vehicle.wheel_names,
            mode=Mode.CONFIGURATION,
            c=c,
            velocity=unscaled,
            scaled_velocity=c * unscaled,
            alpha=np.array(alpha),
            omega=np.array(omega),
        )
