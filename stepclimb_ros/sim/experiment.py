"""The paper's experiments in simulation, faster than real time, with the nodes' own core objects.

One climb (:func:`run_climb`) wires, on simulated time and in one thread:

* the MuJoCo world (:class:`~stepclimb_ros.sim.world.World`), 1 ms steps;
* the sensor board (:class:`~stepclimb_ros.sim.sensors.SensorEmulator`) at 100 Hz, through the
  DBC's sensor frames, into the joint-state estimator of ``joint_state_node``
  (:class:`~stepclimb_ros.core.joint_estimation.JointStateEstimator`, same rate filter);
* ``reference_node``'s controller (:class:`~stepclimb_ros.core.reference_control.ReferenceController`)
  at 100 Hz with the commanded forward speed V0, at each ``joint_states`` the joint-state node
  would publish: on its timer's ticks (``publish_on: timer``, the default, so at 100 Hz from
  the start), or as the readings arrive (``publish_on: arrival``,
  :class:`~stepclimb_ros.core.joint_estimation.PublicationRule`; and, as ``reference_node``'s
  timer does, at a tick with no step in the last period and a half);
* ``wheel_driver_node``'s core (:class:`~stepclimb_ros.core.wheel_control.WheelDriverCore`, the
  PID) at 200 Hz, whose commands travel as CAN frames on a python-can virtual bus to the motor
  driver emulator (:class:`~stepclimb_ros.sim.motor_emulator.MotorDriverEmulator`), which
  applies the torque to the physics and answers with feedback frames.

Only the clock differs from the robot: it is the simulation's.

A run **climbs** when every wheel centre ends on the surface after the last step edge (above it
for a step up, below for a step down). The **climbing phase**, over which the metrics are taken,
runs from the first wheel reaching the first edge to the moment the last wheel's centre is on
that surface.

``observer``, if given, is called at every reference period with the simulated time, the world
(its ground truth), the joint-state estimates and the controller's output: the kinematics
harness (:mod:`stepclimb_ros.sim.kinematics_check`) watches a run through it; an observer with an
``on_imu`` method is given every IMU sample as it is delivered, too.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import can
import numpy as np

from stepclimb_ros.core import attitude, joint_estimation, reference_control, velocity_fusion, wheel_control
from stepclimb_ros.core.can_protocol import WheelFeedback
from stepclimb_ros.core.errors import CommandError
from stepclimb_ros.core.joint_estimation import JointStateEstimator, JointStatus, PublicationRule
from stepclimb_ros.core.metrics import run_figures, wheel_phase_flags
from stepclimb_ros.core.odometry import WheelOdometry
from stepclimb_ros.core.params_file import load_params_sections
from stepclimb_ros.core.pid import PidGains
from stepclimb_ros.core.reference import BodyVelocity, Mode
from stepclimb_ros.core.reference_control import ControllerConfig, ReferenceController
from stepclimb_ros.core.velocity_fusion import VelocityFusion
from stepclimb_ros.core.wheel_control import WheelDriverConfig, WheelDriverCore
from stepclimb_ros.share import default_params_path
from stepclimb_ros.sim.oracle import OracleVelocity, oracle_body_velocity
from stepclimb_ros.sim.plant import SimulatedVehicle, period_steps
from stepclimb_ros.sim.world import terrain_edges

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence
    from pathlib import Path

    from numpy.typing import NDArray

    from stepclimb_ros.core.attitude import ImuSample
    from stepclimb_ros.core.joint_estimation import JointEstimate
    from stepclimb_ros.core.reference_control import ControlOutput
    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.config import SimulationConfig
    from stepclimb_ros.sim.perturbation import Perturbation
    from stepclimb_ros.sim.world import WheelState, World

    Observer = Callable[[float, World, Sequence[JointEstimate], ControlOutput], None]
    """What :func:`run_climb` calls at every reference period (module docstring)."""

V0 = 0.25
"""m/s, Table 1."""
DEFAULT_GAINS = PidGains.from_settings({})
"""The wheel driver's default gains (:data:`stepclimb_ros.core.pid.GAINS`), the same for both references."""
REFERENCE_RATE = reference_control.SETTINGS.number("control_rate")
"""Hz: reference_node's default control rate, at which the record is sampled."""
NODES = ("reference_node", "joint_state_node", "wheel_driver_node")
SETTLE_TIME = 0.3
"""s at rest before the command starts: the suspension settles on its wheels."""
END_MARGIN = 0.3
"""s the run continues after the last wheel is on top."""
LIMIT_MARGIN = 0.03
"""rad: a joint this close to a limit is at it (the simulator's limits are soft: a link stopped
by one stands 0.01-0.02 rad beyond it)."""


