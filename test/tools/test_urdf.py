"""stepclimb-urdf through its console script: a URDF that parses, weighs Table 1's 21.6 kg, uses
the published joint names, and whose forward kinematics equal the core's wheel positions."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from stepclimb_ros.core.kinematics import KinematicModel

URDF_FROM_4 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@pytest.fixture(scope="module")
def urdf(tmp_path_factory, params_path):
    script = shutil.which("stepclimb-urdf", path=str(Path(sys.executable).parent))
    assert script, "stepclimb-urdf is installed next to the interpreter"
    assert script is not None, "the console script is not installed next to this interpreter"
    assert script, "the console script is installed next to the interpreter"
    completed = subprocess.run([script, "--params", str(params_path)], capture_output=True, text=True, timeout=60)
    assert completed.returncode == 0, completed.stderr
    path = tmp_path_factory.mktemp("urdf") / "stepclimb.urdf"
    path.write_text(completed.stdout)
    return yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=True)


def test_joint_names_are_the_published_ones_and_the_masses_table_1s(urdf, vehicle) -> None:
    movable = {name for name, joint in urdf.joint_map.items() if joint.type != "fixed"}
    assert movable == set(vehicle.joint_names) | set(vehicle.wheel_names)  # joint_states and wheel_states
    assert sum(link.inertial.mass for link in urdf.link_map.values() if link.inertial is not None) == pytest.approx(
        21.6
    )
    assert urdf.base_link == "frame_4"


def test_forward_kinematics_equal_the_core_for_random_configurations(urdf, vehicle) -> None:
    model = KinematicModel(vehicle)
    rng = np.random.default_rng(1)
    for _ in range(20):
        angles = [rng.uniform(j.lower, j.upper) * 0.8 for j in vehicle.joints]
        urdf.update_cfg(
            {**dict(zip(vehicle.joint_names, angles)), **dict.fromkeys(vehicle.wheel_names, rng.uniform(-3, 3))}
        )
        expected = model.wheel_positions(angles)
        for i, name in enumerate(vehicle.wheel_names):
            position = urdf.get_transform(f"{name}_link", "frame_4")[:3, 3]
            np.testing.assert_allclose(position, URDF_FROM_4 @ expected[i], atol=1e-9)


def test_a_bad_params_file_exits_2(tmp_path) -> None:
    script = shutil.which("stepclimb-urdf", path=str(Path(sys.executable).parent))
    assert script, "stepclimb-urdf is installed next to the interpreter"
    completed = subprocess.run(
        [script, "--params", str(tmp_path / "missing.yaml")], capture_output=True, text=True, timeout=60
    )
    assert (
        completed.returncode == 2
        and completed.stderr.startswith("stepclimb-urdf: error:")
        and "missing.yaml" in completed.stderr
    )
