"""The core and the simulator never import rclpy: import every module of both with rclpy made unimportable."""

from __future__ import annotations

import pkgutil
import subprocess
import sys

import stepclimb_ros.core
import stepclimb_ros.sim


def test_core_and_simulator_import_without_rclpy() -> None:
    modules = [
        f"{package.__name__}.{m.name}"
        for package in (stepclimb_ros.core, stepclimb_ros.sim)
        for m in pkgutil.iter_modules(package.__path__)
    ]
    assert "stepclimb_ros.core.reference" in modules and "stepclimb_ros.sim.world" in modules
    script = (
        "import sys\n"
        "sys.modules['rclpy'] = None\n"  # any `import rclpy` now raises ImportError
        "import importlib\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "assert not any(m == 'rclpy' or m.startswith('rclpy.') for m in sys.modules if sys.modules[m] is not None)\n"
        "print('ok', len(sys.argv))\n"
    )
    completed = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr


def test_the_robot_graph_imports_without_the_simulators_libraries() -> None:
    """The robot computer runs the core and the three nodes: neither MuJoCo nor Numba (the
    simulator's compiled step, sim/step_kernel.py) may be among what they need."""
    modules = [f"stepclimb_ros.core.{m.name}" for m in pkgutil.iter_modules(stepclimb_ros.core.__path__)]
    modules += [f"stepclimb_ros.nodes.{name}" for name in ("joint_state_node", "reference_node", "wheel_driver_node")]
    modules.append("stepclimb_ros.tools.bringup")
    script = (
        "import sys\n"
        "sys.modules['mujoco'] = sys.modules['numba'] = None\n"  # importing either now raises ImportError
        "import importlib\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "print('ok')\n"
    )
    completed = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0 and completed.stdout == "ok\n", completed.stderr
