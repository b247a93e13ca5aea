"""The simulator's ground truth as message data: what slip (Eq. 19) and the climbing phase need,
carried in a bag of a simulated run beside the topics a robot publishes.

``ground_truth/wheels``  is a ``sensor_msgs/PointCloud2`` in the ``world`` frame with one point
per wheel, in the vehicle's wheel order (Foxglove and RViz draw the wheel centres), every field a
little-endian float64:

===================  =============================================================================
``x y z``            the wheel centre (m)
``vx vy vz``         the wheel centre's velocity (m/s)
``ground_rate``      rotation about the axle relative to the ground (rad/s), Eq. (19)'s omega
``path_speed``       wheel-centre speed along the rim at the contact (m/s), Eq. (19)'s v
``sliding_speed``    speed of the contact point over the terrain (m/s; 0 without contact)
``in_contact``       1 when the wheel touches the ground or a step, else 0
``torque``           the torque the drive applies (N m)
``reached_edge``     1 once the wheel's rim has reached the first step's edge face
``on_last_surface``  1 while the wheel rests on the last surface, past the last edge
===================  =============================================================================

``ground_truth/odometry`` is a ``nav_msgs/Odometry`` of frame {4}'s origin (``world`` to
``base_link``). The layout lives here once; the simulation's node and the experiment's bag
writer fill it, the bag analysis reads it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import NDArray

WHEELS_TOPIC = "ground_truth/wheels"
ODOMETRY_TOPIC = "ground_truth/odometry"
FRAME = "world"
BODY_FRAME = "base_link"
WHEEL_FIELDS = (
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "ground_rate",
    "path_speed",
    "sliding_speed",
    "in_contact",
    "torque",
    "reached_edge",
    "on_last_surface",
)
FLOAT64 = 8
"""sensor_msgs/PointField's datatype code for float64."""
POINT_STEP = 8 * len(WHEEL_FIELDS)


def field_offsets() -> list[tuple[str, int]]:
    """(name, byte offset) of every field of a point, as PointCloud2's ``fields`` lists them."""
    return [(name, 8 * index) for index, name in enumerate(WHEEL_FIELDS)]


@dataclass(frozen=True)
class WheelInstant:
    """Where every wheel is and how it moves at one instant, true (rows in the vehicle's wheel
    order): the fields the simulator's wheel state (:class:`stepclimb_ros.sim.world.WheelState`),
    the ground-truth topic (:class:`WheelTruth`) and a run's record share, declared once."""

    centre: NDArray[np.float64]
    """World position of each wheel centre (m), shape (wheels, 3)."""
    velocity: NDArray[np.float64]
    """World velocity of each wheel centre (m/s), shape (wheels, 3)."""
    ground_rate: NDArray[np.float64]
    """Wheel rotation about its axle relative to the ground (rad/s): the encoder speed plus the
    carrier's rotation about the axle (Eq. 2 turned round), the ``omega`` of Eq. (19)."""
    path_speed: NDArray[np.float64]
    """Wheel-centre speed along the wheel's rim at its contact, ``t = e × n`` (m/s): the ``v`` of
    Eq. (19); without contact, the speed in the plane of the wheel, signed by the drive direction."""
    sliding_speed: NDArray[np.float64]
    """Speed of the contact point over the terrain (m/s; 0 without contact): the simulator's slip."""
    in_contact: NDArray[np.bool_]


@dataclass(frozen=True)
class WheelTruth(WheelInstant):
    """One instant of every wheel as ``ground_truth/wheels`` carries it: the motion, the drives'
    torques and the climbing phase."""

    torque: NDArray[np.float64]
    """N m, what each drive applies."""
    reached_edge: NDArray[np.bool_]
    on_last_surface: NDArray[np.bool_]

    @classmethod
    def of(
        cls,
        motion: WheelInstant,
        torque: NDArray[np.float64],
        reached_edge: NDArray[np.bool_],
        on_last_surface: NDArray[np.bool_],
    ) -> WheelTruth:
        """``motion``'s fields with the torques and the phase flags."""
        shared = {name: getattr(motion, name) for name in WheelInstant.__dataclass_fields__}
        return cls(**shared, torque=torque, reached_edge=reached_edge, on_last_surface=on_last_surface)

    def pack(self) -> bytes:
        """The PointCloud2 ``data``: one row of ``WHEEL_FIELDS`` per wheel."""
        columns = [
            *self.centre.T,
            *self.velocity.T,
            self.ground_rate,
            self.path_speed,
            self.sliding_speed,
            self.in_contact,
            self.torque,
            self.reached_edge,
            self.on_last_surface,
        ]
        return np.column_stack(columns).astype("<f8").tobytes()

    @classmethod
    def unpack(cls, data: bytes, count: int, point_step: int = POINT_STEP) -> WheelTruth:
        """From a PointCloud2's ``data`` of ``count`` points."""
        if point_step != POINT_STEP or len(data) != count * POINT_STEP:
            raise ValueError(
                f"a ground-truth point cloud has {POINT_STEP}-byte points of {WHEEL_FIELDS}; got {count} points of "
                f"{point_step} bytes in {len(data)}"
            )
        rows = np.frombuffer(bytes(data), dtype="<f8").reshape(count, len(WHEEL_FIELDS))
        column = {name: rows[:, i] for i, name in enumerate(WHEEL_FIELDS)}
        return cls(
            centre=rows[:, 0:3].copy(),
            velocity=rows[:, 3:6].copy(),
            ground_rate=column["ground_rate"].copy(),
            path_speed=column["path_speed"].copy(),
            sliding_speed=column["sliding_speed"].copy(),
            in_contact=column["in_contact"] > 0.5,
            torque=column["torque"].copy(),
            reached_edge=column["reached_edge"] > 0.5,
            on_last_surface=column["on_last_surface"] > 0.5,
        )
