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
    # On this machine there is no can0: the CAN nodes must keep running and say so, not crash.
    process = subprocess.Popen([script, "--ros-args", "--params-file", str(params_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    listener = Node("diagnostics_listener")
    arrays: list[DiagnosticArray] = []
    listener.create_subscription(DiagnosticArray, "diagnostics", arrays.append, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(listener)
    try:
        spin_until(executor, lambda: any(s.name.startswith(f"{name}:") for a in arrays for s in a.status), 20.0, f"diagnostics from {name}")
        assert process.poll() is None, process.communicate()
        signal_and_wait(process, signal.SIGTERM, executor)
    finally:
        process.kill()
        process.communicate()
        executor.shutdown()
        listener.destroy_node()
