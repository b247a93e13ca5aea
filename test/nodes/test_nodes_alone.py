"""Each node runs alone from its console script, as `ros2 run stepclimb_ros <node>` starts it."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from graph_tools import signal_and_wait, spin_until
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

pytestmark = pytest.mark.graph


@pytest.mark.parametrize("name", ["joint_state_node", "reference_node", "wheel_driver_node"])
def test_node_starts_from_its_script_reports_and_stops_on_sigterm(ros, params_path, name) -> None:
    script = shutil.which(name, path=str(Path(sys.executable).parent))
    assert script, f"{name} is installed next to the interpreter"
    # On this machine there is no can0: the CAN nodes must keep running and say so, not crash. In a
    # namespace, diagnostics still go to /diagnostics, where the ROS tools listen.
    process = subprocess.Popen(
        [script, "--ros-args", "--params-file", str(params_path), "-r", "__ns:=/robot1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    listener = Node("diagnostics_listener")
    arrays: list[DiagnosticArray] = []
    listener.create_subscription(DiagnosticArray, "/diagnostics", arrays.append, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(listener)
    try:
        # Named after the namespace too (robot1/NAME: ...), so two robots on /diagnostics are told apart.
        spin_until(
            executor,
            lambda: any(s.name.startswith(f"robot1/{name}:") for a in arrays for s in a.status),
            20.0,
            f"diagnostics from robot1/{name}",
        )
        assert process.poll() is None, process.communicate()
        errors = signal_and_wait(process, signal.SIGTERM, executor)
        if name != "reference_node":  # both CAN nodes log the missing bus the same way
            assert "ERROR" in errors and "cannot open socketcan:can0" in errors, errors
    finally:
        process.kill()
        process.communicate()
        executor.shutdown()
        listener.destroy_node()


@pytest.mark.parametrize("name", ["joint_state_node", "reference_node", "wheel_driver_node"])
def test_help_prints_usage_and_starts_nothing(name) -> None:
    script = shutil.which(name, path=str(Path(sys.executable).parent))
    completed = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=30)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.startswith(f"usage: {name} [--ros-args") and "config/stepclimb.yaml" in completed.stdout
    assert "[INFO]" not in completed.stderr  # no node was built


def test_an_override_no_node_declares_is_refused(params_path) -> None:
    """``-p reference_node.mode:=fixed`` names no parameter (the node's is ``mode``); rclpy would
    ignore it. Refused with exit 2, naming it and the form that works."""
    script = shutil.which("reference_node", path=str(Path(sys.executable).parent))
    assert script, "reference_node is installed next to the interpreter"
    completed = subprocess.run(
        [script, "--ros-args", "--params-file", str(params_path), "-p", "reference_node.mode:=fixed"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert completed.returncode == 2
    assert (
        "reference_node: error: parameter override ['reference_node.mode'] is declared by no node here"
        in completed.stderr
    )
    assert "-p reference_node:mode:=..." in completed.stderr