WHEEL_SERIES = {
    "omega": "speed",
    "path_speed": "path_speed",
    "ground_rate": "ground_rate",
    "sliding_speed": "sliding_speed",
    "in_contact": "in_contact",
    "centre": "centre",
    "centre_velocity": "velocity",
}
"""A record's per-wheel series, by name in :meth:`ClimbRecord.arrays`, and the
:class:`~stepclimb_ros.sim.world.WheelState` field each comes from."""


@dataclass
class ClimbRecord:
    """Time series of one run, rows are samples at the reference rate."""

    rate: float = REFERENCE_RATE
    """Hz at which the samples were taken (reference_node's control rate)."""
    time: list[float] = field(default_factory=list)
    wheels: list[WheelState] = field(default_factory=list)
    """Every wheel's true state (:class:`~stepclimb_ros.core.ground_truth.WheelInstant` and the
    encoder speed); :meth:`arrays` gives them as ``omega`` (the encoder speed), ``path_speed``,
    ``ground_rate``, ``sliding_speed``, ``in_contact``, ``centre`` and ``centre_velocity``."""
    omega_ref: list[NDArray[np.float64]] = field(default_factory=list)
    body_speed: list[float] = field(default_factory=list)
    """Horizontal speed of frame {4}'s origin (m/s)."""
    torque: list[NDArray[np.float64]] = field(default_factory=list)
    c: list[float] = field(default_factory=list)
    body_x: list[float] = field(default_factory=list)
    joints: list[NDArray[np.float64]] = field(default_factory=list)
    body_position: list[NDArray[np.float64]] = field(default_factory=list)
    """World position of frame {4}'s origin (m)."""
    body_orientation: list[NDArray[np.float64]] = field(default_factory=list)
    """The body's orientation, quaternion (w, x, y, z)."""
    body_linear: list[NDArray[np.float64]] = field(default_factory=list)
    """World velocity of frame {4}'s origin (m/s)."""

    def arrays(self) -> dict[str, NDArray[Any]]:
        """Every series as one array, samples first."""
        series = {name: getattr(self, name) for name in self.__dataclass_fields__ if name not in ("rate", "wheels")}
        for name, field_name in WHEEL_SERIES.items():
            series[name] = [getattr(state, field_name) for state in self.wheels]
        return {name: np.array(values) for name, values in series.items()}


