"""Benchmark: one configuration-based reference update for the 7-wheel prototype.

The default is the row-median estimate of wheel 4's velocity on the ground-aligned link tree; the
per-command part is kept while the twist holds, so "twist ramping" shows a new command every call.

Target (issues 2 and 10): median under 20 microseconds on the project's 2-core machine. Prints figures;
it asserts nothing, because these machines are shared and noisy.

    make bench            # or: .venv/bin/python bench/bench_reference.py
"""

from __future__ import annotations

import itertools
import statistics
from pathlib import Path

import numpy as np
from results import entry, measure_together, record  # bench/ is on sys.path when run as a script

from stepclimb_ros.core.front_path import FrontRowPath
from stepclimb_ros.core.kinematics import BodyTwist
from stepclimb_ros.core.reference import BodyVelocity, Mode, ReferenceGenerator
from stepclimb_ros.core.vehicle import load_vehicle

PARAMS = Path(__file__).resolve().parents[1] / "config" / "stepclimb.yaml"
BATCH = 200
SAMPLES = 300


def main() -> None:
    vehicle = load_vehicle(PARAMS)
    generator = ReferenceGenerator(vehicle)
    rng = np.random.default_rng(0)
    angles = rng.uniform(-0.3, 0.3, 4).tolist()
    rates = rng.uniform(-1.0, 1.0, 4).tolist()
    twist = BodyTwist(0.25, 0.05, 0.1)
    ramp = itertools.cycle([BodyTwist(0.25 * k / 100, 0.05, 0.1) for k in range(1, 101)])
    cases = {
        "configuration, list input": lambda: generator.compute(twist, angles, rates, Mode.CONFIGURATION),
        "configuration, twist ramping": lambda: generator.compute(next(ramp), angles, rates),
        "configuration, Eq. 13": lambda: generator.compute(twist, angles, rates, body_velocity=BodyVelocity.EQ13),
        "configuration, ndarray input": lambda: generator.compute(twist, np.array(angles), np.array(rates)),
        "fixed": lambda: generator.compute(twist, angles, rates, Mode.FIXED),
        "front_path memory update": _front_path_update(vehicle, angles),
    }
    print(f"reference update, 7 wheels, {SAMPLES} samples of {BATCH} calls, the cases in turn (microseconds per call)")
    medians = {}
    for name, samples in measure_together(cases, BATCH, SAMPLES).items():
        samples.sort()
        p99 = samples[int(0.99 * (len(samples) - 1))]
        medians[name] = (statistics.median(samples), p99)
        print(f"  {name:<30} median {medians[name][0]:6.2f}  p99 {p99:6.2f}  min {samples[0]:6.2f}")
    print(
        "target: configuration median < 20 us; against the fixed one, measured alike: "
        f"{medians['configuration, list input'][0] / medians['fixed'][0]:.2f}x"
    )
    # Each beside the fixed reference's update, the floor of a call through the same interface.
    fixed = medians["fixed"][0]
    record(
        [
            entry(f"reference_update {name} median", median, "us", fixed)
            for name, (median, _) in medians.items()
            if name != "fixed"
        ]
        + [
            entry(f"reference_update {name} p99", p99, "us", medians["fixed"][1])
            for name, (_, p99) in medians.items()
            if name != "fixed"
        ]
    )


def _front_path_update(vehicle, angles):
    """``body_velocity: front_path``'s extra work per joint state (core/front_path.py), in steady
    state: driving at 0.1 m/s, 100 joint states a second, the memory as full as the wheelbase makes it."""
    path = FrontRowPath(vehicle)
    clock = itertools.count()
    for _ in range(1000):
        path.update(next(clock) * 0.01, angles, 0.1)
    return lambda: path.update(next(clock) * 0.01, angles, 0.1)


if __name__ == "__main__":
    main()
