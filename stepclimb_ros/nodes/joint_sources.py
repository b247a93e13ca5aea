"""Where ``joint_state_node`` gets raw passive-joint readings. A source is one class in :data:`SOURCES`.

A source is polled by the node's timer and returns the samples received since the last poll, each
with its receive time on the node's clock (``clock``: ``time.monotonic()`` on the robot); it never
blocks and never raises for a sensor problem (it reports it in :meth:`JointSource.health`). A
source that can say when a reading arrives has ``notify_arrival(callback)``: the node's
``publish_on: arrival`` polls it then (``callback`` may be called from another thread, and only
signals).
Readings are raw: calibration and range checks are the estimator's (:mod:`stepclimb_ros.core.joint_estimation`).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Protocol

from stepclimb_ros.core.can_protocol import JointSample, MotorProtocol
from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.core.joint_estimation import RawSample
from stepclimb_ros.nodes.can_io import CanLink

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path


class JointSource(Protocol):
    description: str

    def poll(self) -> list[RawSample]: ...

    def health(self) -> dict[str, Any]: ...

    def shutdown(self) -> None: ...


class CanJointSource:
    """Joint-sensor frames (``FrontJointSensors``, ``RearTiltSensor``) decoded with the project's DBC,
    over a :class:`~stepclimb_ros.nodes.can_io.CanLink` (reopening with back-off, as the wheel driver's)."""

    def __init__(
        self, interface: str, channel: str, bitrate: int, dbc: Path, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.protocol = MotorProtocol(dbc, {}, {})  # sensor frames only; wheel ids are the driver's
        self.description = f"can {interface}:{channel}"
        self.link = CanLink(interface, channel, bitrate, clock=clock)
        self.frames = 0

    def notify_arrival(self, callback: Callable[[], None]) -> None:
        """``callback()`` (from python-can's Notifier thread) at each joint-sensor frame received."""
        self.link.notify_arrival(self.protocol.sensor_ids, callback)

    def poll(self) -> list[RawSample]:
        samples = [
            RawSample(received, decoded.angles)
            for received, decoded in self.link.poll(self.protocol)
            if isinstance(decoded, JointSample)
        ]
        self.frames += len(samples)
        return samples

    def health(self) -> dict[str, Any]:
        health = self.link.health()
        return {
            "bus": "open" if self.link.is_open else f"down ({self.link.error})", "sensor_frames": self.frames,
            "frames_rejected": health["frames_rejected"], "last_frame_rejection": health["last_frame_rejection"],
            "rx_queue_dropped": health["rx_queue_dropped"], "bus_failures": health["bus_failures"],
        } | ({"arrival_signal_failed": self.link.arrival_error} if self.link.arrival_error else {})  # fmt: skip

    def shutdown(self) -> None:
        self.link.shutdown()


def _sim_source(**_: Any) -> JointSource:
    raise StepclimbError("source = 'sim' needs the simulation in this process: start it with stepclimb-bringup --sim")


def _can_source(
    interface: str, channel: str, bitrate: int, dbc: Path, clock: Callable[[], float] = time.monotonic
) -> JointSource:
    return CanJointSource(interface, channel, bitrate, dbc, clock)


SOURCES: dict[str, Callable[..., JointSource]] = {"can": _can_source, "sim": _sim_source}
"""Source name (parameter ``source``) -> factory taking ``interface, channel, bitrate, dbc, clock``. The
``sim`` source is an object the simulation owns and the bringup passes to the node; without it
the factory says how to get one."""


def make_source(name: str, **kwargs: Any) -> JointSource:
    factory = SOURCES.get(name)
    if factory is None:
        raise StepclimbError(f"source = {name!r}: expected one of {sorted(SOURCES)}")
    return factory(**kwargs)