@dataclass(frozen=True)
class ClimbResult:
    mode: Mode
    climbed: bool
    reason: str
    """Why the run ended: climbed, stalled, timed out, tipped over."""
    slip: dict[str, float]
    """Eq. (19) on the ground-relative rotation, per group and their average."""
    encoder_slip: dict[str, float]
    """Eq. (19) on the encoder speed, as a prototype's encoders measure it
    (:class:`~stepclimb_ros.core.metrics.WheelFigures`)."""
    rotation_error: dict[str, float]
    sliding_speed: dict[str, float]
    """Mean contact-point speed over the terrain per group (m/s): the simulator's slip."""
    stopped: float
    """Seconds of the climbing phase with the body slower than ``STOPPED_SPEED``."""
    max_torque: float
    """Largest absolute torque any drive applied in the climbing phase (N m)."""
    samples: int
    """Wheel-samples counted by the metrics."""
    phase: tuple[float, float]
    """Climbing phase (s)."""
    duration: float
    """Simulated seconds."""
    chassis_contact: bool
    record: ClimbRecord
    rejected_references: int = 0
    """References the wheel driver refused (beyond ``max_wheel_speed``, say), as the node would: it
    then ramps the wheels to zero until a good one comes."""
    last_rejection: str = ""
    most_torque_flips: int = 0
    """The most torque sign flips of any wheel within one window of the wheel driver's oscillation
    check (:data:`stepclimb_ros.core.wheel_control.OSCILLATION_FLIPS`)."""
    joint_range: dict[str, tuple[float, float]] = field(default_factory=dict)
    """Each passive joint's lowest and highest true angle over the run (rad)."""
    joints_at_limit: tuple[str, ...] = ()
    """The joints that came within :data:`LIMIT_MARGIN` of a limit (``vehicle.joints``): a link
    folded as far as it goes (on a step down, the back falling forward until the front link stops
    it, doc/results.md)."""

    def summary(self) -> dict[str, Any]:
        """The JSON RUN object: ``{"climbed", "slip", "rotation_error"}`` as fractions, and more."""
        return {
            "climbed": self.climbed,
            "reason": self.reason,
            "slip": self.slip,
            "encoder_slip": self.encoder_slip,
            "rotation_error": self.rotation_error,
            "sliding_speed": self.sliding_speed,
            "stopped_s": self.stopped,
            "max_torque_nm": self.max_torque,
            "samples": self.samples,
            "phase_s": list(self.phase),
            "simulated_s": self.duration,
            "chassis_contact": self.chassis_contact,
            "rejected_references": self.rejected_references,
            "last_rejection": self.last_rejection,
            "most_torque_flips": self.most_torque_flips,
            "joint_range_rad": {name: list(extremes) for name, extremes in self.joint_range.items()},
            "joints_at_limit": list(self.joints_at_limit),
        }


class _PairEnd(can.BusABC):
    """One end of an in-process CAN link: what one end sends, the other receives, in order. The
    experiment's frames need neither python-can's virtual channel registry nor its copy of every
    message for every receiver (a third of the loop's CAN cost); the frames are the same bytes."""

    def __init__(self, inbox: deque[can.Message], outbox: deque[can.Message]) -> None:
        super().__init__(channel="experiment")
        self._inbox, self._outbox = inbox, outbox

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._outbox.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return (self._inbox.popleft() if self._inbox else None), False

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame, or None at once: in the experiment's one thread nothing can arrive
        while waiting. BusABC's own recv (its clock, its debug log) was 4 % of the loop."""
        while self._inbox:
            message = self._inbox.popleft()
            if self._matches_filters(message):
                return message
        return None


class _Bus:
    """The two ends of the link: the computer's and the motor drivers'."""

    def __init__(self) -> None:
        to_drivers: deque[can.Message] = deque()
        to_computer: deque[can.Message] = deque()
        self.computer = _PairEnd(to_computer, to_drivers)
        self.drivers = _PairEnd(to_drivers, to_computer)

    def shutdown(self) -> None:
        self.computer.shutdown()
        self.drivers.shutdown()


