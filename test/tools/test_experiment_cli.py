"""stepclimb-experiment through the console script a user runs."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

GROUP_KEYS = {"front", "middle", "rear", "average"}


def run(*args: str, timeout: float = 240, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    script = shutil.which("stepclimb-experiment", path=str(Path(sys.executable).parent))
    assert script, "the console script is installed next to the interpreter (make installs the package)"
    return subprocess.run([script, *args, "--no-progress"], capture_output=True, text=True, timeout=timeout, env=env)


ARM_NAMES = ("fixed", "configuration", "oracle")


@pytest.fixture(scope="module")
def table2(tmp_path_factory):
    directory = tmp_path_factory.mktemp("table2")
    completed = run(
        "table2", "--repeats", "2", "--json", str(directory / "table2.json"), "--plots", str(directory / "plots")
    )
    assert completed.returncode == 0, completed.stderr
    return completed, json.loads((directory / "table2.json").read_text()), directory / "plots"


def test_table2_prints_the_ensembles_beside_the_papers(table2) -> None:
    completed, _, plots = table2
    for line in (
        "slippage        fixed",
        "rotation error  configuration",
        "slippage        oracle",
        "paired differences, first - second",
        "average slip [points] configuration-fixed: median ",
    ):
        assert line in completed.stdout
    assert "2 draws (sensor seeds 0-1), each: start yaw ±0.50°" in completed.stdout
    assert "25.7" in completed.stdout and "13.4" in completed.stdout  # the paper's averages
    header = next(line for line in completed.stdout.splitlines() if line.startswith("mean ± sd [%]"))
    ours, papers = header.split("| paper:")
    assert ours.split()[-4:] == papers.split() == ["front", "middle", "rear", "average"], header
    assert "kp 0.4, ki 4" in completed.stdout  # the PID, the same in every run
    assert f"plots (draw 0): {plots / 'fig8_references.png'}" in completed.stdout


def test_table2_json_has_the_documented_shape(table2) -> None:
    _, document, _ = table2
    assert {"step_height", "friction", "paper", "differences", "perturbation_ranges", *ARM_NAMES} <= set(document)
    assert document["step_height"] == pytest.approx(0.065) and document["repeats"] == 2 and document["seeds"] == [0, 1]
    assert document["arms"] == list(ARM_NAMES) and document["symmetric"] is False
    for arm in ARM_NAMES:
        ensemble = document[arm]
        assert (
            set(ensemble["success"]) == {"successes", "runs", "rate", "low", "high"}
            and ensemble["success"]["runs"] == 2
        )
        assert set(ensemble["slip"]) == GROUP_KEYS and set(ensemble["slip"]["average"]) == {
            "mean",
            "sd",
            "low",
            "high",
            "count",
            "median",
        }
        assert [run_["draw"] for run_ in ensemble["runs"]] == [0, 1]
        assert all(isinstance(run_["climbed"], bool) and set(run_["slip"]) == GROUP_KEYS for run_ in ensemble["runs"])
    # Every arm ran on the same draws: the same perturbation and seed, draw by draw.
    for index in (0, 1):
        draws = [document[arm]["runs"][index] for arm in ARM_NAMES]
        assert all(d["perturbation"] == draws[0]["perturbation"] and d["seed"] == draws[0]["seed"] for d in draws)
    assert document["fixed"]["runs"][0]["perturbation"] != document["fixed"]["runs"][1]["perturbation"]
    assert set(document["differences"]) == {"configuration-fixed", "oracle-fixed", "configuration-oracle"}
    assert document["paper"]["fixed"]["slip"]["average"] == pytest.approx(0.257)
    # Each run's joint travel: every passive joint's true extremes, inside the params file's limits
    # (soft in the simulator: LIMIT_MARGIN), and none at a limit on the default climb.
    limits = {"front_pitch": 1.0, "front_roll": 0.35, "rear_pitch": 1.1, "rear_roll": 0.35}
    for arm in ARM_NAMES:
        for run_ in document[arm]["runs"]:
            assert set(run_["joint_range_rad"]) == set(limits) and run_["joints_at_limit"] == []
            for joint, (lowest, highest) in run_["joint_range_rad"].items():
                assert -limits[joint] - 0.03 < lowest <= highest < limits[joint] + 0.03


def test_a_link_folded_to_its_limit_is_named(tmp_path) -> None:
    """The step down's failure that the oracle shares with the true joint states (doc/results.md,
    "A step down"): on draw 0 the back falls forward until the front link stands at its 1.0 rad
    limit, the rear wheels in the air; the run and the table say so."""
    completed = run(
        "table2", "--step-height", "-0.065", "--repeats", "1", "--arms", "oracle", "--json", str(tmp_path / "t.json")
    )
    assert completed.returncode == 0, completed.stderr
    assert "oracle: timed out 1;" in completed.stdout and "; front_pitch at its limit in 1 of 1" in completed.stdout
    (result,) = json.loads((tmp_path / "t.json").read_text())["oracle"]["runs"]
    assert result["joints_at_limit"] == ["front_pitch"] and result["joint_range_rad"]["front_pitch"][1] > 0.97
    assert result["joint_range_rad"]["rear_pitch"][0] < -0.7  # the back, 40° nose-down and more


def test_table2_differences_are_paired_by_draw(table2) -> None:
    """Each difference is the mean over the draws both arms climbed of the per-draw difference."""
    _, document, _ = table2
    for name, entry in document["differences"].items():
        first, second = name.split("-")
        a = {r["draw"]: r for r in document[first]["runs"] if r["climbed"]}
        b = {r["draw"]: r for r in document[second]["runs"] if r["climbed"]}
        both = sorted(a.keys() & b.keys())
        assert entry["both_climbed"] == len(both) == entry["slip"]["average"]["count"]
        climbed = entry["climbed"]  # McNemar's table of the same draws
        assert climbed["both"] == len(both) and climbed["first_only"] == len(a.keys() - b.keys())
        assert climbed["first_only"] + climbed["second_only"] + climbed["both"] + climbed["neither"] == 2
        if both:
            expected = sum(a[k]["slip"]["average"] - b[k]["slip"]["average"] for k in both) / len(both)
            assert entry["slip"]["average"]["mean"] == pytest.approx(expected)


def test_table2_runs_are_physical(table2) -> None:
    """A run either climbs with a slip between that of a clean climb and a stall, or it stalls; no
    drive passes the 8 N m limit (the wall is traction, not torque: 5.2-5.3 N m over 8 draws at
    65 mm when this was written)."""
    _, document, _ = table2
    for arm in ARM_NAMES:
        for run_ in document[arm]["runs"]:
            assert run_["reason"] in ("climbed", "stalled", "timed out")
            if run_["climbed"]:
                assert 0.02 < run_["slip"]["average"] < 0.6 and run_["max_torque_nm"] < 8.0
    assert document["body_velocity"] == "front_path" and document["oracle_velocity"] == "ground"


def test_symmetric_without_noise_every_draw_is_the_same_run(tmp_path) -> None:
    """``--symmetric``: no perturbation. With ideal sensors and the true joint states nothing else
    varies between draws, so both runs agree to the last digit; and they differ from a perturbed draw."""
    completed = run(
        "table2",
        "--symmetric",
        "--sensor-noise",
        "0",
        "--true-joint-states",
        "--arms",
        "configuration",
        "--repeats",
        "2",
        "--json",
        str(tmp_path / "t.json"),
    )
    assert completed.returncode == 0, completed.stderr
    document = json.loads((tmp_path / "t.json").read_text())
    first, second = document["configuration"]["runs"]
    assert (
        document["symmetric"] is True
        and document["perturbation_ranges"] is None
        and document["true_joint_states"] is True
    )
    assert first["slip"] == second["slip"] and first["phase_s"] == second["phase_s"]
    assert first["perturbation"]["yaw_rad"] == 0.0 and first["perturbation"]["friction_scale"] == []
    assert "symmetric: square to the edge" in completed.stdout and "true joint states" in completed.stdout
    assert set(document["arms"]) == {"configuration"} and document["differences"] == {}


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
    assert {r["mode"] for r in rows} == set(ARM_NAMES) and all(r["runs"] == 2 for r in rows)
    for row in rows:
        difference = row["difference_from_fixed"]
        assert (difference is None) == (row["mode"] == "fixed")
        if difference is not None:
            assert difference["climbed"] == {"first_only": 0, "second_only": 0, "both": 2, "neither": 0, "p": None}
            assert difference["both_climbed"] == 2 and set(difference["slip"]["average"]) == {
                "mean",
                "sd",
                "low",
                "high",
                "count",
                "median",
                "signed_rank_p",
            }
    assert all(r["success_rate"] == 1.0 for r in rows)  # 20 mm is well within reach
    assert document["lowest_friction_both_climb"] == {"0.02": 1.1}
    # The options the runs had, from the package's params file, as table2's JSON records them.
    assert {k: document[k] for k in ("body_velocity", "rate_filter_bandwidth", "rate_filter_gate")} == {
        "body_velocity": "front_path",
        "rate_filter_bandwidth": 10.0,
        "rate_filter_gate": 0.0,
    }
    assert document["step_friction"] is None and document["true_joint_states"] is False
    assert document["sensing_age_s"] == {"sensor board": [0.01, 0.01], "imu": [0.01, 0.01]}
    assert "configuration reference: body_velocity front_path, rate filter 10 Hz; oracle:" in completed.stdout
    assert (
        "sensing at each reference tick (100 Hz): the sensor board's newest reading taken 10 ms before it, the "
        "IMU's newest sample 10 ms (simulation.sensor_phase 0 s, imu_phase 0 s)" in completed.stdout
    )
    assert (tmp_path / "sweep_success_8Nm.png").stat().st_size > 10_000
    assert "lowest friction at which both references climbed 20 mm in every run: 1.1" in completed.stdout
    assert "; climbed alone 0 / 0" in completed.stdout  # no discordant draw: no McNemar p


def test_max_step_json_shape(tmp_path) -> None:
    completed = run("max-step", "--tolerance", "0.05", "--repeats", "1", "--json", str(tmp_path / "max.json"),
                    "--body-velocity", "row_median", "--rate-filter-bandwidth", "12")  # fmt: skip
    assert completed.returncode == 0, completed.stderr
    document = json.loads((tmp_path / "max.json").read_text())
    assert (document["body_velocity"], document["rate_filter_bandwidth"]) == ("row_median", 12.0)
    assert "configuration reference: body_velocity row_median, rate filter 12 Hz" in completed.stdout
    assert document["mechanical_limit_m"] == pytest.approx(0.180) and document["repeats"] == 1
    for arm in ARM_NAMES:
        heights = document[arm]["by_draw_m"]
        assert len(heights) == 1 and 0.0 <= heights[0] <= 0.2
        assert (
            document[arm]["max_step_m"]["mean"] == pytest.approx(heights[0])
            and document[arm]["max_step_m"]["count"] == 1
        )
    assert set(document["differences"]) == {"configuration-fixed", "oracle-fixed", "configuration-oracle"}
    assert "mechanical limit" in completed.stdout and "152mm" in completed.stdout


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["table2", "--friction", "-1"], "--friction -1.0: expected a positive number"),
        (["table2", "--step-height", "0.9"], "simulation.step_heights[0] = 0.9"),
        (["sweep", "--repeats", "0"], "--repeats 0"),
        (["table2", "--repeats", "0"], "--repeats 0"),
        (["table2", "--arms", "best"], "invalid choice: 'best'"),
        (["table2", "--profile", "moon"], "invalid choice: 'moon'"),
        (["calibrate", "--slip-tolerance", "0"], "--slip-tolerance 0.0: expected a positive number"),
        (["calibrate", "--grid", "wheel_colour=1"], "--grid 'wheel_colour=1': 'wheel_colour' is not one of"),
        (
            ["calibrate", "--grid", "contact_time_constant=0.01,x"],
            "expected contact_time_constant=V1,V2,... with finite numbers",
        ),
        (
            ["calibrate", "--grid", "contact_time_constant=0.0005"],
            "simulation.contact_time_constant = 0.0005: at least two time steps",
        ),
        (["max-step", "--jobs", "0"], "--jobs 0"),
        (["table2", "--edge-friction", "nan"], "--edge-friction nan: expected a positive number"),
        (["kinematics", "--step-height", "-0.1"], "--step-height -0.1: expected 0 < height <= 0.5 m"),
        (["table2", "--body-velocity", "guess"], "invalid choice: 'guess'"),
        (["table2", "--animation", "/proc/version/gif"], "--animation /proc/version/gif: cannot be a directory"),
        (["sweep", "--symmetric", "--sensing-phase", "drawn"], "--symmetric draws nothing: choose one"),
        (["table2", "--sensing-phase", "late"], "invalid choice: 'late'"),
    ],
)
def test_bad_options_exit_2_and_name_the_value(arguments, message) -> None:
    completed = run(*arguments, timeout=60)
    assert completed.returncode == 2
    assert message in completed.stderr


def test_table2_draws_each_runs_sensing_phase_on_request(tmp_path) -> None:
    """``--sensing-phase drawn``: each draw's phases (fractions of each period) in its runs' JSON,
    the same for every reference and not for every draw, and the ages printed over every phase."""
    completed = run("table2", "--repeats", "2", "--sensing-phase", "drawn", "--json", str(tmp_path / "t.json"))
    assert completed.returncode == 0, completed.stderr
    assert (
        "sensing at each reference tick (100 Hz): the sensor board's newest reading taken 2-11 ms before it, the "
        "IMU's newest sample 5-14 ms (the phases drawn per run, uniformly over each period)"
    ) in completed.stdout
    assert "centre of mass ±10 mm, the sensing's phases over each period" in completed.stdout
    document = json.loads((tmp_path / "t.json").read_text())
    assert document["sensing_phase"] == "drawn per run" and document["perturbation_ranges"]["sensing_phase"]
    phases = {
        arm: [run["perturbation"]["sensing_phase_fraction"] for run in document[arm]["runs"]] for arm in ARM_NAMES
    }
    assert phases["fixed"] == phases["configuration"] == phases["oracle"]
    assert phases["fixed"][0] != phases["fixed"][1]
    assert all(0.0 <= f < 1.0 for draw in phases["fixed"] for f in draw)


def test_kinematics_against_ground_truth(tmp_path) -> None:
    """``stepclimb-experiment kinematics``: with the true joint states and wheel 4's true velocity,
    the configuration reference is the wheels' true no-slip rate (the kinematics are right), and
    with wheel 4's true speed the row-median direction is closer to the truth than Eq. (13)'s on
    the front and rear rows. Measured when this was written (RMS rad/s, front / middle / rear,
    all scenarios): exact 0.22 / 0.04 / 0.10; row_median/true_speed 0.33 / 0.11 / 0.39;
    eq13/true_speed 1.15 / 0.11 / 1.30; fixed 1.54 / 1.79 / 1.76."""
    completed = run(
        "kinematics", "--json", str(tmp_path / "k.json"), "--plots", str(tmp_path), "--animation", str(tmp_path / "gif")
    )
    assert completed.returncode == 0, completed.stderr
    assert sorted(p.name for p in (tmp_path / "gif").iterdir()) == [
        "diagonal_draw00.gif", "down_draw00.gif", "up_draw00.gif"
    ]  # fmt: skip
    document = json.loads((tmp_path / "k.json").read_text())
    cases = (
        {"fixed", "exact", "oracle", "odometry/sensors", "odometry/sensors/scaled", "odometry/best_wheel"}
        | {"fusion/sensors", "fusion/sensors/measured_yaw", "fusion/true_joints", "true_velocity/sensors"}
        | {f"row_median/{k}/true_speed" for k in ("sensors", "sensed_angles", "sensed_rates")}
        | {
            f"{m}/{k}"
            for m in ("eq13", "row_median", "front_path")
            for k in ("true_speed", "sensors", "sensors/scaled")
        }
    )
    assert set(document) == cases
    speed_errors = {}
    for what in (
        "from the encoders, the odometry's (the slowest wheel)",
        "from the encoders, the best wheel's, chosen with the truth at each sample",
        "from the encoders' odometry fused with the IMU",
    ):
        line = next(line for line in completed.stdout.splitlines() if f"wheel 4's speed {what}," in line)
        speed_errors[what] = float(line.split("phase: all ")[1].split(" /")[0])

    # While wheel 4 climbs the wall the row median's direction is far from the ground's (measured
    # when this was written: 65.2 / 70.5 degrees RMS from the true / the sensed joint state), and
    # the step down has no such phase.
    def climbing_up(whose: str) -> float:
        line = next(line for line in completed.stdout.splitlines() if f"direction: wheel 4's, {whose}" in line)
        assert "down none (never climbs)" in line
        return float(line.split(", up ")[1].split(" /")[0])

    for what in ("true", "sensed"):
        row_median = climbing_up(f"the row median's from the {what} joint")
        assert row_median > 30.0
        # The front row's path knows the wall (measured when this was written, up: 7.1 / 13.3
        # degrees RMS from the true / the sensed joint state against the row median's 63.3 / 68.3).
        assert climbing_up(f"the front path's from the {what} joint") < 0.5 * row_median
    # The best wheel's is the odometry's own pick or a nearer one, at every sample.
    encoders = speed_errors["from the encoders, the odometry's (the slowest wheel)"]
    assert speed_errors["from the encoders, the best wheel's, chosen with the truth at each sample"] <= encoders
    # The IMU fused in: measured when this was written, 0.036 m/s RMS against the encoders' 0.064
    # on these three symmetric runs; and every row closer to the truth.
    assert speed_errors["from the encoders' odometry fused with the IMU"] < 0.7 * encoders
    for row in ("front", "middle", "rear"):
        assert document["fusion/sensors"][row]["rms"] < document["odometry/sensors"][row]["rms"]
    # Where the rest comes from (measured when this was written, front / middle / rear): the true
    # joint state with the fused velocity 0.64 / 0.56 / 0.45, the sensed joints with the true
    # velocity 0.79 / 0.13 / 0.25. The middle row's error is the velocity's; the sensed joints'
    # on the front row is the step down's (1.07 there, 0.58 up).
    velocity_known = document["true_velocity/sensors"]
    assert velocity_known["middle"]["rms"] < 0.5 * document["fusion/true_joints"]["middle"]["rms"]
    front = {name: velocity_known["scenarios"][name]["front"]["rms"] for name in ("up", "down")}
    assert front["down"] > 1.5 * front["up"], front
    for entry in document.values():
        assert {"front", "middle", "rear"} <= set(entry) and set(entry["scenarios"]) == {"up", "down", "diagonal"}
        assert all(set(entry[row]) == {"rms", "max"} for row in ("front", "middle", "rear"))
    exact = document["exact"]
    assert max(exact["scenarios"]["down"][row]["rms"] for row in ("front", "middle", "rear")) < 0.1
    assert max(exact[row]["rms"] for row in ("front", "middle", "rear")) < 0.4
    for row in ("front", "rear"):
        assert document["row_median/true_speed"][row]["rms"] < 0.5 * document["eq13/true_speed"][row]["rms"]
        assert exact[row]["rms"] < 0.3 * document["fixed"][row]["rms"]
        # What sensing the joints costs is their rates' (measured when this was written, front /
        # rear: sensed angles 0.33 / 0.40 against the truth's 0.30 / 0.41; sensed rates 0.72 / 0.63).
        sensed_angles = document["row_median/sensed_angles/true_speed"][row]["rms"]
        assert sensed_angles < document["row_median/true_speed"][row]["rms"] + 0.1
        assert document["row_median/sensed_rates/true_speed"][row]["rms"] > sensed_angles + 0.15
    assert "up climbed, down climbed, diagonal climbed" in completed.stdout
    assert (tmp_path / "kinematics_down.png").stat().st_size > 20_000


def test_kinematics_with_the_rate_filter_gate(tmp_path, params_path) -> None:
    """``rate_filter_gate: 0.004`` in the params file (doc/results.md, "A restart at the impact"):
    the best sensed case's front row comes down to that of the true joint state with the same
    fused velocity, and no row gets worse. Measured when this was written on these three
    symmetric runs, front / middle / rear: 0.88 / 0.61 / 0.51 without the gate, 0.65 / 0.58 / 0.49
    with it, the true joints' front row 0.61 with it and 0.64 without."""
    gated = tmp_path / "gated.yaml"
    gated.write_text(params_path.read_text().replace("    rate_filter_gate: 0.0 ", "    rate_filter_gate: 0.004 "))
    assert "rate_filter_gate: 0.004" in gated.read_text()
    documents = {}
    for name, params in (("plain", params_path), ("gated", gated)):
        completed = run("kinematics", "--params", str(params), "--json", str(tmp_path / f"{name}.json"))
        assert completed.returncode == 0, completed.stderr
        documents[name] = json.loads((tmp_path / f"{name}.json").read_text())
    best = {name: document["fusion/sensors/measured_yaw"] for name, document in documents.items()}
    assert best["gated"]["front"]["rms"] < 0.85 * best["plain"]["front"]["rms"]
    true_joints = documents["gated"]["fusion/true_joints"]["front"]["rms"]
    assert best["gated"]["front"]["rms"] < 1.15 * true_joints < best["plain"]["front"]["rms"]
    for row in ("middle", "rear"):
        assert best["gated"][row]["rms"] < best["plain"][row]["rms"] + 0.02


