"""The bus side shared by the nodes that talk CAN: opening a python-can bus and receiving without blocking.

python-can's Notifier thread appends frames to a bounded deque with their receive time; the
node's timer drains it, so a flood of frames can never block the executor or grow memory.
"""

from __future__ import annotations

import time
from collections import deque
from typing import TYPE_CHECKING, Any

import can

from stepclimb_ros.core.errors import FrameDecodeError

if TYPE_CHECKING:
    from stepclimb_ros.core.can_protocol import JointSample, MotorProtocol, WheelFeedback

RX_QUEUE = 4096
OPEN_ERRORS = (can.CanError, OSError, ValueError, ImportError)
"""What ``can.Bus`` raises for a missing interface, channel or driver."""


class BoundedListener(can.Listener):
    """Frames from the Notifier thread into a bounded deque; overflow drops the oldest and counts."""

    def __init__(self) -> None:
        self.frames: deque[tuple[float, can.Message]] = deque(maxlen=RX_QUEUE)
        self.dropped = 0
        self.decode_errors = 0
        self.last_decode_error = ""
        self.error: Exception | None = None

    def on_message_received(self, msg: can.Message) -> None:
        if len(self.frames) == self.frames.maxlen:
            self.dropped += 1
        self.frames.append((time.monotonic(), msg))

    def on_error(self, exc: Exception) -> None:
        self.error = exc

    def decode_pending(self, protocol: MotorProtocol) -> list[tuple[float, WheelFeedback | JointSample]]:
        """Every queued frame that decodes to one of ours, with its receive time; a malformed frame
        is counted in ``decode_errors`` (its reason in ``last_decode_error``) and skipped."""
        decoded_frames = []
        while self.frames:
            received, message = self.frames.popleft()
            try:
                decoded = protocol.decode(message.arbitration_id, bytes(message.data))
            except FrameDecodeError as exc:
                self.decode_errors += 1
                self.last_decode_error = str(exc)
                continue
            if decoded is not None:
                decoded_frames.append((received, decoded))
        return decoded_frames


def open_bus(interface: str, channel: str, bitrate: int = 0) -> tuple[can.BusABC, can.Notifier, BoundedListener]:
    """Bus, its Notifier and the listener it feeds. Raises one of :data:`OPEN_ERRORS`."""
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
    if bitrate:
        kwargs["bitrate"] = bitrate
    bus = can.Bus(**kwargs)
    listener = BoundedListener()
    try:
        notifier = can.Notifier(bus, [listener], timeout=0.1)
    except Exception:
        bus.shutdown()
        raise
    return bus, notifier, listener


def close_bus(bus: can.BusABC | None, notifier: can.Notifier | None) -> None:
    """Notifier first, as python-can asks, then the bus; never raises."""
    if notifier is not None:
        notifier.stop()
    if bus is not None:
        try:
            bus.shutdown()
        except (can.CanError, OSError):
            pass