def run_climb(
    vehicle: Vehicle,
    config: SimulationConfig,
    mode: Mode,
    v0: float = V0,
    gains: PidGains | None = None,
    start_offset: float = 0.0,
    time_limit: float | None = None,
    dbc: str | None = None,
    body_velocity: BodyVelocity | None = None,
    start_yaw: float = 0.0,
    observer: Observer | None = None,
    rate_filter_bandwidth: float | None = None,
    true_joint_states: bool = False,
    node_settings: Mapping[str, Mapping[str, Any]] | None = None,
    perturbation: Perturbation | None = None,
    oracle: OracleVelocity | None = None,
) -> ClimbResult:
    """One climb over ``config``'s steps with the ``mode`` reference (see the module docstring).

    The nodes' cores are built from ``node_settings`` (per node name, the values of a params file,
    :func:`load_node_settings`; default: the package's ``config/stepclimb.yaml``), as the nodes
    build them on the robot: the controller's limits and timeouts, the filter's bandwidth and
    timeout, the wheel driver's gains, rates and timeouts. ``gains``, ``body_velocity`` and
    ``rate_filter_bandwidth`` override them where given; ``mode`` is the experiment's.

    ``true_joint_states`` gives the controller the simulator's true joint angles and rates instead
    of the emulated sensors through the rate filter: what the reference does with perfect sensing.
    ``oracle`` (:mod:`stepclimb_ros.sim.oracle`) gives it the true joint states and wheel 4's true
    velocity: the method's bound. ``perturbation`` is what a real run never controls
    (:mod:`stepclimb_ros.sim.perturbation`; None: the exactly symmetric run).
    """
    if time_limit is None:
        first_edge, _, last_edge = terrain_edges(config)
        wheelbase = max(w.position[0] for w in vehicle.wheels) - min(w.position[0] for w in vehicle.wheels)
        time_limit = SETTLE_TIME + 2.5 * (last_edge + wheelbase + 2 * vehicle.wheel_radius + 0.1) / v0
    bus = _Bus()
    plant: SimulatedVehicle | None = None
    try:
        plant = SimulatedVehicle(
            vehicle,
            config,
            bus.drivers,
            start_offset=start_offset,
            start_yaw=start_yaw,
            dbc=dbc,
            perturbation=perturbation,
        )
        climb = _Climb(
            vehicle, config, plant, bus, mode, node_settings, gains, body_velocity, rate_filter_bandwidth, oracle
        )
        reason = climb.run(v0, time_limit, observer, true_joint_states, oracle)
        return climb.finish(reason)
    finally:
        if plant is not None:
            plant.shutdown()
        bus.shutdown()