def test_the_experiment_runs_with_the_params_files_node_settings(tmp_path, params_path) -> None:
    """The robot's params file sets the experiment's cores too: reference_node's body_velocity
    eq13 in the file makes the configuration run use Eq. 13, as the node would; the joint-state
    filter's gate is in the JSON and the table."""
    text = (
        params_path.read_text()
        .replace("    body_velocity: front_path", "    body_velocity: eq13")
        .replace("        kp: 0.4 ", "        kp: 0.5 ")
        .replace("    rate_filter_gate: 0.0 ", "    rate_filter_gate: 0.004 ")
    )
    assert "body_velocity: eq13" in text and "kp: 0.5" in text and "rate_filter_gate: 0.004" in text
    custom = tmp_path / "robot.yaml"
    custom.write_text(text)
    completed = run(
        "table2",
        "--params",
        str(custom),
        "--repeats",
        "1",
        "--arms",
        "configuration",
        "--json",
        str(tmp_path / "t.json"),
    )
    assert completed.returncode == 0, completed.stderr
    document = json.loads((tmp_path / "t.json").read_text())
    assert document["body_velocity"] == "eq13" and "body_velocity eq13" in completed.stdout
    assert document["rate_filter_gate"] == 0.004 and "restarted beyond 0.004 rad" in completed.stdout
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
    path.write_bytes(
        content if content is not None else params_path.read_bytes().replace(b"      seed: 0", b"      seed: -1")
    )
    completed = run("table2", "--params", str(path), timeout=60)
    assert completed.returncode == 2
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stepclimb-experiment: error:") and message in lines[0], (
        completed.stderr
    )


