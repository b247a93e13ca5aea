"""Benchmark: stepclimb-analyze on a 10-minute bag of every topic of a simulated run.

The bag is table2's configuration run (the experiment runner's samples at 100 Hz: joint_states,
wheel_reference, wheel_states, ground_truth/wheels, ground_truth/odometry, diagnostics) repeated
end to end with shifted times until it spans 600 s, written with the package's bag writer
(mcap). Prints the bag's size and messages and the analysis time (median of 3), beside the time
rosbags alone takes to read every message of it; merges the figures into bench/results.json.

    .venv/bin/python bench/bench_analyze.py
"""

from __future__ import annotations

import dataclasses
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from results import entry, record  # bench/ is on sys.path when run as a script

from stepclimb_ros.core.reference import Mode
from stepclimb_ros.core.vehicle import load_vehicle
from stepclimb_ros.sim.config import SimulationConfig
from stepclimb_ros.sim.experiment import ClimbRecord, run_climb
from stepclimb_ros.sim.run_bag import write_run_bag
from stepclimb_ros.sim.world import terrain_edges

if TYPE_CHECKING:
    from collections.abc import Callable

ROOT = Path(__file__).resolve().parents[1]
DURATION = 600.0
REPEATS = 3


def long_record(record: ClimbRecord, duration: float) -> ClimbRecord:
    """``record`` repeated with its times shifted until it spans ``duration`` seconds."""
    span = record.time[-1] - record.time[0] + 1.0 / record.rate
    copies = int(np.ceil(duration / span))
    longer = ClimbRecord(rate=record.rate)
    for name in (f.name for f in dataclasses.fields(ClimbRecord) if f.name != "rate"):
        values = getattr(record, name)
        if name == "time":
            setattr(longer, name, [t + k * span for k in range(copies) for t in values])
        else:
            setattr(longer, name, [v for _ in range(copies) for v in values])
    return longer


def main() -> None:
    from stepclimb_ros.core.params_file import load_params_file

    params = ROOT / "config" / "stepclimb.yaml"
    vehicle = load_vehicle(params)
    config = SimulationConfig.from_parameters(load_params_file(params))
    result = run_climb(vehicle, config, Mode.CONFIGURATION)
    long = dataclasses.replace(result, record=long_record(result.record, DURATION))
    with tempfile.TemporaryDirectory() as directory:
        bag = Path(directory) / "ten_minutes"
        messages = write_run_bag(bag, long, vehicle, terrain_edges(config))
        size = sum(f.stat().st_size for f in bag.iterdir()) / 2**20
        from rosbags.highlevel import AnyReader

        def read_all() -> None:
            with AnyReader([bag]) as reader:
                for connection, _, raw in reader.messages():
                    reader.deserialize(raw, connection.msgtype)

        def timed(run: Callable[[], object]) -> float:
            start = time.perf_counter()
            run()
            return time.perf_counter() - start

        reading = statistics.median(timed(read_all) for _ in range(REPEATS))
        command = [str(Path(sys.executable).parent / "stepclimb-analyze"), "--no-progress", str(bag)]
        analysing = statistics.median(
            timed(lambda: subprocess.run(command, check=True, capture_output=True)) for _ in range(REPEATS)
        )
    print(
        f"a {DURATION / 60:.0f}-minute bag of every topic of a simulated run: {messages} messages, {size:.1f} MiB "
        "(mcap)"
    )
    print(f"  stepclimb-analyze, the whole command       {analysing:6.2f} s (median of {REPEATS})")
    print(f"  rosbags alone, reading every message       {reading:6.2f} s")
    record([entry("analyze_ten_minute_bag", analysing, "s", reading)])


if __name__ == "__main__":
    main()
