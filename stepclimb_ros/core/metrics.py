"""The paper's wheel metrics (Sec. 3.2): slip ratio (Eq. 19) and rotation error ratio (Eq. 20).

Per sample and wheel::

    slip            s = (r omega - v) / (r omega)          (19)
    rotation error  d = (omega_ref - omega) / omega        (20)

``omega`` is the measured wheel speed (encoder, relative to its carrier), ``omega_ref`` the
reference the wheel was given, ``r`` the radius and ``v`` the wheel-centre speed along its path
(in the plane of the wheel, so climbing counts, sideways rolling on the rollers does not).

Which samples count: the wheel is in contact with the ground or the step, ``|omega|`` is above
``omega_floor`` (both ratios divide by omega; a wheel at rest, such as a sideways-driving wheel
on a straight run, has no ratio), and the sample lies in the climbing phase (chosen by the
caller: from the first wheel touching the step to the last wheel on top). A group's figure is
the mean of ``|s|`` (or ``|d|``) over its wheels' counted samples; "average" is the mean of the
three groups, as the paper's Table 2 averages its columns (25.7 = mean of 26.7, 25.9, 24.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

GROUPS = ("front", "middle", "rear")
OMEGA_FLOOR = 0.5
"""rad/s below which a sample has no ratio (about 3 cm/s at the wheel rim)."""


def slip_ratio(radius: float, omega: NDArray[np.float64], path_speed: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eq. (19), element-wise."""
    rim = radius * omega
    return (rim - path_speed) / rim


def rotation_error_ratio(omega_ref: NDArray[np.float64], omega: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eq. (20), element-wise."""
    return (omega_ref - omega) / omega


@dataclass(frozen=True)
class GroupFigures:
    front: float
    middle: float
    rear: float
    average: float

    def as_dict(self) -> dict[str, float]:
        return {"front": self.front, "middle": self.middle, "rear": self.rear, "average": self.average}


def group_means(values: NDArray[np.float64], counted: NDArray[np.bool_], groups: Sequence[str]) -> GroupFigures:
    """Mean of ``|values|`` (shape samples x wheels) over counted samples, per wheel group; NaN
    for a group with no counted sample, and the average over the groups that have one."""
    means = {}
    for group in GROUPS:
        columns = [i for i, g in enumerate(groups) if g == group]
        selected = np.abs(values[:, columns])[counted[:, columns]] if columns else np.array([])
        means[group] = float(np.mean(selected)) if selected.size else math.nan
    present = [m for m in means.values() if not math.isnan(m)]
    return GroupFigures(average=float(np.mean(present)) if present else math.nan, **means)


def wheel_metrics(
    radius: float,
    omega: NDArray[np.float64],
    omega_ref: NDArray[np.float64],
    path_speed: NDArray[np.float64],
    in_contact: NDArray[np.bool_],
    in_phase: NDArray[np.bool_],
    groups: Sequence[str],
    omega_floor: float = OMEGA_FLOOR,
) -> tuple[GroupFigures, GroupFigures, int]:
    """Slip and rotation-error figures over a run (arrays samples x wheels; ``in_phase`` per
    sample) and how many wheel-samples counted."""
    counted = in_contact & (np.abs(omega) > omega_floor) & in_phase[:, None]
    safe = np.where(counted, omega, 1.0)
    slip = slip_ratio(radius, safe, path_speed)
    error = rotation_error_ratio(omega_ref, safe)
    return group_means(slip, counted, groups), group_means(error, counted, groups), int(counted.sum())
