"""Wheel velocity and rotation vectors in frame {4} from wheel 4's velocity and the joints.

This is the paper's Eq. (1), ``v_{i+1} = v_i + sigma_i × P_{i+1}``, applied over the link tree
with exact rigid-body kinematics. Frame {4} has its origin at wheel 4's axle and is
ground-aligned (``y`` up, "perpendicular to the ground", Sec. 2.1); it turns only with the
vehicle's yaw. The links form a tree (:mod:`stepclimb_ros.core.vehicle`):

* the root link, the back, carries the body wheels (wheel 4 among them) and its own. Its joints
  are its attitude (tilt sensors): ``A = Rz(theta2) Rx(gamma2)`` about wheel 4's axle, and its
  rotation vector is ``sigma = Omega + (gamma2_dot cos theta2, gamma2_dot sin theta2, theta2_dot)``
  (the paper's Eq. 12 prints ``(gamma_dot, 0, theta_dot)``; the roll axis turns with the pitch);
* a link hanging from a parent P turns by ``R = Rz(theta) Rx(gamma)`` relative to it, about the
  pitch joint point J, then about the roll axis ``b`` above J (all in P's rest coordinates). So
  its orientation is ``A = A_P R``, its rotation vector ``sigma = sigma_P + A_P omega_rel`` with
  ``omega_rel = (gamma_dot cos theta, gamma_dot sin theta, theta_dot)``, and a point at rest
  position x moves with ``v = v_P(y) + A_P (omega_rel × (y - J) - gamma_dot b z)``, where
  ``y = J + Rz(theta) h + R (x - J - h)``, ``h = (0, b, 0)``, is where x sits in P's rest
  coordinates.

Every carrier's velocity field is affine in the rest position: ``v = M x + const``, with
``M = [sigma]x A``. With the back level (theta2 = gamma2 = 0) this reproduces Eqs. (7)-(10)
where the printed equations are rigid-body motion, and differs where they are not:
``test/core/test_paper_oracle.py`` shows each place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stepclimb_ros.core.errors import CommandError, JointInputError
from stepclimb_ros.core.vehicle import GROUND

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from numpy.typing import NDArray

    from stepclimb_ros.core.vehicle import Vehicle

    Values = Sequence[float] | NDArray[np.float64]
    """Numbers by index: a list from a message, or an array from the simulator and the tests."""


@dataclass(frozen=True)
class BodyTwist:
    """Commanded planar twist of frame {4}, in REP-103 terms as ``cmd_vel`` carries it.

    ``vx`` forward and ``vy`` to the left (m/s), ``wz`` yaw rate counter-clockwise seen from above
    (rad/s). In the paper's frame {4} (x forward, y up, z right) that is the linear velocity
    ``(vx, 0, -vy)`` and the rotation vector ``(0, wz, 0)``.
    """

    vx: float
    vy: float = 0.0
    wz: float = 0.0

    def __post_init__(self) -> None:
        for name in ("vx", "vy", "wz"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise CommandError(f"body twist {name} = {value!r}: expected a finite number")

    @property
    def linear(self) -> NDArray[np.float64]:
        """Linear velocity of the reference wheel centre in frame {4} (m/s)."""
        return np.array([self.vx, 0.0, -self.vy])

    @property
    def angular(self) -> NDArray[np.float64]:
        """Rotation vector of the body in frame {4} (rad/s)."""
        return np.array([0.0, self.wz, 0.0])

    @property
    def is_zero(self) -> bool:
        return self.vx == 0.0 and self.vy == 0.0 and self.wz == 0.0


@dataclass(frozen=True)
class WheelMotion:
    """Velocity and rotation vector of every wheel in frame {4}, rows in the vehicle's wheel order."""

    velocity: NDArray[np.float64]
    """Shape (wheels, 3), m/s: the paper's ``^4 v_i``."""
    rotation: NDArray[np.float64]
    """Shape (wheels, 3), rad/s: the paper's ``^4 sigma_i``, the rotation vector of what carries the wheel."""
    axle: NDArray[np.float64]
    """Shape (wheels, 3): each wheel's positive rotation axis ``e = y × d`` turned with its carrier
    (a positive omega about it pushes along the drive direction ``d`` on level ground)."""


