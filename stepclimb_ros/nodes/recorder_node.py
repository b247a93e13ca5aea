"""``stepclimb_recorder``: the package's topics into a rosbag2 bag (``stepclimb-record``,
``stepclimb-bringup --record``), for robots and machines without the rosbag2 CLI.

Each topic is subscribed once a publisher for it appears (the graph is looked at every 0.25 s,
as ``ros2 bag record`` does), with the type that publisher offers and a QoS that matches every
publisher (reliable only if all are, transient-local only if all are), and its messages are
taken raw: the CDR bytes go into the bag unchanged, stamped with this node's clock when they
arrive. The publishers' offered QoS goes into the bag's metadata. The bag is made durable once a
second (:meth:`BagWriter.checkpoint`). The counts per topic are on ``/diagnostics``.
"""

from __future__ import annotations

import importlib
import time
from typing import TYPE_CHECKING, Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from stepclimb_ros.bags.recording import CHECKPOINT_PERIOD
from stepclimb_ros.nodes.diagnostics import create_diagnostics_publisher, publish_status

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from stepclimb_ros.bags.recording import BagWriter

DEFAULT_TOPICS = (
    "cmd_vel",
    "joint_states",
    "wheel_reference",
    "wheel_states",
    "imu",
    "odom",
    "/diagnostics",
    "ground_truth/wheels",
    "ground_truth/odometry",
)
"""Every topic of the package, ``cmd_vel`` and, from a simulated run, the ground truth."""
DRAIN = 0.3
"""s the recorder keeps taking messages at shutdown, after the other nodes sent their zeros."""
DEPTH = 1000
"""Messages a subscription may queue while the recorder is busy (10 s of joint_states)."""


def _duration(value: Any) -> QosTime:
    nanoseconds = int(value.nanoseconds)
    return QosTime(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)


def bag_qos(profile: QoSProfile) -> Qos:
    """A publisher's offered QoS as rosbags writes it into the metadata."""
    return Qos(
        history=QosHistory[profile.history.name],
        depth=int(profile.depth),
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=_duration(profile.deadline),
        lifespan=_duration(profile.lifespan),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=_duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def subscription_qos(offered: Sequence[QoSProfile]) -> QoSProfile:
    """A QoS every offered profile matches, keeping what they all give."""
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def message_class(msgtype: str) -> Any:
    """``sensor_msgs/msg/JointState`` -> the rclpy message class."""
    package, _, name = msgtype.rpartition("/")
    return getattr(importlib.import_module(package.replace("/", ".")), name)


class RecorderNode(Node):
    SPINS_AT_SHUTDOWN = True
    """Its :meth:`shutdown` spins its executor to take the zeros of the nodes stopped before it:
    that executor must be its own (:func:`stepclimb_ros.nodes.process.run_nodes`)."""

    def __init__(self, bag: BagWriter, topics: Sequence[str] = DEFAULT_TOPICS, **kwargs: Any) -> None:
        super().__init__("stepclimb_recorder", **kwargs)
        self.bag = bag
        self.pending = {self.resolve_topic_name(topic) for topic in topics}
        """Resolved topics with no publisher seen yet."""
        self.recording: dict[str, str] = {}
        """Resolved topic -> message type, for every topic subscribed to."""
        self.failure = ""
        """Why the bag can no longer be written (a full disk, say): recording has stopped."""
        self.diagnostics_publisher = create_diagnostics_publisher(self)
        self.create_timer(0.25, self._discover)
        self.create_timer(CHECKPOINT_PERIOD, self._checkpoint)
        self._discover()

    def _discover(self) -> None:
        for topic in sorted(self.pending):
            offered = self.get_publishers_info_by_topic(topic)
            if not offered:
                continue
            types = sorted({info.topic_type for info in offered})
            if len(types) > 1:
                self.get_logger().warn(
                    f"{topic} has publishers of several types {types}: recording {types[0]}", once=True
                )
            msgtype = types[0]
            profiles = [info.qos_profile for info in offered if info.topic_type == msgtype]
            self.bag.add_topic(topic, msgtype, [bag_qos(p) for p in profiles])
            self.create_subscription(
                message_class(msgtype), topic, self._writer_for(topic), subscription_qos(profiles), raw=True
            )
            self.pending.discard(topic)
            self.recording[topic] = msgtype
            self.get_logger().info(f"recording {topic} ({msgtype})")

    def _writer_for(self, topic: str) -> Callable[[bytes], None]:
        def write(data: bytes) -> None:
            if self.failure:
                return
            try:
                self.bag.write(topic, self.get_clock().now().nanoseconds, data)
            except OSError as exc:
                self._fail(exc)

        return write

    def _fail(self, exc: OSError) -> None:
        """The bag cannot be written: stop recording, say so, keep what is on the disk."""
        self.failure = f"writing {self.bag.path} failed, recording stopped: {exc}"
        self.get_logger().error(self.failure)

    def _checkpoint(self) -> None:
        if not self.failure:
            try:
                self.bag.checkpoint()
            except OSError as exc:
                self._fail(exc)
        counts = {topic: str(self.bag.counts.get(topic, 0)) for topic in self.recording}
        waiting = {topic: "no publisher yet" for topic in self.pending}
        message = self.failure or f"recording {len(self.recording)} topics into {self.bag.path}" + (
            f", waiting for {sorted(self.pending)}" if self.pending else ""
        )
        publish_status(
            self,
            self.diagnostics_publisher,
            "error" if self.failure else "ok",
            "bag",
            message,
            str(self.bag.path),
            {**counts, **waiting},
        )

    def shutdown(self) -> None:
        """Take what the nodes shut down before this one sent on their way out (their zero
        references and torques), then make the bag durable; the caller closes it."""
        executor = self.executor
        if executor is not None:
            end = time.monotonic() + DRAIN
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.02)
        if not self.failure:
            self.bag.checkpoint()
