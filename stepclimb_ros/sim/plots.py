"""Figures like the paper's Figs. 8-10 and the sweep's heat map, as PNG files (matplotlib, Agg)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")  # files only; no display on a robot computer or in CI
import matplotlib.pyplot as plt
import numpy as np

from stepclimb_ros.core.metrics import OMEGA_FLOOR, rotation_error_ratio, slip_ratio

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.experiment import ClimbResult
    from stepclimb_ros.sim.kinematics_check import ScenarioResult

GROUP_STYLE = {"front": "tab:red", "middle": "tab:green", "rear": "tab:blue"}


def _per_wheel(ax: Any, result: ClimbResult, vehicle: Vehicle, values: np.ndarray, ylabel: str, title: str) -> None:
    times = np.array(result.record.time)
    for index, wheel in enumerate(vehicle.wheels):
        column = values[:, index]
        if not np.any(np.isfinite(column) & (column != 0.0)):
            continue  # sideways wheels on a straight run: no reference, no ratio
        ax.plot(
            times,
            values[:, index],
            color=GROUP_STYLE[wheel.group],
            alpha=0.9 if index % 2 else 0.55,
            lw=1.0,
            label=f"{wheel.name} ({wheel.group})",
        )
    start, end = result.phase
    if np.isfinite(start):
        ax.axvspan(start, end, color="0.9", zorder=0, label="climbing phase")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)


def _ratio(result: ClimbResult, vehicle: Vehicle, which: str) -> np.ndarray:
    data = result.record.arrays()
    omega = data["ground_rate"] if which == "slip" else data["omega"]  # as core.metrics: Eq. 19 on the ground rate
    counted = data["in_contact"] & (np.abs(omega) > OMEGA_FLOOR)
    safe = np.where(counted, omega, 1.0)
    values = (
        slip_ratio(vehicle.wheel_radius, safe, data["path_speed"])
        if which == "slip"
        else rotation_error_ratio(data["omega_ref"], safe)
    )
    return np.where(counted, 100.0 * values, np.nan)


def climb_figures(results: dict[str, ClimbResult], vehicle: Vehicle, directory: Path) -> list[Path]:
    """fig8_references.png, fig9_slip.png, fig10_rotation_error.png: fixed above, configuration below."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    kinds = (
        ("fig8_references.png", "reference omega_ref (rad/s)", lambda r: r.record.arrays()["omega_ref"]),
        ("fig9_slip.png", "slip ratio, Eq. 19 (%)", lambda r: _ratio(r, vehicle, "slip")),
        ("fig10_rotation_error.png", "rotation error ratio, Eq. 20 (%)", lambda r: _ratio(r, vehicle, "error")),
    )
    for name, ylabel, values_of in kinds:
        figure, axes = plt.subplots(len(results), 1, figsize=(9, 3.2 * len(results)), sharex=True, squeeze=False)
        for ax, (mode, result) in zip(axes[:, 0], results.items()):
            _per_wheel(ax, result, vehicle, values_of(result), ylabel, f"{mode} reference")
            if "ratio" in ylabel:
                ax.set_ylim(-100, 100)
        axes[0, 0].legend(fontsize=7, ncol=3, loc="upper right")
        figure.tight_layout()
        path = directory / name
        figure.savefig(path, dpi=110)
        plt.close(figure)
        written.append(path)
    return written


def sweep_heatmaps(rows: Sequence[dict[str, Any]], directory: Path) -> list[Path]:
    """sweep_success_<torque>Nm.png: success rate over friction x step height, one panel per reference."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for torque in sorted({r["torque_limit"] for r in rows}):
        subset = [r for r in rows if r["torque_limit"] == torque]
        frictions = sorted({r["friction"] for r in subset})
        heights = sorted({r["step_height"] for r in subset})
        modes = sorted({r["mode"] for r in subset})
        figure, axes = plt.subplots(1, len(modes), figsize=(4.5 * len(modes), 3.8), squeeze=False)
        for ax, mode in zip(axes[0], modes):
            grid = np.full((len(heights), len(frictions)), np.nan)
            for row in subset:
                if row["mode"] == mode:
                    grid[heights.index(row["step_height"]), frictions.index(row["friction"])] = row["success_rate"]
            image = ax.imshow(grid, origin="lower", vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto")
            ax.set_xticks(range(len(frictions)), [f"{f:g}" for f in frictions])
            ax.set_yticks(range(len(heights)), [f"{h * 1000:.0f}" for h in heights])
            ax.set_xlabel("friction coefficient")
            ax.set_ylabel("step height (mm)")
            ax.set_title(f"{mode}: success rate")
            for (i, j), value in np.ndenumerate(grid):
                if np.isfinite(value):
                    ax.text(
                        j, i, f"{value:.0%}", ha="center", va="center", color="w" if value < 0.6 else "k", fontsize=8
                    )
        figure.colorbar(image, ax=axes[0].tolist(), shrink=0.8)
        path = directory / f"sweep_success_{torque:g}Nm.png"
        figure.savefig(path, dpi=110)
        plt.close(figure)
        written.append(path)
    return written


def kinematics_figures(results: Sequence[ScenarioResult], vehicle: Vehicle, directory: Path) -> list[Path]:
    """kinematics_<scenario>.png: per row (one forward wheel each), the true no-slip rate against
    the fixed reference, Eq. (13) and the row-median estimate as the controller sees them."""
    from stepclimb_ros.sim.kinematics_check import forward_wheels

    directory.mkdir(parents=True, exist_ok=True)
    written = []
    shown: dict[str, int] = {}
    for index in forward_wheels(vehicle):
        shown.setdefault(vehicle.wheels[index].group, index)
    cases = (
        ("fixed", "fixed", "0.5"),
        ("eq13/sensors", "Eq. 13, sensors", "tab:orange"),
        ("row_median/sensors", "row median, sensors", "tab:blue"),
        ("exact", "exact (true v4)", "tab:green"),
    )
    for result in results:
        trace = result.trace
        times = np.array(trace.time)
        truth = np.array(trace.truth)
        figure, axes = plt.subplots(len(shown), 1, figsize=(9, 2.6 * len(shown)), sharex=True, squeeze=False)
        for ax, (group, index) in zip(axes[:, 0], shown.items()):
            ax.plot(times, truth[:, index], color="k", lw=1.6, label="true no-slip rate")
            for case, label, colour in cases:
                ax.plot(times, np.array(trace.cases[case])[:, index], color=colour, lw=1.0, label=label)
            ax.axvspan(*result.phase, color="0.92", zorder=0)
            ax.set_ylabel(f"{vehicle.wheels[index].name} (rad/s)")
            ax.set_title(f"{result.scenario.name}: {group} row", fontsize=9)
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("time (s)")
        axes[0, 0].legend(fontsize=7, ncol=3, loc="upper right")
        figure.tight_layout()
        path = directory / f"kinematics_{result.scenario.name}.png"
        figure.savefig(path, dpi=110)
        plt.close(figure)
        written.append(path)
    return written
