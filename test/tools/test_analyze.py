"""stepclimb-analyze: the experiment runner's numbers from a bag of the same run, a bag without
ground truth, and one clear line for every bag it cannot use."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stepclimb_ros.bags.recording import BagWriter

BIN = Path(sys.executable).parent
ANALYZE = [str(BIN / "stepclimb-analyze"), "--no-progress"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """table2's runs, their JSON and their bags."""
    directory = tmp_path_factory.mktemp("table2")
    completed = subprocess.run(
        [
            str(BIN / "stepclimb-experiment"),
            "table2",
            "--no-progress",
            "--repeats",
            "1",
            "--arms",
            "fixed",
            "configuration",
            "--json",
            str(directory / "table2.json"),
            "--bag",
            str(directory / "bags"),
            "--animation",
            str(directory / "animation"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert completed.returncode == 0, completed.stderr
    return json.loads((directory / "table2.json").read_text()), directory / "bags"


def _frames(path: Path) -> list[np.ndarray]:
    from PIL import Image, ImageSequence

    with Image.open(path) as image:
        return [np.asarray(frame.convert("RGB"), dtype=float) for frame in ImageSequence.Iterator(image)]


def test_table2_writes_a_gif_of_every_run_that_moves(runs) -> None:
    """--animation: one GIF per run at 10 frames per simulated second, the vehicle moving in it."""
    table2, bags = runs
    for arm in ("fixed", "configuration"):
        frames = _frames(bags.parent / "animation" / f"{arm}_draw00.gif")
        duration = table2[arm]["runs"][0]["simulated_s"]
        assert abs(len(frames) - 10 * duration) <= 2, (len(frames), duration)
        assert frames[0].shape == (403, 504, 3)
        side = slice(30, 200)  # the side view, under the title
        assert np.abs(frames[0][side] - frames[-1][side]).mean() > 1.0, "the vehicle did not move between the frames"


def test_a_bag_with_ground_truth_animates_as_its_run(runs, tmp_path) -> None:
    """stepclimb-analyze --animation draws from the bag what table2 drew from the run: the same
    frames, but for the title."""
    _, bags = runs
    completed = subprocess.run(
        [*ANALYZE, str(bags / "configuration"), "--animation", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert completed.returncode == 0, completed.stderr
    assert f"animation: {tmp_path / 'configuration.gif'}" in completed.stdout
    from_bag, from_run = (
        _frames(tmp_path / "configuration.gif"),
        _frames(bags.parent / "animation" / "configuration_draw00.gif"),
    )
    assert len(from_bag) == len(from_run)
    body = slice(65, None)  # all but the title
    differences = [np.abs(a[body] - b[body]).mean() for a, b in zip(from_bag, from_run)]
    # The same pictures: 0.009 of a colour level apart on average (each GIF's palette is its own).
    assert max(differences) < 0.1, differences


def test_an_animation_needs_the_ground_truth(runs, tmp_path) -> None:
    _, bags = runs
    _copy(bags / "configuration", tmp_path / "robot", {"/wheel_reference", "/wheel_states", "/joint_states"})
    completed = subprocess.run(
        [*ANALYZE, str(tmp_path / "robot"), "--animation", str(tmp_path / "gif")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = completed.stderr.strip().splitlines()
    assert completed.returncode == 2 and len(lines) == 1, completed.stderr
    assert "has no /ground_truth/wheels and /ground_truth/odometry: an animation draws" in lines[0]


def test_a_bag_of_a_table2_run_gives_the_runners_numbers(runs, tmp_path) -> None:
    table2, bags = runs
    completed = subprocess.run(
        [
            *ANALYZE,
            str(bags / "fixed"),
            str(bags / "configuration"),
            "--json",
            str(tmp_path / "a.json"),
            "--plots",
            str(tmp_path / "plots"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert completed.returncode == 0, completed.stderr
    analysed = json.loads((tmp_path / "a.json").read_text())["runs"]
    for run, mode in zip(analysed, ("fixed", "configuration")):
        expected = table2[mode]["runs"][0]  # draw 0, the one --bag writes
        assert run["mode"] == mode and run["phase_from"] == "ground truth"
        for metric in ("slip", "rotation_error", "sliding_speed"):
            assert run[metric] == expected[metric], (mode, metric)
        assert (
            run["samples"] == expected["samples"]
            and run["max_torque_nm"] == expected["max_torque_nm"]
            and run["stopped_s"] == expected["stopped_s"]
        )
        assert run["phase_s"] == pytest.approx(expected["phase_s"], abs=1e-9)
        assert f"{100 * expected['slip']['average']:.1f}" in completed.stdout
    names = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert names == sorted(
        f"{mode}_{kind}.png"
        for mode in ("fixed", "configuration")
        for kind in ("references", "speeds", "rotation_error", "slip", "link_angles")
    )


def _copy(
    source: Path, target: Path, topics: set[str], storage: str = "mcap", renamed: dict[str, str] | None = None
) -> None:
    """A bag with only ``topics`` of ``source`` (some ``renamed``), the bytes unchanged."""
    from rosbags.highlevel import AnyReader

    renamed = renamed or {}
    with AnyReader([source]) as reader, BagWriter(target, storage) as writer:
        for connection in reader.connections:
            if connection.topic in topics:
                writer.add_topic(renamed.get(connection.topic, connection.topic), connection.msgtype)
        for connection, stamp, raw in reader.messages():
            if connection.topic in topics:
                writer.write(renamed.get(connection.topic, connection.topic), stamp, raw)


def test_a_sqlite3_bag_gives_the_same_numbers(runs, tmp_path) -> None:
    table2, bags = runs
    everything = {
        "/joint_states",
        "/wheel_reference",
        "/wheel_states",
        "/ground_truth/wheels",
        "/ground_truth/odometry",
        "/diagnostics",
    }
    _copy(bags / "fixed", tmp_path / "fixed", everything, storage="sqlite3")
    completed = subprocess.run(
        [*ANALYZE, str(tmp_path / "fixed"), "--json", str(tmp_path / "f.json")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert completed.returncode == 0, completed.stderr
    run = json.loads((tmp_path / "f.json").read_text())["runs"][0]
    assert (
        run["slip"] == table2["fixed"]["runs"][0]["slip"]
        and run["rotation_error"] == table2["fixed"]["runs"][0]["rotation_error"]
    )


def test_slip_from_a_vehicle_speed_topic(runs, tmp_path) -> None:
    """A robot's bag with an odometry topic: slip with the vehicle's speed for every wheel."""
    _, bags = runs
    _copy(
        bags / "configuration",
        tmp_path / "odom",
        {"/wheel_reference", "/wheel_states", "/joint_states", "/ground_truth/odometry"},
        renamed={"/ground_truth/odometry": "/odom"},
    )
    completed = subprocess.run(
        [*ANALYZE, str(tmp_path / "odom"), "--speed-topic", "odom", "--json", str(tmp_path / "o.json")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert completed.returncode == 0, completed.stderr
    run = json.loads((tmp_path / "o.json").read_text())["runs"][0]
    assert run["slip_from"] == "/odom, the vehicle's speed for every wheel" and "slip from /odom" in completed.stdout
    assert 0.0 < run["slip"]["average"] < 1.0 and run["per_wheel"]["wheel_4"]["slip"] is not None
    absent = subprocess.run(
        [*ANALYZE, str(tmp_path / "odom"), "--speed-topic", "speed"], capture_output=True, text=True, timeout=120
    )
    assert absent.returncode == 2 and "has no /speed topic (--speed-topic)" in absent.stderr


def test_without_ground_truth_rotation_error_from_the_configuration_phase(runs, tmp_path) -> None:
    """A robot's bag: no ground truth, so no slip; rotation error over the phase the link angles show."""
    table2, bags = runs
    _copy(
        bags / "configuration",
        tmp_path / "robot",
        {"/wheel_reference", "/wheel_states", "/joint_states", "/diagnostics"},
    )
    completed = subprocess.run(
        [*ANALYZE, str(tmp_path / "robot"), "--json", str(tmp_path / "r.json")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert completed.returncode == 0, completed.stderr
    run = json.loads((tmp_path / "r.json").read_text())["runs"][0]
    assert run["phase_from"] == "configuration" and run["slip"]["average"] is None
    assert "not in the bag: /ground_truth/wheels" in completed.stdout and "n/a" in completed.stdout
    start, end = run["phase_s"]
    expected_start, expected_end = table2["configuration"]["runs"][0]["phase_s"]
    assert expected_start - 0.5 < start < expected_end and end > start
    assert 0.1 < run["rotation_error"]["average"] < 1.0 and not math.isnan(run["rotation_error"]["average"])


@pytest.mark.parametrize("case", ["absent", "unclosed", "no wheel_states", "corrupt", "not a bag"])
def test_a_bag_it_cannot_use_is_one_line_naming_it(runs, tmp_path, case) -> None:
    _, bags = runs
    bag = tmp_path / "bag"
    expected = {
        "absent": "does not exist",
        "unclosed": "stepclimb-record --reindex",
        "no wheel_states": "has no /wheel_states topic, needed for the measured wheel speeds",
        "corrupt": "cannot be read",
        "not a bag": "cannot be read",
    }[case]
    if case == "unclosed":
        bag.mkdir()
        (bag / "bag.mcap").write_bytes(b"\x89MCAP0\r\n")
    elif case == "no wheel_states":
        _copy(bags / "fixed", bag, {"/wheel_reference", "/joint_states"})
    elif case == "corrupt":
        _copy(bags / "fixed", bag, {"/wheel_reference", "/wheel_states"})
        storage = bag / "bag.mcap"
        storage.write_bytes(storage.read_bytes()[: storage.stat().st_size // 2])
    elif case == "not a bag":
        bag = tmp_path / "notes.mcap"
        bag.write_text("not an mcap file")
    completed = subprocess.run([*ANALYZE, str(bag)], capture_output=True, text=True, timeout=120)
    lines = completed.stderr.strip().splitlines()
    assert completed.returncode == 2 and len(lines) == 1, completed.stderr
    assert lines[0].startswith("stepclimb-analyze: error: ") and str(bag) in lines[0] and expected in lines[0], lines[0]


@pytest.mark.parametrize("progress", [True, False], ids=["with the progress bar", "without"])
def test_a_bad_bag_or_plots_path_is_one_line_and_nothing_else(runs, tmp_path, progress) -> None:
    """The progress bar once came before the error line; --plots under a file gave a traceback."""
    _, bags = runs
    command = [str(BIN / "stepclimb-analyze"), *([] if progress else ["--no-progress"])]
    missing = subprocess.run([*command, str(tmp_path / "absent")], capture_output=True, text=True, timeout=120)
    assert (
        missing.returncode == 2
        and missing.stderr.count("\n") == 1
        and missing.stderr.startswith("stepclimb-analyze: error: ")
    ), repr(missing.stderr)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    under = subprocess.run(
        [*command, str(bags / "fixed"), "--plots", str(blocker / "plots")], capture_output=True, text=True, timeout=120
    )
    assert (
        under.returncode == 2
        and under.stderr.count("\n") == 1
        and "--plots" in under.stderr
        and "Traceback" not in under.stderr
    ), repr(under.stderr)
