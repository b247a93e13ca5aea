"""The experiments built on :func:`~stepclimb_ros.sim.experiment.run_climb`: Table 2, the highest
step (bisection) and the sweep over friction, step height and torque limit, each as an ensemble.

Every repeated experiment runs each reference (:class:`Arm`) on the same :class:`Draw` s: a start
pose, per-wheel grip and load drawn from
:class:`~stepclimb_ros.sim.perturbation.PerturbationRanges`, and a sensor-noise seed. Results are
summarised with :mod:`stepclimb_ros.core.statistics`: per arm the success rate with its Wilson
interval and the mean, sd and t interval of each figure over the runs that climbed; between arms
the paired difference, draw by draw, over the draws both climbed.

Runs are independent, so they are spread over worker processes (``jobs``); each run is
deterministic for its draw, so the results do not depend on the number of jobs.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from stepclimb_ros.core import joint_estimation, reference_control
from stepclimb_ros.core.errors import SimulationConfigError
from stepclimb_ros.core.metrics import GROUPS
from stepclimb_ros.core.reference import BodyVelocity, Mode
from stepclimb_ros.core.statistics import mean_interval, paired_difference, paired_success, success_rate
from stepclimb_ros.share import default_params_path
from stepclimb_ros.sim.experiment import V0, load_node_settings, run_climb
from stepclimb_ros.sim.oracle import OracleVelocity
from stepclimb_ros.sim.perturbation import SYMMETRIC, PerturbationRanges, draw_perturbations
from stepclimb_ros.sim.runner import Execution, Journaled, run_all, study_fingerprint
from stepclimb_ros.sim.video import NO_VIEWS, Views, filming

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping, Sequence

    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.config import SimulationConfig
    from stepclimb_ros.sim.experiment import ClimbResult, Observer
    from stepclimb_ros.sim.perturbation import Perturbation

ArgumentT = TypeVar("ArgumentT")
ResultT = TypeVar("ResultT")


class Arm(str, enum.Enum):
    """One reference as an experiment runs it."""

    FIXED = "fixed"
    """The paper's baseline."""
    CONFIGURATION = "configuration"
    """Eqs. (13)-(18) from what the controller senses (or the true joint states with ``--true-joint-states``)."""
    ORACLE = "oracle"
    """Eqs. (13)-(18) fed the simulator's truth (:mod:`stepclimb_ros.sim.oracle`): the method's bound."""

    @property
    def mode(self) -> Mode:
        return Mode.FIXED if self is Arm.FIXED else Mode.CONFIGURATION


ARMS = tuple(Arm)
COMPARISONS = ((Arm.CONFIGURATION, Arm.FIXED), (Arm.ORACLE, Arm.FIXED), (Arm.CONFIGURATION, Arm.ORACLE))
"""The paired differences an ensemble reports, ``first - second``."""
METRICS = ("slip", "encoder_slip", "rotation_error", "sliding_speed")
"""Per-group figures of a run that an ensemble summarises."""


@dataclass(frozen=True)
class Draw:
    """What one run of an ensemble is given: its perturbation and its sensor-noise seed. Every arm
    runs on the same draws, so results pair up by ``index``."""

    index: int
    seed: int
    perturbation: Perturbation


def ensemble_draws(
    seed: int, repeats: int, wheels: int, symmetric: bool = False, ranges: PerturbationRanges | None = None
) -> list[Draw]:
    """``repeats`` draws: draw k has sensor seed ``seed + k`` and the k-th perturbation of ``seed``
    (:func:`~stepclimb_ros.sim.perturbation.draw_perturbations`), or none with ``symmetric``."""
    if repeats < 1:
        raise SimulationConfigError(f"repeats = {repeats}: expected at least 1")
    perturbations = [SYMMETRIC] * repeats if symmetric else draw_perturbations(seed, repeats, wheels, ranges)
    return [Draw(k, seed + k, perturbation) for k, perturbation in enumerate(perturbations)]


