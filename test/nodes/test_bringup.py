"""stepclimb-bringup as a user starts it: a subprocess, talked to over DDS from this process."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest
from geometry_msgs.msg import Twist
from graph_tools import call_service, spin_until, stop_and_expect_zero
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from stepclimb_ros.core.kinematics import BodyTwist
from stepclimb_ros.core.reference import Mode, ReferenceGenerator

pytestmark = pytest.mark.graph
JOINTS = ["front_pitch", "front_roll", "rear_pitch", "rear_roll"]
STATE = ([0.30, 0.05, -0.10, 0.0], [0.6, 0.0, -0.1, 0.0])


def _start(params_path, *extra: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "stepclimb_ros.tools.bringup", "--params", str(params_path), *extra]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_cmd_vel_in_wheel_reference_out_timeout_and_signal(ros, params_path, vehicle, signum) -> None:
    # This test is reference_node's joint-state source: named so, or the node holds every reference at zero.
    process = _start(
        params_path,
        "--only",
        "reference_node",
        "--ros-args",
        "-p",
        "max_linear_acceleration:=20.0",
        "-p",
        "reference_node:joint_state_source:=bringup_test",
    )
    node = Node("bringup_test")
    cmd = node.create_publisher(Twist, "cmd_vel", 10)
    joints = node.create_publisher(JointState, "joint_states", 10)
    references: list[JointState] = []
    node.create_subscription(JointState, "wheel_reference", references.append, 100)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    expected = list(ReferenceGenerator(vehicle).compute(BodyTwist(0.2), *STATE, Mode.CONFIGURATION).omega)
    sending = {"cmd": True}

    def publish() -> None:
        if sending["cmd"]:
            twist = Twist()
            twist.linear.x = 0.2
            cmd.publish(twist)
        joints.publish(JointState(name=JOINTS, position=STATE[0], velocity=STATE[1]))

    def latest() -> list[float]:
        return list(references[-1].velocity) if references else []

    def matches() -> bool:
        return len(latest()) == 7 and all(abs(a - e) < 1e-6 for a, e in zip(latest(), expected))

    try:
        spin_until(executor, matches, 20.0, f"wheel_reference {expected} from the bringup process", every=publish)
        sending["cmd"] = False
        took = spin_until(
            executor,
            lambda: latest() and not any(latest()),
            5.0,
            "zero references after cmd_vel_timeout",
            every=publish,
        )
        assert took >= 0.4
        sending["cmd"] = True
        spin_until(executor, matches, 5.0, "moving again", every=publish)
        stop_and_expect_zero(process, signum, executor, references, every=publish)
    finally:
        process.kill()
        process.communicate()
        executor.shutdown()
        node.destroy_node()


def test_bad_params_file_is_one_clear_line(tmp_path) -> None:
    broken = tmp_path / "broken.yaml"
    broken.write_text("/**:\n  ros__parameters:\n    vehicle:\n      wheel_radius: -1.0\n")
    process = _start(broken, "--only", "reference_node")
    out, err = process.communicate(timeout=30)
    assert process.returncode == 2
    assert "vehicle.wheel_radius" in err and "-1.0" in err
    assert "Traceback" not in err


def test_sim_options_need_sim(params_path) -> None:
    process = _start(params_path, "--step-height", "0.05", "--profile", "nominal")
    out, err = process.communicate(timeout=30)
    assert process.returncode == 2 and "--step-height, --profile only apply with --sim" in err


def test_an_unknown_profile_exits_2_naming_the_profiles(params_path) -> None:
    process = _start(params_path, "--sim", "--profile", "moon")
    out, err = process.communicate(timeout=60)
    assert process.returncode == 2 and "profile 'moon': expected one of ['nominal'" in err and "Traceback" not in err


def test_help_and_an_override_no_node_declares(params_path) -> None:
    """--help names today's executors and no reST markup; ``-p reference_node.mode:=fixed`` (the
    node's parameter is ``mode``) exits 2, naming it and the NODE:NAME form that works."""
    completed = subprocess.run(
        [sys.executable, "-m", "stepclimb_ros.tools.bringup", "--help"], capture_output=True, text=True, timeout=60
    )
    assert completed.returncode == 0
    assert (
        "multi-threaded" not in completed.stdout
        and "``" not in completed.stdout
        and "reference_node:mode:=fixed" in completed.stdout
    )
    process = _start(params_path, "--only", "reference_node", "--ros-args", "-p", "reference_node.mode:=fixed")
    _, err = process.communicate(timeout=60)
    assert process.returncode == 2, err
    assert (
        "stepclimb-bringup: error: parameter override ['reference_node.mode'] is declared by no node here "
        "(['reference_node'])" in err
    )
    assert "-p reference_node:mode:=..." in err


def test_a_command_line_override_for_all_nodes_wins_over_the_package_params_file(ros, params_path) -> None:
    """``-p mode:=fixed`` once lost to the params file's ``reference_node: mode: configuration``
    (rcl ranks a node's section above a ``-p`` for every node), and so did this module's
    ``-p max_linear_acceleration:=20.0``."""
    from rcl_interfaces.srv import GetParameters

    process = _start(
        params_path,
        "--only",
        "reference_node",
        "--ros-args",
        "-p",
        "mode:=fixed",
        "-p",
        "max_linear_acceleration:=20.0",
    )
    node = Node("override_probe")
    client = node.create_client(GetParameters, "/reference_node/get_parameters")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        spin_until(executor, client.service_is_ready, 20.0, "reference_node's parameter service")
        answer = call_service(
            executor, client, GetParameters.Request(names=["mode", "max_linear_acceleration"]), 5.0, "the parameters"
        )
        mode, acceleration = answer.values
        assert (mode.string_value, acceleration.double_value) == ("fixed", 20.0)
    finally:
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=20)
        executor.shutdown()
        node.destroy_node()
