"""How far each reference is from the wheels' true no-slip rates, over whole climbs.

``stepclimb-experiment kinematics`` drives the simulated vehicle over a step up, a step down and a
diagonal approach at 10 degrees that rolls the links (friction at least 1.3 there), with the fixed
reference, which climbs all three; at
every reference period compares, per wheel, what each reference would command with the rate at
which that wheel would roll without slip, from the simulator's true state
(:func:`~stepclimb_ros.core.metrics.no_slip_rate`: the centre velocity along the rim at the true
contact, plus the carrier's rotation about the axle).

Cases (rad/s of error, per row, over the forward-driving wheels in contact during the climbing
phase; the sideways wheels 2 and 6 are left out):

* ``fixed``: the paper's baseline, V0 / r for every forward wheel.
* ``exact``: the configuration reference fed the true joint states and wheel 4's true velocity
  vector: the kinematics alone. Eq. (17) before Eq. (15)'s scaling (c = 1).
* ``oracle``: what the oracle arm commands (:mod:`stepclimb_ros.sim.oracle`): true joint states,
  the true ground direction under wheel 4 at V0, after Eq. (15). It differs from ``exact`` only by
  wheel 4's speed: V0 where the vehicle is slower (at a wall).
* ``NAME/true_speed``: true joint states, wheel 4's true speed, the direction the ``NAME``
  estimate of :class:`~stepclimb_ros.core.reference.BodyVelocity` gives. Unscaled.
* ``NAME/sensors``: the emulated sensors through the joint-state filter and V0, as the controller
  sees them. Unscaled; ``NAME/sensors/scaled`` is the same after Eq. (15), what the wheels get.
* ``odometry/sensors``: the emulated sensors through the joint-state filter, and wheel 4's velocity
  from the encoders' odometry (:mod:`stepclimb_ros.core.odometry`) instead of V0: what
  ``body_velocity: odometry`` computes. Unscaled, and ``/scaled``.
* ``row_median/sensors/true_speed``: the emulated sensors through the joint-state filter, and wheel
  4's true speed along the direction ``row_median`` gives from them: what sensing the joints costs
  alone. Unscaled.
* ``row_median/sensed_angles/true_speed`` and ``row_median/sensed_rates/true_speed``: as the last,
  but only the sensed angles (with the true rates), or only the sensed rates (with the true
  angles): which half of the joint state the cost of sensing comes from. Unscaled.
* ``odometry/best_wheel``: as ``odometry/sensors``, but at each sample the speed of the one wheel
  whose own solution is nearest wheel 4's true speed, chosen with the truth: the bound of any rule
  that picks among the encoders (the odometry takes the slowest). Unscaled.
* ``fusion/sensors``: as ``odometry/sensors``, but wheel 4's velocity vector from the odometry
  fused with the back's IMU (:mod:`stepclimb_ros.core.velocity_fusion`): what ``body_velocity:
  odometry`` computes with ``velocity_fusion: true``. Unscaled.
* ``fusion/sensors/measured_yaw``: the same, with the yaw rate the fusion measures in the body
  twist instead of the command's (none): what the reference would need of the gyro. Unscaled.
* ``fusion/true_joints``: the true joint state, with wheel 4's velocity vector and the yaw rate from
  the fusion (as ``fusion/sensors/measured_yaw``): what the fused velocity costs alone. Unscaled.
* ``true_velocity/sensors``: the emulated sensors through the joint-state filter, with wheel 4's
  true velocity vector and the frame's true yaw rate: what sensing the joints costs alone once the
  velocity is known (``row_median/sensors/true_speed`` keeps the row median's direction, which
  is worked out from the same sensed joints). Unscaled.
* ``front_path/true_speed``: true joint states, wheel 4's true speed, the direction of
  :mod:`stepclimb_ros.core.front_path` (the front row's path placed by wheel 4's true distance)
  where it gives one, the row median's elsewhere. Unscaled.
* ``front_path/sensors``: what ``body_velocity: front_path`` computes: the emulated sensors
  through the joint-state filter, the path placed by the odometry's distance, V0. Unscaled, and
  ``/scaled``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from stepclimb_ros.core import attitude, reference_control, velocity_fusion
from stepclimb_ros.core.front_path import FrontRowPath
from stepclimb_ros.core.joint_estimation import JointStatus
from stepclimb_ros.core.kinematics import BodyTwist
from stepclimb_ros.core.metrics import GROUPS, no_slip_rate, rms_and_max
from stepclimb_ros.core.odometry import WheelOdometry
from stepclimb_ros.core.reference import BodyVelocity, Mode, ReferenceGenerator
from stepclimb_ros.core.velocity_fusion import VelocityFusion
from stepclimb_ros.sim.experiment import V0, run_climb
from stepclimb_ros.sim.oracle import OracleVelocity, oracle_body_velocity
from stepclimb_ros.sim.perturbation import SYMMETRIC
from stepclimb_ros.sim.video import NO_VIEWS, Views, filming

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence

    from numpy.typing import NDArray

    from stepclimb_ros.core.attitude import ImuSample
    from stepclimb_ros.core.joint_estimation import JointEstimate
    from stepclimb_ros.core.reference_control import ControlOutput
    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.config import SimulationConfig
    from stepclimb_ros.sim.perturbation import Perturbation
    from stepclimb_ros.sim.study import Draw
    from stepclimb_ros.sim.world import World

DIAGONAL_YAW = math.radians(10.0)
"""Heading of the diagonal approach to the edge: left and right wheels meet it apart, so the links roll."""
DIAGONAL_FRICTION = 1.3
"""At least this friction on the diagonal: at 1.1 neither reference climbs a 0.065 m step at 10 degrees
(both stall at the wall), and a run that stalls measures the wall, not the kinematics."""


@dataclass(frozen=True)
class Scenario:
    name: str
    height: float
    """m; negative is a step down."""
    yaw: float = 0.0
    min_friction: float = 0.0
    """Floor and step friction are raised to at least this."""


def scenarios(height: float) -> tuple[Scenario, ...]:
    return (
        Scenario("up", abs(height)),
        Scenario("down", -abs(height)),
        Scenario("diagonal", abs(height), DIAGONAL_YAW, DIAGONAL_FRICTION),
    )


SENSED_TRUE_SPEED = (
    "row_median/sensors/true_speed",
    "row_median/sensed_angles/true_speed",
    "row_median/sensed_rates/true_speed",
)
"""The cases of the sensed joint state at wheel 4's true speed: all of it, its angles, its rates."""
ESTIMATES = tuple(method for method in BodyVelocity if not method.needs_odometry)
"""The estimates of wheel 4's direction from the joint state alone (odometry measures the speed
along row_median's; front_path is placed by the odometry's distance)."""


