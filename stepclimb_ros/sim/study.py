"""The experiments built on :func:`~stepclimb_ros.sim.experiment.run_climb`: Table 2, the highest
step (bisection) and the sweep over friction, step height and torque limit.

Runs are independent, so the sweep spreads them over worker processes (``jobs``); each run is
deterministic for its seed and start offset, so the results do not depend on the number of jobs.
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from stepclimb_ros.core import joint_estimation, reference_control
from stepclimb_ros.core.reference import BodyVelocity, Mode
from stepclimb_ros.core.vehicle import default_params_path
from stepclimb_ros.sim.experiment import V0, load_node_settings, run_climb

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping, Sequence

    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.config import SimulationConfig
    from stepclimb_ros.sim.experiment import ClimbResult

MODES = (Mode.FIXED, Mode.CONFIGURATION)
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
    """The controller gets the simulator's true joint states instead of the sensors."""
    node_settings: Mapping[str, Mapping[str, Any]] | None = None
    """Per node, the params file's values (None: the package's config/stepclimb.yaml)."""

    def with_torque_limit(self, limit: float | None, wheel_names: Sequence[str]) -> RunOptions:
        """The same options with every wheel's PID output limit at ``limit`` (None: unchanged), so
        the PIDs saturate where the drives do and their anti-windup sees the limit; the other
        gains stay the params file's."""
        if limit is None:
            return self
        settings = {node: dict(values) for node, values in (self.node_settings or load_node_settings(default_params_path())).items()}
        settings.setdefault("wheel_driver_node", {}).update({f"gains.{wheel}.torque_limit": limit for wheel in wheel_names})
        return dataclasses.replace(self, node_settings=settings)

    def as_kwargs(self) -> dict[str, Any]:
        return {
            "body_velocity": self.body_velocity, "rate_filter_bandwidth": self.rate_filter_bandwidth,
            "true_joint_states": self.true_joint_states, "node_settings": self.node_settings,
        }  # fmt: skip

    def summary(self) -> dict[str, Any]:
        """The values in force, for the JSON and the table."""
        settings = self.node_settings or {}
        reference = reference_control.SETTINGS.values(settings.get("reference_node", {}))
        joints = joint_estimation.SETTINGS.values(settings.get("joint_state_node", {}))
        return {
            "body_velocity": self.body_velocity.value if self.body_velocity is not None else reference["body_velocity"],
            "rate_filter_bandwidth": self.rate_filter_bandwidth if self.rate_filter_bandwidth is not None else joints["rate_filter_bandwidth"],
            "true_joint_states": self.true_joint_states,
        }


def table2(
    vehicle: Vehicle,
    config: SimulationConfig,
    v0: float = V0,
    progress: Callable[[], None] | None = None,
    options: RunOptions | None = None,
) -> tuple[dict[str, Any], dict[str, ClimbResult]]:
    """Both references over ``config``'s step: the JSON of ``stepclimb-experiment table2``, and
    the runs themselves (for the figures)."""
    options = options or RunOptions()
    results: dict[str, ClimbResult] = {}
    for mode in MODES:
        results[mode.value] = run_climb(vehicle, config, mode, v0=v0, **options.as_kwargs())
        if progress:
            progress()
    document = {
        "step_height": config.total_height,
        "friction": config.floor_friction,
        "step_friction": config.step_friction,
        "edge_friction": config.edge_static,
        **options.summary(),
        "paper": PAPER_TABLE2,
        **{name: result.summary() for name, result in results.items()},
    }
    return document, results


