"""The simulated vehicle in real time, for ``stepclimb-bringup --sim``: the nodes cannot tell it
from the robot except by their CAN channel and joint source.

A daemon thread steps the physics at 1 ms, keeping simulated time on the wall clock. Each step it
gives the motor-driver emulator the wheels' motion and takes its torques; the emulator answers the
wheel driver's command frames on a python-can virtual channel with the real protocol (watchdog
included: if the wheel driver stops commanding, the emulated drives stop). The sensor board's
frames are decoded and handed to ``joint_state_node``'s ``sim`` source.
"""

from __future__ import annotations

import sys
import threading
import time
import uuid
from typing import TYPE_CHECKING, Any

import can
import numpy as np

from stepclimb_ros.core.vehicle import Vehicle, load_params_file
from stepclimb_ros.sim.config import SimulationConfig
from stepclimb_ros.sim.plant import SimulatedVehicle
from stepclimb_ros.sim.sensors import SimJointSource

if TYPE_CHECKING:
    from collections.abc import Mapping
    from pathlib import Path

    from numpy.typing import NDArray

    from stepclimb_ros.core.ground_truth import WheelTruth

MAX_CATCH_UP = 50
"""Steps the thread runs back to back before it yields; beyond that it falls behind real time
(counted in ``lag``) rather than starving the nodes."""


class SimulationSession:
    """World, emulated motor drivers and sensor board, running in real time. A context manager."""

    def __init__(self, vehicle: Vehicle, config: SimulationConfig, dbc: str | Path | None = None) -> None:
        self.vehicle, self.config = vehicle, config
        self.channel = f"stepclimb-sim-{uuid.uuid4().hex[:8]}"
        self.bus = can.Bus(interface="virtual", channel=self.channel)
        self.plant = SimulatedVehicle(vehicle, config, self.bus, dbc=dbc)
        self.source = SimJointSource()
        """The joint-state node's ``sim`` source; the bringup hands it to the node."""
        self._stop = threading.Event()
        self._lock = threading.Lock()
        """Held for each physics step and each ground-truth snapshot."""
        self._torques = np.zeros(len(vehicle.wheels))
        self._thread: threading.Thread | None = None
        self._closed = False
        self._started = time.monotonic()
        self.lag = 0.0
        """s the simulation fell behind the wall clock in total."""
        self.error: BaseException | None = None

    @classmethod
    def from_params_file(
        cls, path: str | Path, step_height: float | None = None, step_distance: float | None = None, friction: float | None = None, seed: int | None = None
    ) -> SimulationSession:
        parameters = load_params_file(path)
        config = SimulationConfig.from_parameters(parameters).replace(floor_friction=friction, step_friction=friction, seed=seed)
        if step_height is not None or step_distance is not None:
            config = config.with_step(height=step_height, distance=step_distance)
        return cls(Vehicle.from_parameters(parameters), config)

    # -- the real-time loop ---------------------------------------------------------------------
    def start(self) -> None:
        self.plant.emulator.send_feedback_all()
        self._started = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="stepclimb-sim", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        dt = self.config.timestep
        sensor_steps = max(1, round(self.plant.sensors.period / dt))
        step = 0
        origin = time.monotonic()
        try:
            while not self._stop.is_set():
                due = int((time.monotonic() - origin) / dt) - step
                if due > MAX_CATCH_UP:
                    self.lag += (due - MAX_CATCH_UP) * dt
                    origin += (due - MAX_CATCH_UP) * dt
                    due = MAX_CATCH_UP
                for _ in range(max(0, due)):
                    with self._lock:
                        self._torques = np.array(self.plant.step(time.monotonic()))
                    if step % sensor_steps == 0:
                        for values in self.plant.sensor_samples():
                            self.source.push(values)
                    step += 1
                self._stop.wait(dt)
        except BaseException as exc:
            self.error = exc
        finally:
            self.plant.world.shutdown()

    def ground_truth(self) -> tuple[WheelTruth, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The wheels' ground truth now, and frame {4}'s world position, orientation (w, x, y, z)
        and velocity: one consistent snapshot between two physics steps."""
        with self._lock:
            world = self.plant.world
            return world.wheel_truth(self._torques), world.body_pose()[0], world.body_orientation(), world.body_velocity()

    def status(self) -> Mapping[str, Any]:
        position, pitch = self.plant.world.body_pose()
        return {
            "sim_time_s": self.plant.world.time, "wall_time_s": time.monotonic() - self._started, "lag_s": self.lag,
            "body_x_m": float(position[0]), "body_pitch_rad": pitch, "error": repr(self.error) if self.error else "",
        }  # fmt: skip

    # -- resource -------------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Stop the thread, the emulator and the bus; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        status = self.status()
        print(
            f"simulation: {status['sim_time_s']:.1f} s simulated in {status['wall_time_s']:.1f} s, {status['lag_s']:.2f} s behind real time"
            + (f"; stopped by {status['error']}" if status["error"] else ""),
            file=sys.stderr,
        )
        self.plant.shutdown()
        self.bus.shutdown()

    def __enter__(self) -> SimulationSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()
