"""doc/parameters.md is what the schemas say: regenerate it when a setting changes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_the_committed_parameter_reference_is_the_generated_one() -> None:
    completed = subprocess.run(
        [sys.executable, "-m", "stepclimb_ros.tools.parameters_doc"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert completed.returncode == 0, completed.stderr
    committed = (REPO / "doc" / "parameters.md").read_text()
    assert completed.stdout == committed, (
        "doc/parameters.md is out of date: .venv/bin/python -m stepclimb_ros.tools.parameters_doc > doc/parameters.md"
    )


def test_every_parameter_a_node_declares_is_in_the_reference() -> None:
    from stepclimb_ros.core import joint_estimation, reference_control, wheel_control
    from stepclimb_ros.core.vehicle import load_vehicle
    from stepclimb_ros.share import default_params_path

    vehicle = load_vehicle(default_params_path())
    text = (REPO / "doc" / "parameters.md").read_text()
    schemas = (
        reference_control.SETTINGS,
        joint_estimation.node_settings(list(vehicle.joint_names)),
        wheel_control.node_settings(list(vehicle.wheel_names)),
    )
    for schema in schemas:
        for setting in schema:
            name = setting.name
            for item in (*vehicle.wheel_names, *vehicle.joint_names):
                name = name.replace(f".{item}.", ".<wheel>." if item in vehicle.wheel_names else ".<joint>.")
            assert f"| `{name}` |" in text, f"{setting.name} is not in doc/parameters.md"
