"""The shipped sros2 policy against the running nodes: every topic each node publishes and
subscribes is in its profile, and nothing more (graph introspection, rclpy)."""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree

import pytest
from graph_tools import spin_until
from rclpy.executors import SingleThreadedExecutor

pytestmark = pytest.mark.graph


def _policy(params_path) -> dict[str, dict[str, dict[str, set[str]]]]:
    """enclave -> node -> {"publish", "subscribe"} -> absolute topic names (profiles are ns="/")."""
    tree = ElementTree.parse(params_path.parent / "sros2" / "stepclimb.policy.xml")
    assert tree.getroot().get("version") == "0.2.0"
    result: dict[str, dict[str, dict[str, set[str]]]] = {}
    for enclave in tree.getroot().iter("enclave"):
        nodes = result.setdefault(enclave.get("path", ""), {})
        for profile in enclave.iter("profile"):
            assert profile.get("ns") == "/"
            kinds = nodes.setdefault(profile.get("node", ""), {"publish": set(), "subscribe": set()})
            for topics in profile.findall("topics"):
                for kind in ("publish", "subscribe"):
                    if topics.get(kind) == "ALLOW":
                        kinds[kind] |= {"/" + (t.text or "").strip().lstrip("/") for t in topics.findall("topic")}
    return result


def test_the_policy_is_exactly_what_the_nodes_use(ros, params_path, tmp_path) -> None:
    from geometry_msgs.msg import Twist
    from rclpy.node import Node
    from rclpy.parameter import Parameter as RclpyParameter
    from sensor_msgs.msg import Imu

    from stepclimb_ros.bags.recording import BagWriter
    from stepclimb_ros.nodes.joint_state_node import JointStateNode
    from stepclimb_ros.nodes.recorder_node import RecorderNode
    from stepclimb_ros.nodes.reference_node import ReferenceNode
    from stepclimb_ros.nodes.wheel_driver_node import WheelDriverNode
    from stepclimb_ros.sim.sensors import SimJointSource

    policy = _policy(params_path)
    bag = BagWriter(tmp_path / "bag")
    # body_velocity odometry: reference_node subscribes odom only then, and the policy allows it.
    nodes = [
        ReferenceNode(parameter_overrides=[RclpyParameter("body_velocity", value="odometry")]),
        JointStateNode(source=SimJointSource(clock=lambda: 0.0)),
        WheelDriverNode(),
        RecorderNode(bag),
    ]
    probe = Node("policy_probe")
    probe.create_publisher(Twist, "cmd_vel", 10)  # the teleop: the recorder subscribes to what has a publisher
    probe.create_publisher(Imu, "imu", 10)  # an IMU driver, for the same reason
    executor = SingleThreadedExecutor()
    for node in [*nodes, probe]:
        executor.add_node(node)
    try:
        for node in nodes:
            name = node.get_name()

            def actual(node_name: str = name) -> dict[str, set[str]]:
                return {
                    "publish": {t for t, _ in probe.get_publisher_names_and_types_by_node(node_name, "/")},
                    "subscribe": {t for t, _ in probe.get_subscriber_names_and_types_by_node(node_name, "/")},
                }

            expected = policy[f"/stepclimb/{'recorder' if name == 'stepclimb_recorder' else name}"][name]
            spin_until(
                executor,
                lambda a=actual, e=expected: a() == e,
                10.0,
                f"{name}'s graph to equal its policy profile {expected}",
            )
            assert policy["/stepclimb/bringup"][name] == expected  # the bringup's enclave holds the same profile
        assert set(policy) == {
            "/stepclimb/reference_node",
            "/stepclimb/joint_state_node",
            "/stepclimb/wheel_driver_node",
            "/stepclimb/recorder",
            "/stepclimb/bringup",
        }
    finally:
        executor.shutdown()
        for node in [*nodes, probe]:
            shutdown = getattr(node, "shutdown", None)
            if shutdown:
                shutdown()
            node.destroy_node()
        bag.shutdown()
