"""Fitting the simulator's unknowns to the paper's measured baseline, the fixed reference.

The paper measured its fixed reference on the prototype: 25.7 % average slip on a 0.065 m step
(Table 2) and 0.072 m as the highest step it climbs (Sec. 3.3). The simulator has settings no
datasheet gives: the wheel-floor friction (Table 1's 0.3 climbs nothing here), the contacts'
softness, the drives' torque limit. ``stepclimb-experiment calibrate`` runs the **fixed reference
only** over a grid of those settings, each cell an ensemble of perturbed draws
(:mod:`stepclimb_ros.sim.study`), and keeps the cells where

* the mean slip at 0.065 m is within ``slip_tolerance`` of 25.7 %, and
* at least half the draws climb ``climbs`` (0.072 m) and fewer than half climb ``fails``
  (0.080 m): the highest step lies in [72, 80) mm.

The configuration reference's result is never looked at: it is the prediction, run afterwards
in the chosen setting (``table2 --profile paper``).

Eq. (19)'s omega can be read two ways, and the paper does not say which (it cites its ref. [16]):
relative to the ground (this package's ``slip``) or the encoder's speed relative to the carrier
(``encoder_slip``, which counts a pitching link as slip), as a prototype most likely measured it.
Both are reported; ``omega`` chooses which one the slip criterion uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from stepclimb_ros.sim.study import PAPER_MAX_STEP, PAPER_TABLE2

if TYPE_CHECKING:
    from collections.abc import Sequence

TABLE2_HEIGHT = 0.065


@dataclass(frozen=True)
class CalibrationTarget:
    """What the fixed reference must reproduce, and how closely."""

    slip: float = PAPER_TABLE2["fixed"]["slip"]["average"]
    slip_tolerance: float = 0.04
    """Fraction (4 points): about the paired sd of slip over a few draws, the ensembles' noise."""
    climbs: float = PAPER_MAX_STEP["fixed"]
    fails: float = 0.080
    """m: the next height tried above ``climbs``; the paper's own steps are unknown."""
    omega: str = "encoder_slip"
    """Which Eq. (19) the slip criterion reads: ``encoder_slip`` (the prototype's encoders, the
    default) or ``slip`` (ground-relative)."""

    @property
    def heights(self) -> tuple[float, ...]:
        return (TABLE2_HEIGHT, self.climbs, self.fails)


def candidates(rows: Sequence[dict[str, Any]], target: CalibrationTarget) -> list[dict[str, Any]]:
    """One entry per setting of the grid (the sweep's rows of the fixed reference grouped by
    friction, torque limit and further settings): the slips at 0.065 m, the success rate at each
    height, whether it meets ``target`` and a score (0 is a perfect fit; below 1 meets the slip
    criterion), best first."""
    cells: dict[tuple[Any, ...], dict[float, dict[str, Any]]] = {}
    for row in rows:
        if row["mode"] != "fixed":
            continue
        key = (row["friction"], row["torque_limit"], tuple(sorted(row["settings"].items())))
        cells.setdefault(key, {})[round(row["step_height"], 6)] = row
    entries = []
    for (friction, torque, extra), by_height in cells.items():
        base = by_height.get(round(TABLE2_HEIGHT, 6))
        success = {height: row["success_rate"] for height, row in sorted(by_height.items())}
        slips = {name: base["ensemble"][name]["average"] if base else None for name in ("slip", "encoder_slip")}
        chosen = slips[target.omega]
        slip_error = abs(chosen["mean"] - target.slip) if chosen and not math.isnan(chosen["mean"]) else math.inf
        bracket = success.get(round(target.climbs, 6), 0.0) >= 0.5 and success.get(round(target.fails, 6), 1.0) < 0.5
        climbs_table2 = success.get(round(TABLE2_HEIGHT, 6), 0.0) >= 0.5
        score = slip_error / target.slip_tolerance + (0.0 if bracket else 1.0) + (0.0 if climbs_table2 else 1.0)
        entries.append(
            {
                "friction": friction,
                "torque_limit": torque,
                "settings": dict(extra),
                "success": success,
                "slip": slips["slip"],
                "encoder_slip": slips["encoder_slip"],
                "meets_slip": slip_error <= target.slip_tolerance,
                "meets_max_step": bracket,
                "climbs_table2": climbs_table2,
                "meets": slip_error <= target.slip_tolerance and bracket and climbs_table2,
                "score": score,
            }
        )
    return sorted(entries, key=lambda entry: entry["score"])
