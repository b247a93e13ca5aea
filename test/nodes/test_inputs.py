"""The backlog rule for unstamped messages after a node stood still (nodes/inputs.py's StallWatch),
on a clock the test moves."""

from __future__ import annotations

import pytest

from stepclimb_ros.nodes import inputs
from stepclimb_ros.nodes.inputs import BACKLOG_DRAIN, BACKLOG_WAIT, CONTROL_SUBSCRIPTION_QOS, StallWatch

TIMEOUT = 0.5
"""s: the node's command timeout, what a gap between callbacks must pass to be a stand-still."""


@pytest.fixture
def clock(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(inputs.time, "monotonic", lambda: now[0])
    return now


def _after_a_stall(clock) -> StallWatch:
    watch = StallWatch()
    clock[0] += 1.0  # SIGSTOP for 1 s: no callback
    watch.ran(TIMEOUT)
    assert watch.stall == pytest.approx(1.0)
    return watch


def test_without_a_stall_nothing_is_backlog(clock) -> None:
    watch = StallWatch()
    for _ in range(20):
        clock[0] += 0.01
        watch.ran(TIMEOUT)
        assert not watch.backlog()


def test_the_queued_ones_are_backlog_however_slowly_they_come_out(clock) -> None:
    """A starved executor hands the queue out over more than BACKLOG_DRAIN: each of the queue's
    depth is still backlog, and the next, fresh, is obeyed."""
    watch = _after_a_stall(clock)
    depth = CONTROL_SUBSCRIPTION_QOS.depth
    for _ in range(depth):
        clock[0] += 1.5 * BACKLOG_DRAIN / depth
        watch.ran(TIMEOUT)
        assert watch.backlog()
    clock[0] += 0.05
    watch.ran(TIMEOUT)
    assert not watch.backlog()
    clock[0] += 0.05
    watch.ran(TIMEOUT)
    assert not watch.backlog()


def test_a_publisher_that_goes_on_is_refused_for_the_window_then_obeyed(clock) -> None:
    watch = _after_a_stall(clock)
    taken = []
    for _ in range(40):  # 50 Hz for 0.8 s after the stand-still
        clock[0] += 0.02
        watch.ran(TIMEOUT)
        taken.append(watch.backlog())
    refused = taken.index(False)
    assert all(taken[:refused]) and not any(taken[refused:])
    assert refused == pytest.approx(BACKLOG_DRAIN / 0.02, abs=1.0)  # the window, longer than five at 50 Hz


def test_a_first_command_long_after_the_stall_is_fresh(clock) -> None:
    watch = _after_a_stall(clock)
    for _ in range(int(1.2 * BACKLOG_WAIT / 0.01)):  # the timer runs; no command comes
        clock[0] += 0.01
        watch.ran(TIMEOUT)
    assert not watch.backlog()