class JointVector:
    """Joint angles and rates as arrays in the vehicle's joint order, built from names."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.names = vehicle.joint_names
        self._index = {name: i for i, name in enumerate(self.names)}

    def from_mapping(
        self, angles: Mapping[str, float], rates: Mapping[str, float]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Angles (rad) and rates (rad/s) by joint name; joints left out are at zero.

        Raises :class:`JointInputError` for an unknown name or a non-finite value.
        """
        result = (np.zeros(len(self.names)), np.zeros(len(self.names)))
        for kind, values, target in (("angle", angles, result[0]), ("rate", rates, result[1])):
            for name, value in values.items():
                if name not in self._index:
                    raise JointInputError(f"unknown joint {name!r} (for its {kind}); joints are {list(self.names)}")
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                    raise JointInputError(f"joint {name!r} {kind} = {value!r}: expected a finite number")
                target[self._index[name]] = float(value)
        return result


Matrix = tuple[float, float, float, float, float, float, float, float, float]
"""3x3, row-major."""
Vector = tuple[float, float, float]
IDENTITY: Matrix = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def joint_rotation(theta: float, gamma: float) -> tuple[Matrix, float, float]:
    """``Rz(theta) Rx(gamma)`` (pitch, then roll about the pitched longitudinal axis), with
    ``cos theta`` and ``sin theta``."""
    ct, st, cg, sg = math.cos(theta), math.sin(theta), math.cos(gamma), math.sin(gamma)
    return (ct, -st * cg, st * sg, st, ct * cg, -ct * sg, 0.0, sg, cg), ct, st


def _mul(a: Matrix, b: Matrix) -> Matrix:
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = b
    return (
        a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8,
        a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8,
        a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8,
    )  # fmt: skip


def _apply(a: Matrix, x: float, y: float, z: float) -> Vector:
    return (a[0] * x + a[1] * y + a[2] * z, a[3] * x + a[4] * y + a[5] * z, a[6] * x + a[7] * y + a[8] * z)


def _offset(rotation: Matrix, ct: float, st: float, joint: Vector, b: float) -> Vector:
    """``t`` of ``y = R x + t``: where a link's rest point x sits in its parent's rest coordinates
    is ``J + Rz(theta) h + R (x - J - h)`` with ``h = (0, b, 0)`` (module docstring)."""
    jx, jy, jz = joint
    kx, ky, kz = _apply(rotation, jx, jy + b, jz)
    return jx - st * b - kx, jy + ct * b - ky, jz - kz


def _skew_times(s: Vector, a: Matrix) -> Matrix:
    """``[s]x A``: the velocity field of a body turning at ``s`` with orientation ``A``."""
    sx, sy, sz = s
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    return (
        sy * a6 - sz * a3, sy * a7 - sz * a4, sy * a8 - sz * a5,
        sz * a0 - sx * a6, sz * a1 - sx * a7, sz * a2 - sx * a8,
        sx * a3 - sy * a0, sx * a4 - sy * a1, sx * a5 - sy * a2,
    )  # fmt: skip


class _LinkGeometry:
    """Precomputed per-link data: joint indices, parent carrier, joint point J and the paper's b."""

    def __init__(self, vehicle: Vehicle, link_name: str, parent: int) -> None:
        link = vehicle.link(link_name)
        joint_index = {name: i for i, name in enumerate(vehicle.joint_names)}
        self.pitch = joint_index[link.pitch_joint]
        self.roll = joint_index[link.roll_joint]
        self.parent = parent
        """Index of the parent carrier, -1 for the ground (the root link)."""
        self.joint = link.joint_position
        self.b = link.roll_axis_height