PAPER_TABLE2 = {
    "fixed": {"slip": {"front": 0.267, "middle": 0.259, "rear": 0.244, "average": 0.257},
              "rotation_error": {"front": 0.325, "middle": 0.298, "rear": 0.307, "average": 0.310}},
    "configuration": {"slip": {"front": 0.129, "middle": 0.120, "rear": 0.104, "average": 0.117},
                      "rotation_error": {"front": 0.127, "middle": 0.134, "rear": 0.142, "average": 0.134}},
}  # fmt: skip
"""Table 2 of the paper, as fractions."""
PAPER_MAX_STEP = {"fixed": 0.072, "configuration": 0.152, "mechanical_limit": 0.180}
"""Sec. 3.3, m."""


@dataclass(frozen=True)
class RunOptions:
    """How the controller side of every run is set up: the nodes' settings from a params file,
    and what the command line overrides."""

    body_velocity: BodyVelocity | None = None
    """The configuration reference's estimate of wheel 4's velocity (None: reference_node's setting)."""
    rate_filter_bandwidth: float | None = None
    """Hz of the joint-rate filter (None: joint_state_node's ``rate_filter_bandwidth``)."""
    true_joint_states: bool = False
    """The configuration arm gets the simulator's true joint states instead of the sensors."""
    node_settings: Mapping[str, Mapping[str, Any]] | None = None
    """Per node, the params file's values (None: the package's config/stepclimb.yaml)."""
    oracle_velocity: OracleVelocity = OracleVelocity.GROUND
    """What the oracle arm gives as wheel 4's velocity (:mod:`stepclimb_ros.sim.oracle`)."""

    def with_torque_limit(self, limit: float | None, wheel_names: Sequence[str]) -> RunOptions:
        """The same options with every wheel's PID output limit at ``limit`` (None: unchanged), so
        the PIDs saturate where the drives do and their anti-windup sees the limit; the other
        gains stay the params file's."""
        if limit is None:
            return self
        settings = {
            node: dict(values)
            for node, values in (self.node_settings or load_node_settings(default_params_path())).items()
        }
        settings.setdefault("wheel_driver_node", {}).update(
            {f"gains.{wheel}.torque_limit": limit for wheel in wheel_names}
        )
        return dataclasses.replace(self, node_settings=settings)

    def climb_kwargs(self, arm: Arm) -> dict[str, Any]:
        """:func:`run_climb`'s keywords for ``arm``."""
        return {
            "body_velocity": self.body_velocity,
            "rate_filter_bandwidth": self.rate_filter_bandwidth,
            "true_joint_states": self.true_joint_states and arm is Arm.CONFIGURATION,
            "node_settings": self.node_settings,
            "oracle": self.oracle_velocity if arm is Arm.ORACLE else None,
        }

    def summary(self) -> dict[str, Any]:
        """The values in force, for the JSON and the table."""
        settings = self.node_settings or {}
        reference = reference_control.SETTINGS.values(settings.get("reference_node", {}))
        joints = joint_estimation.SETTINGS.values(settings.get("joint_state_node", {}))
        return {
            "body_velocity": self.body_velocity.value if self.body_velocity is not None else reference["body_velocity"],
            "rate_filter_bandwidth": self.rate_filter_bandwidth
            if self.rate_filter_bandwidth is not None
            else joints["rate_filter_bandwidth"],
            "rate_filter_gate": joints["rate_filter_gate"],
            "true_joint_states": self.true_joint_states,
            "oracle_velocity": self.oracle_velocity.value,
        }


def run_arm(
    vehicle: Vehicle,
    config: SimulationConfig,
    arm: Arm,
    draw: Draw,
    v0: float = V0,
    options: RunOptions | None = None,
    start_offset: float = 0.0,
    observer: Observer | None = None,
) -> ClimbResult:
    """One run of ``arm`` on ``draw`` over ``config``'s terrain; ``observer`` as :func:`run_climb`'s."""
    options = options or RunOptions()
    return run_climb(
        vehicle,
        config.replace(seed=draw.seed),
        arm.mode,
        v0=v0,
        start_offset=start_offset,
        perturbation=draw.perturbation,
        observer=observer,
        **options.climb_kwargs(arm),
    )


