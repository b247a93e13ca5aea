"""The bus side shared by the nodes that talk CAN: one link object, in the python-can style.

:class:`CanLink` owns a python-can bus, its Notifier and a bounded receive queue: a context
manager with an idempotent :meth:`CanLink.shutdown` (a ResourceWarning names a link that was never
closed), which reopens itself with exponential back-off after the bus fails and keeps its
counters across reopenings. python-can's Notifier thread appends frames to a bounded deque with
their receive time; the node's timer drains it, so a flood of frames can never block the
executor or grow memory. ROS-free: the wheel driver and the joint-state CAN source use it alike.
"""

from __future__ import annotations

import time
import warnings
from collections import deque
from typing import TYPE_CHECKING, Any

import can

from stepclimb_ros.core.can_protocol import WheelCommand
from stepclimb_ros.core.errors import FrameDecodeError, FrameEncodeError

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from stepclimb_ros.core.can_protocol import JointSample, MotorProtocol, WheelFeedback

    Arrival = tuple[frozenset[int], Callable[[], None]]
    """Frame ids, and what to call (from the Notifier's thread) when one of them is received."""

RX_QUEUE = 4096
BACKOFF_START, BACKOFF_MAX = 0.1, 5.0
"""s before the first retry after a failure, doubling up to the last."""
OPEN_ERRORS = (can.CanError, OSError, ValueError, ImportError)
"""What ``can.Bus`` raises for a missing interface, channel or driver."""


class BoundedListener(can.Listener):
    """Frames from the Notifier thread into a bounded deque, stamped on ``clock`` (the node's);
    overflow drops the oldest and counts."""

    def __init__(self, clock: Callable[[], float] = time.monotonic, watch_commands: bool = False) -> None:
        self._clock = clock
        self.frames: deque[tuple[float, can.Message]] = deque(maxlen=RX_QUEUE)
        self.watch_commands = watch_commands
        self.commands: deque[tuple[float, str, int]] = deque(maxlen=64)
        """With ``watch_commands``: (receive time, wheel, id) of each received frame with a wheel's
        command id, which only another sender can have sent (the newest 64)."""
        self.dropped = 0
        self.decode_errors = 0
        self.last_decode_error = ""
        self.error: Exception | None = None
        self.arrival: Arrival | None = None
        """Called for each received frame with one of its ids, once the frame is queued
        (:meth:`CanLink.notify_arrival`)."""
        self.arrival_error = ""
        """Why the arrival call failed, after which it is not called again: the Notifier's thread
        must not die of it (python-can stops a Notifier whose listener raises)."""

    def on_message_received(self, msg: can.Message) -> None:
        if len(self.frames) == self.frames.maxlen:
            self.dropped += 1
        self.frames.append((self._clock(), msg))
        arrival = self.arrival
        if arrival is not None and msg.arbitration_id in arrival[0]:
            try:
                arrival[1]()
            except Exception as exc:  # a node shut down under the Notifier, say
                self.arrival, self.arrival_error = None, f"{type(exc).__name__}: {exc}"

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
            elif self.watch_commands and (wheel := protocol.command_wheel(message.arbitration_id)) is not None:
                self.commands.append((received, wheel, message.arbitration_id))
        return decoded_frames


def open_bus(
    interface: str,
    channel: str,
    bitrate: int = 0,
    clock: Callable[[], float] = time.monotonic,
    watch_commands: bool = False,
) -> tuple[can.BusABC, can.Notifier, BoundedListener]:
    """Bus, its Notifier and the listener it feeds (receive times on ``clock``; ``watch_commands``:
    see :class:`BoundedListener`). Raises one of :data:`OPEN_ERRORS`."""
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
    if bitrate:
        kwargs["bitrate"] = bitrate
    bus = can.Bus(**kwargs)
    listener = BoundedListener(clock, watch_commands)
    try:
        notifier = can.Notifier(bus, [listener], timeout=0.1)
    except Exception:
        bus.shutdown()
        raise
    return bus, notifier, listener


def shutdown_bus(bus: can.BusABC | None, notifier: can.Notifier | None) -> None:
    """Notifier first, as python-can asks, then the bus; never raises."""
    if notifier is not None:
        notifier.stop()
    if bus is not None:
        try:
            bus.shutdown()
        except (can.CanError, OSError):
            pass


