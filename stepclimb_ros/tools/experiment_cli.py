"""``stepclimb-experiment``: the paper's experiments (Sec. 3) in simulation, faster than real time.

Examples::

    stepclimb-experiment table2 --plots plots          # Table 2 and Figs. 8-10 at the default friction
    stepclimb-experiment table2 --friction 0.3         # the paper's friction
    stepclimb-experiment max-step --json max.json      # highest step per reference, by bisection
    stepclimb-experiment sweep --frictions 0.8 1.0 1.2 --heights 0.05 0.065 0.08 --repeats 3 --plots plots
    stepclimb-experiment kinematics --json kinematics.json --plots plots   # references against the true no-slip rates
    stepclimb-experiment table2 --repeats 20 --arms fixed configuration    # a larger ensemble, two references
    stepclimb-experiment table2 --symmetric --repeats 1                    # the exactly symmetric run, an anecdote
    stepclimb-experiment calibrate --frictions 0.3 --grid step_friction=1.6,1.7   # fit fixed to the paper's
    stepclimb-experiment table2 --profile paper                            # in the calibrated settings

Each run uses the core objects the nodes use: the rate filter, the reference controller, the PID
and fail-safe core of the wheel driver, and the DBC codec on a virtual CAN bus. Every reference
runs on the same draws of start pose, grip and load (--symmetric: none), and the results are
ensembles with 95 % intervals. Exit status: 0
after a run (whatever it measured), 2 for bad options or settings, with a message that names them.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import itertools
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stepclimb_ros import INTERRUPTED
from stepclimb_ros.core import joint_estimation, reference_control
from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.core.metrics import GROUPS
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.pid import PidGains
from stepclimb_ros.core.reference import BodyVelocity
from stepclimb_ros.core.settings import error_line, plain_text
from stepclimb_ros.core.vehicle import Vehicle
from stepclimb_ros.share import default_params_path
from stepclimb_ros.sim.calibration import CalibrationTarget
from stepclimb_ros.sim.config import DEFAULT_PROFILE, PROFILES, SimulationConfig, with_profile
from stepclimb_ros.sim.experiment import DEFAULT_GAINS, V0, load_node_settings
from stepclimb_ros.sim.oracle import OracleVelocity
from stepclimb_ros.sim.perturbation import PerturbationRanges
from stepclimb_ros.sim.plant import reading_ages
from stepclimb_ros.sim.runner import Execution
from stepclimb_ros.sim.study import (
    ARMS,
    PAPER_MAX_STEP,
    Arm,
    RunOptions,
    ensemble_draws,
    ensemble_summary,
    lowest_friction_both_climb,
    max_step,
    sweep,
    sweep_points,
    table2,
)
from stepclimb_ros.sim.video import VideoUnavailableError, Views, check_rendering
from stepclimb_ros.tools import command_line

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence

    from stepclimb_ros.sim.kinematics_check import ScenarioResult
    from stepclimb_ros.sim.study import SweepPoint

GROUP_KEYS = ("front", "middle", "rear", "average")
TABLE2_REPEATS = 6
"""table2's default draws: 18 runs, under a minute on two cores (``make demo``); doc/results.md's
figures use more (its "How many draws" says how many and why)."""


ANIMATION_HELP = (
    "write each run's side view as an animated GIF into this directory: the wheels coloured by their slip, "
    'the references against the encoders (doc/results.md, "Watching a climb")'
)
VIDEO_HELP = (
    "also film each run with MuJoCo's own renderer into this directory as MP4 (H.264, 25 frames per simulated "
    'second): needs MUJOCO_GL=egl or osmesa and its OpenGL library (doc/results.md, "Watching a climb")'
)


def _add_study(parser: argparse.ArgumentParser) -> None:
    """Where the runs execute, and the journal (sweep, max-step; :mod:`stepclimb_ros.sim.runner`)."""
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on a Dask distributed cluster: its scheduler's address, tcp://HOST:PORT (or tls://, with "
        "DASK_DISTRIBUTED__COMM__TLS__* set; doc/studies.md); default: --jobs local processes",
    )
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="FILE",
        help="the --json file of an interrupted study (one JSON line per finished run): run only the missing "
        "runs; the result goes to --json, or to FILE",
    )


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--params",
        type=Path,
        default=None,
        help="ROS 2 params file with vehicle.* and simulation.* (default: the package's)",
    )
    parser.add_argument(
        "--profile",
        choices=sorted(PROFILES),
        default=DEFAULT_PROFILE,
        help=f"named simulation settings over the params file's (default {DEFAULT_PROFILE}; doc/results.md, "
        '"Calibrating on the paper\'s baseline")',
    )
    parser.add_argument(
        "--friction",
        type=float,
        default=None,
        help="static friction of wheel-floor contacts (default: simulation.floor_friction)",
    )
    parser.add_argument(
        "--step-friction", type=float, default=None, help="static friction on a step's top (default: as --friction)"
    )
    parser.add_argument(
        "--edge-friction",
        type=float,
        default=None,
        help="static friction at a step's edge, where the rollers catch it (default: simulation.edge_friction)",
    )
    parser.add_argument(
        "--torque-limit",
        type=float,
        default=None,
        help="torque limit, N m, of the drives (simulation.drive_torque_limit) and of every wheel's PID "
        "(gains.<wheel>.torque_limit)",
    )
    parser.add_argument("--seed", type=int, default=None, help="sensor-noise seed (default: simulation.seed)")
    parser.add_argument(
        "--sensor-noise",
        type=float,
        default=None,
        help="scale the sensors' noise and quantisation (0: ideal sensors; default 1)",
    )
    parser.add_argument("--v0", type=float, default=V0, help=f"commanded speed, m/s (default {V0}, Table 1)")
    parser.add_argument(
        "--body-velocity",
        choices=[b.value for b in BodyVelocity],
        default=None,
        help="wheel 4's velocity for the configuration reference: row_median (estimated), eq13 (the paper), odometry "
        "or front_path (doc/parameters.md); default: reference_node's in the params file",
    )
    parser.add_argument(
        "--rate-filter-bandwidth",
        type=float,
        default=None,
        help="Hz of the joint-rate filter (default: joint_state_node's in the params file)",
    )
    parser.add_argument(
        "--true-joint-states",
        action="store_true",
        help="give the configuration reference the simulator's true joint states instead of the sensors",
    )
    parser.add_argument(
        "--symmetric",
        action="store_true",
        help="no perturbation: every run square to the edge, every wheel alike, the load centred (default: drawn per "
        "run)",
    )
    parser.add_argument(
        "--sensing-phase",
        choices=("params", "drawn"),
        default="params",
        help="where the sensor board and the IMU sample against the controllers' ticks: params (simulation."
        "sensor_phase and imu_phase, default) or drawn per run, uniformly over each period, as a board on its own "
        "clock gives it (not with --symmetric)",
    )
    parser.add_argument(
        "--arms",
        nargs="+",
        choices=[a.value for a in ARMS],
        default=[a.value for a in ARMS],
        help="references to run (default: all: fixed, configuration, oracle)",
    )
    parser.add_argument(
        "--oracle-velocity",
        choices=[o.value for o in OracleVelocity],
        default=OracleVelocity.GROUND.value,
        help="wheel 4's velocity for the oracle: ground (the true ground direction at the commanded speed, default) or "
        "true (the true vector)",
    )
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--json", type=Path, default=None, help="write the results as JSON to this file")
    parser.add_argument("--plots", type=Path, default=None, help="write PNG figures into this directory")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="stepclimb-experiment",
        description=plain_text(__doc__ or ""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True)
    table = commands.add_parser("table2", help="Table 2: slip and rotation error on a 0.065 m step, both references")
    _add_common(table)
    table.add_argument("--step-height", type=float, default=0.065, help="m (default 0.065, the paper's)")
    table.add_argument(
        "--step-distance", type=float, default=None, help="m from the front wheels to the edge at the start"
    )
    table.add_argument(
        "--repeats",
        type=int,
        default=TABLE2_REPEATS,
        help=f"draws, each run by every reference (default {TABLE2_REPEATS})",
    )
    table.add_argument(
        "--bag",
        type=Path,
        default=None,
        help="also write draw 0's runs as rosbag2 bags, BAG/<reference> (stepclimb-analyze reads them)",
    )
    table.add_argument("--animation", type=Path, default=None, help=ANIMATION_HELP)
    table.add_argument("--video", type=Path, default=None, help=VIDEO_HELP)
    highest = commands.add_parser("max-step", help="highest step each reference climbs, by bisection")
    _add_common(highest)
    highest.add_argument("--tolerance", type=float, default=0.002, help="bisection tolerance, m (default 0.002)")
    highest.add_argument(
        "--repeats", type=int, default=3, help="draws, a bisection for each reference on each (default 3)"
    )
    _add_study(highest)
    grid = commands.add_parser("sweep", help="success and metrics over friction x step height x torque limit")
    _add_common(grid)
    grid.add_argument("--frictions", type=float, nargs="+", default=[0.6, 0.8, 1.0, 1.2])
    grid.add_argument("--heights", type=float, nargs="+", default=[0.04, 0.065, 0.09, 0.11])
    grid.add_argument(
        "--torque-limits",
        type=float,
        nargs="+",
        default=None,
        help="N m, of the drives and the PIDs (default: simulation.drive_torque_limit)",
    )
    grid.add_argument("--repeats", type=int, default=3, help="draws per cell, each run by every reference (default 3)")
    _add_study(grid)
    fit = commands.add_parser(
        "calibrate", help="fit the simulator's unknowns to the paper's fixed-reference baseline (25.7 %% slip, 72 mm)"
    )
    _add_common(fit)
    fit.add_argument(
        "--frictions",
        type=float,
        nargs="+",
        default=[0.9, 1.0, 1.1],
        help="static friction of floor and step (default 0.9 1.0 1.1)",
    )
    fit.add_argument(
        "--grid",
        nargs="+",
        default=[],
        metavar="NAME=V1,V2",
        help="further axes of the grid: a simulation setting and its values, e.g. contact_time_constant=0.004,0.01 "
        "dynamic_friction_ratio=0.6,0.83",
    )
    fit.add_argument(
        "--torque-limits",
        type=float,
        nargs="+",
        default=None,
        help="N m, of the drives and the PIDs (default: simulation.drive_torque_limit)",
    )
    fit.add_argument("--repeats", type=int, default=6, help="draws per cell and height (default 6)")
    fit.add_argument(
        "--slip-tolerance",
        type=float,
        default=CalibrationTarget.slip_tolerance,
        help=f"fraction (default {CalibrationTarget.slip_tolerance})",
    )
    fit.add_argument(
        "--omega",
        choices=("encoder_slip", "slip"),
        default=CalibrationTarget.omega,
        help="which Eq. 19 the slip criterion reads: the encoders' (default) or ground-relative",
    )
    check = commands.add_parser(
        "kinematics", help="every reference against the wheels' true no-slip rates: a step up, down and a diagonal"
    )
    _add_common(check)
    check.add_argument(
        "--step-height", type=float, default=0.065, help="m (default 0.065); the down scenario uses the same drop"
    )
    check.add_argument("--repeats", type=int, default=1, help="draws per scenario, their errors pooled (default 1)")
    check.add_argument("--animation", type=Path, default=None, help=ANIMATION_HELP)
    check.add_argument("--video", type=Path, default=None, help=VIDEO_HELP)
    args = command_line(parser).parse_args(argv)
    if args.sensor_noise is not None and not (math.isfinite(args.sensor_noise) and args.sensor_noise >= 0):
        parser.error(f"--sensor-noise {args.sensor_noise}: expected a number >= 0")
    for name in ("friction", "step_friction", "edge_friction", "torque_limit", "v0", "rate_filter_bandwidth"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            parser.error(f"--{name.replace('_', '-')} {value}: expected a positive number")
    if args.command == "calibrate" and not (math.isfinite(args.slip_tolerance) and args.slip_tolerance > 0):
        parser.error(f"--slip-tolerance {args.slip_tolerance}: expected a positive number")
    if args.command == "calibrate":
        try:
            args.grid = grid_axes(args.grid)
        except ValueError as exc:
            parser.error(str(exc))
    if args.repeats < 1 or args.jobs < 1:
        parser.error(f"--repeats {args.repeats} and --jobs {args.jobs} must be at least 1")
    if args.symmetric and args.sensing_phase == "drawn":
        parser.error("--sensing-phase drawn draws a phase per run, and --symmetric draws nothing: choose one")
    return args


GRID_EXCLUDED = {"steps", "seed", "floor_friction", "drive_torque_limit"}
"""Settings calibrate's ``--grid`` does not take: the terrain and seed are the experiment's, and
the floor's friction and the torque limit have their own options (``step_friction`` in the grid
overrides ``--frictions`` on the step)."""


def grid_axes(items: Sequence[str]) -> list[tuple[str, tuple[float, ...]]]:
    """``NAME=V1,V2`` items as (name, values); a :class:`ValueError` names a bad one."""
    names = {f.name for f in dataclasses.fields(SimulationConfig)} - GRID_EXCLUDED
    axes = []
    for item in items:
        name, _, text = item.partition("=")
        if name not in names:
            raise ValueError(f"--grid {item!r}: {name!r} is not one of {sorted(names)}")
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            values = ()
        if not values or not all(math.isfinite(v) for v in values):
            raise ValueError(f"--grid {item!r}: expected {name}=V1,V2,... with finite numbers")
        axes.append((name, values))
    return axes


def check_step_height(height: float) -> None:
    """``--step-height`` of a scenario or a drawing: a :class:`StepclimbError` naming it unless in (0, 0.5] m."""
    if not (math.isfinite(height) and 0.0 < height <= 0.5):
        raise StepclimbError(f"--step-height {height}: expected 0 < height <= 0.5 m")


def load_setting(args: argparse.Namespace) -> tuple[Vehicle, SimulationConfig]:
    parameters = load_params_file(args.params or default_params_path())
    vehicle = Vehicle.from_parameters(parameters)
    config = with_profile(SimulationConfig.from_parameters(parameters), args.profile)
    friction = args.friction
    step_friction = args.step_friction if args.step_friction is not None else friction
    config = config.replace(
        floor_friction=friction,
        step_friction=step_friction,
        edge_friction=args.edge_friction,
        drive_torque_limit=args.torque_limit,
        seed=args.seed,
    )
    if args.sensor_noise is not None:
        config = config.scaled_sensors(args.sensor_noise)
    if args.command == "table2":
        config = config.with_step(height=args.step_height, distance=args.step_distance)
    if args.command == "kinematics":
        check_step_height(args.step_height)
    return vehicle, config


class Progress:
    """A tqdm bar on stderr, or nothing."""

    def __init__(self, total: int, enabled: bool, label: str) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=label, unit="run", file=sys.stderr, leave=False)

    def __call__(self) -> None:
        if self.bar is not None:
            self.bar.update(1)

    def shutdown(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _percent(value: float) -> str:
    return _scaled(value, 100)


def _scaled(value: float, scale: float, width: int = 6) -> str:
    return "n/a".rjust(width) if math.isnan(value) else f"{scale * value:{width}.{1 if scale > 1 else 2}f}"


def _estimate(entry: dict[str, Any], scale: float = 100.0) -> str:
    """``mean ± sd`` of an ensemble figure (``n/a`` without values)."""
    mean, sd = entry["mean"], entry["sd"]
    if mean is None or math.isnan(mean):
        return "n/a"
    return f"{scale * mean:.1f}" + ("" if sd is None or math.isnan(sd) else f" ± {scale * sd:.1f}")


def _interval(entry: dict[str, Any], scale: float = 100.0) -> str:
    """``mean [low, high]`` of a paired difference, ``*`` where the interval excludes zero."""
    mean, low, high = entry["mean"], entry["low"], entry["high"]
    if mean is None or math.isnan(mean):
        return "n/a"
    if low is None or math.isnan(low):
        return f"{scale * mean:+.1f}"
    mark = "*" if low > 0 or high < 0 else " "
    return f"{scale * mean:+.1f} [{scale * low:+.1f}, {scale * high:+.1f}]{mark}"


def _ranks(entry: dict[str, Any], scale: float = 100.0) -> str:
    """``median +x.x, signed-rank p 0.xxx`` of a paired difference: what the typical draw shows,
    beside a mean that a few draws standing long at a wall can move (core/statistics.py)."""
    median, p = entry.get("median"), entry.get("signed_rank_p")
    if median is None or math.isnan(median):
        return ""
    return f"median {scale * median:+.1f}" + ("" if p is None or math.isnan(p) else f", signed-rank p {p:.3f}")


def _climbed_alone(entry: dict[str, Any]) -> str:
    """``climbed alone 9 / 2, McNemar p 0.065``: the draws only the first reference climbed, only
    the second, and the exact test of the pairing (core/statistics.py); empty for a document
    without them."""
    outcome = entry.get("climbed")
    if not outcome:
        return ""
    p = outcome["p"]
    return f"climbed alone {outcome['first_only']} / {outcome['second_only']}" + (
        "" if p is None or math.isnan(p) else f", McNemar p {p:.3f}"
    )


def _success(entry: dict[str, Any]) -> str:
    return f"{entry['successes']}/{entry['runs']} [{100 * entry['low']:.0f}-{100 * entry['high']:.0f} %]"


def describe_draws(result: dict[str, Any]) -> str:
    """One line: how many draws, from which ranges."""
    seeds = result["seeds"]
    what = (
        f"{result['repeats']} draws (sensor seeds {seeds[0]}-{seeds[-1]})"
        if len(seeds) > 1
        else f"1 draw (sensor seed {seeds[0]})"
    )
    ranges = result["perturbation_ranges"]
    if ranges is None:
        return what + ", symmetric: square to the edge, every wheel alike, the load centred"
    return what + (
        f", each: start yaw ±{math.degrees(ranges['yaw']):.2f}°, position ±{1000 * ranges['longitudinal']:.0f} mm "
        f"along / ±{1000 * ranges['lateral']:.0f} mm across, "
        f"grip ±{100 * ranges['friction']:.0f} % per wheel, body mass ±{100 * ranges['mass']:.0f} %, centre of mass "
        f"±{1000 * ranges['centre_of_mass']:.0f} mm"
        + (", the sensing's phases over each period" if ranges.get("sensing_phase") else "")
    )


def format_table2(result: dict[str, Any], config: SimulationConfig, gains: PidGains = DEFAULT_GAINS) -> str:
    arms = result["arms"]
    lines = [
        f"Table 2 (simulated): step {result['step_height']:.3f} m, friction floor {config.floor_friction:g} / step "
        f"{config.step_friction:g} / edge {config.edge_static:g} "
        f"(dynamic x{config.dynamic_friction_ratio:.3f}), drive torque limit {config.drive_torque_limit:g} N m",
        describe_draws(result) + "; every reference runs on the same draws",
        f"wheel PID (the params file's, reference wheel), the same in every run: kp {gains.kp:g}, ki {gains.ki:g}, kd "
        f"{gains.kd:g}, kff {gains.kff:g}, limit {gains.output_limit:g} N m",
        "",
        f"{'mean ± sd [%]':<16}{'reference':<15}{'climbed':<18}"
        + "".join(f"{k:>13}" for k in GROUP_KEYS)
        + "   | paper:"
        + "".join(f"{k:>8}" for k in GROUP_KEYS),
    ]
    for metric, label in (
        ("slip", "slippage"),
        ("encoder_slip", "slip, encoders"),
        ("rotation_error", "rotation error"),
    ):
        for arm in arms:
            ensemble = result[arm]
            paper = result["paper"].get(arm, {}).get("slip" if metric == "encoder_slip" else metric)
            lines.append(
                f"{label:<16}{arm:<15}{_success(ensemble['success']):<18}"
                + "".join(f"{_estimate(ensemble[metric][k]):>13}" for k in GROUP_KEYS)
                + "   |       "
                + ("".join(f"{_percent(paper[k]):>8}" for k in GROUP_KEYS) if paper else "")
            )
    for arm in arms:
        ensemble = result[arm]
        lines.append(
            f"{'sliding [mm/s]':<16}{arm:<15}{_success(ensemble['success']):<18}"
            + "".join(f"{_estimate(ensemble['sliding_speed'][k], 1000):>13}" for k in GROUP_KEYS)
            + "   | contact-point speed over the terrain"
        )
    if result["differences"]:
        lines += [
            "",
            "paired differences, first - second, over the draws both climbed: mean [95 % interval], * where it "
            "excludes zero",
        ]
        for name, entry in result["differences"].items():
            for metric, label, scale in (
                ("slip", "slip [points]", 100.0),
                ("encoder_slip", "enc. slip [pts]", 100.0),
                ("rotation_error", "rot. error [pts]", 100.0),
                ("sliding_speed", "sliding [mm/s]", 1000.0),
            ):
                lines.append(
                    f"{label:<17}{name:<22}{entry['both_climbed']:>2} draws "
                    + "".join(f"{_interval(entry[metric][k], scale):>24}" for k in GROUP_KEYS)
                )
        lines += [
            f"average slip [points] {name}: {ranks}"
            for name, entry in result["differences"].items()
            if (ranks := _ranks(entry["slip"]["average"]))
        ]
        lines += [
            f"draws {name}: {alone}"
            for name, entry in result["differences"].items()
            if (alone := _climbed_alone(entry))
        ]
    lines.append(describe_options(result, arms))
    for arm in arms:
        runs = result[arm]["runs"]
        reasons: dict[str, int] = {}
        for run in runs:
            reasons[run["reason"]] = reasons.get(run["reason"], 0) + 1
        torque, stopped = result[arm]["max_torque_nm"], result[arm]["stopped_s"]
        lines.append(
            f"{arm}: "
            + ", ".join(f"{reason} {count}" for reason, count in sorted(reasons.items()))
            + f"; over the climbs, largest torque {_estimate(torque, 1.0)} N m, time stopped {_estimate(stopped, 1.0)} "
            "s"
            + (
                f"; the chassis touched the step in {sum(r['chassis_contact'] for r in runs)}"
                if any(r["chassis_contact"] for r in runs)
                else ""
            )
            + (
                f"; the wheel driver refused {sum(r['rejected_references'] for r in runs)} references in "
                f"{sum(r['rejected_references'] > 0 for r in runs)} runs"
                if any(r["rejected_references"] for r in runs)
                else ""
            )
            + _at_limits(runs)
        )
    return "\n".join(lines)


def describe_options(summary: Mapping[str, Any], arms: Sequence[str]) -> str:
    """How the configuration and oracle arms were set up (:meth:`RunOptions.summary`), one line."""
    return (
        f"configuration reference: body_velocity {summary['body_velocity']}, rate filter "
        f"{summary['rate_filter_bandwidth']:g} Hz"
        + (f", restarted beyond {summary['rate_filter_gate']:g} rad" if summary["rate_filter_gate"] else "")
        + (", true joint states" if summary["true_joint_states"] else "")
        + (f"; oracle: true joint states, wheel 4's velocity {summary['oracle_velocity']}" if "oracle" in arms else "")
    )


def reference_rate(node_settings: Mapping[str, Mapping[str, Any]]) -> float:
    """Hz of ``reference_node``'s loop in the params file's settings."""
    return float(reference_control.SETTINGS.values(node_settings.get("reference_node", {}))["control_rate"])


def describe_sensing(
    config: SimulationConfig,
    rate: float,
    ages: Mapping[str, tuple[float, float]],
    drawn: bool = False,
    on_arrival: bool = False,
) -> str:
    """How old the newest sensor-board reading and IMU sample are at each tick of the ``rate`` Hz
    reference loop, or at each joint state published on arrival (``ages``:
    :func:`~stepclimb_ros.sim.plant.reading_ages`; ``drawn``: over every phase, as each run draws
    its own), one line."""

    def age(name: str) -> str:
        least, most = (round(1000 * a, 3) for a in ages[name])
        return f"{least:g} ms" if least == most else f"{least:g}-{most:g} ms"

    when = "each joint state, published on arrival" if on_arrival else f"each reference tick ({rate:g} Hz)"
    return (
        f"sensing at {when}: the sensor board's newest reading taken {age('sensor board')} before it"
        + (f", the IMU's newest sample {age('imu')}" if "imu" in ages else ", no IMU")
        + (
            " (the phases drawn per run, uniformly over each period)"
            if drawn
            else f" (simulation.sensor_phase {config.sensor_phase:g} s, imu_phase {config.imu_phase:g} s)"
        )
        + (", the IMU on the board's clock" if config.imu_on_board_clock and "imu" in ages else "")
    )


def _say_views(args: argparse.Namespace, run: str) -> None:
    """Where ``--animation`` and ``--video`` put each run's GIF and MP4 (``run``: how a run is named)."""
    for directory, what, suffix in ((args.animation, "animations", "gif"), (args.video, "videos", "mp4")):
        if directory is not None:
            print(f"{what}: {directory}/{run}_drawNN.{suffix}")


