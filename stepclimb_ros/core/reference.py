"""Wheel control references: the configuration-based derivation (Eqs. 13-18) and the fixed baseline.

Configuration-based (Sec. 2.3), for a body twist and the measured joint angles and rates, in the
ground-aligned frame {4} (:mod:`stepclimb_ros.core.kinematics`):

1. Eq. (13): wheel 4's velocity ``^4 v_4``. The paper sets ``^4 v_4x = V0`` (wheel 4 moves
   horizontally, :attr:`BodyVelocity.EQ13`); that is wrong exactly while wheel 4 climbs, so the
   default estimates its direction from the configuration (:attr:`BodyVelocity.ROW_MEDIAN`).
   Eqs. (7)-(12) then give every wheel's velocity ``^4 v_i`` and rotation vector ``^4 sigma_i``.
2. Eq. (14): ``c_i = |V0| / |^4 v_i|`` where ``|^4 v_i| > |V0|``, else 1; ``c = min c_i``.
3. Eq. (15): ``v_i_out = c ^4 v_i``: no wheel is asked to move faster than ``|V0|``.
4. Eq. (18): each wheel sees a slope ``alpha_i`` with ``sin(alpha) v_x + cos(alpha) v_y = 0``
   (its velocity has no component normal to the ground, Eq. 6): the ground's normal ``n_i`` is
   perpendicular to the velocity.
5. Eq. (17): ``omega_i = (cos(alpha) v_x - sin(alpha) v_y) / r + ^4 sigma_iz``: the speed along
   the slope over r, plus the rotation of what carries the wheel about its axle (Eq. 2: the
   encoder turns with the carrier). ``sigma`` is measured, so it is not scaled by ``c``.

Generalisation to the holonomic body twist (vx, vy, wz) and to tilted carriers, documented and
equal to the above for ``vy = wz = 0`` with the links unrolled:

* ``|V0|`` in Eq. (14) becomes ``V_bound``, the largest wheel-centre speed the command asks for on
  flat ground at rest links, ``max_i |V + Omega × p_i|``; for a forward command every wheel's is
  ``|V0|``. A per-wheel bound would collapse ``c`` to 0 for a wheel near the turning centre.
* The slope of Eq. (18) lies along the wheel's horizontal direction of travel ``h_i`` (of the
  command at rest): ``n_i`` is in the vertical plane through ``h_i``, perpendicular to ``v_i``, on
  the side of the ground: below the wheel, or ahead of it while it rises (a wheel rising at a
  wall with a small backward speed still climbs forward; measured with the simulator's true
  state, this halves the error at the wall, ``stepclimb-experiment kinematics``).
* A wheel pushes its centre along its rim at the contact, ``t_i = e_i × n_i``, where ``e_i`` is
  its positive axle (``y × d_i`` at rest) turned with its carrier; its rollers carry the rest. So
  Eq. (17) reads ``omega_i = c v_i · t_i / (r |t_i|^2) - sigma_i · e_i``. For the paper's forward
  wheels on an unrolled carrier ``t_i`` is the unit slope direction and ``-sigma · e = sigma_z``;
  a wheel whose rollers carry the motion (wheels 2 and 6 going forward) does not turn to climb.
* A zero command gives zero references, ``c = 1``: Eq. (14) degenerates at ``V0 = 0`` (``c = 0``,
  leaving ``omega = sigma_z``), and a stopped vehicle must not drive its wheels from sensor noise.

Fixed (the paper's baseline, Sec. 3.1): every wheel from the command alone,
``omega_i = d_i · (V + Omega × p_i) / r`` at rest positions, whatever the configuration.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from stepclimb_ros.core.errors import ControlConfigError, JointInputError
from stepclimb_ros.core.kinematics import KinematicModel

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from stepclimb_ros.core.kinematics import BodyTwist, CarrierMotion
    from stepclimb_ros.core.vehicle import Vehicle

ChoiceT = TypeVar("ChoiceT", bound=enum.Enum)
AxleGroup = tuple[float, float, float, tuple[tuple[int, float, float, float], ...]]
"""A carrier's wheels on one axle at rest: the axle, then per wheel ``(index, rest position)``."""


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
    """``value`` as a member of the string enum ``choices``; a :class:`ControlConfigError` names
    the parameter, the value and the choices otherwise."""
    try:
        return choices(value)
    except ValueError:
        raise ControlConfigError(f"{parameter} = {value!r}: expected one of {[c.value for c in choices]}") from None


