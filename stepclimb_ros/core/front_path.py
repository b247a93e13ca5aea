"""Wheel 4's direction on a rise, from the path the front row took over it (``body_velocity: front_path``).

Eq. (13) sets wheel 4's velocity horizontal, and the ``row_median`` estimate
(:class:`~stepclimb_ros.core.reference.BodyVelocity`) finds its vertical part from the joint rates.
Neither can see a wall: while wheel 4 stands against a step, nothing has moved yet, so the
configuration says "horizontal" (the ground's direction there is nearly vertical; measured with
the true joint state, the row median is 65 degrees RMS off it while wheel 4 climbs,
doc/results.md). The front row has been over that step before: its wheels have the same radius
and roll over the same terrain, so the path their centres took is the path wheel 4's centre will
take. This module remembers it:

* **Recording.** Each update places the front row's centroid (from the carriers' poses at the
  joint angles, :meth:`~stepclimb_ros.core.kinematics.KinematicModel.row_parts`) at
  ``(s + x_front, z_front)``: ``s`` is wheel 4's distance travelled, integrated from the
  odometry's forward speed (:mod:`stepclimb_ros.core.odometry`), and heights are measured from
  the rear row's centroid, which stands on the floor the rise starts from.
* **Use.** Where the remembered path, within ``front_path_tolerance`` of wheel 4's distance (the
  odometry's error over the wheelbase), passes wheel 4's own height (from the rear row) going up
  and rises at least ``front_path_min_rise`` beyond it, wheel 4 is at the foot of that rise or on
  it (a path going down, a step down, never passes it going up): its direction is
  the path's chord from wheel 4's height to :data:`LOOK` higher, taken from the heights, not the
  distance (a wall's path is vertical, so the distance cannot say where on it wheel 4 is).
  Elsewhere there is no direction, and the reference uses ``row_median``. Wheel 4's height is
  taken no lower than :data:`FLOOR_BAND` above the path's floor there (the rows' sensed heights
  differ by millimetres on one floor, and a path traced above wheel 4 would never be passed).
* **Held at a wall's foot.** Wheel 4 cannot be past the foot of a rise it has not climbed, so the
  distance never advances past where the path passes wheel 4's height going up. At a wall the
  wheels spin while wheel 4 stands, and the odometry, which counts their turning, runs on: in the
  ``paper`` profile the distance had run 0.15 m ahead of wheel 4's on average by the end of a
  climb, out of the rise's window (doc/results.md).

What it assumes, and what resets it: the vehicle drives straight forward (a turn or a sideways
command moves the front row off wheel 4's path; backwards, the path ahead is not the one behind),
and the rear row stays on one level from the moment the front row starts a rise until wheel 4 has
climbed it (steps farther apart than the rear row is from the front row). Without a fresh
distance (no odometry) the memory is cleared: a path placed by a distance that stopped counting
would be placed wrong. A stop keeps it (:class:`~stepclimb_ros.core.reference_control.ReferenceController`
clears it).
"""

from __future__ import annotations

import collections
import math
from typing import TYPE_CHECKING

from stepclimb_ros.core.kinematics import KinematicModel
from stepclimb_ros.core.settings import Schema, Setting

if TYPE_CHECKING:
    from collections.abc import Sequence

    from stepclimb_ros.core.kinematics import Matrix, Vector
    from stepclimb_ros.core.vehicle import Vehicle

