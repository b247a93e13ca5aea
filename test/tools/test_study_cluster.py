"""A sweep on a real Dask cluster on 127.0.0.1 (the ``distributed`` package's own scheduler and
worker processes, not a mock), one worker killed in the middle; a sweep interrupted and resumed;
both against the local pool's JSON, to the bit."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
SWEEP = [
    "sweep",
    "--frictions",
    "1.1",
    "1.2",
    "--heights",
    "0.04",
    "--repeats",
    "2",
    "--arms",
    "fixed",
    "configuration",
]
RUNS = 4
START_TIMEOUT = 60.0
"""s for the scheduler and the workers to start and register: a few s here, beside a burner 3x that."""


def experiment(*args: str) -> list[str]:
    return [str(BIN / "stepclimb-experiment"), *SWEEP, "--no-progress", *args]


def _document(path: Path) -> str:
    """The study's JSON but its wall time, as text: equal means equal to the bit."""
    document = json.loads(path.read_text())
    document.pop("wall_time_s")
    return json.dumps(document)


def _wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"{what} not within {timeout} s")
        time.sleep(0.1)


def _journal_runs(path: Path) -> int:
    return max(0, len(path.read_text().splitlines()) - 1) if path.exists() else 0


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("local") / "sweep.json"
    completed = subprocess.run(
        experiment("--jobs", "2", "--json", str(path)), capture_output=True, text=True, timeout=300
    )
    assert completed.returncode == 0, completed.stderr
    assert "runs on 2 local process(es)" in completed.stdout
    return path


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and two single-threaded workers, every one listening on 127.0.0.1 only."""
    scheduler_file = tmp_path / "scheduler.json"
    common = ["--no-dashboard", "--host", "127.0.0.1"]
    processes = [
        subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--port", "0", "--scheduler-file", str(scheduler_file), *common],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        _wait_for(lambda: scheduler_file.exists() and scheduler_file.stat().st_size > 0, START_TIMEOUT, "the scheduler")
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:"), address
        workers = [
            subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny", "--name", name, *common],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            for name in ("first", "second")
        ]
        processes += workers
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT)
        yield address, workers
    finally:
        for process in reversed(processes):
            process.kill()
            process.wait(timeout=30)


def test_a_sweep_on_a_dask_cluster_survives_a_dead_worker_and_equals_the_local_one(cluster, local_sweep, tmp_path):
    address, workers = cluster
    path = tmp_path / "sweep.json"
    study = subprocess.Popen(
        experiment("--scheduler", address, "--json", str(path)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # The --json file grows run by run; once the first run is in, both workers hold a run.
        _wait_for(lambda: _journal_runs(path) >= 1 or study.poll() is not None, 240.0, "the first finished run")
        workers[0].send_signal(signal.SIGKILL)
        out, err = study.communicate(timeout=300)
    finally:
        study.kill()
    assert study.returncode == 0, err
    redone = re.search(rf"runs on Dask cluster {re.escape(address)}; (\d+) redone after a worker died", out)
    assert redone and 1 <= int(redone.group(1)) <= 2, out[-600:]
    assert _document(path) == _document(local_sweep)


def test_an_interrupted_sweep_resumes_with_the_runs_it_kept(local_sweep, tmp_path):
    path = tmp_path / "sweep.json"
    study = subprocess.Popen(experiment("--jobs", "2", "--json", str(path)), stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: _journal_runs(path) >= 2 or study.poll() is not None, 240.0, "two finished runs")
        study.send_signal(signal.SIGINT)
        _, err = study.communicate(timeout=60)
    finally:
        study.kill()
    assert study.returncode == 130, err
    assert f"the finished runs are in {path}: --resume {path} runs the rest" in err
    kept = _journal_runs(path)
    assert 2 <= kept < RUNS
    resumed = subprocess.run(
        experiment("--jobs", "2", "--resume", str(path)), capture_output=True, text=True, timeout=300
    )
    assert resumed.returncode == 0, resumed.stderr
    assert f"{kept} taken from {path}" in resumed.stdout
    assert _document(path) == _document(local_sweep)


def test_a_journal_of_another_study_is_refused(local_sweep, tmp_path):
    journal = tmp_path / "other.json"
    journal.write_text('{"format": "stepclimb-study-journal 1", "study": "0123456789abcdef"}\n')
    refused = subprocess.run(experiment("--resume", str(journal)), capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "a journal of another study" in refused.stderr, refused.stderr
    finished = subprocess.run(experiment("--resume", str(local_sweep)), capture_output=True, text=True, timeout=120)
    assert finished.returncode == 2 and "not a study journal" in finished.stderr, finished.stderr
