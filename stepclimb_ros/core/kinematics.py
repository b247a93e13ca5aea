"""Wheel velocity and rotation vectors in frame {4} from the body twist and the passive joints.

This is the paper's Eq. (1), ``v_{i+1} = v_i + sigma_i × P_{i+1}``, applied over the link tree
with exact rigid-body kinematics. For a wheel on a passive link (pitch ``theta`` about the body's
lateral axis through the joint point J, then roll ``gamma`` about the link's longitudinal axis,
which passes ``b`` above J):

* link orientation ``R = Rz(theta) Rx(gamma)``; wheel centre ``p = J + Rz(theta) h + R q`` with
  ``h = (0, b, 0)`` and ``q`` the wheel's rest offset from the roll axis;
* the link's rotation vector relative to the body (the paper's Eqs. 11-12 give
  ``(gamma_dot, 0, theta_dot)``; the roll axis turns with the pitch, so exactly it is)
  ``omega_link = (gamma_dot cos theta, gamma_dot sin theta, theta_dot)``;
* the wheel velocity ``v = V + Omega × p + omega_link × (p - J) - gamma_dot b z``, the last term
  because the roll axis does not pass through J when ``b != 0``.

For the prototype this reproduces Eqs. (7)-(10) where the printed equations are rigid-body
motion, and differs where they are not: ``test/core/test_paper_oracle.py`` shows each place.
Body wheels move with the body: ``v = V + Omega × p``, ``sigma = Omega``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stepclimb_ros.core.errors import CommandError, JointInputError
from stepclimb_ros.core.vehicle import BODY

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from numpy.typing import NDArray

    from stepclimb_ros.core.vehicle import Vehicle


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


class _LinkGeometry:
    """Precomputed per-link data: joint indices, joint point J and the paper's b."""

    def __init__(self, vehicle: Vehicle, link_name: str) -> None:
        link = vehicle.link(link_name)
        joint_index = {name: i for i, name in enumerate(vehicle.joint_names)}
        self.pitch = joint_index[link.pitch_joint]
        self.roll = joint_index[link.roll_joint]
        self.joint = link.joint_position
        self.b = link.roll_axis_height


_Carrier = tuple[tuple[float, ...], tuple[float, float, float], tuple[float, float, float]]


