"""stepclimb-bringup --sim on simulated time: the same drive as fast as the machine can and at real
time keeps every control period in lock with the physics, and climbs alike (within the spread of
one seed run again)."""

from __future__ import annotations

import bisect
import math
import os
import re
import threading

import pytest
from sim_drive import SETTLE, drive, tick_accounting

from stepclimb_ros.nodes.clock import CLOCK_TIMEOUT
from stepclimb_ros.sim.lockstep import LOCKSTEP_TIMEOUT, MAX_GAP

pytestmark = [pytest.mark.graph, pytest.mark.timeout(900)]

STEP_HEIGHT = 0.04
"""m. Not 65 mm: there this simulator's climb sits at a cliff (issue 18), where the sensors' seed
alone moves the average slip from 6.2 % to 28 %. At 40 mm every run climbs without a stall."""
SLIP_TOLERANCE = {"front": 0.046, "middle": 0.018, "rear": 0.018, "average": 0.018}
"""Slip is a fraction; per row, 1.3 times the range that 28 drives of seed 1 spanned (factors 0,
0.5, 1 and 5, each beside a second drive, 2026-12-17; no factor set apart from another): front
1.04-4.58 %, middle 0.44-1.84 %, rear 0.41-1.75 %, average 0.85-2.26 %, with the ideal tilt
sensor then the default. 8 drives with the sensors as modelled now (the inclinometer, the IMU, the
potentiometers' linearity, the latencies; factors 0 and 1) fell inside that: front 2.25-3.45 %,
middle 0.86-1.75 %, rear 0.69-1.60 %, average 1.30-2.11 %. Two runs of one seed do
not repeat: within a tick, a teleop's cmd_vel races the clock (the command takes effect one tick
earlier or later) and the climb amplifies it. So slip only says the two drives climbed alike; what
the factor could break, the lock, is checked period by period (``tick_accounting``)."""
ROTATION_TOLERANCE = 0.10
"""rad/s of RMS rotation error, average of the rows: 1.3 times the range of the 10 drives with the
sensors as modelled now, 0.283-0.359 (the 8 above, and a fresh clone's pair beside a CPU burner,
0.359 at factor 0 and 0.287 at 1, which failed the earlier 0.06). The 28 drives with the ideal
tilt sensor spanned 0.291-0.337."""
RECORDER_LOSSES = 5
"""Driver periods, polls and answers a bag may lack while the lockstep saw them all (no wait late):
the recorder's losses: 1 or 2 in 4 of 39 drives measured (``sim_drive.tick_accounting``). A graph
out of lock also runs periods twice, which no loss explains."""
PHASE_TOLERANCE = 0.06
"""s: the climbing phase's start and end, from the drive's start (the first ``wheel_reference``
that moves a wheel, ``sim_drive``'s ``drive_start``). With the teleop's start at 4 s of simulated
time (``sim_drive.SETTLE``), 18 of those drives started the phase at 5.045-5.055 s and ended it
at 7.465-7.505 s. The teleop is outside the lockstep: in a fresh clone's run on 2026-12-25 the
drive as fast as possible got its first command 0.74 s of simulated time late (the first moving
reference at 4.74 s, against 4.00 at real time), and its phase started at 5.785 s against 5.045
s: 1.045 s after the drive's start in both, and ended 3.475 s and 3.515 s after it."""


def test_a_drive_as_fast_as_possible_matches_the_same_drive_at_real_time(tmp_path) -> None:
    """Both drives side by side, each graph on its own DDS domain."""
    own = int(os.environ["ROS_DOMAIN_ID"])
    domains = {0.0: own, 1.0: own + 30 if own + 30 <= 232 else own - 30}
    results: dict[float, dict] = {}
    errors: list[BaseException] = []

    def run(factor: float) -> None:
        try:
            results[factor] = drive(
                tmp_path / f"factor_{factor:g}", factor, seed=1, domain_id=domains[factor], step_height=STEP_HEIGHT
            )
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
    assert "as fast as possible" in fast["simulation"] and "asked 1x" in real["simulation"], (
        fast["simulation"],
        real["simulation"],
    )
    runs = f"(factor 0: {fast['simulation']}; factor 1: {real['simulation']})"
    for factor, result in results.items():
        _in_lock(result, f"factor {factor:g} {runs}")
    for row, tolerance in SLIP_TOLERANCE.items():
        assert abs(fast["slip"][row] - real["slip"][row]) <= tolerance, (
            f"{row} slip {fast['slip'][row]:.4f} at factor 0, {real['slip'][row]:.4f} at 1 {runs}"
        )
    rotation = {factor: result["rotation_error"]["average"] for factor, result in results.items()}
    assert abs(rotation[0.0] - rotation[1.0]) <= ROTATION_TOLERANCE, (
        f"rotation error {rotation[0.0]:.4f} at factor 0, {rotation[1.0]:.4f} at 1 {runs}"
    )
    for which, name in ((0, "start"), (1, "end")):
        times = {factor: result["phase_s"][which] - result["drive_start"] for factor, result in results.items()}
        assert abs(times[0.0] - times[1.0]) <= PHASE_TOLERANCE, (
            f"climbing phase {name} {times[0.0]:.3f} s after the drive's start at factor 0, {times[1.0]:.3f} s at 1 "
            f"(drive starts {fast['drive_start']:.3f} and {real['drive_start']:.3f} s)"
        )


TICKED = ("/wheel_states", "/joint_states")
"""The topics whose stamps say the driver's periods and the joint-state node's publications."""


