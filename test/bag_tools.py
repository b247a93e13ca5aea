"""Bags of numbered references for the recorder's and the fault campaign's tests: message k on
``/wheel_reference`` is stamped k s and carries velocity k, so what a reader finds shows what was
kept."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

from stepclimb_ros.bags.recording import typestore

if TYPE_CHECKING:
    from pathlib import Path

    from stepclimb_ros.bags.recording import BagWriter


def write_numbered_references(bag: BagWriter, count: int, checkpoint_every: int = 0) -> list[float]:
    """``count`` references into ``bag`` (a checkpoint after each ``checkpoint_every``, 0: none);
    returns the velocities written."""
    types = typestore().types
    bag.add_topic("/wheel_reference", "sensor_msgs/msg/JointState")
    sent = []
    for k in range(count):
        bag.serialize_and_write(
            "/wheel_reference",
            1_000 + k,
            types["sensor_msgs/msg/JointState"](
                header=types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id=""
                ),
                name=["wheel_1"],
                position=np.zeros(0),
                velocity=np.array([float(k)]),
                effort=np.zeros(0),
            ),
        )
        sent.append(float(k))
        if checkpoint_every and k % checkpoint_every == checkpoint_every - 1:
            bag.checkpoint()
    return sent


def bag_velocities(path: Path) -> list[float]:
    """The first velocity of every message in the bag at ``path``, in order (rosbags)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        return [float(cast("Any", reader.deserialize(raw, c.msgtype)).velocity[0]) for c, _, raw in reader.messages()]
