"""What a node checks on its inputs: the QoS of state and control streams, stamps (fresh, not
from the future), the type and the publishers of a topic, a backlog after a stand-still, and
who may publish an input (:class:`SourceGuard`)."""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from stepclimb_ros.core.settings import FUTURE_STAMP_TOLERANCE

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.node import Node


# Topic QoS (doc/nodes.md, "Topics and QoS"). Publishers are reliable/volatile: `ros2 bag record` and
# best-effort or reliable subscribers all match. Control-stream subscribers are best effort with a
# short queue: the newest sample is the only one that matters, and they match any publisher.
STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
CONTROL_SUBSCRIPTION_QOS = QoSProfile(
    depth=5,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
)


def stamp_fresh(age: float, timeout: float) -> bool:
    """A message stamped ``age`` s ago (:func:`stamp_age`) may be used: no older than ``timeout``,
    and not further ahead of this clock than FUTURE_STAMP_TOLERANCE."""
    return -FUTURE_STAMP_TOLERANCE <= age <= timeout


def stamp_age(node: Node, stamp: Any) -> float:
    """Seconds from a message's header stamp to now on ``node``'s clock; 0 for a zero stamp, which
    many tools leave (such a message is judged by its arrival alone). Never raises: a stamp before
    the epoch (``sec < 0``, which ``rclpy.time.Time`` refuses with an exception) is infinitely
    old, so every freshness check refuses and counts it like any stale message."""
    nanoseconds = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    if nanoseconds == 0:
        return 0.0
    if nanoseconds < 0:
        return math.inf
    return (node.get_clock().now().nanoseconds - nanoseconds) * 1e-9


class PublisherTypeWatch:
    """Publishers of another type on ``topic``: they never match, and no message arrives from them.
    :meth:`check` looks at the graph as it is now; a new set is logged once (with what to do:
    ``switch`` where the type is ``alternative``, the other one this node can take), and
    :attr:`problem` clears when they have gone."""

    def __init__(self, node: Node, topic: str, expected: str, alternative: str, switch: str) -> None:
        self.node, self.topic, self.expected, self.alternative, self.switch = node, topic, expected, alternative, switch
        self.problem = ""

    def check(self) -> None:
        resolved = self.node.resolve_topic_name(self.topic)
        others = sorted({i.topic_type for i in self.node.get_publishers_info_by_topic(resolved)} - {self.expected})
        if not others:
            if self.problem:
                self.node.get_logger().info(f"{self.topic}: no publisher of another type any more ({self.problem})")
            self.problem = ""
            return
        problem = f"{resolved} has a publisher of type {', '.join(others)}; this node takes {self.expected}"
        if problem != self.problem:
            advice = (
                f"set the parameter {self.switch} (or make the publisher send {self.expected})"
                if self.alternative in others
                else f"make it publish {self.expected}"
            )
            self.node.get_logger().warn(f"{problem}: no command will arrive from it; {advice}.")
        self.problem = problem


def foreign_publishers(node: Node, topic: str, expected: str) -> list[str]:
    """Fully qualified names of the nodes other than ``expected`` (a node name in ``node``'s own
    namespace) that publish on ``topic`` (relative to ``node``): anyone on the domain can, and
    SROS2 is the real lock (config/sros2); this is the belt without it."""
    resolved = node.resolve_topic_name(topic)
    own = f"{node.get_namespace().rstrip('/')}/{expected}"
    names = {
        f"{info.node_namespace.rstrip('/')}/{info.node_name}" for info in node.get_publishers_info_by_topic(resolved)
    }
    return sorted(names - {own})


BACKLOG_DRAIN = 0.25
"""s without a message without a stamp that end a backlog (:class:`StallWatch`): after a
stand-still a publisher that stopped is obeyed again from its next message after this pause, one
that goes on from ``BACKLOG_WAIT`` after the stand-still."""
BACKLOG_WAIT = 2.0
"""s of wall time after a stand-still within which messages without a stamp can be backlog.
Timed from the stand-still, not from a first message: beside a CPU burner, the timer events that
piled up during a 1 s SIGSTOP ran first, and the queued commands came more than 0.25 s after it."""