class KinematicModel:
    """Eqs. (1)-(12) for any vehicle description: body twist and joints -> wheel motion in {4}.

    Scalar Python on purpose: for a handful of wheels numpy's per-call overhead costs more than the
    arithmetic (see ``bench/bench_reference.py``).
    """

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self._links = [_LinkGeometry(vehicle, link.name) for link in vehicle.links]
        carrier_of = {link.name: k + 1 for k, link in enumerate(vehicle.links)}  # 0 is the body
        self.carriers = tuple(0 if w.link == BODY else carrier_of[w.link] for w in vehicle.wheels)
        offsets = []
        for wheel, carrier in zip(vehicle.wheels, self.carriers):
            if carrier == 0:
                offsets.append(wheel.position)
            else:
                link = self._links[carrier - 1]
                j = link.joint
                # q: rest offset of the wheel centre from the roll axis point J + h.
                offsets.append((wheel.position[0] - j[0], wheel.position[1] - j[1] - link.b, wheel.position[2] - j[2]))
        self.offsets = tuple(offsets)

    def carrier_motion(
        self, linear: tuple[float, float, float], angular: tuple[float, float, float], angles: Sequence[float], rates: Sequence[float]
    ) -> list[_Carrier]:
        """Per carrier (body first, then each link): ``(M, const, sigma)`` with ``v = M q + const``.

        For the body ``M = [Omega]x``; for a link ``M = [sigma]x R`` and
        ``const = V + sigma × t - omega_link × J - gamma_dot b z`` (module docstring).
        """
        wx, wy, wz = angular
        carriers: list[_Carrier] = [((0.0, -wz, wy, wz, 0.0, -wx, -wy, wx, 0.0), linear, angular)]
        for link in self._links:
            theta, gamma = angles[link.pitch], angles[link.roll]
            ox_, oz = rates[link.roll], rates[link.pitch]  # gamma_dot, theta_dot
            ct, st, cg, sg = math.cos(theta), math.sin(theta), math.cos(gamma), math.sin(gamma)
            ox, oy = ox_ * ct, ox_ * st  # omega_link = (gamma_dot cos theta, gamma_dot sin theta, theta_dot)
            sx, sy, sz = wx + ox, wy + oy, wz + oz
            jx, jy, jz = link.joint
            b = link.b
            tx, ty, tz = jx - st * b, jy + ct * b, jz  # t = J + Rz(theta) h, a point on the roll axis
            # Columns of R = Rz(theta) Rx(gamma).
            r00, r01, r02 = ct, -st * cg, st * sg
            r10, r11, r12 = st, ct * cg, -ct * sg
            r20, r21, r22 = 0.0, sg, cg
            m = (
                sy * r20 - sz * r10, sy * r21 - sz * r11, sy * r22 - sz * r12,
                sz * r00 - sx * r20, sz * r01 - sx * r21, sz * r02 - sx * r22,
                sx * r10 - sy * r00, sx * r11 - sy * r01, sx * r12 - sy * r02,
            )  # fmt: skip
            const = (
                linear[0] + (sy * tz - sz * ty) - (oy * jz - oz * jy),
                linear[1] + (sz * tx - sx * tz) - (oz * jx - ox * jz),
                linear[2] + (sx * ty - sy * tx) - (ox * jy - oy * jx) - ox_ * b,
            )
            carriers.append((m, const, (sx, sy, sz)))
        return carriers

    def wheel_motion(
        self,
        linear: Sequence[float],
        angular: Sequence[float],
        angles: Sequence[float],
        rates: Sequence[float],
    ) -> WheelMotion:
        """Every wheel's velocity ``^4 v_i`` and rotation vector ``^4 sigma_i`` (Eqs. 1, 7-12).

        ``linear`` and ``angular`` are the body twist in frame {4}; ``angles`` (rad) and ``rates``
        (rad/s) follow ``vehicle.joint_names``.
        """
        carriers = self.carrier_motion(
            (float(linear[0]), float(linear[1]), float(linear[2])),
            (float(angular[0]), float(angular[1]), float(angular[2])),
            [float(a) for a in angles],
            [float(r) for r in rates],
        )
        velocity = []
        rotation = []
        for carrier, (qx, qy, qz) in zip(self.carriers, self.offsets):
            m, c, sigma = carriers[carrier]
            velocity.append(
                (
                    m[0] * qx + m[1] * qy + m[2] * qz + c[0],
                    m[3] * qx + m[4] * qy + m[5] * qz + c[1],
                    m[6] * qx + m[7] * qy + m[8] * qz + c[2],
                )
            )
            rotation.append(sigma)
        return WheelMotion(velocity=np.array(velocity), rotation=np.array(rotation))

    def wheel_positions(self, angles: Sequence[float]) -> NDArray[np.float64]:
        """Wheel centres in frame {4} for the given joint angles, shape (wheels, 3) (m)."""
        positions = []
        for carrier, q in zip(self.carriers, self.offsets):
            if carrier == 0:
                positions.append(q)
                continue
            link = self._links[carrier - 1]
            theta, gamma = float(angles[link.pitch]), float(angles[link.roll])
            ct, st, cg, sg = math.cos(theta), math.sin(theta), math.cos(gamma), math.sin(gamma)
            rotation = np.array([[ct, -st * cg, st * sg], [st, ct * cg, -ct * sg], [0.0, sg, cg]])
            roll_point = np.array(link.joint) + np.array([-st * link.b, ct * link.b, 0.0])
            positions.append(tuple(rotation @ np.array(q) + roll_point))
        return np.array(positions, dtype=float)