@dataclass(frozen=True)
class WheelReferences:
    """One reference update, rows in the vehicle's wheel order.

    ``omega`` is built with the update; the other arrays are built from ``rows`` when first read,
    since the control loop reads only ``omega`` and ``c``.
    """

    names: tuple[str, ...]
    mode: Mode
    c: float
    """Eq. (15) scaling coefficient, in (0, 1]."""
    omega: NDArray[np.float64]
    """Wheel rotation speed references from Eq. (17), rad/s, positive pushes along the drive direction."""
    body_velocity: tuple[float, float, float]
    """``^4 v_4`` the derivation started from (Eq. 13 or its estimate), m/s in frame {4}."""
    rows: tuple[tuple[float, float, float, float, float, float], ...]
    """Per wheel ``(v_x, v_y, v_z, alpha, drive / r, sigma term)``: the unscaled velocity, Eq. (18)'s
    alpha, and Eq. (17)'s two terms before scaling (``omega = c drive / r + sigma term``)."""

    @cached_property
    def velocity(self) -> NDArray[np.float64]:
        """``^4 v_i`` before scaling, shape (wheels, 3), m/s."""
        return np.array([row[:3] for row in self.rows])

    @cached_property
    def scaled_velocity(self) -> NDArray[np.float64]:
        """``v_i_out = c ^4 v_i`` (Eq. 15), shape (wheels, 3), m/s."""
        return self.c * self.velocity

    @cached_property
    def alpha(self) -> NDArray[np.float64]:
        """Per-wheel slope angle from Eq. (18), rad."""
        return np.array([row[3] for row in self.rows])

    @cached_property
    def omega_unscaled(self) -> NDArray[np.float64]:
        """Eq. (17) on the unscaled velocities (c = 1): the no-slip rates of the motion the
        derivation assumes, rad/s."""
        return np.array([row[4] + row[5] for row in self.rows])

    def omega_by_name(self) -> dict[str, float]:
        return {name: float(w) for name, w in zip(self.names, self.omega)}


class BodyVelocity(str, enum.Enum):
    """Where wheel 4 is going: the velocity ``^4 v_4`` the derivation starts from (Eq. 13)."""

    EQ13 = "eq13"
    """The paper: ``^4 v_4 = (V0, 0, 0)``, wheel 4 moves along x of the ground-aligned frame {4}
    (horizontally), also while it climbs."""
    ROW_MEDIAN = "row_median"
    """Piecewise-flat terrain: each wheel row in turn is assumed to move horizontally, which gives
    wheel 4's vertical speed from the joint rates; the median of the rows' estimates (wheel 4's own
    row gives Eq. 13) is right while at most one row is off the flat, and the rows are farther
    apart than one wheel's climb. ``|^4 v_4| = |V0|`` in the direction ``tan beta = v_y / |V0|``."""
    ODOMETRY = "odometry"
    """Wheel 4's velocity as measured (``odom``, :mod:`stepclimb_ros.core.odometry`), while the
    measurement is fresh; ``row_median`` without one."""
    FRONT_PATH = "front_path"
    """On a rise the front row has climbed, the direction of the path it took there
    (:mod:`stepclimb_ros.core.front_path`, placed by ``odom``'s distance) at ``|V0|``; ``row_median``
    elsewhere and without a fresh ``odom``."""

    @property
    def needs_odometry(self) -> bool:
        """The estimate reads ``odom`` (the reference node subscribes it only then)."""
        return self in (BodyVelocity.ODOMETRY, BodyVelocity.FRONT_PATH)

    @classmethod
    def parse(cls, value: str) -> BodyVelocity:
        return parse_choice(cls, "body_velocity", value)


