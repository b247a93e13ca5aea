"""``stepclimb-analyze``: the paper's figures from recorded bags (stepclimb-record, ros2 bag record,
stepclimb-bringup --sim --record, stepclimb-experiment table2 --bag).

Examples::

    stepclimb-analyze runs/climb1                            # Table 2's rows for one run
    stepclimb-analyze runs/fixed runs/configuration --plots plots/ --json runs.json

Reads mcap and sqlite3 bags with rosbags. Rotation error (Eq. 20) needs wheel_reference and
wheel_states; slip (Eq. 19) needs the simulator's ground_truth/wheels (a simulated run); the
climbing phase comes from the ground truth, or else from joint_states. Exit status 2, with one
line naming the bag and the problem, for a bag that is missing, unclosed, corrupt or lacks a
topic that is needed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stepclimb_ros.bags.recording import BagError
from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.core.metrics import OMEGA_FLOOR, rotation_error_ratio, slip_ratio
from stepclimb_ros.core.settings import error_line, plain_text
from stepclimb_ros.core.vehicle import load_vehicle
from stepclimb_ros.share import default_params_path
from stepclimb_ros.tools.experiment_cli import GROUP_KEYS, _nan_to_none, _percent, _scaled, check_step_height

if TYPE_CHECKING:
    from collections.abc import Sequence

    from stepclimb_ros.bags.analysis import Analysis
    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.config import SimulationConfig


def format_run(summary: dict[str, Any]) -> str:
    """One bag in Table 2's layout."""
    lines = [
        f"{summary['bag']}: reference {summary['mode']}, {summary['duration_s']:.1f} s, climbing phase from the "
        f"{summary['phase_from']}",
        f"{'ratio [%]':<16}" + "".join(f"{k:>8}" for k in GROUP_KEYS),
    ]
    for metric, label in (("slip", "slippage"), ("rotation_error", "rotation error")):
        lines.append(f"{label:<16}" + "".join(f"{_percent(summary[metric][k]):>8}" for k in GROUP_KEYS))
    lines.append(
        f"{'sliding [mm/s]':<16}" + "".join(f"{_scaled(summary['sliding_speed'][k], 1000):>8}" for k in GROUP_KEYS)
    )
    if summary["per_wheel"]:
        wheels = list(summary["per_wheel"])
        lines.append(f"{'per wheel [%]':<16}" + "".join(f"{w.replace('wheel_', 'w'):>7}" for w in wheels))
        for metric, label in (("slip", "slippage"), ("rotation_error", "rotation error")):
            lines.append(
                f"{label:<16}" + "".join(f"{_scaled(summary['per_wheel'][w][metric], 100, 7):>7}" for w in wheels)
            )
    if summary["slip_from"] and summary["slip_from"] != "ground truth":
        lines.append(f"slip from {summary['slip_from']}")
    start, end = summary["phase_s"]
    lines.append(
        f"climbing phase {start:.2f}-{end:.2f} s from the first sample, {summary['samples']} wheel-samples, largest "
        f"torque {summary['max_torque_nm']:.1f} N m"
        + (f", stopped {summary['stopped_s']:.2f} s" if not math.isnan(summary["stopped_s"]) else "")
    )
    for topic, why in summary["missing"].items():
        lines.append(f"not in the bag: {topic} ({why})")
    return "\n".join(lines)


