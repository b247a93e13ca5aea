"""Emulated motor drivers that speak the project's CAN protocol (``config/PROTOCOL.md``).

Each emulated wheel is a rotor with reflected inertia ``J`` and viscous damping, driven by the
commanded torque (clamped to its limit) against an optional load torque. It answers every valid
command frame with a feedback frame and implements the driver-side rules of the protocol: the
enable bit, the rolling counter (a repeated counter is not a new command), and the command
watchdog (no valid command for ``watchdog`` seconds: torque zero and the watchdog fault latched
until a disable frame arrives).

Faults can be injected for tests: silence, fault bits, garbage frames, reply delays.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import can

from stepclimb_ros.core.can_protocol import WheelFeedback
from stepclimb_ros.core.errors import FrameDecodeError
from stepclimb_ros.native_thread import name_this_thread
from stepclimb_ros.sim.config import SimulationConfig

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from stepclimb_ros.core.can_protocol import MotorProtocol


@dataclass
class EmulatedWheel:
    name: str
    inertia: float = 0.02
    """kg m^2 reflected to the wheel (rotor times gear ratio squared plus the wheel)."""
    damping: float = 0.01
    """N m per rad/s."""
    torque_limit: float = SimulationConfig.drive_torque_limit
    velocity: float = 0.0
    position: float = 0.0
    torque: float = 0.0
    """Torque currently applied (N m)."""
    enabled: bool = False
    load_torque: float = 0.0
    last_command_time: float | None = None
    last_counter: int | None = None
    latched_faults: set[str] = field(default_factory=set)
    injected_faults: set[str] = field(default_factory=set)
    silent: bool = False
    reply_delay: float = 0.0
    counter: int = 0
    torque_history: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=20000))


class MotorDriverEmulator:
    """All wheels' drivers on one bus. Drive it with :meth:`step` or run it in a thread with :meth:`start`."""

    def __init__(
        self,
        bus: can.BusABC,
        protocol: MotorProtocol,
        wheels: list[EmulatedWheel],
        watchdog: float = 0.015,
        clock: Callable[[], float] = time.monotonic,
        integrate_rotors: bool = True,
    ) -> None:
        """``integrate_rotors=False`` when a physics simulation owns the wheels' motion: it writes
        each wheel's ``velocity`` and ``position`` and reads back ``torque``."""
        self.bus = bus
        self.protocol = protocol
        self.wheels = {wheel.name: wheel for wheel in wheels}
        self._ordered = list(wheels)
        self.watchdog = watchdog
        self.clock = clock
        self.garbage_frames = 0
        self.rejected_frames = 0
        self._delayed: deque[tuple[float, can.Message]] = deque()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._last_step: float | None = None
        self.integrate_rotors = integrate_rotors

    # -- fault injection ----------------------------------------------------------------------
    def set_silent(self, wheel: str, silent: bool = True) -> None:
        self.wheels[wheel].silent = silent

    def inject_fault(self, wheel: str, fault: str | None) -> None:
        with self._lock:
            target = self.wheels[wheel]
            if fault is None:
                target.injected_faults.clear()
            else:
                target.injected_faults.add(fault)

    def send_garbage(self, wheel: str) -> None:
        """A feedback id with a too-short payload, as a broken driver would send."""
        self.bus.send(
            can.Message(arbitration_id=self.protocol.feedback_ids[wheel], data=b"\x01\x02", is_extended_id=False)
        )
        self.garbage_frames += 1

    # -- the emulated drivers -----------------------------------------------------------------
    def handle(self, message: can.Message, now: float) -> None:
        try:
            command = self.protocol.decode_command(message.arbitration_id, bytes(message.data))
        except FrameDecodeError:
            if message.arbitration_id in self.protocol.command_ids.values():
                self.rejected_frames += 1
            return
        wheel = self.wheels.get(command.wheel)
        if wheel is None:
            return
        with self._lock:
            if wheel.last_counter is not None and command.counter == wheel.last_counter:
                return  # a repeated counter is not a new command: it does not feed the watchdog
            wheel.last_counter = command.counter
            wheel.last_command_time = now
            if not command.enable:
                wheel.latched_faults.discard("watchdog")
                wheel.enabled = False
                wheel.torque = 0.0
            elif wheel.latched_faults or wheel.injected_faults:
                wheel.enabled = False
                wheel.torque = 0.0
            else:
                wheel.enabled = True
                wheel.torque = max(-wheel.torque_limit, min(wheel.torque_limit, command.torque))
            wheel.torque_history.append((now, wheel.torque))
            reply = self._feedback_message(wheel)
        if reply is not None:
            if wheel.reply_delay > 0:
                self._delayed.append((now + wheel.reply_delay, reply))
            else:
                self.bus.send(reply)

    def step(self, now: float) -> None:
        """Receive what is waiting, apply the watchdog, integrate the rotors, release delayed replies."""
        while True:
            message = self.bus.recv(timeout=0.0)
            if message is None:
                break
            self.handle(message, now)
        dt = 0.0 if self._last_step is None else now - self._last_step
        self._last_step = now
        with self._lock:
            for wheel in self.wheels.values():
                if wheel.enabled and (wheel.last_command_time is None or now - wheel.last_command_time > self.watchdog):
                    wheel.latched_faults.add("watchdog")
                    wheel.enabled = False
                    wheel.torque = 0.0
                    wheel.torque_history.append((now, 0.0))
                if dt > 0 and self.integrate_rotors:
                    acceleration = (wheel.torque - wheel.damping * wheel.velocity - wheel.load_torque) / wheel.inertia
                    wheel.velocity += acceleration * dt
                    wheel.position += wheel.velocity * dt
        while self._delayed and self._delayed[0][0] <= now:
            self.bus.send(self._delayed.popleft()[1])

    def _feedback_message(self, wheel: EmulatedWheel) -> can.Message | None:
        if wheel.silent:
            return None
        faults = frozenset(wheel.latched_faults | wheel.injected_faults)
        frame_id, data = self.protocol.encode_feedback(
            WheelFeedback(wheel.name, wheel.velocity, wheel.position, wheel.enabled, faults, wheel.counter)
        )
        wheel.counter = (wheel.counter + 1) % 16
        return can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)

    def send_feedback_all(self) -> None:
        """Unsolicited feedback from every wheel (at power-up, before any command)."""
        for wheel in self.wheels.values():
            with self._lock:
                message = self._feedback_message(wheel)
            if message is not None:
                self.bus.send(message)

    # -- threading ----------------------------------------------------------------------------
    def start(self, period: float = 0.001) -> None:
        """Run :meth:`step` every ``period`` seconds in a daemon thread."""

        def loop() -> None:
            name_this_thread()
            next_time = self.clock()
            while not self._stop.is_set():
                self.step(self.clock())
                next_time += period
                delay = next_time - self.clock()
                if delay > 0:
                    self._stop.wait(delay)
                else:
                    next_time = self.clock()

        self._thread = threading.Thread(target=loop, name="motor-emulator", daemon=True)
        self._thread.start()

    def shutdown(self) -> None:
        """Stop the thread; idempotent. The bus belongs to the caller."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def __enter__(self) -> MotorDriverEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    def torque_of(self, wheel: str) -> float:
        with self._lock:
            return self.wheels[wheel].torque

    def exchange(self, velocities: Iterable[float], positions: Iterable[float]) -> list[float]:
        """For a physics simulation: set every wheel's measured motion (in the order the wheels
        were given), return the applied torques in that order."""
        with self._lock:
            for wheel, velocity, position in zip(self._ordered, velocities, positions):
                wheel.velocity, wheel.position = float(velocity), float(position)
            return [wheel.torque for wheel in self._ordered]
