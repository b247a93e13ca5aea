"""``stepclimb-experiment``: the paper's experiments (Sec. 3) in simulation, faster than real time.

Examples::

    stepclimb-experiment table2 --plots plots          # Table 2 and Figs. 8-10 at the default friction
    stepclimb-experiment table2 --friction 0.3         # the paper's friction
    stepclimb-experiment max-step --json max.json      # highest step per reference, by bisection
    stepclimb-experiment sweep --frictions 0.8 1.0 1.2 --heights 0.05 0.065 0.08 --repeats 3 --plots plots
    stepclimb-experiment kinematics --json kinematics.json --plots plots   # references against the true no-slip rates

Each run uses the core objects the nodes use: the rate filter, the reference controller, the PID
and fail-safe core of the wheel driver, and the DBC codec on a virtual CAN bus. Exit status: 0
after a run (whatever it measured), 2 for bad options or settings, with a message that names them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.core.metrics import GROUPS
from stepclimb_ros.core.pid import PidGains, gains_from_settings
from stepclimb_ros.core.reference import BodyVelocity
from stepclimb_ros.core.vehicle import Vehicle, default_params_path, load_params_file
from stepclimb_ros.sim.config import SimulationConfig
from stepclimb_ros.sim.experiment import DEFAULT_GAINS, V0, load_node_settings
from stepclimb_ros.sim.study import PAPER_MAX_STEP, RunOptions, lowest_friction_both_climb, max_step, sweep, sweep_points, table2

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

GROUP_KEYS = ("front", "middle", "rear", "average")


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", type=Path, default=None, help="ROS 2 params file with vehicle.* and simulation.* (default: the package's)")
    parser.add_argument("--friction", type=float, default=None, help="static friction of wheel-floor contacts (default: simulation.floor_friction)")
    parser.add_argument("--step-friction", type=float, default=None, help="static friction on a step's top (default: as --friction)")
    parser.add_argument("--edge-friction", type=float, default=None, help="static friction at a step's edge, where the rollers catch it (default: simulation.edge_friction)")
    parser.add_argument("--torque-limit", type=float, default=None, help="torque limit, N m, of the drives (simulation.drive_torque_limit) and of every wheel's PID (gains.<wheel>.torque_limit)")
    parser.add_argument("--seed", type=int, default=None, help="sensor-noise seed (default: simulation.seed)")
    parser.add_argument("--sensor-noise", type=float, default=None, help="scale the sensors' noise and quantisation (0: ideal sensors; default 1)")
    parser.add_argument("--v0", type=float, default=V0, help=f"commanded speed, m/s (default {V0}, Table 1)")
    parser.add_argument(
        "--body-velocity", choices=[b.value for b in BodyVelocity], default=None,
        help="wheel 4's velocity for the configuration reference: row_median (estimated) or eq13 (the paper); default: reference_node's in the params file",
    )  # fmt: skip
    parser.add_argument("--rate-filter-bandwidth", type=float, default=None, help="Hz of the joint-rate filter (default: joint_state_node's in the params file)")
    parser.add_argument("--true-joint-states", action="store_true", help="give the controller the simulator's true joint states instead of the sensors")
    parser.add_argument("--json", type=Path, default=None, help="write the results as JSON to this file")
    parser.add_argument("--plots", type=Path, default=None, help="write PNG figures into this directory")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="stepclimb-experiment", description=__doc__.replace("``", ""), formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    table = commands.add_parser("table2", help="Table 2: slip and rotation error on a 0.065 m step, both references")
    _add_common(table)
    table.add_argument("--step-height", type=float, default=0.065, help="m (default 0.065, the paper's)")
    table.add_argument("--step-distance", type=float, default=None, help="m from the front wheels to the edge at the start")
    table.add_argument("--bag", type=Path, default=None, help="also write each run as a rosbag2 bag, BAG/fixed and BAG/configuration (stepclimb-analyze reads them)")
    highest = commands.add_parser("max-step", help="highest step each reference climbs, by bisection")
    _add_common(highest)
    highest.add_argument("--tolerance", type=float, default=0.002, help="bisection tolerance, m (default 0.002)")
    grid = commands.add_parser("sweep", help="success and metrics over friction x step height x torque limit")
    _add_common(grid)
    grid.add_argument("--frictions", type=float, nargs="+", default=[0.6, 0.8, 1.0, 1.2])
    grid.add_argument("--heights", type=float, nargs="+", default=[0.04, 0.065, 0.09, 0.11])
    grid.add_argument("--torque-limits", type=float, nargs="+", default=None, help="N m, of the drives and the PIDs (default: simulation.drive_torque_limit)")
    grid.add_argument("--repeats", type=int, default=3, help="runs per cell from varied start positions and noise seeds (default 3)")
    grid.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    check = commands.add_parser("kinematics", help="every reference against the wheels' true no-slip rates: a step up, down and a diagonal")
    _add_common(check)
    check.add_argument("--step-height", type=float, default=0.065, help="m (default 0.065); the down scenario uses the same drop")
    args = parser.parse_args(argv)
    if args.sensor_noise is not None and not (math.isfinite(args.sensor_noise) and args.sensor_noise >= 0):
        parser.error(f"--sensor-noise {args.sensor_noise}: expected a number >= 0")
    for name in ("friction", "step_friction", "edge_friction", "torque_limit", "v0", "rate_filter_bandwidth"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            parser.error(f"--{name.replace('_', '-')} {value}: expected a positive number")
    if args.command == "sweep" and (args.repeats < 1 or args.jobs < 1):
        parser.error(f"--repeats {args.repeats} and --jobs {args.jobs} must be at least 1")
    return args


def load_setting(args: argparse.Namespace) -> tuple[Vehicle, SimulationConfig]:
    parameters = load_params_file(args.params or default_params_path())
    vehicle = Vehicle.from_parameters(parameters)
    config = SimulationConfig.from_parameters(parameters)
    friction = args.friction
    step_friction = args.step_friction if args.step_friction is not None else friction
    config = config.replace(floor_friction=friction, step_friction=step_friction, edge_friction=args.edge_friction, drive_torque_limit=args.torque_limit, seed=args.seed)
    if args.sensor_noise is not None:
        config = config.scaled_sensors(args.sensor_noise)
    if args.command == "table2":
        config = config.with_step(height=args.step_height, distance=args.step_distance)
    if args.command == "kinematics" and not (math.isfinite(args.step_height) and 0.0 < args.step_height <= 0.5):
        raise StepclimbError(f"--step-height {args.step_height}: expected 0 < height <= 0.5 m")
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

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _percent(value: float) -> str:
    return _scaled(value, 100)


def _scaled(value: float, scale: float, width: int = 6) -> str:
    return "n/a".rjust(width) if math.isnan(value) else f"{scale * value:{width}.{1 if scale > 1 else 2}f}"


def format_table2(result: dict[str, Any], config: SimulationConfig, gains: PidGains = DEFAULT_GAINS) -> str:
    lines = [
        f"Table 2 (simulated): step {result['step_height']:.3f} m, friction floor {config.floor_friction:g} / step {config.step_friction:g} / edge {config.edge_static:g} "
        f"(dynamic x{config.dynamic_friction_ratio:.3f}), drive torque limit {config.drive_torque_limit:g} N m",
        f"wheel PID (the params file's, reference wheel), the same in both runs: kp {gains.kp:g}, ki {gains.ki:g}, kd {gains.kd:g}, kff {gains.kff:g}, limit {gains.output_limit:g} N m",
        "",
        f"{'ratio [%]':<16}{'reference':<15}{'climbed':<9}" + "".join(f"{k:>8}" for k in GROUP_KEYS) + "   | paper:" + "".join(f"{k:>8}" for k in GROUP_KEYS),
    ]
    for metric, label in (("slip", "slippage"), ("rotation_error", "rotation error")):
        for mode in ("fixed", "configuration"):
            run = result[mode]
            paper = result["paper"][mode][metric]
            lines.append(
                f"{label:<16}{mode:<15}{'yes' if run['climbed'] else 'no':<9}" + "".join(f"{_percent(run[metric][k]):>8}" for k in GROUP_KEYS)
                + "   |       " + "".join(f"{_percent(paper[k]):>8}" for k in GROUP_KEYS)
            )  # fmt: skip
    for mode in ("fixed", "configuration"):
        run = result[mode]
        lines.append(f"{'sliding [mm/s]':<16}{mode:<15}{'yes' if run['climbed'] else 'no':<9}"
                     + "".join(f"{_scaled(run['sliding_speed'][k], 1000):>8}" for k in GROUP_KEYS) + "   | contact-point speed over the terrain")  # fmt: skip
    lines.append(f"configuration reference: body_velocity {result['body_velocity']}, rate filter {result['rate_filter_bandwidth']:g} Hz"
                 + (", true joint states" if result["true_joint_states"] else "") + "; time stopped in the climbing phase: "
                 + ", ".join(f"{mode} {result[mode]['stopped_s']:.2f} s" for mode in ("fixed", "configuration")))  # fmt: skip
    for mode in ("fixed", "configuration"):
        run = result[mode]
        start, end = run["phase_s"]
        lines.append(f"{mode}: {run['reason']} after {run['simulated_s']:.1f} s simulated; climbing phase {start:.2f}-{end:.2f} s, {run['samples']} wheel-samples, "
                     f"largest torque {run['max_torque_nm']:.1f} N m"
                     + (", the chassis touched the step" if run["chassis_contact"] else ""))  # fmt: skip
    return "\n".join(lines)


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


def run_options(args: argparse.Namespace, vehicle: Vehicle) -> RunOptions:
    """The nodes' settings from the same params file as the vehicle and the world, and the overrides."""
    settings = load_node_settings(args.params or default_params_path())
    options = RunOptions(BodyVelocity(args.body_velocity) if args.body_velocity else None, args.rate_filter_bandwidth, args.true_joint_states, settings)
    return options.with_torque_limit(args.torque_limit, vehicle.wheel_names)  # the PIDs saturate where the drives do, as in the sweep