SETTINGS = Schema(
    Setting(
        "front_path_tolerance",
        0.03,
        "body_velocity front_path: how far the odometry's distance may be off over the wheelbase; a remembered rise "
        "this close to wheel 4 is taken as its own",
        "m",
        (0.0, 0.5),
    ),
    Setting(
        "front_path_min_rise",
        0.015,
        "body_velocity front_path: the least rise of the front row's path above wheel 4 that counts as a step (below "
        "it, the sensors' drift between the rows)",
        "m",
        (0.001, 0.5),
    ),
)
"""The front-row path's settings (``reference_node``'s parameters)."""
LOOK = 0.01
"""m of rise over which the path's chord gives the direction: a few potentiometer steps' worth of
height, small beside a wheel's radius (66 mm), so the chord follows a corner's arc."""
SPACING = 0.002
"""m between recorded points (the last one follows the front row): a point per two reference
periods at 0.1 m/s."""
TURN = 0.0005
"""m the last point may lie off the line from the point before it to the front row's new place
before it stays behind as a corner of the path."""
BEHIND = 0.05
"""m behind wheel 4, beyond the tolerance, after which a point is forgotten."""
MOST_POINTS = 4096
"""A bound on the memory: a front link rocking in place adds points without the vehicle moving."""
BACKWARD_SLACK = 0.01
"""m a new point may lie behind the last one (the sensors' noise) and still be recorded."""
FLOOR_BAND = 0.002
"""m above the path's lowest point near wheel 4 that its height is taken to be at least: the
sensed heights of the rows differ by millimetres on one floor (:meth:`FrontRowPath._rise`)."""


