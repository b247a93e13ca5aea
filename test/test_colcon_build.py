"""`colcon build` in a fresh workspace installs what `ros2 run stepclimb_ros <name>` needs."""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def console_scripts() -> list[str]:
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "CONSOLE_SCRIPTS" for t in node.targets):
            return [entry.split("=")[0].strip() for entry in ast.literal_eval(node.value)]
    raise AssertionError("setup.py has no CONSOLE_SCRIPTS list")


@pytest.mark.build
def test_colcon_build_installs_every_executable_and_the_share_files(tmp_path) -> None:
    colcon = Path(sys.executable).parent / "colcon"
    assert colcon.exists(), "colcon-core and colcon-ros come from requirements.txt"
    source = tmp_path / "src" / "stepclimb_ros"
    shutil.copytree(
        REPO,
        source,
        ignore=shutil.ignore_patterns(
            ".venv", ".git", "build", "install", "log", "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis"
        ),
    )
    completed = subprocess.run(
        [
            str(colcon),
            "--log-base",
            "log",
            "build",
            "--base-paths",
            "src",
            "--build-base",
            "build",
            "--install-base",
            "install",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert completed.returncode == 0, completed.stdout + completed.stderr
    prefix = tmp_path / "install" / "stepclimb_ros"
    for name in console_scripts():
        executable = prefix / "lib" / "stepclimb_ros" / name
        assert executable.is_file() and os.access(executable, os.X_OK), f"missing executable {executable}"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "stepclimb_ros").is_file()
    assert (prefix / "share" / "stepclimb_ros" / "package.xml").is_file()
    for config in (REPO / "config").rglob("*"):
        if config.is_file():
            relative = config.relative_to(REPO / "config")
            assert (prefix / "share" / "stepclimb_ros" / "config" / relative).is_file(), str(relative)

    # The installed script runs and finds its params file through the ament index, as `ros2 run` would.
    site = next(prefix.glob("lib/python3*/site-packages"))
    env = dict(os.environ, PYTHONPATH=str(site), AMENT_PREFIX_PATH=str(prefix))
    run = subprocess.run(
        [sys.executable, str(prefix / "lib" / "stepclimb_ros" / "stepclimb-reference"), "--vx", "0.25", "--json"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["c"] == 1.0