def bisect_max_step(
    climbs: Callable[[float], bool], low: float = 0.0, high: float = 0.25, tolerance: float = 0.002, progress: Callable[[], None] | None = None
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


def max_step(
    vehicle: Vehicle,
    config: SimulationConfig,
    v0: float = V0,
    tolerance: float = 0.002,
    progress: Callable[[], None] | None = None,
    options: RunOptions | None = None,
) -> dict[str, Any]:
    """The JSON of ``stepclimb-experiment max-step``."""
    limit = vehicle.wheel_radius + vehicle.chassis.clearance  # the chassis underside above ground
    result: dict[str, Any] = {"mechanical_limit_m": limit, "paper": PAPER_MAX_STEP, "friction": config.floor_friction, "tolerance_m": tolerance}
    for mode in MODES:
        def climbs(height: float, mode: Mode = mode) -> bool:
            return run_climb(vehicle, config.with_step(height=height), mode, v0=v0, **(options or RunOptions()).as_kwargs()).climbed

        result[mode.value] = {"max_step_m": bisect_max_step(climbs, 0.0, min(0.25, limit + 0.02), tolerance, progress)}
    return result


@dataclass(frozen=True)
class SweepPoint:
    friction: float
    height: float
    torque_limit: float
    mode: Mode
    repeat: int
    start_offset: float
    seed: int


def sweep_points(frictions: Sequence[float], heights: Sequence[float], torque_limits: Sequence[float], repeats: int, seed: int, jitter: float = 0.05) -> list[SweepPoint]:
    """Every run of the grid; repeat k starts ``start_offset`` m off (uniform in +-``jitter``, from
    ``seed``) with sensor-noise seed ``seed + k``. Both references share the offsets."""
    offsets = np.random.default_rng(seed).uniform(-jitter, jitter, repeats)
    offsets[0] = 0.0
    return [
        SweepPoint(f, h, t, mode, k, float(offsets[k]), seed + k)
        for f in frictions for h in heights for t in torque_limits for mode in MODES for k in range(repeats)
    ]  # fmt: skip


def _run_point(arguments: tuple[Vehicle, SimulationConfig, SweepPoint, float, RunOptions, float | None]) -> dict[str, Any]:
    vehicle, config, point, v0, options, step_friction = arguments
    step = point.friction if step_friction is None else step_friction
    setting = config.replace(floor_friction=point.friction, step_friction=step, drive_torque_limit=point.torque_limit, seed=point.seed).with_step(height=point.height)
    swept = options.with_torque_limit(point.torque_limit, vehicle.wheel_names)
    result = run_climb(vehicle, setting, point.mode, v0=v0, start_offset=point.start_offset, **swept.as_kwargs())
    return {
        "point": point, "climbed": result.climbed, "slip": result.slip["average"], "rotation_error": result.rotation_error["average"],
        "sliding_speed": result.sliding_speed["average"], "stopped_s": result.stopped,
    }  # fmt: skip


def sweep(
    vehicle: Vehicle,
    config: SimulationConfig,
    points: Sequence[SweepPoint],
    v0: float = V0,
    jobs: int = 1,
    progress: Callable[[], None] | None = None,
    options: RunOptions | None = None,
    step_friction: float | None = None,
) -> list[dict[str, Any]]:
    """Run every point; one row per (friction, height, torque limit, mode) with the success rate
    and the mean and standard deviation of the average slip, rotation error, sliding speed and
    time stopped over the runs that climbed. A point's friction is the floor's and, unless
    ``step_friction`` is given, the step's too."""
    arguments = [(vehicle, config, point, v0, options or RunOptions(), step_friction) for point in points]
    outcomes: list[dict[str, Any]] = []
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for outcome in pool.map(_run_point, arguments):
                outcomes.append(outcome)
                if progress:
                    progress()
    else:
        for argument in arguments:
            outcomes.append(_run_point(argument))
            if progress:
                progress()
    return summarise(outcomes)


def summarise(outcomes: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    cells: dict[tuple[float, float, float, str], list[dict[str, Any]]] = {}
    for outcome in outcomes:
        point = outcome["point"]
        cells.setdefault((point.friction, point.height, point.torque_limit, point.mode.value), []).append(outcome)
    rows = []
    for (friction, height, torque, mode), runs in sorted(cells.items()):
        climbed = [r for r in runs if r["climbed"]]
        row: dict[str, Any] = {"friction": friction, "step_height": height, "torque_limit": torque, "mode": mode, "runs": len(runs), "success_rate": len(climbed) / len(runs)}
        for metric in ("slip", "rotation_error", "sliding_speed", "stopped_s"):
            values = [r[metric] for r in climbed if not math.isnan(r[metric])]
            row[f"{metric}_mean"] = float(np.mean(values)) if values else math.nan
            row[f"{metric}_std"] = float(np.std(values)) if values else math.nan
        rows.append(row)
    return rows


def lowest_friction_both_climb(rows: Sequence[dict[str, Any]], height: float) -> float | None:
    """The lowest friction at which both references climbed ``height`` in every run."""
    by_friction: dict[float, list[dict[str, Any]]] = {}
    for row in rows:
        if math.isclose(row["step_height"], height):
            by_friction.setdefault(row["friction"], []).append(row)
    candidates = [f for f, cell in by_friction.items() if {r["mode"] for r in cell} == {m.value for m in MODES} and all(r["success_rate"] == 1.0 for r in cell)]
    return min(candidates) if candidates else None

