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


def test_a_queue_that_comes_out_slowly_is_backlog_until_it_pauses(clock) -> None:
    """A starved executor hands a queue out over more than BACKLOG_DRAIN, and more of it than the
    subscription's depth (DDS refills the reader's history while it is taken): every one is
    backlog until a pause of BACKLOG_DRAIN, and the first after the pause is obeyed."""
    watch = _after_a_stall(clock)
    for _ in range(4 * CONTROL_SUBSCRIPTION_QOS.depth):  # 20 queued commands over 1 s
        clock[0] += 0.05
        watch.ran(TIMEOUT)
        assert watch.backlog()
    clock[0] += BACKLOG_DRAIN + 0.01  # the queue is empty: the operator had stopped
    watch.ran(TIMEOUT)
    assert not watch.backlog()
    clock[0] += 0.02
    watch.ran(TIMEOUT)
    assert not watch.backlog()


def test_a_publisher_that_goes_on_is_obeyed_from_backlog_wait_after_the_stall(clock) -> None:
    watch = _after_a_stall(clock)
    taken = []
    for _ in range(int(1.5 * BACKLOG_WAIT / 0.02)):  # 50 Hz, no pause
        clock[0] += 0.02
        watch.ran(TIMEOUT)
        taken.append(watch.backlog())
    refused = taken.index(False)
    assert all(taken[:refused]) and not any(taken[refused:])
    assert refused == pytest.approx(BACKLOG_WAIT / 0.02, abs=1.0)


def test_a_first_command_long_after_the_stall_is_fresh(clock) -> None:
    watch = _after_a_stall(clock)
    for _ in range(int(1.2 * BACKLOG_WAIT / 0.01)):  # the timer runs; no command comes
        clock[0] += 0.01
        watch.ran(TIMEOUT)
    assert not watch.backlog()
