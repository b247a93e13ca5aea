"""Simulation settings: terrain, contact friction, motor model and sensor emulation.

They live in the params file under ``simulation.`` (next to ``vehicle.``, in the ``/**`` section),
so one file describes the vehicle and the world it is simulated in; the command lines of
``stepclimb-bringup --sim`` and ``stepclimb-experiment`` override single values.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from stepclimb_ros.core.errors import SimulationConfigError
from stepclimb_ros.core.vehicle import ParameterReader

if TYPE_CHECKING:
    from collections.abc import Mapping


MAX_STEPS = 100
"""Steps a simulated world may hold: a 10,000-step world took 3.1 GB and over a minute to build
(and ignored SIGINT meanwhile), and no staircase of this vehicle's size needs more."""


@dataclass(frozen=True)
class Step:
    distance: float
    """m from the previous edge (for the first step: from the front wheels' ground contact at the start)."""
    height: float
    """m this step rises above the surface before it; negative: a step down (0 is allowed: no step)."""


@dataclass(frozen=True)
class SimulationConfig:
    timestep: float = 0.001
    """Physics step (s)."""
    floor_friction: float = 1.1
    """Static Coulomb coefficient of wheel-floor contacts."""
    step_friction: float = 1.1
    """Static coefficient of wheel contacts with a step's top (and a start platform's)."""
    edge_friction: float | None = None
    """Static coefficient while a wheel touches a step's edge (contact normal more than
    ``EDGE_TILT`` from vertical): an omni wheel's rollers catch an edge (doc/simulator.md).
    None: as ``step_friction``."""
    dynamic_friction_ratio: float = 0.25 / 0.3
    """Dynamic / static coefficient; Table 1 gives 0.3 static and 0.25 dynamic."""
    slip_speed: float = 0.005
    """Contact-point sliding speed (m/s) above which a contact uses the dynamic coefficient."""
    chassis_friction: float = 0.3
    """Chassis-terrain contacts (the chassis scraping a step edge)."""
    contact_time_constant: float = 0.004
    """s: the wheel contacts' softness, MuJoCo's ``solref`` time constant (at least two time steps).
    A rubber tyre on a hard floor is softer than a rigid sphere: larger is softer."""
    contact_damping_ratio: float = 1.0
    """The wheel contacts' ``solref`` damping ratio (1: critically damped, no bounce)."""
    motor_inertia: float = 0.002
    """Motor rotor inertia reflected to the wheel (kg m^2): rotor times gear ratio squared."""
    wheel_damping: float = 0.01
    """Viscous loss of drive and gear, N m per rad/s."""
    drive_torque_limit: float = 8.0
    """Largest torque an emulated motor driver applies, and the world takes (N m). The wheel
    driver's own output limit is ``wheel_driver_node``'s ``gains.<wheel>.torque_limit``."""
    steps: tuple[Step, ...] = (Step(0.3, 0.065),)
    potentiometer_noise: float = 0.001
    """Standard deviation of the potentiometer reading (rad): the board's ADC, 0.7 of its step
    (ASSUMPTION; the Bourns 3382's own resolution is "essentially infinite", data sheet)."""
    potentiometer_span: float = 5.760
    """rad of electrical travel: 330 degrees, the Bourns 3382 rotary position sensor's nominal
    adjustment angle (data sheet, "Electrical Characteristics")."""
    potentiometer_resolution: float = 0.001406
    """Quantisation step of the potentiometer reading (rad): a 12-bit ADC over the span."""
    potentiometer_linearity: float = 0.02
    """Fraction of the span: the track's deviation from a straight line, +-2 % for the Bourns
    3382 (data sheet); each potentiometer's curve is drawn per run (:class:`SensorEmulator`)."""
    tilt_noise: float = 0.002
    tilt_resolution: float = 0.001
    tilt_bandwidth: float = 18.0
    """Hz. 0: the tilt sensor reads the back's true attitude (plus noise). Above 0: it is an
    accelerometer-based inclinometer, as real ones are: the angles of the specific force (gravity
    and the back's own acceleration) at the back's centre of mass, through a first-order low-pass
    of this bandwidth; Murata's SCA100T dual-axis inclinometer has an over-damped sensing element
    with its -3 dB point at 18 Hz (data sheet, "Features")."""
    sensor_rate: float = 100.0
    """Hz of the emulated sensor board."""
    sensor_latency: float = 0.002
    """s from a sensor-board reading to its delivery to the estimator, which stamps it on arrival:
    the ADC, the board's loop and its CAN frames (ASSUMPTION: 1 ms loop, 3 frames of 0.13 ms at
    1 Mbit/s, rounded up)."""
    sensor_phase: float = 0.0
    """s by which the sensor board's readings precede the simulation's period ticks, where the
    experiments' controllers run (multiples of each period from the start; rounded to the time
    step, below one board period). 0: a reading is taken at a tick, so with any latency the
    reference at that tick reads the reading before: a whole period plus the latency old. A real
    board's clock is not the computer's, so on a vehicle the phase is anything and drifts;
    ``sensor_latency`` here has each reading delivered at a tick, the freshest it can be."""
    imu_rate: float = 100.0
    """Hz of the back's IMU (MuJoCo's gyro and accelerometer at the body's centre; 0: the vehicle
    has none, as the paper's). Its noise and offset below are a Bosch BMG160 gyro's and BMA280
    accelerometer's, typical values of Bosch's CISS sensor manual, section 4.11."""
    gyro_noise_density: float = 2.44e-4
    """rad/s per sqrt(Hz): 0.014 deg/s/sqrt(Hz) (BMG160); white noise of density * sqrt(rate / 2) per sample."""
    gyro_offset: float = 0.01745
    """rad/s: the zero-rate offset, 1 deg/s (BMG160, typical); each axis's offset is drawn uniform
    within +- this per run."""
    accelerometer_noise_density: float = 1.18e-3
    """m/s^2 per sqrt(Hz): 120 ug/sqrt(Hz) (BMA280). Its zero-g offset (50 mg) is taken as
    calibrated out on level ground, as the tilt sensor's offset is."""
    imu_latency: float = 0.005
    """s from the IMU's measurement to its delivery to the estimator (the sensor board's bus and
    filter): each sample is held this long, and keeps the time it was taken. 5 ms: the group
    delay of a first-order 32 Hz filter, the BMG160's bandwidth at 100 Hz output (ASSUMPTION: the
    data sheet gives the bandwidth, not the delay)."""
    imu_phase: float = 0.0
    """s by which the IMU's measurements (the end of each averaging period) precede the
    simulation's period ticks, as ``sensor_phase`` for the board (below one IMU period)."""
    imu_on_board_clock: bool = False
    """The IMU is read by the sensor board in its own loop, at the board's readings: it takes each
    measurement at one of the board's reading instants (its rate the board's or a whole multiple
    of it; ``imu_phase`` 0, the board's ``sensor_phase`` sets both). False: the IMU keeps its own
    clock, at ``imu_phase`` (which a board on its own clock makes anything)."""
    seed: int = 0

    def __post_init__(self) -> None:
        positive = (
            "timestep",
            "potentiometer_span",
            "dynamic_friction_ratio",
            "slip_speed",
            "motor_inertia",
            "drive_torque_limit",
            "sensor_rate",
            "contact_time_constant",
            "contact_damping_ratio",
        )
        non_negative = (
            "floor_friction",
            "step_friction",
            "chassis_friction",
            "wheel_damping",
            "potentiometer_noise",
            "potentiometer_resolution",
            "potentiometer_linearity",
            "sensor_latency",
            "tilt_noise",
            "tilt_resolution",
            "tilt_bandwidth",
            "imu_rate",
            "gyro_noise_density",
            "gyro_offset",
            "accelerometer_noise_density",
            "imu_latency",
            "sensor_phase",
            "imu_phase",
        )
        check_numbers(
            self, "simulation.", positive, non_negative + (("edge_friction",) if self.edge_friction is not None else ())
        )
        if not isinstance(self.imu_on_board_clock, bool):
            raise SimulationConfigError(
                f"simulation.imu_on_board_clock = {self.imu_on_board_clock!r}: expected true or false"
            )
        if self.imu_on_board_clock:
            self._check_board_clock()
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SimulationConfigError(f"simulation.seed = {self.seed!r}: expected a whole number >= 0")
        if self.timestep > 0.01:
            raise SimulationConfigError(
                f"simulation.timestep = {self.timestep}: at most 0.01 s (contacts go unstable above)"
            )
        if self.contact_time_constant < 2.0 * self.timestep:
            raise SimulationConfigError(
                f"simulation.contact_time_constant = {self.contact_time_constant}: at least two time steps "
                f"({2.0 * self.timestep} s), or the contacts go unstable"
            )
        for name, rate in (("sensor_phase", self.sensor_rate), ("imu_phase", self.imu_rate)):
            phase = getattr(self, name)
            if phase and (rate == 0.0 or phase >= 1.0 / rate):
                raise SimulationConfigError(
                    f"simulation.{name} = {phase}: expected 0 .. below one period of the "
                    f"{'sensor board' if name == 'sensor_phase' else 'IMU'} ("
                    + (f"{1.0 / rate:g} s at {rate:g} Hz)" if rate else "there is no IMU: imu_rate 0)")
                )
        if self.dynamic_friction_ratio > 1.0:
            raise SimulationConfigError(
                f"simulation.dynamic_friction_ratio = {self.dynamic_friction_ratio}: dynamic friction cannot exceed "
                "static"
            )
        if not self.steps:
            raise SimulationConfigError("simulation.steps: at least one step (height 0 for a flat floor)")
        if len(self.steps) > MAX_STEPS:
            raise SimulationConfigError(
                f"simulation.step_heights: {len(self.steps):,} steps: at most {MAX_STEPS} (each is a body MuJoCo "
                "compiles and collides)"
            )
        for index, step in enumerate(self.steps):
            if not (math.isfinite(step.distance) and step.distance > 0.0):
                raise SimulationConfigError(
                    f"simulation.step_distances[{index}] = {step.distance!r}: expected a positive distance (m)"
                )
            if not (math.isfinite(step.height) and -0.5 <= step.height <= 0.5):
                raise SimulationConfigError(
                    f"simulation.step_heights[{index}] = {step.height!r}: expected -0.5 .. 0.5 m (negative: a step "
                    "down)"
                )

    def _check_board_clock(self) -> None:
        """The IMU on the board's clock (``imu_on_board_clock``) needs an IMU at the board's rate
        or a whole multiple of it, and no phase of its own."""
        ratio = self.imu_rate / self.sensor_rate
        if self.imu_rate == 0.0 or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise SimulationConfigError(
                f"simulation.imu_on_board_clock with imu_rate = {self.imu_rate:g} Hz: expected the sensor board's "
                f"sensor_rate ({self.sensor_rate:g} Hz) or a whole multiple of it"
            )
        if self.imu_phase:
            raise SimulationConfigError(
                f"simulation.imu_phase = {self.imu_phase}: expected 0 with imu_on_board_clock (the board's "
                "sensor_phase sets both)"
            )

    @property
    def edge_static(self) -> float:
        """The static coefficient at a step's edge."""
        return self.step_friction if self.edge_friction is None else self.edge_friction

    @property
    def total_height(self) -> float:
        return sum(step.height for step in self.steps)

    @property
    def start_height(self) -> float:
        """Height of the surface the vehicle starts on (m): a platform high enough that every
        surface after a step down is at or above the floor."""
        level, lowest = 0.0, 0.0
        for step in self.steps:
            level += step.height
            lowest = min(lowest, level)
        return -lowest

    def replace(self, **changes: Any) -> SimulationConfig:
        """A copy with ``changes`` (``None`` values are ignored), validated again."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def scaled_sensors(self, scale: float) -> SimulationConfig:
        """Sensor noise and quantisation times ``scale`` (0: ideal sensors)."""
        names = (
            "potentiometer_noise",
            "potentiometer_resolution",
            "potentiometer_linearity",
            "tilt_noise",
            "tilt_resolution",
            "gyro_noise_density",
            "gyro_offset",
            "accelerometer_noise_density",
        )
        return dataclasses.replace(self, **{name: getattr(self, name) * scale for name in names})

    def with_step(self, height: float | None = None, distance: float | None = None) -> SimulationConfig:
        """One step of ``height`` at ``distance`` (either left as configured when None)."""
        first = self.steps[0]
        return dataclasses.replace(
            self,
            steps=(Step(first.distance if distance is None else distance, first.height if height is None else height),),
        )

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, Any], prefix: str = "simulation") -> SimulationConfig:
        """From flat params-file keys; keys left out keep their defaults."""
        reader = ParameterReader(parameters, prefix, SimulationConfigError)
        known = {f.name for f in dataclasses.fields(cls)} - {"steps"} | {"step_heights", "step_distances"}
        unknown = sorted(
            key for key in parameters if key.startswith(prefix + ".") and key[len(prefix) + 1 :] not in known
        )
        if unknown:
            raise SimulationConfigError(f"unknown simulation settings {unknown}; the settings are {sorted(known)}")
        values: dict[str, Any] = {}
        for field in dataclasses.fields(cls):
            if field.name == "steps" or not reader.has(field.name):
                continue
            if field.name == "imu_on_board_clock":
                values[field.name] = reader.raw(field.name)  # a bool, checked by the constructor
            elif field.name == "seed":
                seed = reader.number(field.name)
                if seed != int(seed):
                    raise SimulationConfigError(f"{prefix}.seed = {seed!r}: expected a whole number >= 0")
                values[field.name] = int(seed)
            else:
                values[field.name] = reader.number(field.name)
        if reader.has("step_heights") or reader.has("step_distances"):
            heights = _numbers(reader, "step_heights")
            distances = _numbers(reader, "step_distances")
            if len(heights) != len(distances):
                raise SimulationConfigError(
                    f"{prefix}.step_heights {heights} and {prefix}.step_distances {distances}: need one distance per "
                    "height"
                )
            values["steps"] = tuple(Step(d, h) for d, h in zip(distances, heights))
        return cls(**values)


@dataclass(frozen=True)
class Profile:
    """A named set of simulation settings, applied over the params file's ``simulation.*``."""

    name: str
    summary: str
    settings: Mapping[str, Any]
    """SimulationConfig field -> value."""


