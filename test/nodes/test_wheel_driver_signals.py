"""A signal that would end a running wheel driver (SIGINT, SIGTERM, and SIGHUP, SIGUSR1, SIGUSR2,
SIGQUIT, SIGALRM, which killed it with the last torque on the wheels before): zero torque and
disabled at every motor driver, exit 0."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from stepclimb_ros.nodes.process import STOPPING_SIGNALS

pytestmark = pytest.mark.graph
HARNESS = Path(__file__).with_name("wheel_driver_harness.py")


def _as_in_a_terminal() -> None:
    """Every stopping signal at its default, as a process started in a terminal has them: the
    suite itself may run under nohup or as a background job, which ignore SIGHUP, SIGINT, SIGQUIT."""
    for name in STOPPING_SIGNALS:
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_DFL)


def _as_a_background_job() -> None:
    _as_in_a_terminal()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a shell starts `cmd &`


@pytest.mark.parametrize(
    ("signum", "inherited"),
    [
        (s, _as_in_a_terminal)
        for s in (
            signal.SIGINT,
            signal.SIGTERM,
            signal.SIGHUP,
            signal.SIGUSR1,
            signal.SIGUSR2,
            signal.SIGQUIT,
            signal.SIGALRM,
        )
    ]
    + [(signal.SIGINT, _as_a_background_job)],
    ids=lambda v: (
        signal.Signals(v).name
        if isinstance(v, int)
        else ("SIGINT inherited ignored" if v is _as_a_background_job else "default")
    ),
)
def test_signal_zeroes_every_wheel_and_exits_cleanly(signum, inherited) -> None:
    process = subprocess.Popen(
        [sys.executable, str(HARNESS), f"sig-{uuid.uuid4().hex[:8]}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=inherited,
    )
    try:
        deadline = time.monotonic() + 30
        assert process.stdout is not None
        line = ""
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            if line.strip() == "moving" or not line:
                break
        if line.strip() != "moving":
            process.kill()
            pytest.fail(f"wheels never moved: {process.communicate(timeout=10)}")
        process.send_signal(signum)
        out, err = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
    report = json.loads(out.strip().splitlines()[-1])
    assert report["moved"]
    assert report["status"] == 0 and process.returncode == 0, err
    assert all(t == 0.0 for t in report["torques"].values()), report
    assert not any(report["enabled"].values()), report
