"""The simulated vehicle for ``stepclimb-bringup --sim``: the nodes cannot tell it from the robot
except by their CAN channel, their joint source and their clock.

The simulator owns the clock, as Gazebo does: a thread steps the physics at 1 ms and, after each
step, hands the new simulated time to ``on_step`` (the simulator node publishes it on ``/clock``,
and every node of the simulated graph runs with ``use_sim_time``), then waits for the graph in
lockstep (:mod:`stepclimb_ros.sim.lockstep`), then, with a real-time factor F > 0, sleeps until
the wall clock has caught up with simulated time / F. A machine too slow for F runs the same
experiment slower, with the same result: the achieved factor is reported, never traded for steps.
F = 0 runs as fast as the machine and the graph can. The pacing's wall clock is the lockstep's
running time (:class:`~stepclimb_ros.core.running_time.RunningTime`): after a stop of the process
(Ctrl-Z, then ``fg``) the simulation goes on at F instead of racing to make up the time it stood.

Each step the motor-driver emulator gets the wheels' motion and gives their torques; it answers
the wheel driver's command frames on a python-can virtual channel with the real protocol, on
simulated time (watchdog included: if the wheel driver stops commanding, the emulated drives
stop). The sensor board's frames are decoded and handed to ``joint_state_node``'s ``sim`` source.
"""

from __future__ import annotations

import copy
import math
import queue
import sys
import threading
import time
import uuid
from typing import TYPE_CHECKING, Any

import can
import numpy as np
from can.interfaces.virtual import VirtualBus

from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.vehicle import Vehicle
from stepclimb_ros.native_thread import name_this_thread
from stepclimb_ros.sim.config import DEFAULT_PROFILE, SimulationConfig, with_profile
from stepclimb_ros.sim.lockstep import CHECK_PERIOD, LOCKSTEP_TIMEOUT, Lockstep
from stepclimb_ros.sim.plant import SimulatedVehicle
from stepclimb_ros.sim.sensors import SimJointSource

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping
    from pathlib import Path

    from numpy.typing import NDArray

    from stepclimb_ros.core.attitude import ImuSample
    from stepclimb_ros.core.ground_truth import WheelTruth

MAX_REAL_TIME_FACTOR = 1000.0
"""The largest real-time factor that can be asked for (0 is "as fast as possible")."""