class _Climb:
    """One run of :func:`run_climb`: the nodes' cores built from the settings, the loop that steps
    the physics and runs each core at its rate, and the result."""

    def __init__(
        self,
        vehicle: Vehicle,
        config: SimulationConfig,
        plant: SimulatedVehicle,
        bus: _Bus,
        mode: Mode,
        node_settings: Mapping[str, Mapping[str, Any]] | None,
        gains: PidGains | None,
        body_velocity: BodyVelocity | None,
        rate_filter_bandwidth: float | None,
        oracle: OracleVelocity | None = None,
    ) -> None:
        self.vehicle, self.plant, self.bus, self.mode = vehicle, plant, bus, mode
        self.names = names = vehicle.wheel_names
        self.edges = terrain_edges(config)
        settings = node_settings if node_settings is not None else load_node_settings(default_params_path())
        driver_values = wheel_control.node_settings(names).values(settings.get("wheel_driver_node", {}))
        wheel_gains = dict.fromkeys(names, gains) if gains is not None else None  # else each wheel's own
        self.driver = WheelDriverCore(WheelDriverConfig.from_settings(names, driver_values, wheel_gains), now=0.0)
        joint_values = (joint_estimation.SETTINGS + attitude.SETTINGS + velocity_fusion.SETTINGS).values(
            settings.get("joint_state_node", {})
        )
        self.estimator = JointStateEstimator.from_settings(vehicle, joint_values, bandwidth_hz=rate_filter_bandwidth)
        self.publication = (
            PublicationRule("arrival", 1.0 / float(joint_values["publish_rate"]))
            if joint_values["publish_on"] == "arrival"
            else None
        )
        """On arrival (:class:`PublicationRule`): the reference steps when the joint-state node
        would publish; None: at every reference period's tick, as on the timer."""
        reference_values = reference_control.SETTINGS.values(settings.get("reference_node", {}))
        base = ControllerConfig.from_settings(reference_values)
        chosen = body_velocity if body_velocity is not None else base.body_velocity
        if oracle is not None and chosen.needs_odometry:
            chosen = BodyVelocity.ROW_MEDIAN  # the oracle gives wheel 4's velocity; where it gives none, the estimate
        self.controller = ReferenceController(
            vehicle, dataclasses.replace(base, mode=mode, body_velocity=chosen), now=0.0
        )
        reference_rate, control_rate = float(reference_values["control_rate"]), float(driver_values["control_rate"])
        self.odometry = (
            WheelOdometry(vehicle, VelocityFusion.from_settings(vehicle, joint_values))
            if self.controller.config.body_velocity.needs_odometry
            else None
        )
        self.imu_listeners: list[Callable[[ImuSample], object]] = [self.estimator.update_imu]
        """Who takes each IMU sample: the estimator's attitude, the odometry's fusion, an observer's ``on_imu``."""
        if self.odometry is not None:
            self.imu_listeners.append(self.odometry.update_imu)
        self.record = ClimbRecord(rate=reference_rate)
        dt = config.timestep
        self.steps_per = {
            "reference": period_steps(reference_rate, dt),
            "control": period_steps(control_rate, dt),
        }
        self.reference_index = names.index(vehicle.reference_wheel)
        self.reference_period = 1.0 / reference_rate
        self.last_reference = -math.inf
        """When the reference last stepped (s)."""
        self.applied_speed = 0.0
        """Wheel 4's commanded speed in the last reference period (the oracle's speed in the next)."""
        self.rejected, self.last_rejection = 0, ""
        self.references = np.zeros(len(names))
        self.c = 1.0
        self.chassis_contact = False

    def run(
        self,
        v0: float,
        time_limit: float,
        observer: Observer | None,
        true_joint_states: bool,
        oracle: OracleVelocity | None,
    ) -> str:
        """Step until the vehicle has climbed, tipped over or run out of time; returns which."""
        plant, world = self.plant, self.plant.world
        first_edge, top, last_edge = self.edges
        plant.emulator.send_feedback_all()
        on_imu = getattr(observer, "on_imu", None)
        if on_imu is not None:
            self.imu_listeners.append(on_imu)
        on_top_since: float | None = None
        step = 0
        while world.time < time_limit:
            now = world.time
            delivered = self._sense(step, now)
            recording = step % self.steps_per["reference"] == 0
            if self._reference_due(now, delivered, recording):
                self._reference_period(now, v0, observer, true_joint_states, oracle)
            if step % self.steps_per["control"] == 0:
                self._control_period(now)
            # The full wheel state is for the record only; the centres decide the end every step.
            state = world.wheel_state() if recording else None
            # The end needs every wheel past the last edge: the centres only once the rearmost is.
            centres = world.wheel_centres() if world.rearmost_wheel_x > last_edge else None
            applied = plant.step(now)
            self.chassis_contact = self.chassis_contact or world.chassis_contact()  # once true, no more look
            if state is not None:
                _record(self.record, now, state, self.references, applied, self.c, world, self.vehicle.joint_names)
            step += 1
            if world.body_up_z() < 0.5:
                return "tipped over"
            if centres is not None and bool(
                wheel_phase_flags(centres[None], self.vehicle.wheel_radius, first_edge, top, last_edge)[1].all()
            ):
                on_top_since = now if on_top_since is None else on_top_since
                if now - on_top_since > END_MARGIN:
                    return "climbed"
            else:
                on_top_since = None
        return "timed out"

    def _sense(self, step: int, now: float) -> bool:
        """The sensor board's and the IMU's readings delivered at ``step``, into the estimator;
        whether there were any."""
        readings, samples = self.plant.sense(now, step)
        for values in readings:
            self.estimator.update(now, values)
        for sample in samples:
            for listener in self.imu_listeners:
                listener(sample)
        return bool(readings or samples)

    def _reference_due(self, now: float, delivered: bool, tick: bool) -> bool:
        """Whether the reference steps at ``now``: at each tick on the timer; on arrival when the
        joint-state node would publish (a delivery, or a tick for its bound), or at a tick with
        no step in the last period and a half (``reference_node``'s own timer)."""
        rule = self.publication
        if rule is None:
            return tick
        if delivered or tick:
            valid = [e for e in self.estimator.estimates(now) if e.status is JointStatus.OK]
            if rule.due(valid, now):
                rule.published(valid, now)
                return True
        return tick and now - self.last_reference >= 1.5 * self.reference_period - 1e-9

    def _reference_period(
        self,
        now: float,
        v0: float,
        observer: Observer | None,
        true_joint_states: bool,
        oracle: OracleVelocity | None,
    ) -> None:
        """``reference_node``'s control step: the command, the joint state (sensed, or the truth),
        the references, and the wheel driver told them."""
        controller, world = self.controller, self.plant.world
        self.last_reference = now
        if now >= SETTLE_TIME:
            controller.on_command(v0, 0.0, 0.0, now)
        estimates = self.estimator.estimates(now)
        joints: tuple[list[float], list[float]] | None = None
        if true_joint_states or oracle:
            true = world.true_motion()
            joints = true.joint_angles.tolist(), true.joint_rates.tolist()
            if oracle is not None:
                velocity = oracle_body_velocity(true, self.reference_index, self.applied_speed, oracle)
                controller.on_body_velocity(None if velocity is None else velocity.tolist(), now)
        elif all(e.status is JointStatus.OK for e in estimates):
            joints = [e.angle for e in estimates], [e.rate for e in estimates]
        if joints is not None:
            angles, rates = joints
            if self.odometry is not None:  # as joint_state_node publishes odom from wheel_states
                speeds = [self.driver.wheels[n].measured_velocity for n in self.names]
                if all(math.isfinite(v) for v in speeds):  # feedback from every drive yet
                    controller.on_body_velocity(self.odometry.update(now, speeds, angles, rates).velocity, now)
            controller.on_joints(angles, rates, now)
        output = controller.step(now)
        self.applied_speed = output.applied.vx  # the oracle's speed in the next period: forward runs only
        self.references, self.c = output.references.omega, output.references.c
        if observer is not None:
            observer(now, world, estimates, output)
        try:
            self.driver.on_reference_lists(self.names, self.references.tolist(), now)
        except CommandError as exc:  # as wheel_driver_node does: refused, the wheels ramp to zero
            self.rejected += 1
            self.last_rejection = str(exc)

    def _control_period(self, now: float) -> None:
        """``wheel_driver_node``'s control step: the drives' feedback in, the commands out."""
        protocol, driver, computer = self.plant.protocol, self.driver, self.bus.computer
        while (message := computer.recv(timeout=0.0)) is not None:
            decoded = protocol.decode(message.arbitration_id, bytes(message.data))
            if isinstance(decoded, WheelFeedback):
                driver.on_feedback(decoded, now)
        for command in driver.step(now):
            frame_id, data = protocol.encode_command(command)
            computer.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))

    def finish(self, reason: str) -> ClimbResult:
        """The result: the metrics of the record, and why a run that did not climb ended."""
        climbed = reason == "climbed"
        if not climbed and reason == "timed out":
            reason = _why_not(self.record)
        first_edge, top, last_edge = self.edges
        return dataclasses.replace(
            _result(
                self.vehicle,
                self.mode,
                climbed,
                reason,
                self.record,
                self.plant.world.time,
                self.chassis_contact,
                first_edge,
                top,
                last_edge,
            ),
            rejected_references=self.rejected,
            last_rejection=self.last_rejection,
            most_torque_flips=max(self.driver.most_flips.values()),
            **_joint_travel(self.vehicle, self.record),
        )


