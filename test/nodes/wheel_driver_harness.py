"""Runs wheel_driver_node's real main() in this process with emulated drivers on a virtual bus,
publishes references from a second context's node, and prints what the drivers saw at exit.

Used by test_wheel_driver_signals.py: the test sends SIGINT or SIGTERM to this process.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import can

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from stepclimb_ros.core.can_protocol import MotorProtocol, default_ids  # noqa: E402
from stepclimb_ros.nodes import wheel_driver_node  # noqa: E402
from stepclimb_ros.sim.motor_emulator import EmulatedWheel, MotorDriverEmulator  # noqa: E402

WHEELS = tuple(f"wheel_{i}" for i in range(1, 8))


def main() -> int:
    channel = sys.argv[1]
    protocol = MotorProtocol(REPO / "config" / "stepclimb.dbc", default_ids(WHEELS, 0x100), default_ids(WHEELS, 0x180))
    bus = can.Bus(interface="virtual", channel=channel)
    emulator = MotorDriverEmulator(
        bus, protocol, [EmulatedWheel(w) for w in WHEELS], watchdog=5.0
    )  # far longer than the wait below: only explicit zero frames can pass
    emulator.send_feedback_all()
    emulator.start(0.001)
    moving = threading.Event()

    def publish_references() -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        context = Context()
        rclpy.init(context=context)
        node = rclpy.create_node("reference_node", context=context)  # the driver's reference_source
        publisher = node.create_publisher(JointState, "wheel_reference", 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        while context.ok():
            publisher.publish(JointState(name=list(WHEELS), velocity=[3.8] * len(WHEELS)))
            if not moving.is_set() and all(w.velocity > 1.0 for w in emulator.wheels.values()):
                moving.set()
                print("moving", flush=True)
            time.sleep(0.02)

    threading.Thread(target=publish_references, daemon=True).start()
    status = wheel_driver_node.main(
        ["wheel_driver_node", "--ros-args", "-p", "can_interface:=virtual", "-p", f"can_channel:={channel}"]
    )
    deadline = time.monotonic() + 0.2
    while time.monotonic() < deadline and not all(not w.enabled and w.torque == 0.0 for w in emulator.wheels.values()):
        time.sleep(0.001)
    emulator.shutdown()
    print(json.dumps({
        "status": status,
        "moved": moving.is_set(),
        "torques": {w.name: w.torque for w in emulator.wheels.values()},
        "enabled": {w.name: w.enabled for w in emulator.wheels.values()},
    }), flush=True)  # fmt: skip
    bus.shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