class DrivesBus(VirtualBus):
    """The emulated drives' end of the simulated channel: python-can's virtual bus, which copies
    every frame it sends for every receiver so that no receiver sees another's changes. The
    emulator builds each reply afresh and never touches it again, so the first receiver (the wheel
    driver) gets the frame itself and any other (a tool listening on the channel) a copy of its
    own, as python-can gives. The copies were 0.025 of a core at standstill (1,400 replies a
    second, ``bench/bench_bringup.py``)."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        receivers = [q for q in self.channel if q is not self.queue or self.receive_own_messages]
        full = False
        for index, receiver in enumerate(receivers):
            frame = msg if index == 0 else copy.deepcopy(msg)
            frame.timestamp, frame.channel, frame.is_rx = timestamp, self.channel_id, receiver is not self.queue
            try:
                receiver.put(frame, block=True, timeout=timeout)
            except queue.Full:
                full = True
        if full:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """python-can's receive; but the emulator's poll each physics step (``timeout`` 0, and no
        filters set) takes the next frame straight off the queue, without the bus's debug log and
        clock reads: 17 of every 24 polls find nothing (1,000 steps a second, 1,400 frames)."""
        if timeout != 0.0 or self._filters:
            return super().recv(timeout)
        self._check_if_open()
        try:
            return self.queue.get_nowait()
        except queue.Empty:
            return None


def check_real_time_factor(value: float) -> float:
    """A real-time factor: 0 (as fast as possible) or in (0, MAX_REAL_TIME_FACTOR]; ValueError naming it."""
    if not (value == 0 or 0 < value <= MAX_REAL_TIME_FACTOR):
        raise ValueError(
            f"real-time factor = {value!r}: expected 0 (as fast as possible) or a number in (0, "
            f"{MAX_REAL_TIME_FACTOR:g}]"
        )
    return float(value)


class SimulationSession:
    """World, emulated motor drivers and sensor board on simulated time. A context manager."""

    def __init__(
        self,
        vehicle: Vehicle,
        config: SimulationConfig,
        dbc: str | Path | None = None,
        real_time_factor: float = 1.0,
        lockstep_timeout: float = LOCKSTEP_TIMEOUT,
    ) -> None:
        self.vehicle, self.config = vehicle, config
        self.real_time_factor = check_real_time_factor(real_time_factor)
        self.channel = f"stepclimb-sim-{uuid.uuid4().hex[:8]}"
        self.bus = DrivesBus(channel=self.channel)
        self.plant = SimulatedVehicle(vehicle, config, self.bus, dbc=dbc)
        self.lockstep = Lockstep(lockstep_timeout)
        self.source = SimJointSource(
            clock=lambda: self.time,
            on_poll=self.lockstep.sensors_polled,
            on_imu=self.lockstep.imu_taken,
            on_handled=self.lockstep.arrival_handled,
        )
        """The joint-state node's ``sim`` source; the bringup hands it to the node."""
        self._stop = threading.Event()
        self._lock = threading.Lock()
        """Held for each physics step and each ground-truth snapshot."""
        self._torques = np.zeros(len(vehicle.wheels))
        self._imu_samples: list[ImuSample] = []
        self._thread: threading.Thread | None = None
        self._closed = False
        self._wall_time = 0.0
        self.time = 0.0
        """Simulated time (s) after the last step."""
        self.clock_period_ns = 0
        """How often ``on_step`` is called (ns of simulated time): 0 (the default) is every step.
        The bringup sets the period every timer of the graph is a multiple of (see
        :meth:`Lockstep.expect`): between two calls nothing in the graph is due."""
        self.error: BaseException | None = None

    @classmethod
    def from_params_file(
        cls,
        path: str | Path,
        step_height: float | None = None,
        step_distance: float | None = None,
        friction: float | None = None,
        seed: int | None = None,
        real_time_factor: float = 1.0,
        profile: str | None = None,
    ) -> SimulationSession:
        """The simulation the params file describes, with ``profile``'s settings (sim.config.PROFILES;
        None: the default profile) and the given values over them."""
        parameters = load_params_file(path)
        config = with_profile(SimulationConfig.from_parameters(parameters), profile or DEFAULT_PROFILE).replace(
            floor_friction=friction, step_friction=friction, seed=seed
        )
        if step_height is not None or step_distance is not None:
            config = config.with_step(height=step_height, distance=step_distance)
        return cls(Vehicle.from_parameters(parameters), config, real_time_factor=real_time_factor)

    # -- the loop ---------------------------------------------------------------------------------
    def start(self, on_step: Callable[[float], None] | None = None) -> None:
        """Start stepping. ``on_step(time)`` is called with the new simulated time after every step
        that ends a clock period (:attr:`clock_period_ns`; the simulator node publishes it on
        ``/clock``), before the lockstep wait."""
        self.plant.emulator.send_feedback_all()
        self._thread = threading.Thread(target=self._run, args=(on_step,), name="stepclimb-sim", daemon=True)
        self._thread.start()

    def _run(self, on_step: Callable[[float], None] | None) -> None:
        name_this_thread()  # "stepclimb-sim" in top -H and /proc: the physics' share of the CPU
        dt = self.config.timestep
        clock_steps = max(1, self.clock_period_ns // round(dt * 1e9))
        factor = self.real_time_factor
        step = 0
        origin = time.monotonic()
        running = self.lockstep.running
        running_origin = running.now()
        try:
            while not self._stop.is_set():
                with self._lock:
                    self._torques = np.array(self.plant.step(self.time))
                    step += 1
                    self.time = step * dt  # by count, not by sum: no drift over hours
                    samples, imu_samples = self.plant.sense(self.time, step)
                    self._imu_samples += imu_samples
                for values in samples:
                    self.source.push(values, self.time)
                # On arrival (the joint-state node's publish_on) a delivery is a clock step: the node
                # handles it at its own instant, and the physics waits for that.
                arrival = self.source.on_arrival and bool(samples or imu_samples)
                if step % clock_steps and not arrival:
                    continue
                self.lockstep.advance(self.time)
                if arrival and samples:
                    self.lockstep.delivered(self.time)
                if on_step is not None:
                    on_step(self.time)
                if arrival and samples:
                    self.source.signal_arrival()  # after the clock: the node polls at this instant
                self.lockstep.wait(self.time)
                if factor > 0:  # in slices: the running clock must be read at least every MAX_GAP
                    while (delay := running_origin + self.time / factor - running.now()) > 0:
                        if self._stop.wait(min(delay, CHECK_PERIOD)):
                            break
                self._wall_time = time.monotonic() - origin
        except BaseException as exc:
            self.error = exc
        finally:
            self.plant.world.shutdown()

    def ground_truth(self) -> tuple[WheelTruth, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The wheels' ground truth now, and frame {4}'s world position, orientation (w, x, y, z)
        and velocity: one consistent snapshot between two physics steps."""
        with self._lock:
            world = self.plant.world
            return (
                world.wheel_truth(self._torques),
                world.body_pose()[0],
                world.body_orientation(),
                world.body_velocity(),
            )

    def take_imu_samples(self) -> list[ImuSample]:
        """The back's IMU samples measured since the last call (none without ``imu_rate``): the
        simulator node publishes them on ``imu``, as an IMU driver would, from the simulation thread
        (``on_step``), and the lockstep waits until the joint-state node has taken them."""
        with self._lock:
            samples, self._imu_samples = self._imu_samples, []
        if samples:  # published before this step's wait, which then waits for the node to take them
            self.lockstep.imu_sent(max(sample.time for sample in samples))
        return samples

    @property
    def achieved_factor(self) -> float:
        """Simulated seconds per wall second since the start (nan before the first step)."""
        return self.time / self._wall_time if self._wall_time > 0 else math.nan

    def status(self) -> Mapping[str, Any]:
        position, pitch = self.plant.world.body_pose()
        return {
            "sim_time_s": self.time, "wall_time_s": self._wall_time, "real_time_factor": self.real_time_factor,
            "achieved_factor": self.achieved_factor, "body_x_m": float(position[0]), "body_pitch_rad": pitch,
            "error": repr(self.error) if self.error else "", **self.lockstep.status(),
        }  # fmt: skip

    def summary(self) -> str:
        """One line for the exit: simulated and wall time, the factor asked and achieved."""
        asked = "as fast as possible" if self.real_time_factor == 0 else f"asked {self.real_time_factor:g}x"
        line = (
            f"simulation: {self.time:.1f} s simulated in {self._wall_time:.1f} s, {self.achieved_factor:.2f}x real "
            f"time ({asked}); waited {self.lockstep.wait_time:.1f} s for the graph, {self.lockstep.late} waits late"
        )
        if self.lockstep.late:
            line += f" ({self.lockstep.late_by_participant()})"
        return line + (f"; stopped by {self.error!r}" if self.error else "")

    # -- resource -------------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Stop the thread, the emulator and the bus; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self.lockstep.shutdown()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            print(self.summary(), file=sys.stderr)  # only for a simulation that ran
        self.plant.shutdown()
        self.bus.shutdown()

    def __enter__(self) -> SimulationSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()
