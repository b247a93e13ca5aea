"""stepclimb-record: what the graph published is what the bag holds, read back by two independent
readers (rosbags; mcap with mcap-ros2-support), and a killed recorder loses at most a second."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, cast

import pytest
from bag_tools import bag_velocities, write_numbered_references
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from graph_tools import spin_until
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.graph
RECORD = [str(Path(sys.executable).parent / "stepclimb-record")]
TOPICS = ["joint_states", "wheel_reference", "cmd_vel", "/diagnostics"]
JOINTS = ["front_pitch", "front_roll", "rear_pitch", "rear_roll"]


class Publisher:
    """Known messages on the package's topics, from a node named like the one that publishes them
    on the robot; keeps what it sent and when."""

    def __init__(self) -> None:
        self.node = Node("joint_state_node")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.publishers = {
            "joint_states": self.node.create_publisher(JointState, "joint_states", 10),
            "wheel_reference": self.node.create_publisher(JointState, "wheel_reference", 10),
            "cmd_vel": self.node.create_publisher(Twist, "cmd_vel", 10),
            "/diagnostics": self.node.create_publisher(DiagnosticArray, "/diagnostics", 10),
        }
        self.sent: dict[str, list[tuple[int, object]]] = {topic: [] for topic in TOPICS}

    def message(self, topic: str, k: int):
        if topic == "cmd_vel":
            twist = Twist()
            twist.linear.x, twist.angular.z = 0.001 * k, -0.002 * k
            return twist
        if topic == "/diagnostics":
            array = DiagnosticArray(status=[DiagnosticStatus(name="test: sent", message=f"message {k}")])
            array.header.stamp.sec, array.header.stamp.nanosec = 1000 + k, k
            return array
        message = JointState(
            name=JOINTS, position=[0.01 * k, -0.01 * k, 0.5, -0.5], velocity=[float(k), 0.0, 1e-9 * k, -1.0]
        )
        message.header.stamp.sec, message.header.stamp.nanosec = 2000 + k, 7 * k
        message.header.frame_id = f"frame {k}"
        return message

    def wait_for_recorder(self) -> None:
        spin_until(
            self.executor,
            lambda: all(p.get_subscription_count() > 0 for p in self.publishers.values()),
            20.0,
            "the recorder subscribed to every topic",
        )
        end = time.monotonic() + 0.5  # the new subscriptions' matching on both sides
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def publish(self, count: int, rate: float = 200.0, stop_after: float | None = None) -> None:
        start = time.monotonic()
        for k in range(count):
            for topic in TOPICS:
                if topic == "/diagnostics" and k % 10:
                    continue
                message = self.message(topic, k)
                self.sent[topic].append((time.time_ns(), message))
                self.publishers[topic].publish(message)
            self.executor.spin_once(timeout_sec=0.0)
            time.sleep(max(0.0, start + (k + 1) / rate - time.monotonic()))
            if stop_after is not None and time.monotonic() - start > stop_after:
                return

    def destroy(self) -> None:
        self.node.destroy_node()


def _fields(message) -> object:
    """A message as plain data, comparable across rclpy, rosbags and mcap-ros2 objects."""
    import dataclasses

    if hasattr(message, "get_fields_and_field_types"):  # rclpy
        return {name: _fields(getattr(message, name)) for name in message.get_fields_and_field_types()}
    if dataclasses.is_dataclass(message):  # rosbags
        return {
            f.name: _fields(getattr(message, f.name))
            for f in dataclasses.fields(message)
            if f.name != "__msgtype__" and not f.name.isupper()
        }  # constants are fields there
    if hasattr(message, "__slots__") and not isinstance(message, (str, bytes)):  # mcap-ros2-support
        return {name: _fields(getattr(message, name)) for name in message.__slots__ if not name.isupper()}
    if hasattr(message, "tolist"):  # numpy arrays and scalars, array.array
        message = message.tolist()
    if isinstance(message, (list, tuple)):
        return [_fields(item) for item in message]
    if isinstance(message, float):
        return round(message, 12)
    if isinstance(message, bytes) and len(message) == 1:  # a byte field: rclpy bytes, the others int
        return message[0]
    return message


def _rosbags_messages(path: Path) -> dict[str, list[tuple[int, object]]]:
    from rosbags.highlevel import AnyReader

    found: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([path]) as reader:
        for connection, stamp, raw in reader.messages():
            found.setdefault(connection.topic, []).append((stamp, reader.deserialize(raw, connection.msgtype)))
    return found


def _mcap_messages(file: Path) -> dict[str, list[tuple[int, object]]]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    found: dict[str, list[tuple[int, object]]] = {}
    with file.open("rb") as stream:
        for _, channel, message, decoded in make_reader(
            stream, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            found.setdefault(channel.topic, []).append((message.log_time, decoded))
    return found


def _ours(topic: str, messages: list[tuple[int, Any]]) -> list[tuple[int, Any]]:
    """The recorder records its own status on /diagnostics too: the test's messages only."""
    if topic != "/diagnostics":
        return messages
    return [(t, m) for t, m in messages if m.status and m.status[0].name == "test: sent"]


