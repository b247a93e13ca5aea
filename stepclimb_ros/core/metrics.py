"""The paper's wheel metrics (Sec. 3.2): slip ratio (Eq. 19) and rotation error ratio (Eq. 20).

Per sample and wheel::

    slip            s = (r omega - v) / (r omega)          (19)
    rotation error  d = (omega_ref - omega) / omega        (20)

In Eq. (19) ``omega`` is the wheel's rotation relative to the **ground**: the encoder speed
minus the carrier's rotation about the axle (Eq. 2: the encoder reads ``v / r + sigma_z``), so a
wheel rolling without slip on a pitching carrier scores 0. ``v`` is the wheel-centre speed along
its rim at the contact (``t = e × n``): climbing counts, sideways rolling on the rollers does not.
In Eq. (20) ``omega`` is the encoder speed, what the reference commands, and ``omega_ref`` that
reference.

Which samples count: the wheel is in contact with the ground or the step, the ratio's divisor
``|omega|`` is above ``omega_floor`` (a wheel at rest, such as a sideways-driving wheel on a
straight run, has no ratio), and the sample lies in the climbing phase (chosen by the caller:
from the first wheel touching the step to the last wheel on top). A group's figure is the mean
of ``|s|`` (or ``|d|``) over its wheels' counted samples; "average" is the mean of the three
groups, as the paper's Table 2 averages its columns (25.7 = mean of 26.7, 25.9, 24.4).

Beside them, where a simulator knows it: the mean speed of the contact point over the terrain
(``sliding_speed``, m/s), slip itself rather than a ratio of rates.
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


def wheel_means(values: NDArray[np.float64], counted: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Mean of ``|values|`` (samples x wheels) over each wheel's counted samples; NaN for a wheel
    with none."""
    totals = np.sum(np.where(counted, np.abs(values), 0.0), axis=0)
    counts = np.sum(counted, axis=0)
    means: NDArray[np.float64] = np.where(counts > 0, totals / np.maximum(counts, 1), np.nan)
    return means


@dataclass(frozen=True)
class WheelFigures:
    slip: GroupFigures
    """Eq. (19) on the ground-relative rotation."""
    encoder_slip: GroupFigures
    """Eq. (19) on the encoder speed (relative to the carrier, Eq. 2), as a prototype's encoders
    most likely measured it: it also counts a carrier's pitching as slip."""
    rotation_error: GroupFigures
    """Eq. (20) on the encoder speed."""
    sliding_speed: GroupFigures
    """Mean contact-point speed over the terrain (m/s) over the slip samples; NaN without it."""
    samples: int
    """Wheel-samples counted for slip."""
    wheel_slip: NDArray[np.float64]
    """Eq. (19) per wheel, the vehicle's wheel order."""
    wheel_rotation_error: NDArray[np.float64]
    """Eq. (20) per wheel."""


def wheel_metrics(
    radius: float,
    omega: NDArray[np.float64],
    omega_ref: NDArray[np.float64],
    ground_rate: NDArray[np.float64],
    path_speed: NDArray[np.float64],
    in_contact: NDArray[np.bool_],
    in_phase: NDArray[np.bool_],
    groups: Sequence[str],
    sliding_speed: NDArray[np.float64] | None = None,
    omega_floor: float = OMEGA_FLOOR,
) -> WheelFigures:
    """Slip, rotation-error and sliding figures over a run (arrays samples x wheels; ``in_phase``
    per sample): ``omega`` the encoder speeds, ``ground_rate`` the rotation relative to the ground."""
    touching = in_contact & in_phase[:, None]
    slip_counted = touching & (np.abs(ground_rate) > omega_floor)
    error_counted = touching & (np.abs(omega) > omega_floor)
    slip = slip_ratio(radius, np.where(slip_counted, ground_rate, 1.0), path_speed)
    encoder_slip = slip_ratio(radius, np.where(error_counted, omega, 1.0), path_speed)
    error = rotation_error_ratio(omega_ref, np.where(error_counted, omega, 1.0))
    sliding = (
        group_means(sliding_speed, slip_counted, groups)
        if sliding_speed is not None
        else GroupFigures(math.nan, math.nan, math.nan, math.nan)
    )
    return WheelFigures(
        group_means(slip, slip_counted, groups),
        group_means(encoder_slip, error_counted, groups),
        group_means(error, error_counted, groups),
        sliding,
        int(slip_counted.sum()),
        wheel_means(slip, slip_counted),
        wheel_means(error, error_counted),
    )