def _joint_travel(vehicle: Vehicle, record: ClimbRecord) -> dict[str, Any]:
    """:class:`ClimbResult`'s ``joint_range`` and ``joints_at_limit`` from the record's true angles."""
    if not record.joints:
        return {}
    angles = np.array(record.joints)
    lowest, highest = angles.min(axis=0).tolist(), angles.max(axis=0).tolist()
    return {
        "joint_range": {joint.name: (lowest[k], highest[k]) for k, joint in enumerate(vehicle.joints)},
        "joints_at_limit": tuple(
            joint.name
            for k, joint in enumerate(vehicle.joints)
            if lowest[k] <= joint.lower + LIMIT_MARGIN or highest[k] >= joint.upper - LIMIT_MARGIN
        ),
    }


def _record(
    record: ClimbRecord,
    now: float,
    state: WheelState,
    references: NDArray[np.float64],
    applied: list[float],
    c: float,
    world: World,
    joint_names: tuple[str, ...],
) -> None:
    record.time.append(now)
    record.wheels.append(state)  # computed or copied for this sample by World.wheel_state
    record.omega_ref.append(np.array(references, dtype=float))
    linear = world.body_velocity()
    record.body_speed.append(float(np.hypot(*linear[:2])))
    record.body_linear.append(linear)
    record.body_position.append(world.body_pose()[0])
    record.body_orientation.append(world.body_orientation())
    record.torque.append(np.array(applied))
    record.c.append(float(c))
    record.body_x.append(float(world.body_pose()[0][0]))
    angles = world.joint_angles()
    record.joints.append(np.array([angles[j] for j in joint_names]))