DIRECTIONS = ("row_median/true", "row_median/sensed", "front_path/true", "front_path/sensed")
"""Whose direction of wheel 4 is compared with the ground's: the row median's or the front path's
(the row median's where it gives none), from the true joint state (and for the path, wheel 4's
true distance) or from the sensed one (and the odometry's distance)."""


def case_names() -> list[str]:
    names = ["fixed", "exact", "oracle"]
    for method in ESTIMATES:
        names += [f"{method.value}/true_speed", f"{method.value}/sensors", f"{method.value}/sensors/scaled"]
    return [
        *names,
        *SENSED_TRUE_SPEED,
        "odometry/sensors",
        "odometry/sensors/scaled",
        "odometry/best_wheel",
        "fusion/sensors",
        "fusion/sensors/measured_yaw",
        "fusion/true_joints",
        "true_velocity/sensors",
        "front_path/true_speed",
        "front_path/sensors",
        "front_path/sensors/scaled",
    ]


@dataclass
class Trace:
    """Per sample: time, the true no-slip rates and every case's references (wheels), rad/s."""

    time: list[float] = field(default_factory=list)
    truth: list[NDArray[np.float64]] = field(default_factory=list)
    cases: dict[str, list[NDArray[np.float64]]] = field(default_factory=lambda: {name: [] for name in case_names()})
    odometry_speed: list[float] = field(default_factory=list)
    """Wheel 4's speed from the encoders' odometry (m/s; NaN before a complete joint state)."""
    true_speed: list[float] = field(default_factory=list)
    """Wheel 4's true speed (m/s, negative backwards)."""
    best_wheel_speed: list[float] = field(default_factory=list)
    """The one wheel's solution nearest the true speed (m/s; NaN where none has one)."""
    fusion_speed: list[float] = field(default_factory=list)
    """Wheel 4's speed from the odometry fused with the IMU (m/s; NaN before it runs)."""
    direction_error: dict[str, list[float]] = field(default_factory=lambda: {key: [] for key in DIRECTIONS})
    """Wheel 4's direction, an estimate's minus the ground's while wheel 4 climbs (degrees, in the
    vertical plane of frame {4}; NaN where the oracle gives none: flat ground, a convex edge, the
    air), by :data:`DIRECTIONS`."""


