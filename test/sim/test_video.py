"""sim/video.py's Film as an observer of run_climb: frames at 25 per simulated second, the
observer it wraps still called at every reference period. MuJoCo picks its OpenGL backend when
it is imported, so the run is in a child process started with MUJOCO_GL=egl."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from stepclimb_ros.sim.video import VideoUnavailableError, check_rendering

SCRIPT = """
import json, sys
from pathlib import Path
from stepclimb_ros.core.reference import Mode
from stepclimb_ros.core.vehicle import load_vehicle
from stepclimb_ros.share import default_params_path
from stepclimb_ros.sim.config import SimulationConfig
from stepclimb_ros.sim.experiment import run_climb
from stepclimb_ros.sim.video import filming

times = []
with filming(Path(sys.argv[1]), "run", then=lambda now, *_: times.append(now)) as film:
    run_climb(load_vehicle(default_params_path()), SimulationConfig(), Mode.FIXED, time_limit=0.5, observer=film)
print(json.dumps({"frames": film.frames, "times": times}))
"""


def test_a_film_shoots_every_40_ms_and_passes_every_period_on(tmp_path) -> None:
    environment = {**os.environ, "MUJOCO_GL": "egl"}
    try:
        check_rendering(environment)
    except VideoUnavailableError as exc:
        pytest.skip(str(exc))
    completed = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True, text=True, env=environment, timeout=120
    )
    assert completed.returncode == 0, completed.stderr
    result = json.loads(completed.stdout.splitlines()[-1])
    times = result["times"]
    assert len(times) == 50 and times[0] == 0.0  # every 10 ms reference period of the 0.5 s run
    assert result["frames"] == 13  # 0, 40, ..., 480 ms
    assert (tmp_path / "run.mp4").stat().st_size > 1000
