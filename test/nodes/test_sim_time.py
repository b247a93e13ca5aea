"""stepclimb-bringup --sim on simulated time: the same drive as fast as the machine can and at real
time gives the same Table 2 figures, within the noise of the sensors' seed."""

from __future__ import annotations

import os
import threading

import pytest
from sim_drive import drive

pytestmark = [pytest.mark.graph, pytest.mark.timeout(900)]

STEP_HEIGHT = 0.04
"""m. Not 65 mm: there this simulator's climb sits at a cliff (issue 18), where the sensors' seed
alone moves the average slip from 6.2 % to 28 % (seeds 1-3 at factor 0) and no comparison of two
single runs can be tight. At 40 mm every run climbs without a stall."""
SLIP_TOLERANCE = 0.015
"""Slip is a fraction: 1.5 percentage points per row. Measured at 40 mm, seeds 1, 2, 3 at factor
0: front 2.86 / 2.73 / 1.63 %, middle 1.45 / 0.62 / 0.87 %, rear 1.16 / 0.75 / 0.84 %, average
1.83 / 1.37 / 1.11 %: the seed's spread is up to 1.2 points a row, and the factor may not move a
row more than that plus a little; seed 1 at factor 1 gave 2.43 / 1.08 / 1.18 / 1.57 %."""
ROTATION_TOLERANCE = 0.12
"""rad/s of RMS rotation error per row. The seeds 1-3 at factor 0 spread 0.014-0.031 a row, but
seed 1 alone, run again, spreads as wide: on the middle row 0.431, 0.400, 0.408 at factor 0 and
0.449, 0.465, 0.500, 0.456 at 1 (quiet, in fresh clones, beside a burner), with no lockstep wait
late. Within one tick the driver's period and the reference answering the same sample race, as do
a teleop's commands and the clock, and the climb amplifies it; the largest difference of a pair
was 0.093. A graph off simulated time (timeouts judged on the wall clock) moves them far more."""
PHASE_TOLERANCE = 0.1
"""s: the climbing phase's length (2.43-2.45 s in those runs). Its start is not compared: it
follows the first cmd_vel, and a teleop that finds /clock late starts late (0.43 s once)."""


def test_a_drive_as_fast_as_possible_matches_the_same_drive_at_real_time(tmp_path) -> None:
    """Both drives side by side, each graph on its own DDS domain."""
    own = int(os.environ["ROS_DOMAIN_ID"])
    domains = {0.0: own, 1.0: own + 30 if own + 30 <= 232 else own - 30}
    results: dict[float, dict] = {}
    errors: list[BaseException] = []

    def run(factor: float) -> None:
        try:
            results[factor] = drive(tmp_path / f"factor_{factor:g}", factor, seed=1, domain_id=domains[factor], step_height=STEP_HEIGHT)
        except BaseException as exc:  # reported below, in the test's thread
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(factor,)) for factor in domains]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if errors:
        raise errors[0]
    fast, real = results[0.0], results[1.0]
    assert "as fast as possible" in fast["simulation"] and "asked 1x" in real["simulation"], (fast["simulation"], real["simulation"])
    runs = f"(factor 0: {fast['simulation']}; factor 1: {real['simulation']})"  # late waits would say the lock broke
    for row in ("front", "middle", "rear", "average"):
        assert abs(fast["slip"][row] - real["slip"][row]) <= SLIP_TOLERANCE, f"{row} slip {fast['slip'][row]:.4f} at factor 0, {real['slip'][row]:.4f} at 1 {runs}"
        assert abs(fast["rotation_error"][row] - real["rotation_error"][row]) <= ROTATION_TOLERANCE, (
            f"{row} rotation error {fast['rotation_error'][row]:.4f} at factor 0, {real['rotation_error'][row]:.4f} at 1 {runs}"
        )
    length = {factor: result["phase_s"][1] - result["phase_s"][0] for factor, result in results.items()}
    assert abs(length[0.0] - length[1.0]) <= PHASE_TOLERANCE, f"climbing phase {length[0.0]:.3f} s at factor 0, {length[1.0]:.3f} s at 1"