def parallel_map(
    function: Callable[[ArgumentT], ResultT],
    arguments: Sequence[ArgumentT],
    jobs: int = 1,
    progress: Callable[[], None] | None = None,
) -> list[ResultT]:
    """``function`` over ``arguments`` in order, on ``jobs`` worker processes (1: in this one)."""
    return run_all(function, arguments, Execution(jobs=jobs), progress)


def _run_summary(
    arguments: tuple[Vehicle, SimulationConfig, Arm, Draw, float, RunOptions, bool, Views],
) -> tuple[dict[str, Any], ClimbResult | None]:
    vehicle, config, arm, draw, v0, options, keep, views = arguments
    name = f"{arm.value}_draw{draw.index:02d}"
    with filming(views.video, name) as observer:  # in the worker, beside its run: made in parallel too
        result = run_arm(vehicle, config, arm, draw, v0, options, observer=observer)
    if views.animation is not None:
        from stepclimb_ros.sim.animation import animate_run

        title = (
            f"{arm.value}, draw {draw.index}: {1000 * config.total_height:.0f} mm, friction "
            f"{config.floor_friction:g}; {result.reason}"
        )
        animate_run(result.record, vehicle, config, views.animation, name, title)
    summary = {
        "arm": arm.value,
        "draw": draw.index,
        "seed": draw.seed,
        "perturbation": draw.perturbation.summary(),
        **result.summary(),
    }
    return summary, (result if keep else None)