def no_slip_rate(
    radius: float,
    velocity: NDArray[np.float64],
    rotation: NDArray[np.float64],
    axle: NDArray[np.float64],
    normal: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The encoder speed at which a wheel would roll without slip (rad/s), rows of wheels: its
    centre velocity along its rim at the contact, ``t = e × n``, over ``r |t|^2``, minus the
    carrier's rotation about the axle ``e``. The same rule the configuration reference applies to
    its hypothesised ground (:mod:`stepclimb_ros.core.reference`), here with the true contact
    normal ``n``; NaN where there is no contact (``n = 0``)."""
    tangent = np.cross(axle, normal)
    tt = np.sum(tangent * tangent, axis=1)
    drive = np.sum(velocity * tangent, axis=1) / np.where(tt > 1e-12, tt, np.nan)
    rate: NDArray[np.float64] = drive / radius - np.sum(rotation * axle, axis=1)
    return rate


def rms_and_max(errors: NDArray[np.float64]) -> dict[str, float]:
    """``{"rms", "max"}`` of the absolute values; NaN for no value."""
    if errors.size == 0:
        return {"rms": math.nan, "max": math.nan}
    return {"rms": float(np.sqrt(np.mean(errors * errors))), "max": float(np.max(np.abs(errors)))}


# -- a whole run: the climbing phase and the figures the experiment runner and the bag analysis report --
ON_TOP_TOLERANCE = 0.01
"""m: a wheel centre within this of radius above the last surface is on it."""
STOPPED_SPEED = 0.02
"""m/s of the body's horizontal speed below which the vehicle counts as stopped (at a wall)."""
EDGE_REACH = 0.002
"""m: a wheel whose rim is this close to a step's edge face has reached it."""


def wheel_phase_flags(
    centres: NDArray[np.float64], radius: float, first_edge: float, top: float, last_edge: float
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Per sample and wheel (``centres`` samples x wheels x 3, world, m): the wheel has reached the
    first step's edge (its rim at the edge face), and it rests on the last surface (past the last
    edge, its centre within ``ON_TOP_TOLERANCE`` of resting there)."""
    reached = centres[:, :, 0] >= first_edge - radius - EDGE_REACH
    on_top = (np.abs(centres[:, :, 2] - (top + radius)) < ON_TOP_TOLERANCE) & (centres[:, :, 0] > last_edge)
    return reached, on_top


def climbing_phase(
    times: NDArray[np.float64], reached: NDArray[np.bool_], on_top: NDArray[np.bool_]
) -> tuple[float, float, NDArray[np.bool_]]:
    """The climbing phase from the wheels' flags (:func:`wheel_phase_flags`): from the first wheel
    reaching the first edge to every wheel on the last surface (or the end of the run); NaNs and
    no sample without a wheel reaching it."""
    if times.size == 0 or not reached.any():
        return math.nan, math.nan, np.zeros(times.size, dtype=bool)
    touching = reached.any(axis=1)
    start = float(times[np.argmax(touching)])
    after = on_top.all(axis=1) & (times >= start)
    end = float(times[np.argmax(after)]) if after.any() else float(times[-1])
    return start, end, (times >= start) & (times <= end)


@dataclass(frozen=True)
class RunFigures:
    """What a run scores: the wheel figures over its climbing phase, and beside them."""

    wheels: WheelFigures | None
    """None when no sample lies in a climbing phase."""
    phase: tuple[float, float]
    stopped: float
    """Seconds of the climbing phase with the body slower than ``STOPPED_SPEED``."""
    max_torque: float
    """Largest absolute torque any drive applied in the climbing phase (N m)."""


def run_figures(
    times: NDArray[np.float64],
    radius: float,
    groups: Sequence[str],
    omega: NDArray[np.float64],
    omega_ref: NDArray[np.float64],
    ground_rate: NDArray[np.float64],
    path_speed: NDArray[np.float64],
    in_contact: NDArray[np.bool_],
    sliding_speed: NDArray[np.float64] | None,
    torque: NDArray[np.float64],
    body_speed: NDArray[np.float64],
    reached: NDArray[np.bool_],
    on_top: NDArray[np.bool_],
    rate: float | None = None,
) -> RunFigures:
    """The figures of one run sampled at ``times`` (s; arrays samples x wheels, ``body_speed`` per
    sample) at ``rate`` (Hz; default: from the median interval): Eqs. (19)-(20) over the climbing
    phase (:func:`climbing_phase`), the time stopped and the largest torque in it."""
    start, end, in_phase = climbing_phase(times, reached, on_top)
    if not in_phase.any():
        return RunFigures(None, (start, end), math.nan, math.nan)
    figures = wheel_metrics(
        radius, omega, omega_ref, ground_rate, path_speed, in_contact, in_phase, groups, sliding_speed=sliding_speed
    )
    if rate is None:
        rate = 1.0 / float(np.median(np.diff(times))) if times.size > 1 else math.inf
    stopped = float(np.sum(body_speed[in_phase] < STOPPED_SPEED)) / rate
    return RunFigures(figures, (start, end), stopped, float(np.max(np.abs(torque[in_phase]))))
