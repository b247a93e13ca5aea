"""Benchmark: latency through the real graph, beside a bare rclpy relay of the same messages on
the same transport (shared memory, localhost), in one process and in separate processes.

Paths, each sample matched by a value of its own, then a random 0-10 ms pause so the samples do
not lock onto a timer:

* ``joint_states -> wheel_reference``: a joint_states with a front_pitch rate of its own, until
  the wheel_reference computed from it (the omega it must give) comes back;
* ``cmd_vel -> wheel_reference``: a cmd_vel with a vx of its own, likewise;
* baseline for both, two hops like them: the same message through a node that republishes it;
* ``wheel_reference -> CAN``: a wheel_reference whose sign flips each sample, until the wheel
  driver's command frame for wheel_1 carries a torque of that sign (the driver runs at
  ``control_rate``, 200 Hz, against emulated drives on a python-can virtual bus in the driver's
  process); baseline: one hop to a node that only notes the arrival. Target: at most one driver
  period plus that hop.

Prints median and p99 (ms) and the ratios, and merges them into bench/results.json as
``{"name", "value", "unit", "baseline", "ratio"}``. It asserts nothing: these machines are shared
and noisy.

    make bench            # or: .venv/bin/python bench/bench_latency.py
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "SHM")

import can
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

if TYPE_CHECKING:
    from collections.abc import Callable

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = 300
V0 = 0.2
JOINTS = ["front_pitch", "front_roll", "rear_pitch", "rear_roll"]
ANGLES = [0.2, 0.0, 0.1, 0.0]
WHEELS = [f"wheel_{i}" for i in range(1, 8)]
DRIVER_PERIOD_MS = 5.0  # wheel_driver_node's control_rate, 200 Hz
FAST_RAMP = [Parameter("max_linear_acceleration", value=50.0)]  # no acceleration limit between samples


class Relay(Node):
    """The baseline of the reference paths: republishes what it receives (two hops, as through
    reference_node). :class:`Sink` is the one-hop baseline of the CAN path."""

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
        self.references = self.create_publisher(JointState, "bench_wheel_reference", 10)
        self.sink = self.create_publisher(JointState, "sink", 10)
        self.wanted: tuple[str, float] | None = None
        self.arrived = threading.Event()
        self.create_subscription(JointState, "wheel_reference", self._on_reference, 100)
        self.create_subscription(JointState, "relay_out", self._on_relay, 100)

    def _on_reference(self, message: JointState) -> None:
        self._check("reference", message.velocity[4] if len(message.velocity) > 4 else None)

    def _on_relay(self, message: JointState) -> None:
        self._check("relay", message.velocity[0])

    def _check(self, kind: str, value: float | None) -> None:
        wanted = self.wanted
        if wanted is not None and wanted[0] == kind and value is not None and abs(value - wanted[1]) < 1e-9:
            self.arrived.set()


class Sink(Node):
    def __init__(self, arrived: threading.Event) -> None:
        super().__init__("bench_sink")
        self.create_subscription(JointState, "sink", lambda m: arrived.set(), 10)


def _spin(executor: SingleThreadedExecutor, stop: threading.Event) -> None:
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.01)


def _round(arrived: threading.Event, send: Callable[..., object], setup: Callable[[], object] | None = None) -> float:
    arrived.clear()
    if setup is not None:
        setup()
    start = time.perf_counter()
    send()
    if not arrived.wait(1.0):
        return float("nan")
    return 1e3 * (time.perf_counter() - start)


class FrameWatch:
    """wheel_1's command frames on the driver's virtual bus: sets ``arrived`` at the first whose
    torque has the wanted sign."""

    def __init__(self, bus: can.BusABC, frame_id: int, decode: Callable[[int, bytes], Any]) -> None:
        self.bus, self.frame_id, self.decode = bus, frame_id, decode
        self.sign = 0.0
        self.arrived = threading.Event()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            message = self.bus.recv(timeout=0.05)
            if message is not None and message.arbitration_id == self.frame_id and self.sign:
                torque = self.decode(message.arbitration_id, bytes(message.data)).torque
                if torque * self.sign > 0:
                    self.arrived.set()

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)


def _start_processes() -> list[subprocess.Popen]:
    bin_dir = Path(sys.executable).parent
    return [
        subprocess.Popen(
            [str(bin_dir / "reference_node"), "--ros-args", "-p", "max_linear_acceleration:=50.0"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        ),
        subprocess.Popen([sys.executable, __file__, "--relay"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
    ]


def _spin_all(nodes: list[Node], stop: threading.Event) -> tuple[list[SingleThreadedExecutor], list[threading.Thread]]:
    executors = []
    for node in nodes:
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executors.append(executor)
    threads = [threading.Thread(target=_spin, args=(e, stop), daemon=True) for e in executors]
    for thread in threads:
        thread.start()
    return executors, threads


def _stop_all(
    stop: threading.Event, executors: list[SingleThreadedExecutor], threads: list[threading.Thread], nodes: list[Node]
) -> None:
    stop.set()
    for thread in threads:
        thread.join(timeout=2.0)
    for executor in executors:
        executor.shutdown()
    for node in nodes:
        node.destroy_node()


def measure_reference(separate: bool) -> dict[str, list[float]]:
    """joint_states and cmd_vel -> wheel_reference and the relay, with reference_node and the relay
    in this process or in their own."""
    from stepclimb_ros.nodes.reference_node import ReferenceNode

    generator = ReferenceGenerator(load_vehicle(ROOT / "config" / "stepclimb.yaml"))
    probe = Probe()
    nodes: list[Node] = [probe]
    processes = _start_processes() if separate else []
    if not separate:
        nodes += [ReferenceNode(parameter_overrides=FAST_RAMP), Relay()]
    stop = threading.Event()
    executors, threads = _spin_all(nodes, stop)
    samples: dict[str, list[float]] = {"joint": [], "cmd": [], "relay": []}

    def joints(rates: list[float]) -> None:
        probe.joints.publish(JointState(name=JOINTS, position=ANGLES, velocity=rates))

    def settle() -> None:  # joints at rest, and a pause for them to pass
        joints([0.0] * 4)
        time.sleep(0.002)

    try:
        twist = Twist()
        twist.linear.x = V0
        deadline = time.monotonic() + (6.0 if separate else 3.0)
        while time.monotonic() < deadline:  # discovery, and the command ramped to V0
            probe.cmd.publish(twist)
            joints([0.0] * 4)
            time.sleep(0.02)
        for k in range(SAMPLES):
            rates = [0.1 + 0.001 * (k % 500), 0.0, 0.0, 0.0]
            probe.wanted = ("reference", float(generator.compute(BodyTwist(V0), ANGLES, rates).omega[4]))
            samples["joint"].append(_round(probe.arrived, lambda r=rates: joints(r)))
            time.sleep(random.uniform(0.0, 0.01))
            vx = V0 + 0.0001 * (k % 50 + 1)
            command = Twist()
            command.linear.x = vx
            probe.wanted = ("reference", float(generator.compute(BodyTwist(vx), ANGLES, [0.0] * 4).omega[4]))
            samples["cmd"].append(
                _round(
                    probe.arrived,
                    lambda c=command: probe.cmd.publish(c),
                    setup=settle,
                )
            )
            probe.cmd.publish(twist)  # back to V0 (the command stays fresh); the pause lets its step pass
            time.sleep(random.uniform(0.002, 0.01))
            marker = 1.0 + 0.001 * k
            probe.wanted = ("relay", marker)
            samples["relay"].append(
                _round(probe.arrived, lambda m=marker: probe.relay_in.publish(JointState(name=["x"], velocity=[m])))
            )
            time.sleep(random.uniform(0.0, 0.01))
    finally:
        for process in processes:
            process.terminate()
            process.wait(timeout=10)
        _stop_all(stop, executors, threads, nodes)
    return samples


def measure_can() -> dict[str, list[float]]:
    """wheel_reference -> the command frame, and one hop, with the wheel driver in this process and
    emulated drives on its virtual bus (stepping every 2 ms: they stand for hardware)."""
    from stepclimb_ros.nodes.wheel_driver_node import WheelDriverNode
    from stepclimb_ros.sim.motor_emulator import EmulatedWheel, MotorDriverEmulator

    channel = f"bench-{uuid.uuid4().hex[:8]}"
    driver = WheelDriverNode(
        parameter_overrides=[
            Parameter("can_interface", value="virtual"),
            Parameter("can_channel", value=channel),
            Parameter("reference_source", value="joint_state_node"),
        ],  # the probe sends the references here
        cli_args=["--ros-args", "-r", "wheel_reference:=bench_wheel_reference"],
    )
    drive_bus = can.Bus(interface="virtual", channel=channel)
    watch_bus = can.Bus(interface="virtual", channel=channel)
    emulator = MotorDriverEmulator(
        drive_bus, driver.protocol, [EmulatedWheel(w) for w in WHEELS], watchdog=0.05, integrate_rotors=False
    )
    emulator.send_feedback_all()
    emulator.start(period=0.002)
    watch = FrameWatch(watch_bus, driver.protocol.command_ids["wheel_1"], driver.protocol.decode_command)
    sink_arrived = threading.Event()
    probe = Probe()
    nodes: list[Node] = [probe, driver, Sink(sink_arrived)]
    stop = threading.Event()
    executors, threads = _spin_all(nodes, stop)
    samples: dict[str, list[float]] = {"can": [], "hop": []}

    def reference(sign: float) -> None:
        message = JointState(name=WHEELS, velocity=[2.0 * sign] * len(WHEELS))
        message.header.stamp = probe.get_clock().now().to_msg()
        probe.references.publish(message)

    try:
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:  # discovery, the driver running
            reference(1.0)
            time.sleep(0.02)
        for k in range(SAMPLES):
            sign = -1.0 if k % 2 else 1.0
            watch.sign = sign
            samples["can"].append(_round(watch.arrived, lambda s=sign: reference(s)))
            time.sleep(random.uniform(0.0, 0.01))
            samples["hop"].append(_round(sink_arrived, lambda: probe.sink.publish(JointState(name=["x"]))))
            time.sleep(random.uniform(0.0, 0.01))
    finally:
        watch.stop()
        emulator.shutdown()
        _stop_all(stop, executors, threads, nodes)
        drive_bus.shutdown()
        watch_bus.shutdown()
    return samples


def _stats(values: list[float]) -> tuple[float, float, int]:
    good = sorted(v for v in values if v == v)
    return statistics.median(good), good[int(0.99 * (len(good) - 1))], len(values) - len(good)


def report(
    where: str, samples: dict[str, list[float]], can_samples: dict[str, list[float]] | None = None
) -> list[dict[str, object]]:
    figures = {name: _stats(values) for name, values in {**samples, **(can_samples or {})}.items()}
    print(f"latency, {SAMPLES} samples each, {where}, shared memory (ms)")
    labels = {
        "joint": "joint_states -> wheel_reference (reference_node)",
        "cmd": "cmd_vel -> wheel_reference (reference_node)",
        "relay": "baseline: bare rclpy relay, two hops",
        "can": "wheel_reference -> CAN command frame (driver)",
        "hop": "baseline: one hop to a subscriber",
    }
    for name, (median, p99, lost) in figures.items():
        print(f"  {labels[name]:50s} median {median:6.3f}  p99 {p99:6.3f}  lost {lost}")
    relay = figures["relay"][0]
    print(
        f"  ratios (median): joint_states {figures['joint'][0] / relay:.2f}, cmd_vel {figures['cmd'][0] / relay:.2f} "
        "(target at most 1.5)"
    )
    tag = "one_process" if where == "one process" else "separate_processes"
    out = []
    for name, path in (("joint", "joint_states_to_wheel_reference"), ("cmd", "cmd_vel_to_wheel_reference")):
        out.append(entry(f"latency_{path}_{tag}_median", figures[name][0], "ms", figures["relay"][0]))
        out.append(entry(f"latency_{path}_{tag}_p99", figures[name][1], "ms", figures["relay"][1]))
    if can_samples:
        hop = figures["hop"]
        print(
            f"  CAN: median {figures['can'][0]:.2f} ms against one driver period + one hop = "
            f"{DRIVER_PERIOD_MS + hop[0]:.2f} ms"
        )
        out.append(
            entry("latency_wheel_reference_to_can_frame_median", figures["can"][0], "ms", DRIVER_PERIOD_MS + hop[0])
        )
        out.append(
            entry("latency_wheel_reference_to_can_frame_p99", figures["can"][1], "ms", DRIVER_PERIOD_MS + hop[1])
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--relay", action="store_true", help="run only the relay node (the separate-process baseline)")
    args = parser.parse_args()
    rclpy.init()
    if args.relay:
        relay = Relay()
        try:
            rclpy.spin(relay)
        except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
            pass
        return
    try:
        entries = report("one process", measure_reference(separate=False), measure_can())
        entries += report("reference_node and the relay in their own processes", measure_reference(separate=True))
    finally:
        rclpy.shutdown()
    record(entries)


if __name__ == "__main__":
    main()
