"""stepclimb-bringup --sim: the whole graph against the simulated vehicle, driven by cmd_vel."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from graph_tools import spin_until, statuses, stop_and_expect_zero, value
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.nodes.joint_sources import make_source

pytestmark = pytest.mark.graph
V0 = 0.2


def test_sim_source_needs_the_simulation_in_process() -> None:
    """Without the simulation's source handed to it, source sim says how to get one."""
    with pytest.raises(StepclimbError, match="stepclimb-bringup --sim"):
        make_source("sim", interface="virtual", channel="x", bitrate=0, dbc=None)


def test_cmd_vel_drives_the_simulated_vehicle_and_sigint_stops_it(ros, params_path, vehicle, tmp_path) -> None:
    """With the simulator's IMU on (``imu_rate``, the package's default), and --record:
    joint_state_node takes the back's attitude from ``imu`` and publishes ``odom``; the bag holds
    every topic, the ground truth and the shutdown's zeros."""
    bag = tmp_path / "run"
    params = params_path
    assert "      imu_rate: 100.0" in params.read_text()
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "stepclimb_ros.tools.bringup",
            "--params",
            str(params),
            "--sim",
            "--step-height",
            "0",
            "--record",
            str(bag),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    node = Node("sim_teleop")
    cmd = node.create_publisher(Twist, "cmd_vel", 10)
    latest: dict[str, JointState] = {}
    diagnostics: list[DiagnosticArray] = []
    references: list[JointState] = []
    node.create_subscription(JointState, "wheel_states", lambda m: latest.__setitem__("wheels", m), 10)
    node.create_subscription(JointState, "joint_states", lambda m: latest.__setitem__("joints", m), 10)
    node.create_subscription(JointState, "wheel_reference", references.append, 100)
    node.create_subscription(DiagnosticArray, "diagnostics", diagnostics.append, 10)
    node.create_subscription(Odometry, "odom", lambda m: latest.__setitem__("odom", m), 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    target = V0 / vehicle.wheel_radius
    forward = [w.name for w in vehicle.wheels if w.drive_direction[0] > 0.5]

    def drive() -> None:
        twist = Twist()
        twist.linear.x = V0
        cmd.publish(twist)

    def at_speed() -> bool:
        wheels = latest.get("wheels")
        if wheels is None:
            return False
        speeds = dict(zip(wheels.name, wheels.velocity))
        return all(abs(speeds[name] - target) < 0.1 * target for name in forward)

    try:
        spin_until(
            executor, at_speed, 30.0, f"every forward wheel within 10 % of {target:.2f} rad/s", every=drive, period=0.05
        )
        joints = latest["joints"]
        assert set(joints.name) == set(vehicle.joint_names)  # joint_state_node's sim source is live
        assert all(abs(a) < 0.05 for a in joints.position)  # flat floor: links level
        spin_until(
            executor,
            lambda: bool(statuses(diagnostics, "wheel_driver_node: wheels")),
            3.0,
            "wheel driver diagnostics",
            every=drive,
            period=0.05,
        )
        # odom at the commanded speed (within 10 %), the back's joints from the simulated IMU.
        spin_until(
            executor,
            lambda: "odom" in latest and abs(latest["odom"].twist.twist.linear.x - V0) < 0.1 * V0,
            5.0,
            "odom at V0",
            every=drive,
            period=0.05,
        )
        spin_until(
            executor,
            lambda: any(value(s, "imu").startswith("ok") for s in statuses(diagnostics, "joint_state_node: joints")),
            5.0,
            "joint_state_node's imu ok",
            every=drive,
            period=0.05,
        )

        # The recorder subscribes to a topic once it sees its publisher (every 0.25 s of simulated
        # time): drive until it takes cmd_vel, then a little more, so the bag holds some.
        def recording() -> bool:
            return any(
                info.node_name == "stepclimb_recorder" for info in node.get_subscriptions_info_by_topic("/cmd_vel")
            )

        spin_until(executor, recording, 10.0, "the recorder subscribed to cmd_vel", every=drive, period=0.05)
        subscribed = len(references)
        spin_until(
            executor,
            lambda: len(references) >= subscribed + 20,
            10.0,
            "20 more references while driving",
            every=drive,
            period=0.05,
        )
        assert statuses(diagnostics, "wheel_driver_node: wheels")[-1].message.startswith("running")
        # The package's threads by name for top -H and /proc (stepclimb_ros.native_thread).
        if sys.platform.startswith("linux"):
            names = {(task / "comm").read_text().strip() for task in Path(f"/proc/{process.pid}/task").iterdir()}
            assert {"stepclimb-sim", "spin-nodes"} <= names, names  # every node in one executor (--threads one)
        stop_and_expect_zero(process, signal.SIGINT, executor, references)
    finally:
        process.kill()
        process.communicate()
        executor.shutdown()
        node.destroy_node()
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        last: Any = None
        for connection, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == "/wheel_reference"]
        ):
            last = reader.deserialize(raw, connection.msgtype)
    expected = {
        "/cmd_vel",
        "/joint_states",
        "/wheel_reference",
        "/wheel_states",
        "/diagnostics",
        "/ground_truth/wheels",
        "/ground_truth/odometry",
        "/imu",
        "/odom",
    }
    assert expected <= set(counts) and all(counts[t] > 0 for t in expected), counts
    assert last is not None and not any(last.velocity), "the bag does not end with the shutdown's zero references"
    analysed = subprocess.run(
        [sys.executable, "-m", "stepclimb_ros.tools.analyze", "--no-progress", str(bag)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert analysed.returncode == 0 and "climbing phase from the ground truth" in analysed.stdout, analysed.stderr
