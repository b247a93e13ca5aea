"""Diagnostics as diagnostic_updater publishes them: on the absolute ``/diagnostics``, each
status named after the node's fully qualified name, with a hardware id; and the watch for
another node sending statuses in this node's name."""

from __future__ import annotations

import time
import weakref
from collections import deque
from typing import TYPE_CHECKING, Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from stepclimb_ros.core.settings import MAX_MESSAGE_ENTRIES, brief, cut
from stepclimb_ros.nodes.inputs import STATE_QOS

if TYPE_CHECKING:
    from collections.abc import Mapping

    from rclpy.node import Node
    from rclpy.publisher import Publisher


DIAGNOSTICS_TOPIC = "/diagnostics"
"""Absolute, as diagnostic_updater publishes: the aggregator and rqt_robot_monitor listen there,
whatever namespace the nodes run in."""
LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}


def create_diagnostics_publisher(node: Node) -> Publisher:
    """The node's ``/diagnostics`` publisher, and the watch for statuses others send in its name
    (:class:`StatusNameWatch`)."""
    _WATCHES[node] = StatusNameWatch(node)
    return node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, STATE_QOS)


SPOOF_WINDOW = 5.0
"""s of wall time over which the statuses carrying this node's names are counted."""
SPOOF_MARGIN = 2
"""Statuses a window may hold beyond those the node sent before it says so: one in flight at each
end of the window."""


class StatusNameWatch:
    """Counts the statuses on ``/diagnostics`` named after this node (``status_prefix``) against those
    it sent itself: more than it sent means another publisher uses its names, and a monitor would
    show whichever came last (a spoof of OK at 20 Hz outnumbered a real ERROR 94 to 7). Nothing in
    a DiagnosticArray says who sent it (rclpy's EventsExecutor gives no message info), so the count
    is the evidence, and the publishers of ``/diagnostics`` are named for the reader to look at."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.prefix = status_prefix(node) + ": "
        self.sent: deque[float] = deque()
        self.seen: deque[float] = deque()
        node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_array, STATE_QOS)

    def _on_array(self, array: DiagnosticArray) -> None:
        now = time.monotonic()
        for status in array.status[:MAX_MESSAGE_ENTRIES]:
            if status.name.startswith(self.prefix):
                self.seen.append(now)

    def on_sent(self) -> None:
        self.sent.append(time.monotonic())

    def problem(self) -> str:
        now = time.monotonic()
        for times in (self.sent, self.seen):
            while times and now - times[0] > SPOOF_WINDOW:
                times.popleft()
        extra = len(self.seen) - len(self.sent)
        if extra <= SPOOF_MARGIN:
            return ""
        publishers = sorted(
            {
                f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                for i in self.node.get_publishers_info_by_topic(DIAGNOSTICS_TOPIC)
            }
        )
        return (
            f"{len(self.seen)} statuses named {self.prefix.rstrip(': ')!r} in {SPOOF_WINDOW:g} s, {len(self.sent)} of "
            "them sent by this node: "
            f"another publisher uses its name (publishers of {DIAGNOSTICS_TOPIC}: {brief(publishers)})"
        )


def publish_status(
    node: Node, publisher: Publisher, level: str, name: str, message: str, hardware_id: str, values: Mapping[str, Any]
) -> None:
    """One DiagnosticStatus named ``<node>: <name>`` on ``diagnostics``; ``level`` is ok, warn or error.

    ``<node>`` is the node's fully qualified name without its leading slash, as diagnostic_updater
    names a status with ``use_fqn``: ``reference_node`` in the root namespace, ``robot1/reference_node``
    under ``robot1``, so two robots on one ``/diagnostics`` are told apart. The message and every
    value are cut to TEXT_LIMIT (core.settings.cut) characters (the count of the rest kept): no input can make
    a status of unbounded size."""
    watch = _WATCHES.get(node)
    spoofed = watch.problem() if watch is not None else ""
    if spoofed:
        level = "error" if level == "error" else "warn"
        message = f"{message}; {spoofed}"
    array = DiagnosticArray()
    array.header.stamp = node.get_clock().now().to_msg()
    array.status = [
        DiagnosticStatus(
            level=LEVELS[level],
            name=f"{status_prefix(node)}: {name}",
            message=cut(message),
            hardware_id=hardware_id or "none",
            values=[KeyValue(key=cut(str(k)), value=cut(str(v))) for k, v in values.items()],
        )  # fmt: skip
    ]
    publisher.publish(array)
    if watch is not None:
        watch.on_sent()


def status_prefix(node: Node) -> str:
    """What this node's statuses are named after: its fully qualified name without the leading
    slash (``publish_status``)."""
    return node.get_fully_qualified_name().lstrip("/")


_WATCHES: weakref.WeakKeyDictionary[Node, StatusNameWatch] = weakref.WeakKeyDictionary()
