"""RunningTime: wall time while the process runs; a stop counts as one capped gap."""

from __future__ import annotations

import time

import pytest

from stepclimb_ros.core import running_time
from stepclimb_ros.core.running_time import RunningTime


class SteppedClock:
    """``time.monotonic`` under the test's control."""

    def __init__(self) -> None:
        self.now = 100.0

    def monotonic(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> SteppedClock:
    stepped = SteppedClock()
    monkeypatch.setattr(running_time, "time", stepped)
    return stepped


def test_checks_closer_than_the_gap_count_in_full(clock: SteppedClock) -> None:
    measure = RunningTime(max_gap=0.25)
    start = measure.now()
    for _ in range(30):
        clock.now += 0.1
        measure.now()
    assert measure.now() - start == pytest.approx(3.0)


def test_a_stop_counts_as_one_gap_at_most(clock: SteppedClock) -> None:
    measure = RunningTime(max_gap=0.25)
    start = measure.now()
    clock.now += 0.1
    assert measure.now() - start == pytest.approx(0.1)
    clock.now += 60.0  # SIGSTOP, Ctrl-Z, a paused machine
    assert measure.now() - start == pytest.approx(0.35)
    clock.now -= 1.0  # the monotonic clock cannot go back, but a reading must never subtract
    assert measure.now() - start == pytest.approx(0.35)


def test_on_the_real_clock_it_follows_the_wall() -> None:
    measure = RunningTime(max_gap=0.25)
    running = measure.now()
    start = time.monotonic()  # after the first reading: the running time spans at least the loop
    while time.monotonic() - start < 0.05:
        measure.now()
    assert 0.05 <= measure.now() - running <= time.monotonic() - start + 0.001


@pytest.mark.parametrize("max_gap", [0.0, -1.0, float("nan")])
def test_the_gap_must_be_positive(max_gap: float) -> None:
    with pytest.raises(ValueError, match=f"max_gap = {max_gap!r}"):
        RunningTime(max_gap)
