"""The simulator node's own work per step: the lockstep's stamps read from the serialized bytes,
and the ground truth computed only while something listens to it."""

from __future__ import annotations

import struct
import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState, PointCloud2

from stepclimb_ros.nodes import simulator_node
from stepclimb_ros.nodes.simulator_node import SimulatorNode, stamp_of_serialized
from stepclimb_ros.sim.session import SimulationSession

pytestmark = pytest.mark.graph
MATCH_TIMEOUT = 10.0
"""s of wall time for a new subscription to match the node's publisher (DDS discovery on this host)."""


def _message(sec: int, nanosec: int) -> JointState:
    message = JointState(name=[f"wheel_{i}" for i in range(1, 8)], velocity=[1.5] * 7, position=[0.25] * 7)
    message.header.stamp.sec, message.header.stamp.nanosec = sec, nanosec
    return message


@pytest.mark.parametrize(("sec", "nanosec"), [(0, 0), (3, 5_000_000), (86_400, 999_999_999), (-1, 0)])
def test_the_stamp_read_from_the_bytes_is_the_deserialized_one(sec, nanosec) -> None:
    data = serialize_message(_message(sec, nanosec))
    assert data[:2] == b"\x00\x01"  # plain CDR, little-endian: what rclpy and Fast DDS write
    assert stamp_of_serialized(data) == float(sec) + 1e-9 * float(nanosec)
    big_endian = b"\x00\x00" + data[2:4] + struct.pack(">iI", sec, nanosec) + data[12:]
    assert stamp_of_serialized(big_endian) == float(sec) + 1e-9 * float(nanosec)


def test_another_encapsulation_is_deserialized(monkeypatch) -> None:
    """Not plain CDR (XCDR2's ids, say): the stamp is not guessed from the bytes."""
    seen: list[bytes] = []

    def deserialize(data: bytes, kind: type) -> JointState:
        seen.append(data)
        return _message(7, 250_000_000)

    monkeypatch.setattr(simulator_node, "deserialize_message", deserialize)
    data = b"\x00\x07\x00\x00" + serialize_message(_message(1, 0))[4:]
    assert stamp_of_serialized(data) == 7.25 and seen == [data]


def test_ground_truth_is_worked_out_only_while_something_subscribes(ros, params_path) -> None:
    session = SimulationSession.from_params_file(params_path)
    node = SimulatorNode(session)
    listener = Node("truth_listener")
    executor = SingleThreadedExecutor()
    executor.add_node(listener)
    snapshots = 0
    ground_truth = session.ground_truth

    def counted():
        nonlocal snapshots
        snapshots += 1
        return ground_truth()

    session.ground_truth = counted  # type: ignore[method-assign]
    received: list[PointCloud2] = []
    try:
        step = 0

        def steps(count: int) -> None:
            nonlocal step
            for _ in range(count):
                step += 5  # one 5 ms clock period: ground truth is due every other one (100 Hz)
                node._on_step(step * 1e-3)

        steps(20)
        assert snapshots == 0, "ground truth worked out with nobody subscribed"
        listener.create_subscription(PointCloud2, "ground_truth/wheels", received.append, 10)
        deadline = time.monotonic() + MATCH_TIMEOUT
        while node.wheels.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                pytest.fail(f"ground_truth/wheels not matched in {MATCH_TIMEOUT} s")
            executor.spin_once(timeout_sec=0.05)
        steps(20)
        assert snapshots == 10, f"{snapshots} snapshots in 100 ms of simulated time at 100 Hz"
        deadline = time.monotonic() + MATCH_TIMEOUT
        while not received:
            if time.monotonic() > deadline:
                pytest.fail(f"no ground_truth/wheels in {MATCH_TIMEOUT} s")
            executor.spin_once(timeout_sec=0.05)
        assert received[0].width == len(session.vehicle.wheels)
    finally:
        executor.shutdown()
        listener.destroy_node()
        node.destroy_node()
        session.shutdown()


def test_a_second_clock_on_the_domain_is_an_error_naming_it(ros, params_path) -> None:
    """Two simulations on one ROS_DOMAIN_ID (measured: two bringups side by side ran 0.31x and
    0.12x real time, 9 and 6 waits late, every clock jumping): each simulator reports the other
    on /diagnostics as ERROR, logged once, and clears it when the other goes."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rosgraph_msgs.msg import Clock

    session = SimulationSession.from_params_file(params_path)
    node = SimulatorNode(session)
    second = Node("simulator", namespace="/other")  # a second bringup's simulator, say
    statuses: list[DiagnosticStatus] = []

    def collect(array: DiagnosticArray) -> None:
        statuses.extend(array.status)

    second.create_subscription(DiagnosticArray, "/diagnostics", collect, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(second)
    try:
        assert node.other_clocks() == ""
        publisher = second.create_publisher(Clock, "/clock", 10)
        deadline = time.monotonic() + MATCH_TIMEOUT
        while not node.other_clocks():
            if time.monotonic() > deadline:
                pytest.fail(f"the second /clock publisher not seen in {MATCH_TIMEOUT} s")
            executor.spin_once(timeout_sec=0.05)
        reason = node.other_clocks()
        domain = node.context.get_domain_id()
        assert f"1 other publisher(s) on ROS_DOMAIN_ID {domain}" in reason and "/other/simulator" in reason, reason
        deadline = time.monotonic() + MATCH_TIMEOUT
        while not any(s.level == DiagnosticStatus.ERROR and "other publisher" in s.message for s in statuses):
            if time.monotonic() > deadline:
                pytest.fail(f"no ERROR naming the second clock on /diagnostics in {MATCH_TIMEOUT} s: {statuses[-2:]}")
            node._publish_diagnostics()
            executor.spin_once(timeout_sec=0.05)
        second.destroy_publisher(publisher)
        deadline = time.monotonic() + MATCH_TIMEOUT
        while node.other_clocks():
            if time.monotonic() > deadline:
                pytest.fail(f"the second /clock publisher still counted {MATCH_TIMEOUT} s after it went")
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        second.destroy_node()
        node.destroy_node()
        session.shutdown()