def _compare(
    sent: dict[str, list[tuple[int, object]]], found: dict[str, list[tuple[int, object]]], reader: str
) -> None:
    for topic in TOPICS:
        got = _ours(topic, found.get("/" + topic.lstrip("/"), []))  # the bag holds resolved names
        assert len(got) == len(sent[topic]), (
            f"{reader}: {topic}: {len(got)} messages in the bag, {len(sent[topic])} published"
        )
        for (published_ns, expected), (stamp, actual) in zip(sent[topic], got):
            assert _fields(actual) == _fields(expected), f"{reader}: {topic}: {actual} != {expected}"
            assert published_ns <= stamp <= published_ns + 1_000_000_000, (
                f"{reader}: {topic}: receive stamp {stamp} for a message published at {published_ns}"
            )


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_every_published_message_is_in_the_bag_as_sent(ros, tmp_path, storage) -> None:
    bag = tmp_path / "bag"
    recorder = subprocess.Popen(
        [*RECORD, str(bag), "--storage", storage, "--topics", *TOPICS],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    publisher = Publisher()
    try:
        publisher.wait_for_recorder()
        publisher.publish(300)
        time.sleep(0.5)
        recorder.send_signal(signal.SIGINT)
        _, err = recorder.communicate(timeout=30)
        assert recorder.returncode == 0, err
    finally:
        if recorder.poll() is None:
            recorder.kill()
        publisher.destroy()
    assert (bag / "metadata.yaml").is_file()
    found = _rosbags_messages(bag)
    _compare(publisher.sent, found, "rosbags")
    if storage == "mcap":
        _compare(publisher.sent, _mcap_messages(bag / "bag.mcap"), "mcap-ros2-support")
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability, QosReliability

    with AnyReader([bag]) as reader:
        qos = {c.topic: cast("Any", c.ext).offered_qos_profiles for c in reader.connections}  # rosbag2's
    # What discovery tells of a publisher (DDS does not carry history and depth; ros2 bag records the same).
    offered = qos["/joint_states"][0]
    assert offered.reliability is QosReliability.RELIABLE and offered.durability is QosDurability.VOLATILE


def test_a_killed_recorder_loses_at_most_the_last_second_and_its_bag_is_recovered(ros, tmp_path) -> None:
    bag = tmp_path / "killed"
    recorder = subprocess.Popen(
        [*RECORD, str(bag), "--topics", *TOPICS], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    publisher = Publisher()
    try:
        publisher.wait_for_recorder()
        publisher.publish(10_000, rate=100.0, stop_after=3.5)
        killed_at = time.time_ns()
        recorder.kill()
        recorder.wait(timeout=10)
    finally:
        publisher.destroy()
    sent = publisher.sent["joint_states"]
    before_kill = [
        m for t, m in sent if t <= killed_at - 1_000_000_000 - 200_000_000
    ]  # a second, and the checkpoint's own time
    # Read as it was left, with no footer: the mcap stream reader.
    from mcap.exceptions import EndOfFile
    from mcap.stream_reader import StreamReader

    with (bag / "killed.mcap").open("rb") as stream:
        raw = []
        try:
            for record in StreamReader(stream).records:
                if type(record).__name__ == "Message":
                    raw.append(record)
        except EndOfFile:  # a killed recorder leaves no footer: the stream ends inside a record
            pass
    assert len(raw) > 0
    completed = subprocess.run([*RECORD, "--reindex", str(bag)], capture_output=True, text=True, timeout=60)
    assert completed.returncode == 0, completed.stderr
    assert "recovered" in completed.stdout
    found = _rosbags_messages(bag)["/joint_states"]
    assert len(found) >= len(before_kill), (
        f"{len(found)} joint_states recovered, {len(before_kill)} were published more than 1.2 s before the kill"
    )
    assert [_fields(m) for _, m in found] == [_fields(m) for _, m in sent[: len(found)]]
    print(f"\nSIGKILL after {len(sent)} joint_states at 100 Hz: {len(found)} recovered ({len(sent) - len(found)} lost)")


def test_an_existing_directory_is_refused_in_one_line(tmp_path) -> None:
    completed = subprocess.run([*RECORD, str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert completed.returncode == 2
    assert (
        completed.stderr.strip()
        == f"stepclimb-record: error: {tmp_path} exists already; a bag is written into a new directory"
    )
    closed = subprocess.run([*RECORD, "--reindex", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert closed.returncode == 2 and "no .mcap or .db3" in closed.stderr


def test_a_full_disk_stops_the_recording_with_an_error_and_the_node_runs_on(ros, tmp_path, monkeypatch) -> None:
    from stepclimb_ros.bags.recording import BagWriter
    from stepclimb_ros.nodes.recorder_node import RecorderNode

    bag = BagWriter(tmp_path / "full")
    recorder = RecorderNode(bag, ["joint_states", "/diagnostics"])
    publisher = Publisher()
    publisher.executor.add_node(recorder)
    diagnostics: list[DiagnosticArray] = []
    publisher.node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 100)

    def no_space(*_: object) -> None:
        raise OSError(28, "No space left on device")

    try:
        spin_until(
            publisher.executor,
            lambda: "/joint_states" in recorder.recording,
            10.0,
            "the recorder subscribed",
            every=lambda: publisher.publishers["joint_states"].publish(publisher.message("joint_states", 0)),
        )
        monkeypatch.setattr(bag, "write", no_space)

        def reported() -> bool:
            found = [s for a in diagnostics for s in a.status if s.name == "stepclimb_recorder: bag"]
            return (
                bool(found)
                and found[-1].level == DiagnosticStatus.ERROR
                and "No space left on device" in found[-1].message
            )

        spin_until(
            publisher.executor,
            reported,
            5.0,
            "ERROR on diagnostics",
            every=lambda: publisher.publishers["joint_states"].publish(publisher.message("joint_states", 1)),
        )
        assert recorder.failure.startswith(f"writing {tmp_path / 'full'} failed, recording stopped")
    finally:
        publisher.executor.remove_node(recorder)
        recorder.destroy_node()
        publisher.destroy()
        monkeypatch.undo()
        bag.shutdown()


def test_an_unclosed_sqlite3_bag_is_recovered_up_to_its_last_checkpoint(tmp_path) -> None:
    """The storage file as a killed recorder leaves it: committed once, never closed."""
    import shutil

    from stepclimb_ros.bags.recording import BagWriter, reindex

    with BagWriter(tmp_path / "open", "sqlite3") as bag:
        write_numbered_references(bag, 20)
        bag.checkpoint()
        (tmp_path / "killed").mkdir()
        shutil.copy(tmp_path / "open" / "open.db3", tmp_path / "killed" / "killed.db3")
    result = reindex(tmp_path / "killed")
    assert result.messages == {"/wheel_reference": 20}
    assert bag_velocities(tmp_path / "killed") == [float(k) for k in range(20)]