class _Observer:
    """Called by :func:`run_climb` every reference period: evaluates every case on the true state."""

    def __init__(self, vehicle: Vehicle, v0: float, node_settings: Mapping[str, Mapping[str, Any]] | None) -> None:
        self.generator = ReferenceGenerator(vehicle)
        self.odometry = WheelOdometry(vehicle)
        joint_values = (attitude.SETTINGS + velocity_fusion.SETTINGS).values(
            (node_settings or {}).get("joint_state_node", {})
        )
        self.fused_odometry = WheelOdometry(
            vehicle, VelocityFusion.from_settings(vehicle, {**joint_values, "velocity_fusion": True})
        )
        """The odometry with ``velocity_fusion`` on (the settings' noises), whatever the flag says."""
        values = reference_control.SETTINGS.values((node_settings or {}).get("reference_node", {}))
        self.paths = {
            source: FrontRowPath(vehicle, float(values["front_path_tolerance"]), float(values["front_path_min_rise"]))
            for source in ("true", "sensed")
        }
        self.v0 = v0
        self.radius = vehicle.wheel_radius
        self.reference = vehicle.wheel_names.index(vehicle.reference_wheel)
        self.trace = Trace()

    def on_imu(self, sample: ImuSample) -> None:
        self.fused_odometry.update_imu(sample)

    def __call__(self, now: float, world: World, estimates: Sequence[JointEstimate], output: ControlOutput) -> None:
        if output.applied.is_zero:
            return
        true = world.true_motion()
        compute = self.generator.compute
        command = BodyTwist(self.v0)
        turning = BodyTwist(self.v0, 0.0, true.yaw_rate)  # the frame's true yaw, for the true-state cases
        angles, rates = true.joint_angles.tolist(), true.joint_rates.tolist()
        v4 = true.velocity[self.reference]
        speed = float(np.linalg.norm(v4))
        cases = self.trace.cases
        cases["fixed"].append(compute(command, angles, rates, Mode.FIXED).omega)
        cases["exact"].append(compute(turning, angles, rates, reference_velocity=v4.tolist()).omega_unscaled)
        ground = oracle_body_velocity(true, self.reference, self.v0, OracleVelocity.GROUND)
        ground_angle = math.nan if ground is None else math.atan2(float(ground[1]), float(ground[0]))
        cases["oracle"].append(
            compute(command, angles, rates, reference_velocity=None if ground is None else ground.tolist()).omega
        )
        sensed = all(e.status is JointStatus.OK for e in estimates)
        for method in ESTIMATES:
            direction = np.array(compute(turning, angles, rates, body_velocity=method).body_velocity)
            direction /= np.linalg.norm(direction)
            if method is BodyVelocity.ROW_MEDIAN:
                self.trace.direction_error["row_median/true"].append(_degrees_from(direction, ground_angle))
                path = self.paths["true"].update(now, angles, float(v4[0]))
                along = direction if path is None else np.array([path[0], path[1], 0.0])
                self.trace.direction_error["front_path/true"].append(_degrees_from(along, ground_angle))
                cases["front_path/true_speed"].append(
                    compute(turning, angles, rates, reference_velocity=(speed * along).tolist()).omega_unscaled
                )
            cases[f"{method.value}/true_speed"].append(
                compute(turning, angles, rates, reference_velocity=(speed * direction).tolist()).omega_unscaled
            )
            if sensed:
                result = compute(
                    command, [e.angle for e in estimates], [e.rate for e in estimates], body_velocity=method
                )
                unscaled, scaled = result.omega_unscaled, result.omega
            else:
                unscaled = scaled = np.full(len(true.in_contact), math.nan)  # no complete joint state yet
            cases[f"{method.value}/sensors"].append(unscaled)
            cases[f"{method.value}/sensors/scaled"].append(scaled)
        true_speed = math.copysign(speed, float(v4[0]))
        unknown = np.full(len(true.in_contact), math.nan)
        unscaled, scaled, best_case = unknown, unknown, unknown
        at_true_speed = dict.fromkeys(SENSED_TRUE_SPEED, unknown)
        sensed_direction_error = path_direction_error = math.nan
        path_unscaled = path_scaled = unknown
        measured_speed = best_speed = fused_speed = math.nan
        fused_case = fused_yaw_case = fused_true_joints = true_velocity_case = unknown
        if sensed:  # the joint state as sensed, wheel 4's velocity from the encoders' odometry
            sensed_angles, sensed_rates = [e.angle for e in estimates], [e.rate for e in estimates]
            joint_states = ((sensed_angles, sensed_rates), (sensed_angles, rates), (angles, sensed_rates))
            for name, (case_angles, case_rates) in zip(SENSED_TRUE_SPEED, joint_states):
                direction = np.array(compute(turning, case_angles, case_rates).body_velocity)
                if name == "row_median/sensors/true_speed":  # the whole joint state as sensed
                    sensed_direction_error = _degrees_from(direction, ground_angle)
                direction *= speed / np.linalg.norm(direction)
                at_true_speed[name] = compute(
                    turning, case_angles, case_rates, reference_velocity=direction.tolist()
                ).omega_unscaled
            true_velocity_case = compute(
                turning, sensed_angles, sensed_rates, reference_velocity=v4.tolist()
            ).omega_unscaled
            odometry = self.odometry.update(now, true.encoder.tolist(), sensed_angles, sensed_rates)
            path = self.paths["sensed"].update(now, sensed_angles, odometry.velocity[0])
            result = compute(
                command,
                sensed_angles,
                sensed_rates,
                reference_velocity=None if path is None else [self.v0 * path[0], self.v0 * path[1], 0.0],
            )
            path_unscaled, path_scaled = result.omega_unscaled, result.omega
            path_direction_error = _degrees_from(np.array(result.body_velocity), ground_angle)
            fused = self.fused_odometry.update(now, true.encoder.tolist(), sensed_angles, sensed_rates)
            if fused.fused:
                fused_speed = fused.speed
                fused_case = compute(
                    command, sensed_angles, sensed_rates, reference_velocity=fused.velocity
                ).omega_unscaled
                assert self.fused_odometry.fusion is not None
                estimate = self.fused_odometry.fusion.estimate()
                yaw_rate = 0.0 if estimate is None else estimate.yaw_rate
                measured_turning = BodyTwist(self.v0, 0.0, yaw_rate)
                fused_yaw_case = compute(
                    measured_turning, sensed_angles, sensed_rates, reference_velocity=fused.velocity
                ).omega_unscaled
                fused_true_joints = compute(
                    measured_turning, angles, rates, reference_velocity=fused.velocity
                ).omega_unscaled
            result = compute(command, sensed_angles, sensed_rates, reference_velocity=odometry.velocity)
            unscaled, scaled, measured_speed = result.omega_unscaled, result.omega, odometry.speed
            solutions = [c for c in odometry.candidates if math.isfinite(c)]
            if solutions:
                best_speed = min(solutions, key=lambda c: abs(c - true_speed))
                velocity = [best_speed * u for u in odometry.direction]
                best_case = compute(command, sensed_angles, sensed_rates, reference_velocity=velocity).omega_unscaled
        self.trace.direction_error["row_median/sensed"].append(sensed_direction_error)
        self.trace.direction_error["front_path/sensed"].append(path_direction_error)
        cases["front_path/sensors"].append(path_unscaled)
        cases["front_path/sensors/scaled"].append(path_scaled)
        self.trace.odometry_speed.append(measured_speed)
        self.trace.best_wheel_speed.append(best_speed)
        self.trace.fusion_speed.append(fused_speed)
        cases["fusion/sensors"].append(fused_case)
        cases["fusion/sensors/measured_yaw"].append(fused_yaw_case)
        cases["fusion/true_joints"].append(fused_true_joints)
        cases["true_velocity/sensors"].append(true_velocity_case)
        self.trace.true_speed.append(true_speed)
        cases["odometry/sensors"].append(unscaled)
        cases["odometry/sensors/scaled"].append(scaled)
        cases["odometry/best_wheel"].append(best_case)
        for name, omega in at_true_speed.items():
            cases[name].append(omega)
        self.trace.time.append(now)
        self.trace.truth.append(no_slip_rate(self.radius, true.velocity, true.carrier_rotation, true.axle, true.normal))


