"""Where ``joint_state_node`` gets raw passive-joint readings. A source is one class in :data:`SOURCES`.

A source is polled by the node's timer and returns the samples received since the last poll, each
with its receive time on ``time.monotonic()``; it never blocks and never raises for a sensor
problem (it reports it in :meth:`JointSource.health`). Readings are raw: calibration and range
checks are the estimator's (:mod:`stepclimb_ros.core.joint_estimation`).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Protocol

from stepclimb_ros.core.can_protocol import JointSample, MotorProtocol
from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.core.joint_estimation import RawSample
from stepclimb_ros.nodes.can_io import OPEN_ERRORS, close_bus, open_bus

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

REOPEN_PERIOD = 1.0


class JointSource(Protocol):
    description: str

    def poll(self) -> list[RawSample]: ...

    def health(self) -> dict[str, Any]: ...

    def shutdown(self) -> None: ...


class CanJointSource:
    """Joint-sensor frames (``FrontJointSensors``, ``RearTiltSensor``) decoded with the project's DBC."""

    def __init__(self, interface: str, channel: str, bitrate: int, dbc: Path) -> None:
        self.protocol = MotorProtocol(dbc, {}, {})  # sensor frames only; wheel ids are the driver's
        self.interface, self.channel, self.bitrate = interface, channel, bitrate
        self.description = f"can {interface}:{channel}"
        self.bus: Any = None
        self._notifier: Any = None
        self._listener: Any = None
        self._error = ""
        self._reopen_at = 0.0
        self.frames = 0
        self._open()

    def _open(self) -> None:
        try:
            self.bus, self._notifier, self._listener = open_bus(self.interface, self.channel, self.bitrate)
            self._error = ""
        except OPEN_ERRORS as exc:
            self._error = f"cannot open {self.interface}:{self.channel}: {exc}"
            self._reopen_at = time.monotonic() + REOPEN_PERIOD

    def poll(self) -> list[RawSample]:
        if self.bus is None:
            if time.monotonic() >= self._reopen_at:
                self._open()
            return []
        if self._listener.error is not None:
            self._error = f"receive failed: {self._listener.error}"
            self.shutdown()
            self._reopen_at = time.monotonic() + REOPEN_PERIOD
            return []
        samples = [RawSample(received, decoded.angles) for received, decoded in self._listener.decode_pending(self.protocol) if isinstance(decoded, JointSample)]
        self.frames += len(samples)
        return samples

    def health(self) -> dict[str, Any]:
        listener = self._listener
        return {
            "bus": "open" if self.bus is not None else f"down ({self._error})",
            "sensor_frames": self.frames,
            "frames_rejected": listener.decode_errors if listener is not None else 0,
            "last_frame_rejection": listener.last_decode_error if listener is not None else "",
            "rx_queue_dropped": listener.dropped if listener is not None else 0,
        }

    def shutdown(self) -> None:
        close_bus(self.bus, self._notifier)
        self.bus, self._notifier = None, None


def _sim_source(**_: Any) -> JointSource:
    from stepclimb_ros.sim.sensors import SimJointSource  # the simulator is optional at import time

    return SimJointSource.attach()


def _can_source(interface: str, channel: str, bitrate: int, dbc: Path) -> JointSource:
    return CanJointSource(interface, channel, bitrate, dbc)


SOURCES: dict[str, Callable[..., JointSource]] = {"can": _can_source, "sim": _sim_source}
"""Source name (parameter ``source``) -> factory taking ``interface, channel, bitrate, dbc``."""


def make_source(name: str, **kwargs: Any) -> JointSource:
    factory = SOURCES.get(name)
    if factory is None:
        raise StepclimbError(f"source = {name!r}: expected one of {sorted(SOURCES)}")
    return factory(**kwargs)
