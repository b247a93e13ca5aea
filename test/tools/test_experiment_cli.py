"""stepclimb-experiment through the console script a user runs."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

GROUP_KEYS = {"front", "middle", "rear", "average"}


def run(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    script = shutil.which("stepclimb-experiment", path=str(Path(sys.executable).parent))
    assert script, "the console script is installed next to the interpreter (make installs the package)"
    return subprocess.run([script, *args, "--no-progress"], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def table2(tmp_path_factory):
    directory = tmp_path_factory.mktemp("table2")
    completed = run("table2", "--json", str(directory / "table2.json"), "--plots", str(directory / "plots"))
    assert completed.returncode == 0, completed.stderr
    return completed, json.loads((directory / "table2.json").read_text()), directory / "plots"


def test_table2_prints_the_table_beside_the_papers(table2) -> None:
    completed, _, plots = table2
    assert "slippage        fixed" in completed.stdout and "rotation error  configuration" in completed.stdout
    assert "25.7" in completed.stdout and "13.4" in completed.stdout  # the paper's averages
    assert "kp 0.4, ki 4" in completed.stdout  # the PID, the same in both runs
    assert f"plots: {plots / 'fig8_references.png'}" in completed.stdout


def test_table2_json_has_the_documented_shape(table2) -> None:
    _, document, _ = table2
    assert {"step_height", "friction", "paper", "fixed", "configuration"} <= set(document)
    assert document["step_height"] == pytest.approx(0.065)
    for mode in ("fixed", "configuration"):
        run_ = document[mode]
        assert isinstance(run_["climbed"], bool)
        assert set(run_["slip"]) == GROUP_KEYS and set(run_["rotation_error"]) == GROUP_KEYS
        assert set(document["paper"][mode]["slip"]) == GROUP_KEYS
    assert document["paper"]["fixed"]["slip"]["average"] == pytest.approx(0.257)


def test_table2_default_setting_measured_truth(table2) -> None:
    """At the default friction (1.1) both climb. With the emulated sensors the configuration
    reference (row median) slips a little MORE than the fixed one on Eq. 19, 6.9 % against 6.5 %
    when this was written, while its contact points slide less (13.1 against 15.3 mm/s). The paper
    reports 11.7 % against 25.7 %. README "What the physics gives": the sensors' noise decides it;
    with the true joint states it slips less (the next test)."""
    _, document, _ = table2
    fixed, configuration = document["fixed"], document["configuration"]
    assert fixed["climbed"] and configuration["climbed"]
    assert configuration["slip"]["average"] > fixed["slip"]["average"]
    assert configuration["sliding_speed"]["average"] < fixed["sliding_speed"]["average"]
    assert 0.03 < fixed["slip"]["average"] < 0.3
    assert max(fixed["max_torque_nm"], configuration["max_torque_nm"]) < 7.0  # the wall is traction, not torque
    assert document["body_velocity"] == "row_median"


def test_table2_with_the_true_joint_states_the_configuration_reference_slips_less(tmp_path) -> None:
    """The method with perfect sensing: 5.6 % against 6.5 % slip and 11.7 against 15.3 mm/s of
    sliding when this was written."""
    completed = run("table2", "--true-joint-states", "--json", str(tmp_path / "t.json"))
    assert completed.returncode == 0, completed.stderr
    document = json.loads((tmp_path / "t.json").read_text())
    fixed, configuration = document["fixed"], document["configuration"]
    assert fixed["climbed"] and configuration["climbed"] and document["true_joint_states"] is True
    assert configuration["slip"]["average"] < fixed["slip"]["average"]
    assert configuration["sliding_speed"]["average"] < fixed["sliding_speed"]["average"]
    assert "true joint states" in completed.stdout


def test_table2_writes_figures_like_8_to_10(table2) -> None:
    _, _, plots = table2
    for name in ("fig8_references.png", "fig9_slip.png", "fig10_rotation_error.png"):
        data = (plots / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_sweep_table_json_and_heat_map(tmp_path) -> None:
    completed = run("sweep", "--frictions", "1.1", "--heights", "0.02", "--repeats", "2", "--jobs", "2",
                    "--json", str(tmp_path / "sweep.json"), "--plots", str(tmp_path))  # fmt: skip
    assert completed.returncode == 0, completed.stderr
    document = json.loads((tmp_path / "sweep.json").read_text())
    rows = document["rows"]
    assert {r["mode"] for r in rows} == {"fixed", "configuration"} and all(r["runs"] == 2 for r in rows)
    assert all(r["success_rate"] == 1.0 for r in rows)  # 20 mm is well within reach
    assert document["lowest_friction_both_climb"] == {"0.02": 1.1}
    assert (tmp_path / "sweep_success_8Nm.png").stat().st_size > 10_000
    assert "lowest friction at which both references climbed 20 mm in every run: 1.1" in completed.stdout


def test_max_step_json_shape(tmp_path) -> None:
    completed = run("max-step", "--tolerance", "0.05", "--json", str(tmp_path / "max.json"))
    assert completed.returncode == 0, completed.stderr
    document = json.loads((tmp_path / "max.json").read_text())
    assert document["mechanical_limit_m"] == pytest.approx(0.180)
    for mode in ("fixed", "configuration"):
        assert 0.0 <= document[mode]["max_step_m"] <= 0.2
    assert "mechanical limit" in completed.stdout and "152mm" in completed.stdout


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["table2", "--friction", "-1"], "--friction -1.0: expected a positive number"),
        (["table2", "--step-height", "0.9"], "simulation.step_heights[0] = 0.9"),
        (["sweep", "--repeats", "0"], "--repeats 0"),
        (["table2", "--edge-friction", "nan"], "--edge-friction nan: expected a positive number"),
        (["kinematics", "--step-height", "-0.1"], "--step-height -0.1: expected 0 < height <= 0.5 m"),
        (["table2", "--body-velocity", "guess"], "invalid choice: 'guess'"),
    ],
)
def test_bad_options_exit_2_and_name_the_value(arguments, message) -> None:
    completed = run(*arguments, timeout=60)
    assert completed.returncode == 2
    assert message in completed.stderr


def test_kinematics_against_ground_truth(tmp_path) -> None:
    """``stepclimb-experiment kinematics``: with the true joint states and wheel 4's true velocity,
    the configuration reference is the wheels' true no-slip rate (the kinematics are right), and
    with wheel 4's true speed the row-median direction is closer to the truth than Eq. (13)'s on
    the front and rear rows. Measured when this was written (RMS rad/s, front / middle / rear,
    all scenarios): exact 0.22 / 0.04 / 0.10; row_median/true_speed 0.33 / 0.11 / 0.39;
    eq13/true_speed 1.15 / 0.11 / 1.30; fixed 1.54 / 1.79 / 1.76."""
    completed = run("kinematics", "--json", str(tmp_path / "k.json"), "--plots", str(tmp_path))
    assert completed.returncode == 0, completed.stderr
    document = json.loads((tmp_path / "k.json").read_text())
    cases = {"fixed", "exact"} | {f"{m}/{k}" for m in ("eq13", "row_median") for k in ("true_speed", "sensors", "sensors/scaled")}
    assert set(document) == cases
    for entry in document.values():
        assert {"front", "middle", "rear"} <= set(entry) and set(entry["scenarios"]) == {"up", "down", "diagonal"}
        assert all(set(entry[row]) == {"rms", "max"} for row in ("front", "middle", "rear"))
    exact = document["exact"]
    assert max(exact["scenarios"]["down"][row]["rms"] for row in ("front", "middle", "rear")) < 0.1
    assert max(exact[row]["rms"] for row in ("front", "middle", "rear")) < 0.4
    for row in ("front", "rear"):
        assert document["row_median/true_speed"][row]["rms"] < 0.5 * document["eq13/true_speed"][row]["rms"]
        assert exact[row]["rms"] < 0.3 * document["fixed"][row]["rms"]
    assert "up climbed, down climbed, diagonal climbed" in completed.stdout
    assert (tmp_path / "kinematics_down.png").stat().st_size > 20_000


def test_the_experiment_runs_with_the_params_files_node_settings(tmp_path, params_path) -> None:
    """The robot's params file sets the experiment's cores too: reference_node's body_velocity
    eq13 in the file makes the configuration run use Eq. 13, as the node would."""
    text = params_path.read_text().replace("    body_velocity: row_median", "    body_velocity: eq13").replace("        kp: 0.4 ", "        kp: 0.5 ")
    assert "body_velocity: eq13" in text and "kp: 0.5" in text
    custom = tmp_path / "robot.yaml"
    custom.write_text(text)
    completed = run("table2", "--params", str(custom), "--json", str(tmp_path / "t.json"))
    assert completed.returncode == 0, completed.stderr
    document = json.loads((tmp_path / "t.json").read_text())
    assert document["body_velocity"] == "eq13" and "body_velocity eq13" in completed.stdout
    assert "kp 0.5, ki 4" in completed.stdout  # the wheel driver's gains from the same file


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"/**:\n  ros__parameters:\n    vehicle: [1, 2\n", "is not valid YAML at line 4, column 1"),
        (b"\xff\xfe not text", "is not UTF-8 text"),
        (None, "simulation.seed = -1: expected a whole number >= 0"),
        (b"", "expected a mapping of node names"),
    ],
    ids=["yaml-syntax", "not-utf8", "negative-seed", "empty"],
)
def test_a_bad_params_file_exits_2_with_one_line(tmp_path, params_path, content, message) -> None:
    path = tmp_path / "bad.yaml"
    path.write_bytes(content if content is not None else params_path.read_bytes().replace(b"      seed: 0", b"      seed: -1"))
    completed = run("table2", "--params", str(path), timeout=60)
    assert completed.returncode == 2
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stepclimb-experiment: error:") and message in lines[0], completed.stderr


def test_a_negative_seed_on_the_command_line_exits_2() -> None:
    completed = run("table2", "--seed", "-1", timeout=60)
    assert completed.returncode == 2 and "simulation.seed = -1" in completed.stderr and "Traceback" not in completed.stderr