def run_table2(args: argparse.Namespace, vehicle: Vehicle, config: SimulationConfig) -> dict[str, Any]:
    progress = Progress(2, not args.no_progress, "table2")
    options = run_options(args, vehicle)
    try:
        result, results = table2(vehicle, config, v0=args.v0, progress=progress, options=options)
    finally:
        progress.close()
    # The gains the runs used: the params file's for the reference wheel (all wheels share them by default).
    driver = (options.node_settings or {}).get("wheel_driver_node", {})
    reference = f"gains.{vehicle.reference_wheel}."
    gains = gains_from_settings({k[len(reference):]: v for k, v in driver.items() if k.startswith(reference)})
    print(format_table2(result, config, gains))
    if args.plots is not None:
        from stepclimb_ros.sim.plots import climb_figures

        written = climb_figures(results, vehicle, args.plots)
        print("plots: " + ", ".join(str(p) for p in written))
    if args.bag is not None:
        from stepclimb_ros.sim.run_bag import write_run_bag
        from stepclimb_ros.sim.world import terrain_edges

        for mode, run in results.items():
            count = write_run_bag(args.bag / mode, run, vehicle, terrain_edges(config))
            print(f"bag: {args.bag / mode} ({count} messages)")
    return result


def run_max_step(args: argparse.Namespace, vehicle: Vehicle, config: SimulationConfig) -> dict[str, Any]:
    steps = 2 * (math.ceil(math.log2(0.25 / args.tolerance)) + 1)
    progress = Progress(steps, not args.no_progress, "max-step")
    try:
        result = max_step(vehicle, config, v0=args.v0, tolerance=args.tolerance, progress=progress, options=run_options(args, vehicle))
    finally:
        progress.close()
    print(f"highest step climbed (bisection to {1000 * args.tolerance:g} mm), friction {config.floor_friction:g} / {config.step_friction:g}:")
    print(f"{'reference':<16}{'simulated':>10}{'paper':>10}")
    for mode in ("fixed", "configuration"):
        print(f"{mode:<16}{1000 * result[mode]['max_step_m']:>8.0f}mm{1000 * PAPER_MAX_STEP[mode]:>8.0f}mm")
    print(f"{'mechanical limit':<16}{1000 * result['mechanical_limit_m']:>8.0f}mm{1000 * PAPER_MAX_STEP['mechanical_limit']:>8.0f}mm  (chassis underside above ground)")
    return result