@dataclass(frozen=True)
class ScenarioResult:
    scenario: Scenario
    climbed: bool
    phase: tuple[float, float]
    errors: dict[str, dict[str, NDArray[np.float64]]]
    """case -> row -> errors (rad/s) of every counted wheel-sample."""
    trace: Trace
    draw: int = 0
    """Which draw of the ensemble (:func:`~stepclimb_ros.sim.study.ensemble_draws`) the run had."""


def forward_wheels(vehicle: Vehicle) -> list[int]:
    """Wheels that drive along the forward command (the others' rollers carry it)."""
    return [i for i, wheel in enumerate(vehicle.wheels) if abs(wheel.drive_direction[0]) > 0.5]


def run_scenario(
    vehicle: Vehicle,
    config: SimulationConfig,
    scenario: Scenario,
    v0: float = V0,
    perturbation: Perturbation | None = None,
    draw: int = 0,
    views: Views = NO_VIEWS,
    node_settings: Mapping[str, Mapping[str, Any]] | None = None,
) -> ScenarioResult:
    """One run of ``scenario`` with the fixed reference, on ``perturbation`` (None: symmetric);
    ``views``: its GIF and MP4, ``SCENARIO_drawNN.gif`` and ``.mp4``; ``node_settings``: the nodes'
    settings the cores are built from, the joint-state estimator's included (None: the package's
    params file, :func:`~stepclimb_ros.sim.experiment.run_climb`)."""
    observer = _Observer(vehicle, v0, node_settings)
    name = f"{scenario.name}_draw{draw:02d}"
    setting = config.with_step(height=scenario.height).replace(
        floor_friction=max(config.floor_friction, scenario.min_friction),
        step_friction=max(config.step_friction, scenario.min_friction),
    )
    with filming(views.video, name, then=observer) as watching:
        result = run_climb(
            vehicle, setting, Mode.FIXED, v0=v0, start_yaw=scenario.yaw, observer=watching, perturbation=perturbation,
            node_settings=node_settings,
        )  # fmt: skip
    if views.animation is not None:
        from stepclimb_ros.sim.animation import animate_run

        title = f"{scenario.name}, draw {draw}: fixed reference; {result.reason}"
        animate_run(result.record, vehicle, setting, views.animation, name, title)
    trace = observer.trace
    time = np.array(trace.time)
    start, end = result.phase
    in_phase = (time >= start) & (time <= end)
    truth = np.array(trace.truth)
    forward = forward_wheels(vehicle)
    groups = np.array([vehicle.wheels[i].group for i in forward])
    errors: dict[str, dict[str, NDArray[np.float64]]] = {}
    for name, rows in trace.cases.items():
        difference = (np.array(rows) - truth)[in_phase][:, forward]
        errors[name] = {group: _finite(difference[:, groups == group]) for group in GROUPS}
    return ScenarioResult(scenario, result.climbed, (start, end), errors, trace, draw)


