"""A foreign ``wheel_reference`` publisher in its own process, steered on standard input.

    python test/reference_publisher.py          # then lines on stdin:
    on 3.8        publish 3.8 rad/s to every wheel at 50 Hz, stamped now
    on 3.8 unstamped   the same with zero stamps (a tool that leaves the header empty)
    off           publish nothing
    once NAME=V,NAME=V [age=S]   one message as given (a stamp S s old; negative: from the future)

Prints ``ready`` once its publisher exists. Used by the fault campaign to kill a node that feeds
the wheel driver, and to hold references back while the driver is frozen.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

import rclpy
from rclpy.duration import Duration
from sensor_msgs.msg import JointState

WHEELS = [f"wheel_{i}" for i in range(1, 8)]


def main() -> None:
    rclpy.init()
    node = rclpy.create_node(
        "reference_node"
    )  # the wheel driver's reference_source: it stands in for the reference node
    publisher = node.create_publisher(JointState, "wheel_reference", 10)
    state: dict[str, Any] = {"velocity": None, "stamped": True}

    def message(names: list[str], velocities: list[float], age: float = 0.0) -> JointState:
        out = JointState(name=names, velocity=velocities)
        if state["stamped"]:
            out.header.stamp = (node.get_clock().now() - Duration(nanoseconds=int(age * 1e9))).to_msg()
        return out

    def read_commands() -> None:
        for line in sys.stdin:
            words = line.split()
            if not words:
                continue
            if words[0] == "on":
                state["velocity"], state["stamped"] = float(words[1]), words[2:] != ["unstamped"]
            elif words[0] == "off":
                state["velocity"] = None
            elif words[0] == "once":
                pairs = [item.split("=") for item in words[1].split(",")]
                age = float(words[2].split("=")[1]) if len(words) > 2 else 0.0
                publisher.publish(message([n for n, _ in pairs], [float(v) for _, v in pairs], age))

    threading.Thread(target=read_commands, daemon=True).start()
    print("ready", flush=True)
    while True:
        velocity = state["velocity"]
        if velocity is not None:
            publisher.publish(message(WHEELS, [velocity] * len(WHEELS)))
        time.sleep(0.02)


if __name__ == "__main__":
    main()
