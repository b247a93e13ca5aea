"""Benchmark: wheel_driver_node's control loop for 7 wheels at 200 and 500 Hz.

Runs the real node against the motor-driver emulator on python-can's virtual bus (one process, so
the emulator's thread competes for the GIL: an upper bound on what the robot sees), with a
reference published at 50 Hz. Prints achieved rate, period jitter (p50, p99), CPU per cycle, the
settling time to omega_ref, and the CAN bus load the loop implies. Asserts nothing.

    .venv/bin/python bench/bench_wheel_driver.py
"""

from __future__ import annotations

import os
import statistics
import time
import uuid
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "SHM")
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

import can
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from results import entry, record  # bench/ is on sys.path when run as a script
from sensor_msgs.msg import JointState

from stepclimb_ros.core.can_protocol import MotorProtocol, default_ids
from stepclimb_ros.nodes.wheel_driver_node import WheelDriverNode
from stepclimb_ros.sim.motor_emulator import EmulatedWheel, MotorDriverEmulator

WHEELS = tuple(f"wheel_{i}" for i in range(1, 8))
DBC = Path(__file__).resolve().parents[1] / "config" / "stepclimb.dbc"
TARGET = 3.8
DURATION = 4.0


def frame_bits(dlc: int) -> tuple[int, int]:
    """Bits of a standard (11-bit id) CAN 2.0 data frame: without stuffing, and with worst-case stuffing."""
    base = 47 + 8 * dlc  # SOF..EOF and 3-bit interframe space
    stuffable = 34 + 8 * dlc
    return base, base + (stuffable - 1) // 4


def run(rate: float) -> None:
    channel = f"bench-{uuid.uuid4().hex[:6]}"
    protocol = MotorProtocol(DBC, default_ids(WHEELS, 0x100), default_ids(WHEELS, 0x180))
    bus = can.Bus(interface="virtual", channel=channel)
    emulator = MotorDriverEmulator(bus, protocol, [EmulatedWheel(w) for w in WHEELS], watchdog=0.2)
    emulator.send_feedback_all()
    emulator.start(0.001)
    rclpy.init()
    node = WheelDriverNode(
        parameter_overrides=[
            Parameter("can_interface", value="virtual"),
            Parameter("can_channel", value=channel),
            Parameter("control_rate", value=rate),
        ]
    )
    source = rclpy.create_node("reference_node")  # the driver's reference_source
    publisher = source.create_publisher(JointState, "wheel_reference", 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(source)
    start = time.monotonic()
    next_publish = start
    settled_at = None
    sent_before = 0
    while time.monotonic() - start < DURATION:
        now = time.monotonic()
        if now >= next_publish:
            publisher.publish(JointState(name=list(WHEELS), velocity=[TARGET] * len(WHEELS)))
            next_publish += 0.02
        executor.spin_once(timeout_sec=0.0005)
        if settled_at is None and all(abs(w.velocity - TARGET) <= 0.02 * TARGET for w in emulator.wheels.values()):
            settled_at = now - start
        if now - start < 1.0:
            node.core.counters.periods.clear()
            node.period_timer.cpu.clear()
            sent_before = node.link.frames_sent
            window_start = now
    periods = sorted(node.core.counters.periods)
    cpu = list(node.period_timer.cpu)
    window = time.monotonic() - window_start
    achieved = len(periods) / window
    commands_per_s = (node.link.frames_sent - sent_before) / window
    p50 = 1e3 * statistics.median(periods)
    p99 = 1e3 * periods[int(0.99 * (len(periods) - 1))]
    print(
        f"{rate:5.0f} Hz: achieved {achieved:6.1f} Hz, period p50 {p50:.3f} ms p99 {p99:.3f} ms, "
        f"CPU per cycle {1e6 * statistics.fmean(cpu):.0f} us (p99 {1e6 * sorted(cpu)[int(0.99 * (len(cpu) - 1))]:.0f} "
        "us), "
        f"settled to 2 % of omega_ref in {settled_at if settled_at is not None else float('nan'):.3f} s"
    )
    command_bits = frame_bits(protocol.command_dlc)
    feedback_bits = frame_bits(8)
    for bitrate in (500_000, 1_000_000):
        load = [rate * len(WHEELS) * (command_bits[k] + feedback_bits[k]) / bitrate for k in (0, 1)]
        print(
            f"        bus load at {bitrate // 1000} kbit/s: {100 * load[0]:.1f} % (worst-case stuffing "
            f"{100 * load[1]:.1f} %), "
            f"{rate * len(WHEELS) * 2:.0f} frames/s"
        )
    print(f"        command frames sent {commands_per_s:.0f}/s (expected {rate * len(WHEELS):.0f}/s)")
    nominal = 1e3 / rate
    record(
        [
            entry(f"wheel_driver_{rate:.0f}Hz achieved rate", achieved, "Hz", rate),
            entry(f"wheel_driver_{rate:.0f}Hz period p50", p50, "ms", nominal),
            entry(f"wheel_driver_{rate:.0f}Hz period p99 (jitter)", p99, "ms", nominal),
            entry(f"wheel_driver_{rate:.0f}Hz CPU per cycle", 1e6 * statistics.fmean(cpu), "us", 1e6 / rate),
            entry(
                f"wheel_driver_{rate:.0f}Hz CAN load at 1 Mbit/s",
                100 * rate * len(WHEELS) * (command_bits[1] + feedback_bits[1]) / 1_000_000,
                "%",
                100.0,
            ),
        ]
    )
    emulator.shutdown()
    executor.shutdown()
    node.destroy_node()
    source.destroy_node()
    rclpy.shutdown()
    bus.shutdown()


def main() -> None:
    print("wheel_driver_node control loop, 7 wheels, virtual bus + emulator in-process")
    for rate in (200.0, 500.0):
        run(rate)


if __name__ == "__main__":
    main()