def run_sweep(args: argparse.Namespace, vehicle: Vehicle, config: SimulationConfig) -> dict[str, Any]:
    torques = args.torque_limits or [config.drive_torque_limit]
    points = sweep_points(args.frictions, args.heights, torques, args.repeats, config.seed)
    progress = Progress(len(points), not args.no_progress, "sweep")
    try:
        rows = sweep(vehicle, config, points, v0=args.v0, jobs=args.jobs, progress=progress, options=run_options(args, vehicle), step_friction=args.step_friction)
    finally:
        progress.close()
    print(f"{len(points)} runs: success rate, and mean +- sd over the runs that climbed of the average slip, rotation error, "
          "contact sliding speed and time stopped")  # fmt: skip
    print(f"{'friction':>8}{'step mm':>8}{'torque':>7}  {'reference':<14}{'success':>8}{'slip %':>15}{'rot. err. %':>15}{'slide mm/s':>15}{'stopped s':>13}")
    for row in rows:
        print(f"{row['friction']:>8g}{1000 * row['step_height']:>8.0f}{row['torque_limit']:>7g}  {row['mode']:<14}{row['success_rate']:>8.0%}"
              f"{_percent(row['slip_mean'])} +-{_percent(row['slip_std'])}{_percent(row['rotation_error_mean'])} +-{_percent(row['rotation_error_std'])}"
              f"{_scaled(row['sliding_speed_mean'], 1000)} +-{_scaled(row['sliding_speed_std'], 1000)}{_scaled(row['stopped_s_mean'], 1, 5)} +-{_scaled(row['stopped_s_std'], 1, 4)}")  # fmt: skip
    for height in args.heights:
        lowest = lowest_friction_both_climb(rows, height)
        print(f"lowest friction at which both references climbed {1000 * height:.0f} mm in every run: {lowest if lowest is not None else 'none in the grid'}")
    if args.plots is not None:
        from stepclimb_ros.sim.plots import sweep_heatmaps

        print("plots: " + ", ".join(str(p) for p in sweep_heatmaps(rows, args.plots)))
    return {"rows": rows, "repeats": args.repeats, "lowest_friction_both_climb": {str(h): lowest_friction_both_climb(rows, h) for h in args.heights}}