SPEEDS = ("odometry_speed", "best_wheel_speed", "fusion_speed")
"""The :class:`Trace`'s estimates of wheel 4's speed."""


def odometry_speed_error(results: Sequence[ScenarioResult], speed: str = "odometry_speed") -> dict[str, float]:
    """``{"rms", "max"}`` (m/s) of an estimate of wheel 4's speed (``speed``, one of :data:`SPEEDS`:
    the odometry's, the best wheel's, the fusion's) minus its true speed over the climbing phases
    of ``results``."""
    return _over_phases(results, lambda trace: np.array(getattr(trace, speed)) - np.array(trace.true_speed))


def direction_error(results: Sequence[ScenarioResult], key: str = "row_median/true") -> dict[str, float]:
    """``{"rms", "max"}`` (degrees) of wheel 4's direction, an estimate's minus the ground's while
    wheel 4 climbs (:attr:`Trace.direction_error`, ``key`` one of :data:`DIRECTIONS`), over the
    climbing phases of ``results``."""
    return _over_phases(results, lambda trace: np.array(trace.direction_error[key]))


def _over_phases(
    results: Sequence[ScenarioResult], errors_of: Callable[[Trace], NDArray[np.float64]]
) -> dict[str, float]:
    """``{"rms", "max"}`` of every run's per-sample errors (``errors_of`` its trace) inside its
    climbing phase, the non-finite ones left out."""
    errors = []
    for result in results:
        time = np.array(result.trace.time)
        start, end = result.phase
        errors.append(errors_of(result.trace)[(time >= start) & (time <= end)])
    return rms_and_max(_finite(np.concatenate(errors)) if errors else np.zeros(0))


