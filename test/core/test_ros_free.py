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