def run_kinematics(args: argparse.Namespace, vehicle: Vehicle, config: SimulationConfig) -> dict[str, Any]:
    from stepclimb_ros.sim.kinematics_check import kinematics_check, scenarios

    progress = Progress(len(scenarios(args.step_height)), not args.no_progress, "kinematics")
    try:
        document, results = kinematics_check(vehicle, config, height=args.step_height, v0=args.v0, progress=progress)
    finally:
        progress.close()
    print(format_kinematics(document, [(r.scenario.name, r.climbed) for r in results]))
    if args.plots is not None:
        from stepclimb_ros.sim.plots import kinematics_figures

        print("plots: " + ", ".join(str(p) for p in kinematics_figures(results, vehicle, args.plots)))
    return document


def format_kinematics(document: dict[str, Any], runs: Sequence[tuple[str, bool]]) -> str:
    names = [name for name, _ in runs]
    lines = [
        "reference minus the true no-slip rate (rad/s), RMS / max, forward-driving wheels in contact, climbing phase",
        "runs (driven by the fixed reference): " + ", ".join(f"{name} {'climbed' if climbed else 'did not climb'}" for name, climbed in runs),
        f"{'case':<34}{'all':>20}" + "".join(f"{name:>20}" for name in names),
    ]
    for case, entry in document.items():
        for group in GROUPS:
            cells = [entry[group]] + [entry["scenarios"][name][group] for name in names]
            lines.append(f"{case if group == 'front' else '':<27}{group:<7}" + "".join(f"{c['rms']:>10.2f} /{c['max']:>7.2f}" for c in cells))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        vehicle, config = load_setting(args)
    except StepclimbError as exc:
        print(f"stepclimb-experiment: error: {exc}", file=sys.stderr)
        return 2
    runners: dict[str, Callable[[argparse.Namespace, Vehicle, SimulationConfig], dict[str, Any]]] = {
        "table2": run_table2, "max-step": run_max_step, "sweep": run_sweep, "kinematics": run_kinematics,
    }  # fmt: skip
    start = time.perf_counter()
    result = runners[args.command](args, vehicle, config)
    wall = time.perf_counter() - start
    print(f"wall time {wall:.1f} s")
    if args.command != "kinematics":  # its JSON is {CASE: ...} alone
        result["wall_time_s"] = wall
    _write_json(args.json, _nan_to_none(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