def test_on_arrival_the_graph_holds_the_lock_and_answers_each_reading_as_its_imu_sample_arrives(
    tmp_path, params_path
) -> None:
    """``publish_on: arrival`` and the IMU on the board's clock, as fast as the machine can: no
    wait late, the joint states every 10 ms at the board's stamps (2 ms after each reading),
    none missing or twice, and the reference answering each 3 ms later, where the IMU's sample
    of that instant arrives (its latency 5 ms), not at the next 10 ms tick as on the timer; or
    at the board's stamp itself, where the reference node had not yet taken the ``/clock`` of
    that instant (DDS does not order it against ``joint_states``: 11 of 1449 in a drive on
    2026-12-25)."""
    from stepclimb_ros.bags.analysis import read_bag
    from stepclimb_ros.core.vehicle import load_vehicle

    text = params_path.read_text()
    for default, arrival in (
        ("publish_on: timer ", "publish_on: arrival"),
        ("imu_on_board_clock: false", "imu_on_board_clock: true"),
    ):
        assert default in text
        text = text.replace(default, arrival)
    params = tmp_path / "arrival.yaml"
    params.write_text(text)
    bag = tmp_path / "bag"
    result = drive(bag, 0.0, seed=1, domain_id=int(os.environ["ROS_DOMAIN_ID"]), step_height=STEP_HEIGHT, params=params)
    what = f"on arrival ({result['simulation']})"
    assert " 0 waits late" in result["simulation"], what
    data = read_bag(bag, load_vehicle(params))
    # From 0.1 s on: the lockstep waits for a node once it has seen it, and before that, with the
    # clock out at every delivery, a first period can run off the grid (beside two CPU burners the
    # driver's first wheel_states was stamped 0.022 s).
    wheel_states, joint_states = ([t for t in data.series[topic].times if t >= 0.1] for topic in TICKED)
    ticks = tick_accounting(wheel_states, joint_states, [], sample_latency=0.002)
    assert not {k: v for k, v in ticks.items() if k.endswith(("_repeated", "_off_grid")) and v}, (what, ticks)
    assert ticks["driver_missing"] + ticks["poll_missing"] <= RECORDER_LOSSES, (what, ticks)
    answers = sorted(data.series["/wheel_reference"].times)
    delays = []
    for stamp in data.series["/joint_states"].times:
        index = bisect.bisect_left(answers, stamp - 1e-6)
        delays.append(round(answers[index] - stamp, 6) if index < len(answers) else math.inf)
    late = [d for d in delays if d not in (0.0, 0.003)]
    assert len(late) <= RECORDER_LOSSES, f"{what}: joint states answered after {sorted(set(late))} s"
    assert 2 * delays.count(0.003) > len(delays), f"{what}: {delays.count(0.003)} of {len(delays)} at 3 ms"


def _in_lock(result: dict, what: str) -> None:
    """No wait late, no period run twice or off the grid, no more lost than the recorder loses."""
    assert " 0 waits late" in result["simulation"], f"{what}: the lockstep timed out ({result['simulation']})"
    ticks = result["ticks"]
    twice = {k: v for k, v in ticks.items() if k.endswith(("_repeated", "_off_grid")) and v}
    assert not twice, f"{what}: the graph was out of lock: {ticks}"
    lost = ticks["driver_missing"] + ticks["poll_missing"] + ticks["unanswered_joint_states"]
    assert lost <= RECORDER_LOSSES, f"{what}: {lost} periods or answers missing from the bag: {ticks}"


STOP = max(CLOCK_TIMEOUT, LOCKSTEP_TIMEOUT) + 0.5
"""s of wall time each stop lasts: longer than both deadlines of the simulated graph."""


def test_a_drive_stopped_with_ctrl_z_and_continued_holds_the_lock_and_the_pace(tmp_path) -> None:
    """SIGSTOP, as Ctrl-Z in the terminal of a ``stepclimb-bringup --sim`` does, twice during the
    climb for longer than the lockstep's deadline and the nodes' clock watchdog, then SIGCONT: the
    simulation goes on where it stood. The stopped process held the nodes with the physics, so
    neither deadline may count the stop: no wait late, no stopped clock reported. Before the
    deadlines counted running time, a 4 s stop broke the lock in 1 of 4 drives at factor 0 (a
    sensor poll lost); the deterministic check is ``test_lockstep``'s stopped child. At factor 1
    the simulation then goes on at 1x: its wall time holds both stops (less one ``MAX_GAP`` each,
    and 0.5 s of margin), where racing to make up for them would have taken it back toward the
    simulated time (measured with the pacing on plain wall time: 19.3 s for 14.5 s simulated,
    under the bound of 20.5; one 4 s stop at factor 1 now takes 18.4 s)."""
    result = drive(
        tmp_path / "stopped",
        1.0,
        seed=1,
        domain_id=int(os.environ["ROS_DOMAIN_ID"]),
        step_height=STEP_HEIGHT,
        pauses=[(SETTLE + 1.0, STOP), (SETTLE + 2.5, STOP)],
    )
    _in_lock(result, "stopped twice")
    assert not result["clock_stalls"], result["clock_stalls"]
    found = re.search(r"simulation: ([\d.]+) s simulated in ([\d.]+) s", result["simulation"])
    assert found is not None, result["simulation"]
    simulated, wall = float(found[1]), float(found[2])
    assert wall >= simulated + 2 * (STOP - MAX_GAP) - 0.5, f"it raced to make up for the stops: {result['simulation']}"