def arm_summary(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One arm's ensemble: the success rate, and per metric and group the mean, sd and interval
    over the runs that climbed; also the time stopped and the largest torque."""
    climbed = [run for run in runs if run["climbed"]]
    document: dict[str, Any] = {"success": success_rate(len(climbed), len(runs)).as_dict()}
    for metric in METRICS:
        document[metric] = {
            group: mean_interval(run[metric][group] for run in climbed).as_dict() for group in (*GROUPS, "average")
        }
    document["stopped_s"] = mean_interval(run["stopped_s"] for run in climbed).as_dict()
    document["max_torque_nm"] = mean_interval(run["max_torque_nm"] for run in climbed).as_dict()
    return document


def arm_differences(runs: Mapping[str, Sequence[Mapping[str, Any]]]) -> dict[str, Any]:
    """``{"FIRST-SECOND": {metric: {group: estimate}, "both_climbed": n, "climbed": outcome}}`` for
    each of :data:`COMPARISONS` whose arms both ran: the metrics paired by draw over the draws both
    climbed; ``climbed`` the draws only one climbed, with McNemar's p
    (:func:`~stepclimb_ros.core.statistics.paired_success`)."""
    document: dict[str, Any] = {}
    for first, second in COMPARISONS:
        if first.value not in runs or second.value not in runs:
            continue
        a = {run["draw"]: run for run in runs[first.value] if run["climbed"]}
        b = {run["draw"]: run for run in runs[second.value] if run["climbed"]}
        entry: dict[str, Any] = {
            "both_climbed": len(a.keys() & b.keys()),
            "climbed": paired_success(
                {run["draw"]: run["climbed"] for run in runs[first.value]},
                {run["draw"]: run["climbed"] for run in runs[second.value]},
            ).as_dict(),
        }
        for metric in METRICS:
            entry[metric] = {
                group: paired_difference(
                    {k: r[metric][group] for k, r in a.items()}, {k: r[metric][group] for k, r in b.items()}
                ).as_dict()
                for group in (*GROUPS, "average")
            }
        document[f"{first.value}-{second.value}"] = entry
    return document


def ensemble_summary(
    vehicle: Vehicle, draws: Sequence[Draw], ranges: PerturbationRanges | None, symmetric: bool
) -> dict[str, Any]:
    """What the ensemble drew, for the JSON."""
    return {
        "repeats": len(draws),
        "symmetric": symmetric,
        "seeds": [draw.seed for draw in draws],
        "perturbation_ranges": None if symmetric else dataclasses.asdict(ranges or PerturbationRanges()),
        "wheels": list(vehicle.wheel_names),
    }


def table2(
    vehicle: Vehicle,
    config: SimulationConfig,
    v0: float = V0,
    progress: Callable[[], None] | None = None,
    options: RunOptions | None = None,
    repeats: int = 1,
    symmetric: bool = False,
    arms: Sequence[Arm] = ARMS,
    jobs: int = 1,
    ranges: PerturbationRanges | None = None,
    views: Views = NO_VIEWS,
) -> tuple[dict[str, Any], dict[str, ClimbResult]]:
    """Every arm over ``config``'s step on ``repeats`` draws: the JSON of ``stepclimb-experiment
    table2`` (per arm its ensemble and its runs, and the paired differences), and draw 0's runs
    (for the figures and the bags). ``views``: each run's GIF and MP4, ``ARM_drawNN.gif`` and
    ``.mp4`` (:mod:`stepclimb_ros.sim.animation`, :mod:`stepclimb_ros.sim.video`)."""
    options = options or RunOptions()
    draws = ensemble_draws(config.seed, repeats, len(vehicle.wheels), symmetric, ranges)
    work = [(vehicle, config, arm, draw, v0, options, draw.index == 0, views) for arm in arms for draw in draws]
    outcomes = parallel_map(_run_summary, work, jobs, progress)
    runs: dict[str, list[dict[str, Any]]] = {arm.value: [] for arm in arms}
    first: dict[str, ClimbResult] = {}
    for summary, result in outcomes:
        runs[summary["arm"]].append(summary)
        if result is not None:
            first[summary["arm"]] = result
    document = {
        "step_height": config.total_height,
        "friction": config.floor_friction,
        "step_friction": config.step_friction,
        "edge_friction": config.edge_static,
        **options.summary(),
        **ensemble_summary(vehicle, draws, ranges, symmetric),
        "arms": [arm.value for arm in arms],
        "paper": PAPER_TABLE2,
        **{name: {**arm_summary(arm_runs), "runs": arm_runs} for name, arm_runs in runs.items()},
        "differences": arm_differences(runs),
    }
    return document, first


def bisect_max_step(
    climbs: Callable[[float], bool],
    low: float = 0.0,
    high: float = 0.25,
    tolerance: float = 0.002,
    progress: Callable[[], None] | None = None,
) -> float:
    """Highest height (m) for which ``climbs`` holds, by bisection between ``low`` (assumed to
    climb) and ``high``. Assumes success is monotonic in height; where it is not (a run near the
    limit can fail by chance), the answer is one height at which it climbed and half a tolerance
    below one at which it did not."""
    if climbs(high):
        return high
    while high - low > tolerance:
        middle = (low + high) / 2.0
        if climbs(middle):
            low = middle
        else:
            high = middle
        if progress:
            progress()
    return low


def _bisect_arm(
    arguments: tuple[Vehicle, SimulationConfig, Arm, Draw, float, float, RunOptions],
) -> tuple[str, int, float]:
    vehicle, config, arm, draw, v0, tolerance, options = arguments
    limit = vehicle.wheel_radius + vehicle.chassis.clearance

    def climbs(height: float) -> bool:
        return run_arm(vehicle, config.with_step(height=height), arm, draw, v0, options).climbed

    return arm.value, draw.index, bisect_max_step(climbs, 0.0, min(0.25, limit + 0.02), tolerance)


BISECTIONS: Journaled[tuple[Vehicle, SimulationConfig, Arm, Draw, float, float, RunOptions], tuple[str, int, float]]
BISECTIONS = Journaled(
    key=lambda work: f"{work[2].value} draw {work[3].index}",
    encode=list,
    decode=lambda payload, _: (str(payload[0]), int(payload[1]), float(payload[2])),
)
"""A max-step journal: one line per reference and draw, its highest step."""


def max_step(
    vehicle: Vehicle,
    config: SimulationConfig,
    v0: float = V0,
    tolerance: float = 0.002,
    progress: Callable[[], None] | None = None,
    options: RunOptions | None = None,
    repeats: int = 1,
    symmetric: bool = False,
    arms: Sequence[Arm] = ARMS,
    jobs: int = 1,
    ranges: PerturbationRanges | None = None,
    execution: Execution | None = None,
) -> dict[str, Any]:
    """The JSON of ``stepclimb-experiment max-step``: per arm and draw the highest step by
    bisection, their mean and interval, and the paired differences. ``execution``: where the
    bisections run (:mod:`stepclimb_ros.sim.runner`; default ``jobs`` local processes)."""
    limit = vehicle.wheel_radius + vehicle.chassis.clearance  # the chassis underside above ground
    options = options or RunOptions()
    draws = ensemble_draws(config.seed, repeats, len(vehicle.wheels), symmetric, ranges)
    work = [(vehicle, config, arm, draw, v0, tolerance, options) for arm in arms for draw in draws]
    execution = execution or Execution(jobs=jobs)
    execution.study = study_fingerprint("max-step", work)
    heights: dict[str, dict[int, float]] = {arm.value: {} for arm in arms}
    for arm_name, index, height in run_all(_bisect_arm, work, execution, progress, BISECTIONS):
        heights[arm_name][index] = height
    result: dict[str, Any] = {
        "mechanical_limit_m": limit,
        "paper": PAPER_MAX_STEP,
        "friction": config.floor_friction,
        "tolerance_m": tolerance,
        **options.summary(),
        **ensemble_summary(vehicle, draws, ranges, symmetric),
        "arms": [arm.value for arm in arms],
    }
    for name, by_draw in heights.items():
        result[name] = {
            "max_step_m": mean_interval(by_draw.values()).as_dict(),
            "by_draw_m": [by_draw[d.index] for d in draws],
        }
    result["differences"] = {
        f"{a.value}-{b.value}": paired_difference(heights[a.value], heights[b.value]).as_dict()
        for a, b in COMPARISONS
        if a.value in heights and b.value in heights
    }
    return result


@dataclass(frozen=True)
class SweepPoint:
    friction: float
    height: float
    torque_limit: float
    arm: Arm
    draw: Draw
    settings: tuple[tuple[str, float], ...] = ()
    """Further simulation settings of the cell (:class:`~stepclimb_ros.sim.config.SimulationConfig`
    field names), such as the contacts' softness."""


def sweep_points(
    frictions: Sequence[float],
    heights: Sequence[float],
    torque_limits: Sequence[float],
    draws: Sequence[Draw],
    arms: Sequence[Arm] = ARMS,
    settings: Sequence[tuple[tuple[str, float], ...]] = ((),),
) -> list[SweepPoint]:
    """Every run of the grid: each cell runs every arm on the same ``draws``; ``settings`` are
    further axes of the grid, one tuple of (name, value) pairs per value."""
    return [
        SweepPoint(f, h, t, arm, draw, extra)
        for f in frictions
        for h in heights
        for t in torque_limits
        for extra in settings
        for arm in arms
        for draw in draws
    ]


def _run_point(
    arguments: tuple[Vehicle, SimulationConfig, SweepPoint, float, RunOptions, float | None],
) -> dict[str, Any]:
    vehicle, config, point, v0, options, step_friction = arguments
    step = point.friction if step_friction is None else step_friction
    setting = config.replace(
        **{
            "floor_friction": point.friction,
            "step_friction": step,
            "drive_torque_limit": point.torque_limit,
            **dict(point.settings),
        }
    ).with_step(height=point.height)
    result = run_arm(
        vehicle, setting, point.arm, point.draw, v0, options.with_torque_limit(point.torque_limit, vehicle.wheel_names)
    )
    return {"point": point, "draw": point.draw.index, **result.summary()}


def _point_key(arguments: tuple[Vehicle, SimulationConfig, SweepPoint, float, RunOptions, float | None]) -> str:
    point = arguments[2]
    return (
        f"friction {point.friction!r} height {point.height!r} torque {point.torque_limit!r} settings "
        f"{list(point.settings)} {point.arm.value} draw {point.draw.index}"
    )


SWEEP_RUNS: Journaled[tuple[Vehicle, SimulationConfig, SweepPoint, float, RunOptions, float | None], dict[str, Any]]
SWEEP_RUNS = Journaled(
    key=_point_key,
    encode=lambda outcome: {k: v for k, v in outcome.items() if k != "point"},
    decode=lambda payload, arguments: {"point": arguments[2], **payload},
)
"""A sweep journal: one line per run, its summary (the point is the study's, by its key)."""


def sweep(
    vehicle: Vehicle,
    config: SimulationConfig,
    points: Sequence[SweepPoint],
    v0: float = V0,
    jobs: int = 1,
    progress: Callable[[], None] | None = None,
    options: RunOptions | None = None,
    step_friction: float | None = None,
    execution: Execution | None = None,
) -> list[dict[str, Any]]:
    """Run every point; one row per (friction, height, torque limit, arm) (:func:`summarise`). A
    point's friction is the floor's and, unless ``step_friction`` is given, the step's too.
    ``execution``: where the runs run and whether they stream to a journal
    (:mod:`stepclimb_ros.sim.runner`; default ``jobs`` local processes)."""
    arguments = [(vehicle, config, point, v0, options or RunOptions(), step_friction) for point in points]
    execution = execution or Execution(jobs=jobs)
    execution.study = study_fingerprint("sweep", arguments)
    return summarise(run_all(_run_point, arguments, execution, progress, SWEEP_RUNS))


def summarise(outcomes: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (friction, height, torque limit, further settings, arm): the runs (``runs_by_draw``), the
    success rate with its interval, the ensemble of every metric (:func:`arm_summary`; ``slip_mean``
    and friends are its averages), and the paired differences in the same cell where this arm is
    the first of :data:`COMPARISONS` (``difference_from_fixed`` the one from fixed)."""
    cells: dict[tuple[float, float, float, tuple[tuple[str, float], ...]], dict[str, list[dict[str, Any]]]] = {}
    for outcome in outcomes:
        point = outcome["point"]
        cells.setdefault((point.friction, point.height, point.torque_limit, point.settings), {}).setdefault(
            point.arm.value, []
        ).append(outcome)
    rows = []
    for (friction, height, torque, extra), by_arm in sorted(cells.items()):
        differences = arm_differences(by_arm)
        for arm in [a for a in ARMS if a.value in by_arm]:
            runs = by_arm[arm.value]
            ensemble = arm_summary(runs)
            row: dict[str, Any] = {
                "friction": friction,
                "step_height": height,
                "torque_limit": torque,
                **dict(extra),
                "settings": dict(extra),
                "mode": arm.value,
                "runs": len(runs),
                "success_rate": ensemble["success"]["rate"],
            }
            for metric in (*METRICS, "stopped_s"):
                figure = ensemble[metric]["average"] if metric in METRICS else ensemble[metric]
                row[f"{metric}_mean"], row[f"{metric}_std"] = figure["mean"], figure["sd"]
            row["ensemble"] = ensemble
            row["difference_from_fixed"] = differences.get(f"{arm.value}-fixed")
            row["differences"] = {
                name: entry for name, entry in differences.items() if name.startswith(f"{arm.value}-")
            }
            row["runs_by_draw"] = [{k: v for k, v in run.items() if k != "point"} for run in runs]
            rows.append(row)
    return rows


def lowest_friction_both_climb(
    rows: Sequence[dict[str, Any]], height: float, arms: Sequence[Arm] = (Arm.FIXED, Arm.CONFIGURATION)
) -> float | None:
    """The lowest friction at which every one of ``arms`` climbed ``height`` in every run."""
    by_friction: dict[float, list[dict[str, Any]]] = {}
    for row in rows:
        if math.isclose(row["step_height"], height):
            by_friction.setdefault(row["friction"], []).append(row)
    wanted = {arm.value for arm in arms}
    candidates = [
        f
        for f, cell in by_friction.items()
        if wanted <= {r["mode"] for r in cell} and all(r["success_rate"] == 1.0 for r in cell if r["mode"] in wanted)
    ]
    return min(candidates) if candidates else None
