"""The robot's hardware, simulated: the MuJoCo world, the motor drivers on a CAN bus and the
sensor board. The experiment loop (simulated time) and the real-time session drive the same
object, so both couple the physics to the drives in one way.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from stepclimb_ros.core.can_protocol import MotorProtocol, default_ids
from stepclimb_ros.core.errors import SimulationConfigError
from stepclimb_ros.core.joint_estimation import JointEstimate, JointStatus, PublicationRule
from stepclimb_ros.share import dbc_path
from stepclimb_ros.sim.motor_emulator import EmulatedWheel, MotorDriverEmulator
from stepclimb_ros.sim.sensors import ImuEmulator, SensorEmulator
from stepclimb_ros.sim.world import World

if TYPE_CHECKING:
    from pathlib import Path

    import can

    from stepclimb_ros.core.attitude import ImuSample
    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.config import SimulationConfig
    from stepclimb_ros.sim.perturbation import Perturbation

WATCHDOG = 0.05
"""s: the emulated drives' command watchdog, as config/PROTOCOL.md recommends for 200 Hz."""


def period_steps(rate: float, timestep: float) -> int:
    """Physics steps of ``timestep`` in one period of a ``rate`` Hz loop, at least one: where the
    simulation runs the sensors and the controllers."""
    return max(1, round((1.0 / rate) / timestep))


def sampling_steps(config: SimulationConfig) -> tuple[tuple[int, int], tuple[int, int]]:
    """``((period, phase), (period, phase))`` in physics steps, the sensor board's and the IMU's:
    each takes a reading at the steps where step + phase is a multiple of its period (the IMU's
    period 0: there is none). An IMU on the board's clock takes the board's phase."""
    board = period_steps(config.sensor_rate, config.timestep)
    imu = period_steps(config.imu_rate, config.timestep) if config.imu_rate > 0.0 else 0
    board_phase = round(config.sensor_phase / config.timestep) % board
    imu_phase = board_phase if config.imu_on_board_clock else round(config.imu_phase / config.timestep)
    return (board, board_phase), (imu, imu_phase % imu if imu else 0)


def phased(config: SimulationConfig, fractions: tuple[float, float]) -> SimulationConfig:
    """``config`` with the sensor board's and the IMU's phases at ``fractions`` (each in [0, 1)) of
    their periods, as whole physics steps: a draw's
    :attr:`~stepclimb_ros.sim.perturbation.Perturbation.sensing_phase` (an IMU on the board's
    clock takes the board's, and its own fraction is not used)."""
    for fraction in fractions:
        if not 0.0 <= fraction < 1.0:
            raise SimulationConfigError(f"sensing phase fractions {list(fractions)}: expected each in [0, 1)")
    (board, _), (imu, _) = sampling_steps(config)
    return config.replace(
        sensor_phase=math.floor(fractions[0] * board) * config.timestep,
        imu_phase=0.0 if config.imu_on_board_clock else math.floor(fractions[1] * imu) * config.timestep,
    )


