"""Benchmark: joint_states -> wheel_reference latency through reference_node, beside a bare rclpy
relay of the same message type on the same transport, in this process (shared memory, localhost).

Each sample publishes one joint_states with a front_pitch rate of its own and waits for the
wheel_reference computed from it (matched by the omega it must give), then waits a random 0-10 ms
so the samples do not lock onto the node's 100 Hz timer. The relay sample is the same round
through a node that republishes what it receives. Prints median and p99 (ms) and the ratio, and
merges them into bench/results.json as ``{"name", "value", "unit", "baseline", "ratio"}``.
It asserts nothing: these machines are shared and noisy.

    make bench            # or: .venv/bin/python bench/bench_latency.py
"""

from __future__ import annotations

import os
import random
import statistics
import threading
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "SHM")

import rclpy
from geometry_msgs.msg import Twist
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from results import entry, record  # bench/ is on sys.path when run as a script
from sensor_msgs.msg import JointState

from stepclimb_ros.core.kinematics import BodyTwist
from stepclimb_ros.core.reference import ReferenceGenerator
from stepclimb_ros.core.vehicle import load_vehicle
from stepclimb_ros.nodes.reference_node import ReferenceNode

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = 300
V0 = 0.2
JOINTS = ["front_pitch", "front_roll", "rear_pitch", "rear_roll"]
ANGLES = [0.2, 0.0, 0.1, 0.0]


class Relay(Node):
    def __init__(self) -> None:
        super().__init__("bench_relay")
        self.out = self.create_publisher(JointState, "relay_out", 10)
        self.create_subscription(JointState, "relay_in", self.out.publish, 10)


class Probe(Node):
    def __init__(self) -> None:
        super().__init__("joint_state_node")  # the expected publisher of joint_states
        self.cmd = self.create_publisher(Twist, "cmd_vel", 10)
        self.joints = self.create_publisher(JointState, "joint_states", 10)
        self.relay_in = self.create_publisher(JointState, "relay_in", 10)
        self.wanted: tuple[str, float] | None = None
        self.arrived = threading.Event()
        self.create_subscription(JointState, "wheel_reference", lambda m: self._check("reference", m.velocity[4] if len(m.velocity) > 4 else None), 100)
        self.create_subscription(JointState, "relay_out", lambda m: self._check("relay", m.velocity[0]), 100)

    def _check(self, kind: str, value: float | None) -> None:
        wanted = self.wanted
        if wanted is not None and wanted[0] == kind and value is not None and abs(value - wanted[1]) < 1e-9:
            self.arrived.set()


def _spin(executor: SingleThreadedExecutor, stop: threading.Event) -> None:
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.01)


def _round(probe: Probe, kind: str, expected: float, send) -> float:  # type: ignore[no-untyped-def]
    probe.arrived.clear()
    probe.wanted = (kind, expected)
    start = time.perf_counter()
    send()
    if not probe.arrived.wait(1.0):
        return float("nan")
    return 1e3 * (time.perf_counter() - start)


def main() -> None:
    rclpy.init()
    vehicle = load_vehicle(ROOT / "config" / "stepclimb.yaml")
    generator = ReferenceGenerator(vehicle)
    nodes = [ReferenceNode(parameter_overrides=[Parameter("max_linear_acceleration", value=50.0)]), Relay(), Probe()]
    probe = nodes[2]
    assert isinstance(probe, Probe)
    stop = threading.Event()
    executors = []
    for node in nodes:
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executors.append(executor)
    threads = [threading.Thread(target=_spin, args=(e, stop), daemon=True) for e in executors]
    for thread in threads:
        thread.start()
    try:
        twist = Twist()
        twist.linear.x = V0
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:  # discovery, and the command ramped to V0
            probe.cmd.publish(twist)
            probe.joints.publish(JointState(name=JOINTS, position=ANGLES, velocity=[0.0] * 4))
            time.sleep(0.02)
        reference, relay = [], []
        for k in range(SAMPLES):
            probe.cmd.publish(twist)
            rates = [0.1 + 0.001 * (k % 500), 0.0, 0.0, 0.0]
            expected = float(generator.compute(BodyTwist(V0), ANGLES, rates).omega[4])
            reference.append(_round(probe, "reference", expected, lambda r=rates: probe.joints.publish(JointState(name=JOINTS, position=ANGLES, velocity=r))))
            time.sleep(random.uniform(0.0, 0.01))
            marker = 1.0 + 0.001 * k
            relay.append(_round(probe, "relay", marker, lambda m=marker: probe.relay_in.publish(JointState(name=["x"], velocity=[m]))))
            time.sleep(random.uniform(0.0, 0.01))
    finally:
        stop.set()
        for thread in threads:
            thread.join(timeout=2.0)
        for executor in executors:
            executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown()
    report(reference, relay)


def _stats(values: list[float]) -> tuple[float, float, int]:
    good = sorted(v for v in values if v == v)
    return statistics.median(good), good[int(0.99 * (len(good) - 1))], len(values) - len(good)


def report(reference: list[float], relay: list[float]) -> None:
    ref_median, ref_p99, ref_lost = _stats(reference)
    relay_median, relay_p99, relay_lost = _stats(relay)
    print(f"latency, {SAMPLES} samples, one process, shared memory (ms)")
    print(f"  joint_states -> wheel_reference (reference_node)  median {ref_median:6.3f}  p99 {ref_p99:6.3f}  lost {ref_lost}")
    print(f"  bare rclpy relay, same message and transport       median {relay_median:6.3f}  p99 {relay_p99:6.3f}  lost {relay_lost}")
    print(f"  ratio (median): {ref_median / relay_median:.2f}   target: at most 1.5")
    record([
        entry("latency_joint_states_to_wheel_reference_median", ref_median, "ms", relay_median),
        entry("latency_joint_states_to_wheel_reference_p99", ref_p99, "ms", relay_p99),
    ])


if __name__ == "__main__":
    main()