class CanLink:
    """A bus that reopens itself (module docstring). ``on_lost(reason, retry_in_s)`` and
    ``on_restored()`` are called as the link goes down and comes back; the first open happens in
    the constructor (so they may be called before it returns). ``clock`` stamps received frames
    and times the retries: the node's clock."""

    def __init__(
        self,
        interface: str,
        channel: str,
        bitrate: int = 0,
        on_lost: Callable[[str, float], None] | None = None,
        on_restored: Callable[[], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        watch_commands: bool = False,
    ) -> None:
        self.interface, self.channel, self.bitrate = interface, channel, bitrate
        self.watch_commands = watch_commands
        """Keep the wheels' command frames that others send (the wheel driver's link): :meth:`take_foreign_commands`."""
        self.description = f"{interface}:{channel}"
        self._on_lost, self._on_restored, self._clock = on_lost, on_restored, clock
        self.bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._listener = BoundedListener(clock, watch_commands)
        self.error = ""
        """Why the link is down (empty while it is up)."""
        self.backoff = BACKOFF_START
        self.reopen_at = 0.0
        self.frames_sent = 0
        self.send_errors = 0
        self.failures = 0
        self._decode_errors = 0
        self._last_decode_error = ""
        self._dropped = 0
        self._arrival: Arrival | None = None
        self._arrival_error = ""
        self._closed = False
        self._open()

    def notify_arrival(self, frame_ids: frozenset[int], callback: Callable[[], None]) -> None:
        """Call ``callback`` (from python-can's Notifier thread: it must only hand the work on, as
        ``Executor.create_task`` does) each time a frame with one of ``frame_ids`` is queued, on
        this bus and every one it reopens."""
        self._arrival = (frozenset(frame_ids), callback)
        self._listener.arrival = self._arrival

    # -- resource ---------------------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self.bus is not None

    def shutdown(self) -> None:
        """Notifier first, as python-can asks, then the bus; idempotent, never raises."""
        self._closed = True
        self._release()

    def __enter__(self) -> CanLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    def __del__(self) -> None:
        if not getattr(self, "_closed", True):
            warnings.warn(f"CanLink {self.description} was not shut down", ResourceWarning, stacklevel=1)
            self._release()

    # -- traffic ----------------------------------------------------------------------------------
    def poll(self, protocol: MotorProtocol) -> list[tuple[float, WheelFeedback | JointSample]]:
        """Reopen when a retry is due, report a receive failure, then every queued frame that
        decodes, with its receive time (a malformed frame is counted and skipped)."""
        if self.bus is None:
            if not self._closed and self._clock() >= self.reopen_at:
                self._open()
            return []
        if self._listener.error is not None:
            error, self._listener.error = self._listener.error, None
            self.fail(f"receive failed: {error}")
            return []
        return self._listener.decode_pending(protocol)

    def take_foreign_commands(self) -> list[tuple[float, str, int]]:
        """(receive time, wheel, id) of every frame with a wheel's command id that :meth:`poll`
        found since the last call: a bus does not hand a sender its own frames, so another sender
        sent them. Empty unless ``watch_commands``."""
        commands = list(self._listener.commands)
        self._listener.commands.clear()
        return commands

    def send(self, frame_id: int, data: bytes, timeout: float = 0.005) -> bool:
        """One standard frame; False (and the link down, to retry later) when the send fails."""
        if self.bus is None:
            return False
        try:
            self.bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False), timeout=timeout)
        except (can.CanError, OSError) as exc:
            self.send_errors += 1
            self.fail(f"send to {self.description} failed: {exc}")
            return False
        self.frames_sent += 1
        return True

    def send_commands(
        self, protocol: MotorProtocol, commands: Iterable[WheelCommand], log_error: Callable[[str], None]
    ) -> None:
        """Each command as its frame, in order, until a send fails. One the codec refuses (the core
        never makes one; belt and braces) is logged and goes out as that wheel's zero, disabled."""
        for command in commands:
            try:
                frame_id, data = protocol.encode_command(command)
            except FrameEncodeError as exc:
                log_error(str(exc))
                frame_id, data = protocol.encode_command(WheelCommand(command.wheel, 0.0, False, command.counter))
            if not self.send(frame_id, data):
                return

    def fail(self, reason: str) -> None:
        """Close the bus and retry after the back-off, which then doubles."""
        self._release()
        self.error = reason
        self.failures += 1
        retry_in = self.backoff
        self.reopen_at = self._clock() + retry_in
        self.backoff = min(BACKOFF_MAX, self.backoff * 2)
        if self._on_lost is not None:
            self._on_lost(reason, retry_in)

    # -- counters ---------------------------------------------------------------------------------
    @property
    def decode_errors(self) -> int:
        """Frames with one of our ids that did not decode, over every bus this link opened."""
        return self._decode_errors + self._listener.decode_errors

    @property
    def last_decode_error(self) -> str:
        return self._listener.last_decode_error or self._last_decode_error

    @property
    def arrival_error(self) -> str:
        """Why the last :meth:`notify_arrival` call failed ("" for never)."""
        return self._listener.arrival_error or self._arrival_error

    @property
    def dropped(self) -> int:
        """Frames dropped from a full receive queue, over every bus this link opened."""
        return self._dropped + self._listener.dropped

    def health(self) -> dict[str, Any]:
        return {
            "bus": f"{self.description} " + ("open" if self.bus is not None else f"down ({self.error})"),
            "frames_sent": self.frames_sent,
            "send_errors": self.send_errors,
            "bus_failures": self.failures,
            "frames_rejected": self.decode_errors,
            "last_frame_rejection": self.last_decode_error,
            "rx_queue_dropped": self.dropped,
        }

    # -- internals ---------------------------------------------------------------------------------
    def _open(self) -> None:
        try:
            bus, notifier, listener = open_bus(
                self.interface, self.channel, self.bitrate, self._clock, self.watch_commands
            )
        except OPEN_ERRORS as exc:
            self.fail(f"cannot open {self.description}: {exc}")
            return
        listener.arrival = self._arrival
        self.bus, self._notifier, self._listener = bus, notifier, listener
        self.error = ""
        self.backoff = BACKOFF_START
        if self._on_restored is not None:
            self._on_restored()

    def _release(self) -> None:
        # Keep the counters across reopenings: each bus gets a new listener.
        self._decode_errors += self._listener.decode_errors
        self._last_decode_error = self._listener.last_decode_error or self._last_decode_error
        self._dropped += self._listener.dropped
        self._arrival_error = self._listener.arrival_error or self._arrival_error
        self._listener = BoundedListener(self._clock, self.watch_commands)
        shutdown_bus(self.bus, self._notifier)
        self.bus, self._notifier = None, None