def reading_ages(
    config: SimulationConfig, tick_rate: float, any_phase: bool = False, on_arrival: bool = False
) -> dict[str, tuple[float, float]]:
    """How long before a tick of a ``tick_rate`` loop (its ticks at multiples of its period from
    the start, as the experiments' controllers run) the newest reading delivered by then was
    taken, least and most over the ticks (s): ``"sensor board"`` and, with an IMU, ``"imu"``
    (its sample's end). At the defaults, 100 Hz everywhere and phase 0, both are a whole period:
    each reading arrives its latency after the tick it was taken at. ``any_phase``: least and most
    over every phase each could have (:func:`phased`), as when the phases are drawn per run.
    ``on_arrival``: at each joint state published on arrival instead of each tick
    (:func:`arrival_ages`)."""
    if any_phase:
        (board, _), (imu, _) = sampling_steps(config)
        dt = config.timestep
        # On a tick each sensor's ages depend on its own phase alone: step both through every phase
        # at once. On arrival they depend on the two phases together: every pair.
        own = bool(imu) and not config.imu_on_board_clock
        pairs = (
            [(b, i) for b in range(board) for i in range(imu)]
            if on_arrival and own
            else [(k % board, k % imu if own else 0) for k in range(max(board, imu))]
        )
        spans = [
            reading_ages(config.replace(sensor_phase=b * dt, imu_phase=i * dt), tick_rate, on_arrival=on_arrival)
            for b, i in pairs
        ]
        return {name: (min(s[name][0] for s in spans), max(s[name][1] for s in spans)) for name in spans[0]}
    if on_arrival:
        return arrival_ages(config)
    tick = period_steps(tick_rate, config.timestep)
    ages = {}
    for name, (period, phase), latency in zip(
        ("sensor board", "imu"), sampling_steps(config), (config.sensor_latency, config.imu_latency)
    ):
        if not period:
            continue
        delay = math.ceil(latency / config.timestep - 1e-9)  # the first step it is delivered at
        cycle = period * tick // math.gcd(period, tick)
        # Ticks after the first delivery, over one cycle of the two grids; the newest reading
        # delivered by a tick at T was taken at the last sampling step at or before T - delay.
        first = (-phase) % period + delay
        start = -(-first // tick) * tick
        steps = [t - ((t - delay + phase) // period * period - phase) for t in range(start, start + cycle, tick)]
        ages[name] = (min(steps) * config.timestep, max(steps) * config.timestep)
    return ages


def arrival_ages(config: SimulationConfig, publish_rate: float = 100.0) -> dict[str, tuple[float, float]]:
    """As :func:`reading_ages`, at each joint state published on arrival: the joint-state node's
    own rule (:class:`~stepclimb_ros.core.joint_estimation.PublicationRule`, at ``publish_rate``)
    over the board's readings (stamped on arrival) and the IMU's samples (stamped when taken), from
    the start. With the IMU on the board's clock at the board's rate, both are the larger latency
    old at every phase."""
    rule = PublicationRule("arrival", 1.0 / publish_rate)
    dt = config.timestep
    sensors = [
        (name, period, phase, math.ceil(latency / dt - 1e-9))
        for name, (period, phase), latency in zip(
            ("sensor board", "imu"), sampling_steps(config), (config.sensor_latency, config.imu_latency)
        )
        if period
    ]
    cycle = math.lcm(*(period for _, period, _, _ in sensors))
    newest: dict[str, tuple[float, int]] = {}  # each one's reading: its stamp (s) and the step it was taken at
    spans: dict[str, list[int]] = {name: [] for name, _, _, _ in sensors}
    for t in range(10 * cycle + max(delay for _, _, _, delay in sensors)):
        for name, period, phase, delay in sensors:
            taken = t - delay
            if taken >= 0 and (taken + phase) % period == 0:
                # The board's frames are stamped as they arrive, the IMU's samples when taken.
                newest[name] = ((t if name == "sensor board" else taken) * dt, taken)
        if len(newest) < len(sensors):
            continue
        valid = [JointEstimate(name, JointStatus.OK, 0.0, 0.0, stamp) for name, (stamp, _) in newest.items()]
        if rule.due(valid, t * dt):
            rule.published(valid, t * dt)
            if t >= 5 * cycle:  # from the start, as a run; read once it repeats
                for name, (_, taken) in newest.items():
                    spans[name].append(t - taken)
    return {name: (min(span) * dt, max(span) * dt) for name, span in spans.items()}


class SimulatedVehicle:
    """World, emulated motor drivers answering on ``bus``, and the sensor board, sampling at
    ``perturbation``'s sensing phase where it has one (:func:`phased`). A context manager."""

    def __init__(
        self,
        vehicle: Vehicle,
        config: SimulationConfig,
        bus: can.BusABC,
        start_offset: float = 0.0,
        start_yaw: float = 0.0,
        dbc: str | Path | None = None,
        perturbation: Perturbation | None = None,
    ) -> None:
        if perturbation is not None and perturbation.sensing_phase is not None:
            config = phased(config, perturbation.sensing_phase)
        self.names = vehicle.wheel_names
        self.protocol = MotorProtocol(dbc_path(dbc), default_ids(self.names, 0x100), default_ids(self.names, 0x180))
        self.world = World(vehicle, config, start_offset=start_offset, start_yaw=start_yaw, perturbation=perturbation)
        self.emulator = MotorDriverEmulator(
            bus,
            self.protocol,
            [EmulatedWheel(n, torque_limit=config.drive_torque_limit) for n in self.names],
            watchdog=WATCHDOG,
            integrate_rotors=False,
        )
        self.sensors = SensorEmulator(vehicle, config, self.protocol)
        self.imu = ImuEmulator(config)
        (self._sensor_steps, self._sensor_phase), (self._imu_steps, self._imu_phase) = sampling_steps(config)

    def step(self, now: float) -> list[float]:
        """One physics step: the drives see the encoders, handle their frames at ``now`` (their
        clock), and the torques they apply drive the world. Returns those torques (N m), in the
        vehicle's wheel order."""
        speeds, angles = self.world.encoders()
        torques = self.emulator.exchange(speeds, angles)
        self.emulator.step(now)
        self.world.step(torques)
        if self.imu.active:
            self.imu.accumulate(self.world.imu_reading(copy=False))  # added up at once
        return torques

    def sense(self, now: float, step: int) -> tuple[list[dict[str, float]], list[ImuSample]]:
        """The sensor board's readings and the IMU's samples delivered at physics step ``step``
        (simulated time ``now``), with a reading or a measurement taken where one is due
        (``sensor_rate``, ``imu_rate``, shifted earlier by ``sensor_phase`` and ``imu_phase``;
        each delivered its latency later). Call it on every step,
        so that no delivery is held over."""
        readings: list[dict[str, float]] = []
        samples: list[ImuSample] = []
        sensing = (step + self._sensor_phase) % self._sensor_steps == 0
        if sensing or self.sensors.pending:
            readings = self.sensors.measure(now, self.world.sensed_angles() if sensing else None)
        imu_sensing = bool(self._imu_steps) and (step + self._imu_phase) % self._imu_steps == 0
        if imu_sensing or self.imu.pending:
            # The mean over the steps since the last measurement, as a MEMS IMU filters; an
            # instant's reading at the first step, before any was accumulated.
            samples = self.imu.measure(
                now, (self.imu.period_mean() or self.world.imu_reading()) if imu_sensing else None
            )
        return readings, samples

    def shutdown(self) -> None:
        """Stop the emulator's thread if any and zero the world's torques; idempotent. The bus
        belongs to the caller."""
        self.emulator.shutdown()
        self.world.shutdown()

    def __enter__(self) -> SimulatedVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()
