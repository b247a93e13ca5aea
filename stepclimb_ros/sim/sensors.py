"""Emulated joint sensors: potentiometers on the front joint, a tilt sensor on the back, and
the back's IMU where ``simulation.imu_rate`` is set.

A reading is the simulated angle (:meth:`World.joint_angles`) plus Gaussian noise, quantised to
the sensor's resolution, then put into the DBC's sensor frames and decoded again, so the node and
the experiment see exactly what the sensor board would send (the frames quantise to 0.1 mrad
once more). Noise comes from a generator seeded by ``simulation.seed``: a run is repeatable.

:class:`SimJointSource` is ``joint_state_node``'s ``sim`` source: the simulation running in this
process (``stepclimb-bringup --sim``) pushes the decoded frames into it, and the bringup passes it
to the node.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import numpy as np

from stepclimb_ros.core.attitude import ImuSample
from stepclimb_ros.core.can_protocol import JOINT_SENSOR_SIGNALS, JointSample
from stepclimb_ros.core.joint_estimation import RawSample

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import NDArray

    from stepclimb_ros.core.can_protocol import MotorProtocol
    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.config import SimulationConfig


T = TypeVar("T")


class _Delivery(Generic[T]):
    """What a sensor took and has not delivered yet: each item is due ``latency`` after the time
    it was taken."""

    def __init__(self, latency: float) -> None:
        self.latency = latency
        self._held: deque[tuple[float, T]] = deque()

    def __bool__(self) -> bool:
        return bool(self._held)

    def put(self, time: float, item: T) -> None:
        self._held.append((time, item))

    def due(self, time: float) -> list[T]:
        """The items taken at least ``latency`` before ``time``, in order, each once."""
        delivered = []
        while self._held and self._held[0][0] <= time - self.latency + 1e-12:
            delivered.append(self._held.popleft()[1])
        return delivered


class SensorEmulator:
    """Noisy, quantised readings of every joint, as sensor-board frames, delivered
    ``sensor_latency`` after they are taken.

    The potentiometers read their joint through a track whose deviation from a straight line is
    within ``potentiometer_linearity`` of the electrical travel (``potentiometer_span``): per run,
    each gets the curve ``L S (a1 sin(pi u) + a2 sin(2 pi u)) / 2`` over its travel ``u`` in
    [0, 1] (zero at both terminals, as a terminal-based linearity is; a1, a2 uniform in [-1, 1],
    from a generator of its own), mounted at mid-travel and zeroed there at commissioning.
    """

    def __init__(self, vehicle: Vehicle, config: SimulationConfig, protocol: MotorProtocol) -> None:
        self.protocol = protocol
        self.rng = np.random.default_rng(config.seed)
        self._noise = {}
        self._track: dict[str, tuple[float, float]] = {}
        track_rng = np.random.default_rng([config.seed, 2])  # the noise stream stays as it was
        for joint in vehicle.joints:
            tilt = joint.sensor == "tilt"
            self._noise[joint.name] = (
                (config.tilt_noise, config.tilt_resolution)
                if tilt
                else (config.potentiometer_noise, config.potentiometer_resolution)
            )
            if not tilt and config.potentiometer_linearity > 0.0:
                a1, a2 = track_rng.uniform(-1.0, 1.0, 2)
                self._track[joint.name] = (float(a1), float(a2))
        self._track_scale = config.potentiometer_linearity * config.potentiometer_span / 2.0
        self._span = config.potentiometer_span
        self._held: _Delivery[list[dict[str, float]]] = _Delivery(config.sensor_latency)

    def track_error(self, name: str, angle: float) -> float:
        """The potentiometer's linearity error at joint angle ``angle`` (rad), zero at 0."""
        if name not in self._track:
            return 0.0
        a1, a2 = self._track[name]
        u = 0.5 + angle / self._span
        curve = a1 * math.sin(math.pi * u) + a2 * math.sin(2.0 * math.pi * u)
        return self._track_scale * (curve - a1)  # a1 sin(pi / 2) + a2 sin(pi): the zero reading

    def read(self, angles: dict[str, float]) -> dict[str, float]:
        """One noisy, quantised reading per joint (rad)."""
        readings = {}
        for name, angle in angles.items():
            sigma, resolution = self._noise[name]
            value = angle + self.track_error(name, angle) + (self.rng.normal(0.0, sigma) if sigma else 0.0)
            readings[name] = round(value / resolution) * resolution if resolution else value
        return readings

    @property
    def pending(self) -> bool:
        """Readings taken and not yet delivered."""
        return bool(self._held)

    def measure(self, time: float, angles: dict[str, float] | None) -> list[dict[str, float]]:
        """Take a reading at ``time`` (None: none now); returns the decoded readings delivered
        by then: those taken at least ``sensor_latency`` ago. The receiver stamps them on arrival,
        as a board that sends no time of its own is stamped."""
        if angles is not None:
            self._held.put(time, self.samples(angles))
        return [sample for reading in self._held.due(time) for sample in reading]

    def frames(self, angles: dict[str, float]) -> list[tuple[int, bytes]]:
        """The sensor board's frames for one reading."""
        readings = self.read(angles)
        return [self.protocol.encode_joint_sample(message, readings) for message in JOINT_SENSOR_SIGNALS]

    def samples(self, angles: dict[str, float]) -> list[dict[str, float]]:
        """One reading through the CAN codec and back: what a receiver decodes."""
        decoded = (self.protocol.decode(frame_id, data) for frame_id, data in self.frames(angles))
        return [sample.angles for sample in decoded if isinstance(sample, JointSample)]