def _degrees_from(direction: NDArray[np.float64], ground_angle: float) -> float:
    """The angle of ``direction`` (frame {4}: x forward, y up) minus ``ground_angle`` (rad), in degrees."""
    return math.degrees(math.atan2(float(direction[1]), float(direction[0])) - ground_angle)


def _finite(values: NDArray[np.float64]) -> NDArray[np.float64]:
    flat = values.ravel()
    return flat[np.isfinite(flat)]


def summarise(results: Sequence[ScenarioResult]) -> dict[str, Any]:
    """``{CASE: {"front"|"middle"|"rear": {"rms", "max"}, "scenarios": {NAME: {row: {...}}}}}`` over all
    runs together, and each scenario's (its draws pooled) under ``scenarios``."""
    document: dict[str, Any] = {}
    names = list(dict.fromkeys(r.scenario.name for r in results))
    for name in case_names():
        entry: dict[str, Any] = {}
        for group in GROUPS:
            entry[group] = rms_and_max(np.concatenate([r.errors[name][group] for r in results]))
        entry["scenarios"] = {
            scenario: {
                group: rms_and_max(
                    np.concatenate([r.errors[name][group] for r in results if r.scenario.name == scenario])
                )
                for group in GROUPS
            }
            for scenario in names
        }
        document[name] = entry
    return document


def _run(
    arguments: tuple[Vehicle, SimulationConfig, Scenario, float, Draw, Views, Mapping[str, Mapping[str, Any]] | None],
) -> ScenarioResult:
    vehicle, config, scenario, v0, draw, views, node_settings = arguments
    return run_scenario(
        vehicle, config.replace(seed=draw.seed), scenario, v0, draw.perturbation, draw.index, views, node_settings
    )


def kinematics_check(
    vehicle: Vehicle,
    config: SimulationConfig,
    height: float = 0.065,
    v0: float = V0,
    progress: Callable[[], None] | None = None,
    draws: Sequence[Draw] | None = None,
    jobs: int = 1,
    views: Views = NO_VIEWS,
    node_settings: Mapping[str, Mapping[str, Any]] | None = None,
) -> tuple[dict[str, Any], list[ScenarioResult]]:
    """Every scenario (:func:`scenarios`) on every draw (None: one symmetric run each), the JSON
    document and the runs (for the figures); ``views``: each run's GIF and MP4; ``node_settings``
    as :func:`run_scenario`'s."""
    from stepclimb_ros.sim.study import Draw, parallel_map

    draws = draws if draws is not None else [Draw(0, config.seed, SYMMETRIC)]
    results = parallel_map(
        _run,
        [
            (vehicle, config, scenario, v0, draw, views, node_settings)
            for scenario in scenarios(height)
            for draw in draws
        ],
        jobs,
        progress,
    )
    return summarise(results), results