class StallWatch:
    """Whether a message without a stamp that a callback takes now is backlog. :meth:`ran` is
    called first in every callback of the node; a gap of more than ``timeout`` of wall time since
    the last (a node's control timer keeps them far closer while it runs) means the node stood
    still (SIGSTOP, a starved process) while its publishers went on, and what queued meanwhile
    comes out of the queue: within ``BACKLOG_WAIT`` of the stand-still, every unstamped message
    until one comes ``BACKLOG_DRAIN`` or more after the one before it (the queue has emptied) is
    that backlog (:meth:`backlog`). Rclpy's EventsExecutor gives no message info, so no DDS source
    timestamp judges them one by one (doc/nodes.md, "stale commands without a stamp")."""

    def __init__(self) -> None:
        self.last = time.monotonic()
        self.stall = 0.0
        """Wall seconds the node last stood still."""
        self._waiting_until = -math.inf
        self._previous = -math.inf
        """When the last backlog message was taken."""

    def ran(self, timeout: float) -> None:
        now = time.monotonic()
        gap, self.last = now - self.last, now
        if gap > timeout:
            self.stall, self._waiting_until, self._previous = gap, now + BACKLOG_WAIT, -math.inf

    def backlog(self) -> bool:
        """For a message without a stamp taken now (after :meth:`ran`): whether it is backlog.
        Ended by a quiet gap, not by a count or a window from the first: beside a CPU burner the
        commands queued in a 1 s SIGSTOP came out over more than ``BACKLOG_DRAIN``, and more than
        the subscription's depth of them (DDS's receive thread refills the reader's history while
        the executor takes from it; the fault campaign's case took one, twice)."""
        now = time.monotonic()
        if now >= self._waiting_until:
            return False
        if now - self._previous >= BACKLOG_DRAIN and self._previous > -math.inf:
            self._waiting_until = -math.inf  # a quiet gap: the queue is empty, this one is fresh
            return False
        self._previous = now
        return True


def unstamped(stamp: Any) -> bool:
    return not (int(stamp.sec) or int(stamp.nanosec))


class SourceGuard:
    """Who may publish on ``topic``: the node named by the parameter ``source_parameter`` only,
    unless ``accept_parameter`` is true. While a stranger publishes, ``on_strangers(reason)`` is
    called (the node holds its output at zero), and ``on_clear()`` once none is left; a stranger's
    plausible messages would drive the robot otherwise.

    A new publisher is known to the graph before its first message arrives (discovery matches it
    first): :meth:`on_message` counts the publishers on every message and looks at who they are
    only on a change; :meth:`check` looks now (on a parameter change, at diagnostics time, when a
    stranger that left sends nothing to say so)."""

    def __init__(
        self,
        node: Node,
        topic: str,
        source_parameter: str,
        accept_parameter: str,
        consequence: str,
        on_strangers: Callable[[str], None] = lambda reason: None,
        on_clear: Callable[[], None] = lambda: None,
    ) -> None:
        self.node, self.topic = node, topic
        self.source_parameter, self.accept_parameter = source_parameter, accept_parameter
        self.consequence = consequence
        """What the node does while a stranger publishes, for the reason it gives."""
        self.on_strangers, self.on_clear = on_strangers, on_clear
        self._count = -1
        """The topic's publisher count at the last check of who they are."""
        self._strangers: list[str] = []
        """Who they were then, other than the source."""
        self.reason = ""
        """Why the topic is refused now (a stranger publishes and accepting is off), or empty."""

    @property
    def source(self) -> str:
        return str(self.node.get_parameter(self.source_parameter).value)

    @property
    def accepting(self) -> bool:
        return bool(self.node.get_parameter(self.accept_parameter).value)

    def strangers(self) -> list[str]:
        return foreign_publishers(self.node, self.topic, self.source)

    def check(self) -> None:
        self._count = self.node.count_publishers(self.topic)
        self._strangers = strangers = self.strangers()
        if strangers and not self.accepting:
            expected = f"not only {self.source}" if self.source else f"and {self.source_parameter} names no node"
            self.reason = (
                f"{self.topic} also published by {strangers}, {expected}{self.consequence} "
                f"({self.accept_parameter} is false)"
            )
            self.on_strangers(self.reason)
        else:
            self.reason = ""
            self.on_clear()

    def on_message(self) -> None:
        if self.node.count_publishers(self.topic) != self._count:
            self.check()

    def accepted_report(self) -> str:
        """For diagnostics, after :meth:`check`: the strangers it found that ``accept_parameter``
        lets through, or empty."""
        strangers = self._strangers if self.accepting else []
        return (
            f"{self.topic} also published by {strangers} (accepted: {self.accept_parameter} is true)"
            if strangers
            else ""
        )