class ImuEmulator:
    """The back's IMU: MuJoCo's gyro and accelerometer averaged over each sample period
    (:meth:`period_mean`), plus white noise of the configured densities, the gyro's zero-rate
    offset (drawn per run, each axis uniform within +- ``gyro_offset``) and the delivery latency.
    Its own generator (seeded by ``[seed, 1]``), so adding an IMU leaves the joint sensors' noise as it was."""

    def __init__(self, config: SimulationConfig) -> None:
        self.period = 1.0 / config.imu_rate if config.imu_rate > 0.0 else math.inf
        self.rng = np.random.default_rng([config.seed, 1])
        self.offset = (
            self.rng.uniform(-config.gyro_offset, config.gyro_offset, 3) if config.gyro_offset else np.zeros(3)
        )
        band = math.sqrt(config.imu_rate / 2.0) if config.imu_rate > 0.0 else 0.0
        self.gyro_sigma, self.force_sigma = config.gyro_noise_density * band, config.accelerometer_noise_density * band
        self._held: _Delivery[ImuSample] = _Delivery(config.imu_latency)
        self._gyro_sum, self._force_sum = np.zeros(3), np.zeros(3)
        self._count = 0

    @property
    def active(self) -> bool:
        """The vehicle has an IMU (``imu_rate`` above 0)."""
        return math.isfinite(self.period)

    def accumulate(self, reading: tuple[NDArray[np.float64], NDArray[np.float64]]) -> None:
        """One physics step's angular velocity and specific force, toward the next sample's mean."""
        self._gyro_sum += reading[0]
        self._force_sum += reading[1]
        self._count += 1

    def period_mean(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The mean of what :meth:`accumulate` was given since the last call (None: nothing), and
        a fresh start. A MEMS IMU filters before it decimates to its output rate (the BMG160 and
        BMA280 at 100 Hz: 32 and 62.5 Hz bandwidth), so a sample is not one instant: taken at one
        physics step, the 1-2 ms spikes of a wheel's impact alias into it (over a 1.5 s drive of
        1 ms steps, samples every 10 ms averaged 4.2 m/s^2 forward where the velocity changed at
        1.8; the period's mean gives 1.794 against 1.794)."""
        if not self._count:
            return None
        mean = self._gyro_sum / self._count, self._force_sum / self._count
        self._gyro_sum, self._force_sum = np.zeros(3), np.zeros(3)
        self._count = 0
        return mean

    @property
    def pending(self) -> bool:
        """Samples taken and not yet delivered."""
        return bool(self._held)

    def measure(self, time: float, reading: tuple[NDArray[np.float64], NDArray[np.float64]] | None) -> list[ImuSample]:
        """Take a measurement at ``time`` of ``reading`` (angular velocity, specific force; None:
        none now); returns the samples delivered by then (latency). Each keeps the time it was
        taken."""
        if reading is not None:
            angular_velocity, specific_force = reading
            gyro = (
                angular_velocity + self.offset + (self.rng.normal(0.0, self.gyro_sigma, 3) if self.gyro_sigma else 0.0)
            )
            force = specific_force + (self.rng.normal(0.0, self.force_sigma, 3) if self.force_sigma else 0.0)
            self._held.put(
                time,
                ImuSample(
                    time,
                    (float(gyro[0]), float(gyro[1]), float(gyro[2])),
                    (float(force[0]), float(force[1]), float(force[2])),
                ),
            )
        return self._held.due(time)


class SimJointSource:
    """``joint_state_node``'s ``sim`` source: decoded sensor frames from the in-process simulation.

    The simulation session owns one and the bringup hands it to the node it builds
    (``JointStateNode(source=...)``); nothing is process-global. Samples carry their simulated
    time (the nodes run on the simulator's clock); ``on_poll(now, newest)`` is told of every poll,
    with the simulated time and the newest sample taken (None for none), and ``on_imu(stamp)`` of
    every ``imu`` message the node took: the lockstep waits on both. With ``publish_on: arrival``
    the node asks for :meth:`notify_arrival`: the session then calls :meth:`signal_arrival` at each
    delivery once its clock is out, a poll tells ``on_poll`` of no sample (the node may hold the
    readings back), and the node's :meth:`handled` tells ``on_handled(taken, published)`` what it
    took and published.
    """

    def __init__(
        self,
        clock: Callable[[], float],
        on_poll: Callable[[float, float | None], None] | None = None,
        on_imu: Callable[[float], None] | None = None,
        on_handled: Callable[[float | None, float | None], None] | None = None,
    ) -> None:
        self.description = "sim (emulated sensor board)"
        self._queue: deque[RawSample] = deque(maxlen=1000)
        self._clock, self._on_poll, self._on_imu, self._on_handled = clock, on_poll, on_imu, on_handled
        self.samples = 0
        self._arrival: Callable[[], None] | None = None
        self._taken: float | None = None
        """The newest sample polled since the last :meth:`handled`."""

    @property
    def on_arrival(self) -> bool:
        """The node publishes on arrival (it asked for :meth:`notify_arrival`)."""
        return self._arrival is not None

    def notify_arrival(self, callback: Callable[[], None]) -> None:
        """``callback()`` at each delivery of board readings (:meth:`signal_arrival`)."""
        self._arrival = callback

    def signal_arrival(self) -> None:
        """Called by the simulation thread after publishing the clock of a step that pushed readings."""
        if self._arrival is not None:
            self._arrival()

    def handled(self, published: float | None) -> None:
        """The node decided after a poll: ``published`` the newest sample time of the joint state it
        published, None for none. On arrival, the lockstep waits on it."""
        taken, self._taken = self._taken, None
        if self._arrival is not None and self._on_handled is not None:
            self._on_handled(taken, published)

    def imu_taken(self, stamp: float) -> None:
        """The node's ``imu`` callback took a message stamped ``stamp`` (s): the lockstep waits on it."""
        if self._on_imu is not None:
            self._on_imu(stamp)

    def push(self, values: dict[str, float], time: float) -> None:
        """Called by the simulation thread for every decoded sensor frame, taken at simulated ``time``."""
        self._queue.append(RawSample(time, values))

    def poll(self) -> list[RawSample]:
        samples = []
        while self._queue:
            samples.append(self._queue.popleft())
        self.samples += len(samples)
        if samples:
            self._taken = max(self._taken or -math.inf, samples[-1].time)
        if self._on_poll is not None:
            # On arrival the node may hold what it took back: :meth:`handled` says what went out.
            self._on_poll(self._clock(), samples[-1].time if samples and self._arrival is None else None)
        return samples

    def health(self) -> dict[str, Any]:
        return {"sim_samples": self.samples}

    def shutdown(self) -> None:
        self._queue.clear()
