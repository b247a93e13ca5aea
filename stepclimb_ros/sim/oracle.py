"""The configuration method's bound in this physics: the reference fed the simulator's truth.

Eqs. (13)-(18) need two things the robot estimates: the joint angles and rates, and wheel 4's
velocity ``^4 v_4``. The oracle gives the controller both from the simulator's true state at every
reference period, so what it achieves is what the method can give at best here; a sensed
reference can only approach it (issue 18, ``stepclimb-experiment table2``'s ``oracle`` row).

Wheel 4's velocity comes in one of two forms (:class:`OracleVelocity`):

* ``ground`` (the oracle): Eq. (13) made exact. The paper sets ``^4 v_4 = (V0, 0, 0)``: wheel 4
  moves at the commanded speed along flat ground. The oracle keeps the commanded speed and takes
  the true direction wheel 4 can go while it climbs: against rising ground (its true contact
  normal leaning back: a wall, an up-slope, a step's corner) that is along the ground:
  perpendicular to the normal, in the vertical plane of the heading, forward or up. That is where
  Eq. 13's assumption fails and an estimate is weakest. Elsewhere (flat ground, over a convex
  edge, in the air) the oracle gives nothing, and the controller uses its ``body_velocity``
  estimate on the true joint states, which is exact on flat ground. Measured: with the flat
  ground's horizontal direction at V0 also given on a step down (draw 1 of ``table2 --step-height
  -0.065``), the back, still pitching off the edge, was driven 40 degrees nose-down and the run
  never finished; with the estimate there it descends. On a step down the oracle still fails in 3
  of 6 draws, as the configuration reference with the true joint states does: the back falls
  forward off the edge, Eq. 17 and Eq. 14 (its c made small by the rear wheels rising in the air)
  hold wheel 4 at c V0 over the ground instead of letting it surge under the back as the fixed
  reference does, and the back falls until the front link stands at its limit
  (doc/results.md, "A step down").
* ``true``: wheel 4's true velocity vector, magnitude included. Then every reference equals the
  wheel's true no-slip rate (the kinematics harness's ``exact`` case), which is no controller: the
  references follow the vehicle's own deceleration at a wall and nothing asks for more
  (``stepclimb-experiment table2 --oracle-velocity true`` stalls, doc/results.md, "The oracle: the method's bound").
"""

from __future__ import annotations

import enum
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from stepclimb_ros.sim.world import TrueMotion


class OracleVelocity(str, enum.Enum):
    """What the oracle gives as wheel 4's velocity (module docstring)."""

    GROUND = "ground"
    TRUE = "true"


def ground_direction(normal: NDArray[np.float64], heading: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The unit direction along the ground whose contact normal (into the wheel) is ``normal``, in
    the vertical plane of the horizontal unit ``heading``, forward or up; frame {4} (y up). None
    without contact (a zero normal)."""
    up = np.array([0.0, 1.0, 0.0])
    across, lift = float(normal @ heading), float(normal @ up)
    if across == 0.0 and lift == 0.0:
        return None
    # Perpendicular to the normal's part in that plane: flat ground (0, 1) gives the heading, a
    # wall ahead (-1, 0) gives up, a rising slope (-sin, cos) gives (cos, sin).
    direction = lift * heading - across * up
    if lift < 0.0:  # a normal pointing down (a ceiling) would reverse it: never backwards
        direction = -direction
    norm = float(np.linalg.norm(direction))
    return direction / norm if norm > 1e-9 else None


def oracle_body_velocity(
    true: TrueMotion, reference: int, speed: float, kind: OracleVelocity
) -> NDArray[np.float64] | None:
    """Wheel 4's velocity for the oracle at the applied forward ``speed`` (m/s): see the module
    docstring; ``reference`` is wheel 4's index."""
    if kind is OracleVelocity.TRUE:
        velocity: NDArray[np.float64] = true.velocity[reference].copy()
        return velocity
    heading = np.array([1.0 if speed >= 0.0 else -1.0, 0.0, 0.0])
    normal = true.normal[reference]
    if not bool(true.in_contact[reference]) or float(normal @ heading) >= 0.0:
        return None  # flat, over a convex edge or in the air: the estimate (module docstring)
    direction = ground_direction(normal, heading)
    return None if direction is None else abs(speed) * direction
