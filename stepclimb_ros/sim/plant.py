"""The robot's hardware, simulated: the MuJoCo world, the motor drivers on a CAN bus and the
sensor board. The experiment loop (simulated time) and the real-time session drive the same
object, so both couple the physics to the drives in one way.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from stepclimb_ros.core.can_protocol import MotorProtocol, dbc_path, default_ids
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


class SimulatedVehicle:
    """World, emulated motor drivers answering on ``bus``, and the sensor board. A context manager."""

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
        self.names = vehicle.wheel_names
        self.protocol = MotorProtocol(dbc_path(dbc), default_ids(self.names, 0x100), default_ids(self.names, 0x180))
        self.world = World(vehicle, config, start_offset=start_offset, start_yaw=start_yaw, perturbation=perturbation)
        self.emulator = MotorDriverEmulator(
            bus, self.protocol, [EmulatedWheel(n, torque_limit=config.drive_torque_limit) for n in self.names], watchdog=WATCHDOG,
            integrate_rotors=False,
        )  # fmt: skip
        self.sensors = SensorEmulator(vehicle, config, self.protocol)
        self.imu = ImuEmulator(config)

    def step(self, now: float) -> list[float]:
        """One physics step: the drives see the encoders, handle their frames at ``now`` (their
        clock), and the torques they apply drive the world. Returns those torques (N m), in the
        vehicle's wheel order."""
        speeds, angles = self.world.encoders()
        torques = self.emulator.exchange(speeds, angles)
        self.emulator.step(now)
        self.world.step(torques)
        if self.imu.active:
            self.imu.accumulate(self.world.imu_reading())
        return torques

    def sensor_samples(self, now: float, measure: bool = True) -> list[dict[str, float]]:
        """A reading of the sensor board at ``now`` if ``measure``, through its CAN frames and
        back; returns the readings delivered by ``now`` (``simulation.sensor_latency``). Call it
        on every step where ``sensors.pending``, so that no delivery is held over."""
        return self.sensors.measure(now, self.world.sensed_angles() if measure else None)

    def imu_samples(self, now: float, measure: bool = True) -> list[ImuSample]:
        """A measurement of the back's IMU at ``now`` if ``measure`` (the mean over the steps since
        the last, as a MEMS IMU filters); returns the samples delivered by then
        (``simulation.imu_latency``)."""
        if not measure:
            return self.imu.measure(now, None)
        return self.imu.measure(now, self.imu.period_mean() or self.world.imu_reading())

    def shutdown(self) -> None:
        """Stop the emulator's thread if any and zero the world's torques; idempotent. The bus
        belongs to the caller."""
        self.emulator.shutdown()
        self.world.shutdown()

    def __enter__(self) -> SimulatedVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()