def test_a_negative_seed_on_the_command_line_exits_2() -> None:
    completed = run("table2", "--seed", "-1", timeout=60)
    assert (
        completed.returncode == 2 and "simulation.seed = -1" in completed.stderr and "Traceback" not in completed.stderr
    )


EGL = {**os.environ, "MUJOCO_GL": "egl"}


@pytest.fixture(scope="module")
def rendering() -> None:
    """MuJoCo renders offscreen with EGL here, or the video tests are skipped (they need an OpenGL
    library the machine may not have; doc/results.md says which)."""
    from stepclimb_ros.sim.video import VideoUnavailableError, check_rendering

    try:
        check_rendering(EGL)
    except VideoUnavailableError as exc:
        pytest.skip(str(exc))


def test_table2_films_each_run_with_mujocos_renderer(rendering, tmp_path) -> None:
    """--video: one MP4 per run, 640 x 480 H.264 at 25 frames per simulated second over the whole
    run, the vehicle moving in it; the results are the same as without it (the camera only looks)."""
    import av
    import numpy as np

    arguments = ("table2", "--repeats", "1", "--arms", "fixed", "--jobs", "1")
    filmed = run(*arguments, "--json", str(tmp_path / "filmed.json"), "--video", str(tmp_path / "video"), env=EGL)
    assert filmed.returncode == 0, filmed.stderr
    assert f"videos: {tmp_path / 'video'}/<reference>_drawNN.mp4" in filmed.stdout
    assert [p.name for p in (tmp_path / "video").iterdir()] == ["fixed_draw00.mp4"]
    plain = run(*arguments, "--json", str(tmp_path / "plain.json"))
    assert plain.returncode == 0, plain.stderr
    documents = [json.loads((tmp_path / f"{name}.json").read_text()) for name in ("filmed", "plain")]
    for document in documents:
        document.pop("wall_time_s", None)
    assert documents[0] == documents[1]
    with av.open(str(tmp_path / "video" / "fixed_draw00.mp4")) as container:
        stream = container.streams.video[0]
        assert (stream.codec_context.name, stream.width, stream.height, stream.average_rate) == ("h264", 640, 480, 25)
        frames = [frame.to_ndarray(format="rgb24").astype(float) for frame in container.decode(video=0)]
    simulated = documents[0]["fixed"]["runs"][0]["simulated_s"]
    assert abs(len(frames) - 25 * simulated) <= 2  # a frame at 0 s and every 40 ms of the run
    assert all(frame.std() > 20 for frame in frames)  # a scene, not a blank or black buffer
    changes = [np.abs(b - a).mean() for a, b in zip(frames, frames[1:])]
    assert np.abs(frames[-1] - frames[0]).mean() > 5 * np.median(changes) > 0  # the view moves over the run


def test_video_without_an_opengl_context_is_refused_before_any_run(tmp_path) -> None:
    """No rendering backend (here MUJOCO_GL=disable): exit 2 in seconds with what to set, no run, no file."""
    completed = run("table2", "--video", str(tmp_path / "video"), env={**os.environ, "MUJOCO_GL": "disable"})
    assert completed.returncode == 2
    assert "--video needs MuJoCo's offscreen OpenGL rendering: start the program with MUJOCO_GL=egl" in completed.stderr
    assert "not MUJOCO_GL='disable'" in completed.stderr
    assert "slippage" not in completed.stdout and list((tmp_path / "video").iterdir()) == []