def _at_limits(runs: Sequence[dict[str, Any]]) -> str:
    """``; front_pitch at its limit in 3 of 6``: the joints that folded as far as they go."""
    counts: dict[str, int] = {}
    for run in runs:
        for joint in run.get("joints_at_limit", ()):
            counts[joint] = counts.get(joint, 0) + 1
    return "".join(f"; {joint} at its limit in {count} of {len(runs)}" for joint, count in counts.items())


def _write_json(path: Path | None, document: dict[str, Any]) -> None:
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=2, default=_json_default) + "\n", encoding="utf-8")
    print(f"JSON written to {path}")


def _json_default(value: Any) -> Any:
    """numpy scalars; NaN floats were already made None by :func:`_nan_to_none`."""
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"not JSON serialisable: {value!r}")


def _nan_to_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _nan_to_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_nan_to_none(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def node_settings_of(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """Per node, the ``--params`` file's values (the package's file without it)."""
    return load_node_settings(args.params or default_params_path())


def run_options(args: argparse.Namespace, vehicle: Vehicle) -> RunOptions:
    """The nodes' settings from the same params file as the vehicle and the world, and the overrides."""
    settings = node_settings_of(args)
    options = RunOptions(
        BodyVelocity(args.body_velocity) if args.body_velocity else None,
        args.rate_filter_bandwidth,
        args.true_joint_states,
        settings,
        OracleVelocity(args.oracle_velocity),
    )
    return options.with_torque_limit(
        args.torque_limit, vehicle.wheel_names
    )  # the PIDs saturate where the drives do, as in the sweep


def arms(args: argparse.Namespace) -> list[Arm]:
    return [Arm(name) for name in dict.fromkeys(args.arms)]


def perturbation_ranges(args: argparse.Namespace) -> PerturbationRanges:
    """The draws' ranges: the defaults, with the sensing's phases drawn as ``--sensing-phase`` says."""
    return PerturbationRanges(sensing_phase=args.sensing_phase == "drawn")


def run_table2(args: argparse.Namespace, vehicle: Vehicle, config: SimulationConfig) -> dict[str, Any]:
    progress = Progress(args.repeats * len(arms(args)), not args.no_progress, "table2")
    options = run_options(args, vehicle)
    try:
        result, results = table2(
            vehicle,
            config,
            v0=args.v0,
            progress=progress,
            options=options,
            repeats=args.repeats,
            symmetric=args.symmetric,
            arms=arms(args),
            jobs=args.jobs,
            ranges=perturbation_ranges(args),
            views=Views(args.animation, args.video),
        )
    finally:
        progress.shutdown()
    _say_views(args, "<reference>")
    # The gains the runs used: the params file's for the reference wheel (all wheels share them by default).
    driver = (options.node_settings or {}).get("wheel_driver_node", {})
    gains = PidGains.of_wheel(driver, vehicle.reference_wheel)
    print(format_table2(result, config, gains))
    if args.plots is not None:
        from stepclimb_ros.sim.plots import climb_figures

        written = climb_figures(results, vehicle, args.plots)
        print("plots (draw 0): " + ", ".join(str(p) for p in written))
    if args.bag is not None:
        from stepclimb_ros.sim.run_bag import write_run_bag
        from stepclimb_ros.sim.world import terrain_edges

        for mode, run in results.items():
            count = write_run_bag(args.bag / mode, run, vehicle, terrain_edges(config))
            print(f"bag: {args.bag / mode} ({count} messages)")
    return result


def run_max_step(args: argparse.Namespace, vehicle: Vehicle, config: SimulationConfig) -> dict[str, Any]:
    progress = Progress(args.repeats * len(arms(args)), not args.no_progress, "max-step")
    try:
        result = max_step(
            vehicle,
            config,
            v0=args.v0,
            tolerance=args.tolerance,
            progress=progress,
            options=run_options(args, vehicle),
            repeats=args.repeats,
            symmetric=args.symmetric,
            arms=arms(args),
            jobs=args.jobs,
            ranges=perturbation_ranges(args),
            execution=(study := execution(args)),
        )
    finally:
        progress.shutdown()
    print(study.summary())
    print(
        f"highest step climbed (bisection to {1000 * args.tolerance:g} mm), friction {config.floor_friction:g} / "
        f"{config.step_friction:g}, {describe_draws(result)}:"
    )
    print(f"{'reference':<16}{'mean ± sd':>14}{'95 % interval':>18}   {'per draw':<30}{'paper':>8}")
    for arm in result["arms"]:
        entry = result[arm]["max_step_m"]
        interval = (
            ""
            if entry["low"] is None or math.isnan(entry["low"])
            else f"[{1000 * entry['low']:.0f}, {1000 * entry['high']:.0f}] mm"
        )
        paper = f"{1000 * PAPER_MAX_STEP[arm]:.0f}mm" if arm in PAPER_MAX_STEP else ""
        print(
            f"{arm:<16}{_estimate(entry, 1000):>11} mm{interval:>18}   "
            f"{' '.join(f'{1000 * h:.0f}' for h in result[arm]['by_draw_m']):<30}{paper:>8}"
        )
    for name, entry in result["differences"].items():
        print(f"paired difference {name}: {_interval(entry, 1000)} mm over {entry['count']} draws")
    print(describe_options(result, result["arms"]))
    print(
        f"{'mechanical limit':<16}{1000 * result['mechanical_limit_m']:>11.0f} mm   (chassis underside above ground; "
        f"paper {1000 * PAPER_MAX_STEP['mechanical_limit']:.0f}mm)"
    )
    return result


def execution(args: argparse.Namespace) -> Execution:
    """Where a sweep's or a max-step's runs execute, and the --json file they stream to."""
    return Execution(jobs=args.jobs, scheduler=args.scheduler, journal=args.json, resume=args.resume)


def _run_points(
    args: argparse.Namespace,
    vehicle: Vehicle,
    config: SimulationConfig,
    points: list[SweepPoint],
    label: str,
    study: Execution,
    options: RunOptions,
) -> list[dict[str, Any]]:
    """A grid's runs with the progress bar, ``options`` (:func:`run_options`) and ``study``'s execution."""
    progress = Progress(len(points), not args.no_progress, label)
    try:
        return sweep(
            vehicle, config, points, v0=args.v0, progress=progress, options=options,
            step_friction=args.step_friction, execution=study,
        )  # fmt: skip
    finally:
        progress.shutdown()


def run_sweep(args: argparse.Namespace, vehicle: Vehicle, config: SimulationConfig) -> dict[str, Any]:
    torques = args.torque_limits or [config.drive_torque_limit]
    draws = ensemble_draws(config.seed, args.repeats, len(vehicle.wheels), args.symmetric, perturbation_ranges(args))
    points = sweep_points(args.frictions, args.heights, torques, draws, arms(args))
    study = execution(args)
    options = run_options(args, vehicle)
    rows = _run_points(args, vehicle, config, points, "sweep", study, options)
    print(study.summary())
    print(
        f"{len(points)} runs, {args.repeats} draws per cell{' (symmetric)' if args.symmetric else ''}: success rate, "
        "and mean +- sd over the runs that climbed of the average slip, "
        "rotation error, contact sliding speed and time stopped; the paired slip difference from fixed, mean [95 % "
        "interval], its median and Wilcoxon's signed-rank p; the draws only this reference or only fixed climbed, "
        "with McNemar's exact p"
    )
    print(
        f"{'friction':>8}{'step mm':>8}{'torque':>7}  "
        f"{'reference':<14}{'success':>8}{'slip %':>15}{'rot. err. %':>15}{'slide mm/s':>15}{'stopped s':>13}  "
        f"{'slip - fixed, points':<22}"
    )
    for row in rows:
        difference = row["difference_from_fixed"]
        print(
            f"{row['friction']:>8g}{1000 * row['step_height']:>8.0f}{row['torque_limit']:>7g}  "
            f"{row['mode']:<14}{row['success_rate']:>8.0%}"
            f"{_percent(row['slip_mean'])} +-{_percent(row['slip_std'])}{_percent(row['rotation_error_mean'])} "
            f"+-{_percent(row['rotation_error_std'])}"
            f"{_scaled(row['sliding_speed_mean'], 1000)} "
            f"+-{_scaled(row['sliding_speed_std'], 1000)}{_scaled(row['stopped_s_mean'], 1, 5)} "
            f"+-{_scaled(row['stopped_s_std'], 1, 4)}"
            f"  {_interval(difference['slip']['average']) if difference else '':<22}"
            f"  {_ranks(difference['slip']['average']) if difference else ''}"
            f"{'; ' + _climbed_alone(difference) if difference and _climbed_alone(difference) else ''}"
        )
    for height in args.heights:
        lowest = lowest_friction_both_climb(rows, height)
        print(
            f"lowest friction at which both references climbed {1000 * height:.0f} mm in every run: "
            f"{lowest if lowest is not None else 'none in the grid'}"
        )
    if args.plots is not None:
        from stepclimb_ros.sim.plots import sweep_heatmaps

        print("plots: " + ", ".join(str(p) for p in sweep_heatmaps(rows, args.plots)))
    summary = options.summary()
    print(describe_options(summary, arms(args)))
    return {
        "rows": rows,
        "repeats": args.repeats,
        "symmetric": args.symmetric,
        "step_friction": args.step_friction,
        **summary,
        "lowest_friction_both_climb": {str(h): lowest_friction_both_climb(rows, h) for h in args.heights},
    }


def run_calibrate(args: argparse.Namespace, vehicle: Vehicle, config: SimulationConfig) -> dict[str, Any]:
    from stepclimb_ros.sim.calibration import candidates

    target = CalibrationTarget(slip_tolerance=args.slip_tolerance, omega=args.omega)
    torques = args.torque_limits or [config.drive_torque_limit]
    settings = [
        tuple(zip([name for name, _ in args.grid], values))
        for values in itertools.product(*[values for _, values in args.grid])
    ]
    for extra in settings:
        config.replace(**dict(extra))  # a bad value fails here, before any run
    draws = ensemble_draws(config.seed, args.repeats, len(vehicle.wheels), args.symmetric, perturbation_ranges(args))
    points = sweep_points(args.frictions, target.heights, torques, draws, (Arm.FIXED,), settings)
    study, options = Execution(jobs=args.jobs), run_options(args, vehicle)
    rows = _run_points(args, vehicle, config, points, "calibrate", study, options)
    found = candidates(rows, target)
    drawn = ensemble_summary(vehicle, draws, perturbation_ranges(args), args.symmetric)
    print(f"calibration of the fixed reference: {len(points)} runs, {describe_draws(drawn)}")
    print(
        f"target: slip ({args.omega}) {100 * target.slip:.1f} ± {100 * target.slip_tolerance:.1f} % at 65 mm; climbs "
        f"{1000 * target.climbs:.0f} mm and not {1000 * target.fails:.0f} mm in at least half the draws"
    )
    print(
        f"{'friction':>8}{'torque':>7}  {'settings':<28}{'slip % (ground)':>17}{'slip % (encoders)':>19}  "
        f"{'climbed 65 / 72 / 80 mm':<25}{'meets':>6}{'score':>7}"
    )
    for entry in found:
        success = " / ".join(f"{rate:.0%}" for rate in entry["success"].values())
        described = ", ".join(f"{k} {v:g}" for k, v in entry["settings"].items()) or "-"
        print(
            f"{entry['friction']:>8g}{entry['torque_limit']:>7g}  "
            f"{described:<28}{_estimate(entry['slip']) if entry['slip'] else 'n/a':>17}"
            f"{_estimate(entry['encoder_slip']) if entry['encoder_slip'] else 'n/a':>19}  "
            f"{success:<25}{'yes' if entry['meets'] else 'no':>6}{entry['score']:>7.2f}"
        )
    return {"target": dataclasses.asdict(target), "candidates": found, "rows": rows, **drawn}


def run_kinematics(args: argparse.Namespace, vehicle: Vehicle, config: SimulationConfig) -> dict[str, Any]:
    from stepclimb_ros.sim.kinematics_check import direction_error, kinematics_check, odometry_speed_error, scenarios

    progress = Progress(len(scenarios(args.step_height)) * args.repeats, not args.no_progress, "kinematics")
    draws = ensemble_draws(config.seed, args.repeats, len(vehicle.wheels), args.symmetric, perturbation_ranges(args))
    settings = node_settings_of(args)  # the estimator's, as the node's
    try:
        document, results = kinematics_check(
            vehicle, config, height=args.step_height, v0=args.v0, progress=progress, draws=draws, jobs=args.jobs,
            views=Views(args.animation, args.video), node_settings=settings,
        )  # fmt: skip
    finally:
        progress.shutdown()
    _say_views(args, "<scenario>")
    print(
        format_kinematics(
            document, [(f"{r.scenario.name}" + (f" #{r.draw}" if args.repeats > 1 else ""), r.climbed) for r in results]
        )
    )
    for speed, what in (
        ("odometry_speed", "from the encoders, the odometry's (the slowest wheel)"),
        ("best_wheel_speed", "from the encoders, the best wheel's, chosen with the truth at each sample"),
        ("fusion_speed", "from the encoders' odometry fused with the IMU"),
    ):
        figures = _by_scenario(results, functools.partial(odometry_speed_error, speed=speed), 3)
        print(f"odometry: wheel 4's speed {what}, minus its true speed (m/s), RMS / max, climbing "
              f"phase: {figures}")  # fmt: skip
    for key, what in (
        ("row_median/true", "the row median's from the true joint state"),
        ("row_median/sensed", "the row median's from the sensed joint state"),
        ("front_path/true", "the front path's from the true joint state and distance"),
        ("front_path/sensed", "the front path's from the sensed joint state and the odometry's distance"),
    ):
        figures = _by_scenario(results, functools.partial(direction_error, key=key), 1)
        print(f"direction: wheel 4's, {what}, minus the ground's while wheel 4 climbs (degrees), RMS / max, climbing "
              f"phase: {figures}")  # fmt: skip
    if args.plots is not None:
        from stepclimb_ros.sim.plots import kinematics_figures

        print(
            "plots (draw 0): "
            + ", ".join(str(p) for p in kinematics_figures([r for r in results if r.draw == 0], vehicle, args.plots))
        )
    return document


def _by_scenario(
    results: Sequence[ScenarioResult], measure: Callable[[Sequence[ScenarioResult]], dict[str, float]], digits: int
) -> str:
    """``all RMS / max, up ..., ...``: ``measure`` over every run, then over each scenario's; a
    scenario without a sample (wheel 4 never climbs on a step down) says so."""
    by_name: dict[str, list[ScenarioResult]] = {}
    for result in results:
        by_name.setdefault(result.scenario.name, []).append(result)
    figures = {"all": measure(results)} | {name: measure(runs) for name, runs in by_name.items()}
    return ", ".join(
        f"{name} {e['rms']:.{digits}f} / {e['max']:.{digits}f}"
        if math.isfinite(e["rms"])
        else f"{name} none (never climbs)"
        for name, e in figures.items()
    )


def format_kinematics(document: dict[str, Any], runs: Sequence[tuple[str, bool]]) -> str:
    names = list(next(iter(document.values()))["scenarios"])
    lines = [
        "reference minus the true no-slip rate (rad/s), RMS / max, forward-driving wheels in contact, climbing phase",
        "runs (driven by the fixed reference): "
        + ", ".join(f"{name} {'climbed' if climbed else 'did not climb'}" for name, climbed in runs),
    ]
    width = max(len(case) for case in document) + 2
    lines.append(f"{'case':<{width + 7}}{'all':>20}" + "".join(f"{name:>20}" for name in names))
    for case, entry in document.items():
        for group in GROUPS:
            cells = [entry[group]] + [entry["scenarios"][name][group] for name in names]
            lines.append(
                f"{case if group == 'front' else '':<{width}}{group:<7}"
                + "".join(f"{c['rms']:>10.2f} /{c['max']:>7.2f}" for c in cells)
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        vehicle, config = load_setting(args)
    except StepclimbError as exc:
        print(error_line("stepclimb-experiment", exc), file=sys.stderr)
        return 2
    runners: dict[str, Callable[[argparse.Namespace, Vehicle, SimulationConfig], dict[str, Any]]] = {
        "table2": run_table2,
        "max-step": run_max_step,
        "sweep": run_sweep,
        "kinematics": run_kinematics,
        "calibrate": run_calibrate,
    }
    if getattr(args, "resume", None) is not None and args.json is None:
        args.json = args.resume  # the finished study replaces its journal
    for option in ("animation", "video"):  # before any run: a bad path costs nothing
        directory = getattr(args, option, None)
        if directory is None:
            continue
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(
                f"stepclimb-experiment: --{option} {directory}: cannot be a directory ({exc.strerror or exc})",
                file=sys.stderr,
            )
            return 2
    if getattr(args, "video", None) is not None:
        try:
            check_rendering()
        except VideoUnavailableError as exc:
            print(error_line("stepclimb-experiment", exc), file=sys.stderr)
            return 2
    start = time.perf_counter()
    print(f"profile {args.profile}: {PROFILES[args.profile].summary}")
    settings = node_settings_of(args)
    rate = reference_rate(settings)
    drawn = perturbation_ranges(args).sensing_phase
    on_arrival = joint_estimation.SETTINGS.values(settings.get("joint_state_node", {}))["publish_on"] == "arrival"
    ages = reading_ages(config, rate, any_phase=drawn, on_arrival=on_arrival)
    print(describe_sensing(config, rate, ages, drawn, on_arrival))
    try:
        result = runners[args.command](args, vehicle, config)
    except StepclimbError as exc:  # a setting only a run checks (calibrate's --grid values)
        print(error_line("stepclimb-experiment", exc), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        journal = args.json if args.command in ("sweep", "max-step") else None
        kept = f"; the finished runs are in {journal}: --resume {journal} runs the rest" if journal else ""
        print(f"stepclimb-experiment: interrupted (SIGINT){kept}", file=sys.stderr)
        return INTERRUPTED
    wall = time.perf_counter() - start
    print(f"wall time {wall:.1f} s")
    if args.command != "kinematics":  # its JSON is {CASE: ...} alone
        result["wall_time_s"] = wall
        result["profile"] = args.profile
        result["sensing_age_s"] = ages
        result["sensing_phase"] = "drawn per run" if drawn else "params"
    _write_json(args.json, _nan_to_none(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