PROFILES: dict[str, Profile] = {
    "nominal": Profile(
        "nominal", "the params file's simulation.* as they are (config/stepclimb.yaml: friction 1.1, contacts 4 ms)", {}
    ),
    "paper": Profile(
        "paper",
        "floor friction 0.3 (Table 1) and 1.7 on the step, where the rollers meet it: over 20 draws at 65 mm the fixed "
        "reference slips "
        "29.3 +- 8.3 % on its encoders (25.1 +- 9.0 % ground-relative), within 4 points of the paper's 25.7 %; its "
        "highest step (72 mm) "
        'is not reproduced (doc/results.md, "Calibrating on the paper\'s baseline")',
        {"floor_friction": 0.3, "step_friction": 1.7},
    ),
}
"""The simulator's settings by name (``--profile``); doc/results.md, "Calibrating on the paper's
baseline", says where each comes from."""
DEFAULT_PROFILE = "nominal"


def with_profile(config: SimulationConfig, name: str) -> SimulationConfig:
    """``config`` with profile ``name``'s settings; a :class:`SimulationConfigError` names an unknown one."""
    if name not in PROFILES:
        raise SimulationConfigError(f"profile {name!r}: expected one of {sorted(PROFILES)}")
    return dataclasses.replace(config, **PROFILES[name].settings)


def check_numbers(owner: object, prefix: str, positive: tuple[str, ...], non_negative: tuple[str, ...]) -> None:
    """Each named attribute of ``owner`` is a finite number, above zero or at least zero: a
    :class:`SimulationConfigError` names the first that is not (``prefix`` + name)."""
    for name in positive + non_negative:
        value = getattr(owner, name)
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
            or value < 0
            or (name in positive and value == 0)
        ):
            raise SimulationConfigError(
                f"{prefix}{name} = {value!r}: expected a {'positive' if name in positive else 'non-negative'} finite "
                "number"
            )


def _numbers(reader: ParameterReader, name: str) -> list[float]:
    value = reader.raw(name)
    if not isinstance(value, (list, tuple)) or not all(
        not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) for v in value
    ):
        raise SimulationConfigError(f"{reader.key(name)} = {value!r}: expected a list of finite numbers")
    return [float(v) for v in value]