class FrontRowPath:
    """The front row's remembered path, and wheel 4's direction on it (module docstring)."""

    def __init__(
        self,
        vehicle: Vehicle,
        tolerance: float = SETTINGS.number("front_path_tolerance"),
        min_rise: float = SETTINGS.number("front_path_min_rise"),
    ) -> None:
        self.model = KinematicModel(vehicle)
        self.tolerance, self.min_rise = tolerance, min_rise
        # The rows by their centroids at rest: the front row is the farthest forward, the rear the farthest back.
        rows = sorted(self.model.rows(), key=lambda parts: sum(weight * centroid[0] for _, weight, centroid in parts))
        self._front, self._rear = rows[-1], rows[0]
        self.points: collections.deque[tuple[float, float]] = collections.deque(maxlen=MOST_POINTS)
        """The path: (distance, height above the rear row) of the front row's centroid (m)."""
        self.distance = 0.0
        """s: wheel 4's distance travelled since the memory was cleared (m)."""
        self.height = 0.0
        """Wheel 4's height above the rear row at the last update (m)."""
        self._time = math.nan

    def clear(self) -> None:
        """Forget the path and the distance (module docstring: what resets it)."""
        self.points.clear()
        self.distance, self.height, self._time = 0.0, 0.0, math.nan

    def update(self, time: float, angles: Sequence[float], forward_speed: float) -> tuple[float, float] | None:
        """Advance the distance at ``forward_speed`` (m/s, wheel 4's, from the odometry) since the
        last update, record the front row's place and return wheel 4's direction ``(along,
        up)`` in frame {4} (a unit vector), or None where the path does not rise ahead of it."""
        previous = self.distance
        if math.isfinite(self._time) and time > self._time:
            self.distance += forward_speed * (time - self._time)
        self._time = time if math.isnan(self._time) else max(self._time, time)
        poses = self.model.carrier_poses(angles)
        front_x, front_y = _centroid(poses, self._front)
        _, rear_y = _centroid(poses, self._rear)
        self.height = -rear_y  # wheel 4 is frame {4}'s origin
        if self.distance > previous:
            # Wheel 4 cannot be past the foot of a rise it has not climbed: at a wall its wheels
            # spin while it stands, and the odometry's distance would run on up the wall and
            # beyond it (a distance past the rise's window gives no direction).
            rise = self._rise(previous - self.tolerance, self.distance + self.tolerance + LOOK)
            if rise is not None and rise[0] < self.distance:
                self.distance = max(previous, rise[0])
        point = (self.distance + front_x, front_y - rear_y)
        points = self.points
        # The last point follows the front row. It stays behind as a point of the path when the
        # front row is SPACING past the point before it, or turns off the line from there (a rise
        # then starts where the front row was when it began).
        if len(points) < 2:
            points.append(point)
        elif point[0] > points[-2][0] - BACKWARD_SLACK:
            (ax, az), (hx, hz) = points[-2], points[-1]
            dx, dz = point[0] - ax, point[1] - az
            length = math.hypot(dx, dz)
            off_line = abs(dx * (hz - az) - dz * (hx - ax)) / length if length > 0.0 else 0.0
            if length > SPACING * (1.0 + 1e-6) or off_line > TURN:  # (a whole SPACING in rounded steps stays one)
                points.append(point)
            else:
                points[-1] = point
        while points and points[0][0] < self.distance - self.tolerance - BEHIND:
            points.popleft()
        return self.direction()

    def direction(self) -> tuple[float, float] | None:
        """Wheel 4's direction on the remembered path at its distance and height (module docstring):
        the chord from where the path, near wheel 4's distance, passes its height going up, to
        :data:`LOOK` higher. None where no rise of at least ``min_rise`` passes it there (a path
        going down, a step down, never passes it going up)."""
        s = self.distance
        rise = self._rise(s - self.tolerance, s + self.tolerance + LOOK)
        if rise is None:
            return None
        low, z, ahead = rise
        top = min(z + LOOK, max(pz for _, pz in ahead))
        high = self._distance_at([(low, z), *ahead], top - 1e-9)
        along, up = max(0.0, high - low), top - z
        norm = math.hypot(along, up)
        return along / norm, up / norm

    def _rise(self, start: float, end: float) -> tuple[float, float, list[tuple[float, float]]] | None:
        """The rise of the remembered path, between distances ``start`` and ``end``, that wheel 4 is
        at: ``(distance, height, the points after it)`` where the path last passes wheel 4's height
        going up before it is ``min_rise`` above it (the foot, for wheel 4 at that height), or None.

        Wheel 4's height is taken at least :data:`FLOOR_BAND` above the lowest point of the window:
        wheel 4 rolls on the ground the path was traced on, and a height the sensors put below the
        path (the rows' small offsets, 1-6 mm measured) would never meet it. The last passing, not
        the first: where the path wanders on the floor before the rise, wheel 4 is at the rise."""
        near = []
        for ps, pz in self.points:  # in the order driven: the window is near the start, the front row far ahead
            if ps > end + BACKWARD_SLACK:
                break
            if start <= ps <= end:
                near.append((ps, pz))
        if len(near) < 2:
            return None
        z = max(self.height, min(pz for _, pz in near) + FLOOR_BAND)
        crossing: int | None = None
        for k in range(1, len(near)):
            if near[k - 1][1] <= z < near[k][1]:
                crossing = k
            elif near[k][1] <= z:
                crossing = None  # back down to wheel 4's height: not the rise yet
            if crossing is not None and near[k][1] >= z + self.min_rise:
                return self._distance_at(near[crossing - 1 : crossing + 1], z), z, near[crossing:]
        return None

    @staticmethod
    def _distance_at(points: Sequence[tuple[float, float]], height: float) -> float:
        """The distance where the path first passes ``height`` going up (its last point's where it
        never does)."""
        for (s0, z0), (s1, z1) in zip(points, points[1:]):
            if z0 <= height < z1:
                return s0 + (s1 - s0) * (height - z0) / (z1 - z0)
        return points[-1][0]


def _centroid(
    poses: Sequence[tuple[Matrix, Vector]], parts: Sequence[tuple[int, float, Vector]]
) -> tuple[float, float]:
    """A row's centroid (x forward, y up) in frame {4} from the carriers' poses and its
    :meth:`~stepclimb_ros.core.kinematics.KinematicModel.row_parts`."""
    x = y = 0.0
    for carrier, weight, (qx, qy, qz) in parts:
        a, origin = poses[carrier]
        x += weight * (a[0] * qx + a[1] * qy + a[2] * qz + origin[0])
        y += weight * (a[3] * qx + a[4] * qy + a[5] * qz + origin[1])
    return x, y