class ReferenceGenerator:
    """Turns a body twist and the measured joints into per-wheel omega references."""

    def __init__(self, vehicle: Vehicle, body_velocity: BodyVelocity = BodyVelocity.ROW_MEDIAN) -> None:
        self.vehicle = vehicle
        self.model = KinematicModel(vehicle)
        self.body_velocity = body_velocity
        """The default estimate of ``^4 v_4`` for :meth:`compute`."""
        self._radius = vehicle.wheel_radius
        self._names = vehicle.wheel_names  # a property that builds the tuple: once, not per update
        self._rest = vehicle.rest_positions()
        self._drive = vehicle.drive_directions()
        self._joint_count = len(vehicle.joints)
        # Per wheel, everything the hot path reads: carrier, rest position x, rest x and z, drive d,
        # positive axle e = y × d at rest.
        self._wheels = tuple(
            (carrier, q, float(q[0]), float(q[2]), tuple(map(float, d)), e)
            for carrier, q, d, e in zip(self.model.carriers, self.model.offsets, self._drive, self.model.axles)
        )
        self._wheel_rows = {i: (i, *q, *e) for i, (q, e) in enumerate(zip(self.model.offsets, self.model.axles))}
        """Per wheel index: ``(index, rest position, axle at rest)``."""
        self._by_carrier = tuple(self._axle_groups(carrier) for carrier in range(len(self.model.link_names)))
        """Per carrier, its wheels grouped by their axle at rest: ``(axle, ((index, rest position),
        ...))``, so the hot loop reads each carrier's motion once and turns each axle once (the
        prototype's seven wheels have three: the back's forward and sideways ones, the front's)."""
        self._travel_cache: tuple[tuple[float, float, float], float, tuple[tuple[float, float, bool], ...]] = (
            (math.nan,) * 3,
            0.0,
            (),
        )
        self._rows = self.model.rows()
        """Per wheel row (the description's groups): ``(carrier, share of the row's wheels, centroid
        of those wheels at rest)`` for each carrier in it; the row's mean velocity is affine in them."""

    def _axle_groups(self, carrier: int) -> tuple[AxleGroup, ...]:
        """``carrier``'s wheels grouped by their axle at rest (see ``_by_carrier``)."""
        wheels: dict[tuple[float, float, float], list[tuple[int, float, float, float]]] = {}
        for i, (k, (qx, qy, qz), (ex, ey, ez)) in enumerate(
            zip(self.model.carriers, self.model.offsets, self.model.axles)
        ):
            if k == carrier:
                wheels.setdefault((float(ex), float(ey), float(ez)), []).append((i, float(qx), float(qy), float(qz)))
        return tuple((*axle, tuple(rows)) for axle, rows in wheels.items())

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
        angles: Sequence[float] | NDArray[np.float64],
        rates: Sequence[float] | NDArray[np.float64],
        mode: Mode = Mode.CONFIGURATION,
        body_velocity: BodyVelocity | None = None,
        reference_velocity: Sequence[float] | None = None,
    ) -> WheelReferences:
        """References for every wheel. ``angles``/``rates`` follow ``vehicle.joint_names``.

        ``body_velocity`` chooses the estimate of ``^4 v_4`` (default: the generator's);
        ``reference_velocity`` gives ``^4 v_4`` itself (m/s, frame {4}), for a known true motion.
        Raises :class:`JointInputError` when an angle or rate is not finite or there are not one
        per joint: a NaN must never become a wheel command.
        """
        angles, rates = self._joint_input(angles, rates)
        if mode is Mode.FIXED or twist.is_zero:
            return self._fixed(twist, mode)
        return self._configuration(twist, angles, rates, body_velocity or self.body_velocity, reference_velocity)

    def _joint_input(
        self, angles: Sequence[float] | NDArray[np.float64], rates: Sequence[float] | NDArray[np.float64]
    ) -> tuple[list[float], list[float]]:
        """The joint angles and rates as floats, one per joint, all finite; a :class:`JointInputError`
        that names them otherwise."""
        angles = [float(a) for a in angles]
        rates = [float(r) for r in rates]
        if len(angles) != self._joint_count or len(rates) != self._joint_count:
            raise JointInputError(
                f"expected {self._joint_count} joint angles and rates for {list(self.vehicle.joint_names)}, "
                f"got {len(angles)} and {len(rates)}"
            )
        # A sum is finite when every value is (or all are finite and it overflowed: then look closer).
        if not math.isfinite(sum(angles) + sum(rates)) and not all(math.isfinite(v) for v in angles + rates):
            names = self.vehicle.joint_names
            raise JointInputError(
                f"joint input is not finite: angles {dict(zip(names, angles))}, rates {dict(zip(names, rates))}"
            )
        return angles, rates

    def unit_motion(
        self,
        angles: Sequence[float] | NDArray[np.float64],
        rates: Sequence[float] | NDArray[np.float64],
        wheels: Sequence[int],
    ) -> tuple[tuple[float, float, float], list[tuple[float, float, float, float]]]:
        """What the odometry needs of a forward command at 1 m/s (:mod:`stepclimb_ros.core.odometry`):
        the ``row_median`` direction ``u`` of ``^4 v_4`` (Eq. 13's estimate, ``|u| = 1``) and, for
        each wheel index in ``wheels``, ``(v_x, v_y, v_z, sigma term)``: its centre velocity with
        wheel 4 moving at ``u`` (Eqs. 7-12) and Eq. 17's ``-sigma · e``. The same numbers as
        ``compute(BodyTwist(1.0), angles, rates).rows`` (the same operations in the same order),
        without Eqs. 14-18, which the odometry does not read: about a third of the time."""
        angles, rates = self._joint_input(angles, rates)
        carriers = self.model.carrier_motion((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), angles, rates)
        ux, uy, uz = self._row_median(1.0, -0.0, carriers)  # BodyTwist(1.0) in frame {4}: vz = -vy = -0.0
        rows = []
        for index in wheels:
            (m0, m1, m2, m3, m4, m5, m6, m7, m8), (c0, c1, c2), (sx, sy, sz), a = carriers[self.model.carriers[index]]
            _, qx, qy, qz, ex_, ey_, ez_ = self._wheel_rows[index]
            ex = a[0] * ex_ + a[1] * ey_ + a[2] * ez_
            ey = a[3] * ex_ + a[4] * ey_ + a[5] * ez_
            ez = a[6] * ex_ + a[7] * ey_ + a[8] * ez_
            rows.append(
                (
                    m0 * qx + m1 * qy + m2 * qz + (c0 + ux),
                    m3 * qx + m4 * qy + m5 * qz + (c1 + uy),
                    m6 * qx + m7 * qy + m8 * qz + (c2 + uz),
                    -(sx * ex + sy * ey + sz * ez),
                )
            )
        return (ux, uy, uz), rows

    def _fixed(self, twist: BodyTwist, mode: Mode) -> WheelReferences:
        radius = self._radius
        rows = tuple(
            (nx, ny, nz, 0.0, (dx * nx + dz * nz) / radius, 0.0)
            for (nx, ny, nz), (_, _, _, _, (dx, _, dz), _) in zip(self._nominal_rows(twist), self._wheels)
        )
        return WheelReferences(
            names=self._names,
            mode=mode,
            c=1.0,
            omega=np.array([row[4] for row in rows]),
            body_velocity=(twist.vx, 0.0, -twist.vy),
            rows=rows,
        )

    def _configuration(
        self,
        twist: BodyTwist,
        angles: list[float],
        rates: list[float],
        body_velocity: BodyVelocity,
        reference_velocity: Sequence[float] | None,
    ) -> WheelReferences:
        vx, vz, wy = twist.vx, -twist.vy, twist.wz
        # Every carrier's motion with wheel 4 at rest: the joints' share of each wheel's velocity.
        carriers = self.model.carrier_motion((0.0, 0.0, 0.0), (0.0, wy, 0.0), angles, rates)
        if reference_velocity is not None:
            ux, uy, uz = (float(v) for v in reference_velocity)
        elif body_velocity is BodyVelocity.EQ13:
            ux, uy, uz = vx, 0.0, vz  # Eq. (13) on frame {4}
        else:
            ux, uy, uz = self._row_median(vx, vz, carriers)
        bound_sq, travel = self._travel(vx, vz, wy)
        count = len(travel)
        rows = [(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)] * count  # filled below, in wheel order
        fastest_sq = 0.0
        inverse_radius = 1.0 / self._radius
        hypot, atan2 = math.hypot, math.atan2  # local names: this loop is the update's cost
        for (
            (m0, m1, m2, m3, m4, m5, m6, m7, m8),
            (c0, c1, c2),
            (sx, sy, sz),
            (a0, a1, a2, a3, a4, a5, a6, a7, a8),
        ), axles in zip(carriers, self._by_carrier):
            c0, c1, c2 = c0 + ux, c1 + uy, c2 + uz
            for ex_, ey_, ez_, wheels in axles:
                # The axle turned with the carrier, and Eq. (17)'s sigma term: one per carrier and axle.
                ex = a0 * ex_ + a1 * ey_ + a2 * ez_
                ey = a3 * ex_ + a4 * ey_ + a5 * ez_
                ez = a6 * ex_ + a7 * ey_ + a8 * ez_
                spin = -(sx * ex + sy * ey + sz * ez)
                for i, qx, qy, qz in wheels:
                    v0 = m0 * qx + m1 * qy + m2 * qz + c0
                    v1 = m3 * qx + m4 * qy + m5 * qz + c1
                    v2 = m6 * qx + m7 * qy + m8 * qz + c2
                    speed_sq = v0 * v0 + v1 * v1 + v2 * v2
                    if speed_sq > fastest_sq:  # max(), without its call: the same for every input, NaN too
                        fastest_sq = speed_sq
                    hx, hz, backwards = travel[i]
                    along = v0 * hx + v2 * hz
                    slope = hypot(along, v1)
                    # The ground is below the wheel, or ahead of it while it rises (a wall): a rising
                    # wheel climbs forward unless it moves back faster than it rises.
                    sign = -1.0 if along + (v1 if v1 > 0.0 else 0.0) < 0.0 else 1.0
                    # Eq. (6): the ground's normal n lies in the plane of travel, perpendicular to the velocity.
                    if slope > 0.0:
                        gx, gy, gz = -sign * v1 * hx / slope, sign * along / slope, -sign * v1 * hz / slope
                    else:
                        gx, gy, gz = 0.0, 1.0, 0.0
                    # The wheel pushes its centre along t = e × n (its rim at the contact), its
                    # rollers carry the rest.
                    tx, ty, tz = ey * gz - ez * gy, ez * gx - ex * gz, ex * gy - ey * gx
                    tt = tx * tx + ty * ty + tz * tz
                    drive = (v0 * tx + v1 * ty + v2 * tz) / tt if tt > 1e-12 else 0.0
                    # Eq. (18)'s alpha in the wheel's own frame (x along d): mirrored for a wheel driving backwards.
                    alpha = atan2(-sign * v1, sign * along)
                    rows[i] = (
                        v0,
                        v1,
                        v2,
                        -alpha if backwards else alpha,
                        drive * inverse_radius,
                        spin,
                    )
        # Eq. (14) and c = min c_i: only the fastest wheel can set it.
        c = math.sqrt(bound_sq / fastest_sq) if fastest_sq > bound_sq else 1.0
        if not math.isfinite(fastest_sq):  # finite but huge input overflowed: never a wheel command
            raise JointInputError(
                f"the wheel velocities overflow for the command {twist} and joint angles {angles}, rates {rates}"
            )
        return WheelReferences(
            names=self._names,
            mode=Mode.CONFIGURATION,
            c=c,
            # Eq. (17) on the scaled velocity (Eq. 15); sigma is measured, so it is not scaled.
            omega=np.array([c * row[4] + row[5] for row in rows]),
            body_velocity=(ux, uy, uz),
            rows=tuple(rows),
        )

    def _travel(self, vx: float, vz: float, wy: float) -> tuple[float, tuple[tuple[float, float, bool], ...]]:
        """What depends on the command alone, kept for the last command (it changes only while the
        twist ramps): the bound ``V_bound^2`` of Eq. (14) and per wheel its horizontal direction of
        travel ``h`` at rest links, ``V + Omega × p`` (the terrain's slope lies along it, Eq. 18),
        and whether it drives backwards along it."""
        key, bound_sq, travel = self._travel_cache
        if key == (vx, vz, wy):
            return bound_sq, travel
        rows = []
        bound_sq = 0.0
        for _, _, px, pz, (dx, _, dz), _ in self._wheels:
            nx, nz = vx + wy * pz, vz - wy * px
            nominal_sq = nx * nx + nz * nz
            bound_sq = max(bound_sq, nominal_sq)
            norm = math.sqrt(nominal_sq)
            hx, hz = (nx / norm, nz / norm) if norm > 0.0 else (dx, dz)
            rows.append((hx, hz, dx * hx + dz * hz < 0.0))
        self._travel_cache = ((vx, vz, wy), bound_sq, tuple(rows))  # one assignment: safe across threads
        return bound_sq, self._travel_cache[2]

    def _row_median(self, vx: float, vz: float, carriers: list[CarrierMotion]) -> tuple[float, float, float]:
        """:attr:`BodyVelocity.ROW_MEDIAN`: row k horizontal gives ``v_4y = -(v_y of row k's centroid,
        wheel 4 at rest)``; the median over the rows, then ``|v_4| = |V0|``."""
        estimates = []
        for parts in self._rows:
            lift = 0.0
            for carrier, weight, (x, y, z) in parts:
                m, c, _, _ = carriers[carrier]
                lift += weight * (m[3] * x + m[4] * y + m[5] * z + c[1])
            estimates.append(-lift)
        estimates.sort()
        count = len(estimates)
        climb = estimates[count // 2] if count % 2 else 0.5 * (estimates[count // 2 - 1] + estimates[count // 2])
        speed = math.hypot(vx, vz)
        if speed == 0.0:
            return 0.0, 0.0, 0.0
        scale = speed / math.hypot(speed, climb)  # tan beta = v_4y / |V0|
        return vx * scale, climb * scale, vz * scale