def _why_not(record: ClimbRecord) -> str:
    """A run that timed out either stopped moving (stalled) or was still creeping."""
    x = record.body_x
    window = max(1, int(record.rate))  # the last second
    return "stalled" if len(x) > window and abs(x[-1] - x[-window]) < 0.02 else "timed out"


def _result(
    vehicle: Vehicle,
    mode: Mode,
    climbed: bool,
    reason: str,
    record: ClimbRecord,
    duration: float,
    chassis_contact: bool,
    first_edge: float,
    top: float,
    last_edge: float,
) -> ClimbResult:
    data = record.arrays()
    empty = {"front": math.nan, "middle": math.nan, "rear": math.nan, "average": math.nan}

    def without_figures(phase: tuple[float, float]) -> ClimbResult:
        """No sample, or none that counts: NaN figures."""
        return ClimbResult(
            mode, climbed, reason, empty, dict(empty), dict(empty), dict(empty), math.nan, math.nan, 0, phase,
            duration, chassis_contact, record,
        )  # fmt: skip

    if data["time"].size == 0:
        return without_figures((math.nan, math.nan))
    reached, on_top = wheel_phase_flags(data["centre"], vehicle.wheel_radius, first_edge, top, last_edge)
    run = run_figures(
        data["time"],
        vehicle.wheel_radius,
        [w.group for w in vehicle.wheels],
        data["omega"],
        data["omega_ref"],
        data["ground_rate"],
        data["path_speed"],
        data["in_contact"],
        data["sliding_speed"],
        data["torque"],
        data["body_speed"],
        reached,
        on_top,
        rate=record.rate,
    )
    if run.wheels is None:
        return without_figures(run.phase)
    figures = run.wheels
    return ClimbResult(
        mode,
        climbed,
        reason,
        figures.slip.as_dict(),
        figures.encoder_slip.as_dict(),
        figures.rotation_error.as_dict(),
        figures.sliding_speed.as_dict(),
        run.stopped,
        run.max_torque,
        figures.samples,
        run.phase,
        duration,
        chassis_contact,
        record,
    )


def load_node_settings(path: str | Path) -> dict[str, dict[str, Any]]:
    """Per node name, its parameters from a ROS 2 params file (the ``/**`` section and its own)."""
    sections = load_params_sections(path, list(NODES))
    return {node: sections[node] for node in NODES}


def run_pair(vehicle: Vehicle, config: SimulationConfig, **kwargs: Any) -> dict[Mode, ClimbResult]:
    """The same climb with the fixed and the configuration-based reference."""
    return {mode: run_climb(vehicle, config, mode, **kwargs) for mode in (Mode.FIXED, Mode.CONFIGURATION)}