CarrierMotion = tuple[Matrix, Vector, Vector, Matrix]
"""``(M, const, sigma, A)`` of one carrier: a point at rest position x moves with ``M x + const``;
``sigma`` is the carrier's rotation vector and ``A`` its orientation in frame {4}."""


def _ordered_links(vehicle: Vehicle) -> list[str]:
    """Link names, every parent before its children; the root first."""
    ordered = [vehicle.root_link.name]
    remaining = [link for link in vehicle.links if link.parent != GROUND]
    while remaining:
        ready = [link for link in remaining if link.parent in ordered]
        ordered += [link.name for link in ready]
        remaining = [link for link in remaining if link not in ready]
    return ordered


class KinematicModel:
    """Eqs. (1)-(12) for any vehicle description: wheel 4's velocity, the frame's yaw rate and the
    joints -> every wheel's motion in frame {4}.

    Scalar Python on purpose: for a handful of wheels numpy's per-call overhead costs more than the
    arithmetic (see ``bench/bench_reference.py``).
    """

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        order = _ordered_links(vehicle)
        position = {name: k for k, name in enumerate(order)}
        self._links = [
            _LinkGeometry(
                vehicle, name, -1 if vehicle.link(name).parent == GROUND else position[vehicle.link(name).parent]
            )
            for name in order
        ]
        self.link_names = tuple(order)
        """Carrier k is link ``link_names[k]``; carrier 0 is the root link, which carries the body wheels."""
        self.carriers = tuple(position[vehicle.carrier_link(w).name] for w in vehicle.wheels)
        self.offsets = tuple(wheel.position for wheel in vehicle.wheels)
        """Each wheel's rest position: the x of ``v = M x + const``."""
        up = (0.0, 1.0, 0.0)
        self.axles = tuple(_cross(up, wheel.drive_direction) for wheel in vehicle.wheels)
        """Each wheel's positive rotation axis at rest, ``e = y × d``."""

    def rows(self) -> tuple[tuple[tuple[int, float, Vector], ...], ...]:
        """:meth:`row_parts` of every row, in the order the description first names each group."""
        return tuple(self.row_parts(group) for group in dict.fromkeys(wheel.group for wheel in self.vehicle.wheels))

    def row_parts(self, group: str) -> tuple[tuple[int, float, Vector], ...]:
        """The wheels of one row (a description's ``group``) by carrier: ``(carrier, share of the
        row's wheels, centroid of those wheels at rest)``; the row's centroid is the shares' sum of
        ``A x + a`` (:meth:`carrier_poses`), and its velocity is affine in the carriers' motion."""
        members = [
            (carrier, q)
            for carrier, q, wheel in zip(self.carriers, self.offsets, self.vehicle.wheels)
            if wheel.group == group
        ]
        parts = []
        for carrier in dict.fromkeys(carrier for carrier, _ in members):
            points = [q for k, q in members if k == carrier]
            x, y, z = (sum(q[i] for q in points) / len(points) for i in range(3))
            parts.append((carrier, len(points) / len(members), (float(x), float(y), float(z))))
        return tuple(parts)

    def carrier_motion(
        self, linear: Vector, angular: Vector, angles: Sequence[float], rates: Sequence[float]
    ) -> list[CarrierMotion]:
        """Per carrier, in :attr:`link_names` order: ``(M, const, sigma, A)`` (module docstring).

        ``linear`` is wheel 4's velocity and ``angular`` frame {4}'s rotation vector (the yaw rate
        about y), both in frame {4}.
        """
        carriers: list[CarrierMotion] = []
        for link in self._links:
            rotation, ct, st = joint_rotation(angles[link.pitch], angles[link.roll])
            gamma_dot, theta_dot = rates[link.roll], rates[link.pitch]
            wx, wy, wz = gamma_dot * ct, gamma_dot * st, theta_dot  # omega_rel
            if link.parent < 0:
                # The root turns about wheel 4's axle (validated): const is wheel 4's velocity.
                sigma = (angular[0] + wx, angular[1] + wy, angular[2] + wz)
                carriers.append((_skew_times(sigma, rotation), linear, sigma, rotation))
                continue
            m_p, c_p, s_p, a_p = carriers[link.parent]
            orientation = _mul(a_p, rotation)
            rx, ry, rz = _apply(a_p, wx, wy, wz)
            sigma = (s_p[0] + rx, s_p[1] + ry, s_p[2] + rz)
            jx, jy, jz = link.joint
            b = link.b
            tx, ty, tz = _offset(rotation, ct, st, link.joint, b)
            px, py, pz = _apply(m_p, tx, ty, tz)
            dx, dy, dz = tx - jx, ty - jy, tz - jz
            qx, qy, qz = _apply(a_p, wy * dz - wz * dy, wz * dx - wx * dz, wx * dy - wy * dx - gamma_dot * b)
            const = (c_p[0] + px + qx, c_p[1] + py + qy, c_p[2] + pz + qz)
            carriers.append((_skew_times(sigma, orientation), const, sigma, orientation))
        return carriers

    def wheel_motion(
        self,
        linear: Values,
        angular: Values,
        angles: Values,
        rates: Values,
    ) -> WheelMotion:
        """Every wheel's velocity ``^4 v_i``, rotation vector ``^4 sigma_i`` and axle (Eqs. 1, 7-12).

        ``linear`` is wheel 4's velocity and ``angular`` frame {4}'s rotation (yaw), both in frame
        {4}; ``angles`` (rad) and ``rates`` (rad/s) follow ``vehicle.joint_names``.
        """
        carriers = self.carrier_motion(
            (float(linear[0]), float(linear[1]), float(linear[2])),
            (float(angular[0]), float(angular[1]), float(angular[2])),
            [float(a) for a in angles],
            [float(r) for r in rates],
        )
        velocity = []
        rotation = []
        axle = []
        for carrier, (x, y, z), (ex, ey, ez) in zip(self.carriers, self.offsets, self.axles):
            m, c, sigma, orientation = carriers[carrier]
            vx, vy, vz = _apply(m, x, y, z)
            velocity.append((vx + c[0], vy + c[1], vz + c[2]))
            rotation.append(sigma)
            axle.append(_apply(orientation, ex, ey, ez))
        return WheelMotion(velocity=np.array(velocity), rotation=np.array(rotation), axle=np.array(axle))

    def carrier_poses(self, angles: Values) -> list[tuple[Matrix, Vector]]:
        """Per carrier: ``(A, a)``, so a point at rest position x is at ``A x + a`` in frame {4}."""
        poses: list[tuple[Matrix, Vector]] = []
        for link in self._links:
            rotation, ct, st = joint_rotation(float(angles[link.pitch]), float(angles[link.roll]))
            if link.parent < 0:
                poses.append((rotation, (0.0, 0.0, 0.0)))
                continue
            a_p, o_p = poses[link.parent]
            tx, ty, tz = _apply(a_p, *_offset(rotation, ct, st, link.joint, link.b))
            poses.append((_mul(a_p, rotation), (tx + o_p[0], ty + o_p[1], tz + o_p[2])))
        return poses

    def wheel_positions(self, angles: Values) -> NDArray[np.float64]:
        """Wheel centres in frame {4} for the given joint angles, shape (wheels, 3) (m)."""
        poses = self.carrier_poses(angles)
        positions = []
        for carrier, (x, y, z) in zip(self.carriers, self.offsets):
            orientation, origin = poses[carrier]
            px, py, pz = _apply(orientation, x, y, z)
            positions.append((px + origin[0], py + origin[1], pz + origin[2]))
        return np.array(positions, dtype=float)


def _cross(a: Sequence[float], b: Sequence[float]) -> Vector:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