def figures(analysis: Analysis, vehicle: Vehicle, directory: Path, label: str) -> list[Path]:
    """PNG plots over time: references and measured speeds, link angles, slip and rotation error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from stepclimb_ros.sim.plots import GROUP_STYLE

    directory.mkdir(parents=True, exist_ok=True)
    time = analysis.time - analysis.time[0] if analysis.time.size else analysis.time
    origin = analysis.time[0] if analysis.time.size else 0.0
    safe = np.where(np.abs(analysis.omega) > OMEGA_FLOOR, analysis.omega, np.nan)
    panels: list[tuple[str, str, Any]] = [
        ("references", "wheel reference omega_ref (rad/s)", analysis.omega_ref),
        ("speeds", "measured wheel speed omega (rad/s)", analysis.omega),
        ("rotation_error", "rotation error ratio, Eq. 20 (%)", 100 * rotation_error_ratio(analysis.omega_ref, safe)),
    ]
    if analysis.ground_rate is not None and analysis.path_speed is not None:
        ground = np.where(np.abs(analysis.ground_rate) > OMEGA_FLOOR, analysis.ground_rate, np.nan)
        panels.append(
            ("slip", "slip ratio, Eq. 19 (%)", 100 * slip_ratio(vehicle.wheel_radius, ground, analysis.path_speed))
        )
    written = []
    for name, ylabel, values in panels:
        fig, ax = plt.subplots(figsize=(9, 4))
        for index, wheel in enumerate(vehicle.wheels):
            ax.plot(
                time,
                values[:, index],
                color=GROUP_STYLE[wheel.group],
                lw=1.0,
                alpha=0.9 if index % 2 else 0.55,
                label=f"{wheel.name} ({wheel.group})",
            )
        _finish(ax, time, analysis, ylabel, f"{label}: {name.replace('_', ' ')}")
        written.append(_save(fig, directory / f"{label}_{name}.png"))
    if analysis.joints.size:
        fig, ax = plt.subplots(figsize=(9, 4))
        for index, joint in enumerate(vehicle.joint_names):
            ax.plot(analysis.joint_time - origin, analysis.joints[:, index], lw=1.0, label=joint)
        _finish(ax, time, analysis, "link angle (rad)", f"{label}: link angles")
        written.append(_save(fig, directory / f"{label}_link_angles.png"))
    return written


def _finish(ax: Any, time: Any, analysis: Analysis, ylabel: str, title: str) -> None:
    if analysis.in_phase.any():
        ax.axvspan(
            time[analysis.in_phase][0], time[analysis.in_phase][-1], color="0.9", zorder=0, label="climbing phase"
        )
    ax.set_xlabel("time from the first sample (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="best")


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _terrain(args: argparse.Namespace) -> SimulationConfig:
    """The terrain an animation draws: the params file's simulation settings, and ``--step-height``."""
    from stepclimb_ros.core.params_file import load_params_file
    from stepclimb_ros.sim.config import SimulationConfig

    config = SimulationConfig.from_parameters(load_params_file(args.params or default_params_path()))
    if args.step_height is not None:
        check_step_height(args.step_height)
        config = config.with_step(height=args.step_height)
    return config


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="stepclimb-analyze",
        description=plain_text(__doc__ or ""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "bags", nargs="+", type=Path, metavar="BAG", help="rosbag2 bag directories (or .mcap / .db3 files)"
    )
    parser.add_argument(
        "--params",
        type=Path,
        default=None,
        help="the vehicle's params file (default: the package's config/stepclimb.yaml)",
    )
    parser.add_argument("--plots", type=Path, default=None, help="write PNG plots into this directory")
    parser.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    parser.add_argument(
        "--speed-topic",
        default=None,
        metavar="TOPIC",
        help="without ground truth: slip from this vehicle-speed topic (nav_msgs/Odometry or "
        "geometry_msgs/TwistStamped), the same speed for every wheel",
    )
    parser.add_argument(
        "--animation",
        type=Path,
        default=None,
        help="write each bag's side view as an animated GIF, DIR/<bag>.gif (needs the simulator's ground truth)",
    )
    parser.add_argument(
        "--step-height",
        type=float,
        default=None,
        help="m: the step the animation draws (a bag does not carry the terrain; default: the params file's "
        "simulation step)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    from stepclimb_ros.bags.analysis import analyze, read_bag

    documents = []
    try:
        for option, directory in (
            ("--plots", args.plots),
            ("--json", args.json.parent if args.json is not None else None),
            ("--animation", args.animation),
        ):
            if directory is not None:  # before any bag is read: a bad path costs nothing
                try:
                    directory.mkdir(parents=True, exist_ok=True)
                except OSError as exc:
                    raise StepclimbError(
                        f"{option} {directory}: cannot be a directory ({exc.strerror or exc})"
                    ) from None
        vehicle = load_vehicle(args.params or default_params_path())
        terrain = _terrain(args) if args.animation is not None else None
        for bag in args.bags:
            bars: list[Any] = []

            def progress(done: int, total: int, bag: Path = bag, bars: list[Any] = bars) -> None:
                # The bar appears with the first message read, so a bag that cannot be opened
                # gets its one-line error and nothing before it.
                if args.no_progress:
                    return
                if not bars:
                    from tqdm import tqdm

                    bars.append(tqdm(desc=bag.name, unit="msg", file=sys.stderr, leave=False))
                bars[0].total = total
                bars[0].update(done - bars[0].n)

            try:
                data = read_bag(bag, vehicle, progress, args.speed_topic)
                analysis = analyze(data, vehicle)
            finally:
                for bar in bars:
                    bar.close()
            print(format_run(analysis.summary) + "\n")
            if terrain is not None:
                from stepclimb_ros.bags.analysis import climb_frames
                from stepclimb_ros.sim.animation import write_animation

                name = bag.name if bag.is_dir() else bag.stem
                title = f"{name}: {analysis.summary['mode']} reference"
                path = write_animation(
                    climb_frames(data, analysis), vehicle, terrain, args.animation / f"{name}.gif", title
                )
                print(f"animation: {path}\n")
            if args.plots is not None:
                written = figures(analysis, vehicle, args.plots, bag.name)
                print("plots: " + ", ".join(str(p) for p in written) + "\n")
            documents.append(analysis.summary)
    except (BagError, StepclimbError) as exc:
        print(error_line("stepclimb-analyze", exc), file=sys.stderr)
        return 2
    if args.json is not None:
        args.json.write_text(json.dumps({"runs": _nan_to_none(documents)}, indent=2) + "\n", encoding="utf-8")
        print(f"JSON written to {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
