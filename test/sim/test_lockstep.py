"""The lockstep's rules, ROS-free: what is due when, what a wait waits for, what a timeout costs."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from typing import TYPE_CHECKING

import pytest
from sim_drive import stop_for

from stepclimb_ros.sim.lockstep import Lockstep

if TYPE_CHECKING:
    from collections.abc import Callable

DRIVER, POLL = 0.005, 0.01  # s: the wheel driver's and the joint-state node's default periods


def stepped(lockstep: Lockstep, now: float) -> float:
    """One clock tick as the session makes it; returns the wall seconds the wait took."""
    lockstep.advance(now)
    start = time.monotonic()
    lockstep.wait(now)
    return time.monotonic() - start


def answer_later(delay: float, action: Callable[[], object]) -> threading.Thread:
    def later() -> None:
        time.sleep(delay)
        action()

    thread = threading.Thread(target=later)
    thread.start()
    return thread


def answered_in_turn(
    lockstep: Lockstep, now: float, first: Callable[[], object], joint_stamp: float, reference_stamp: float
) -> float:
    """Step to ``now`` while the graph, 50 ms apart: does ``first`` (a poll, an IMU sample taken),
    publishes the ``joint_states`` stamped ``joint_stamp``, then the reference stamped
    ``reference_stamp``. Returns the wall seconds the wait took: 0.15 s or more when it waited
    for all three."""

    def graph() -> None:
        for action in (
            first,
            lambda: lockstep.joint_states_published(joint_stamp),
            lambda: lockstep.reference_published(reference_stamp),
        ):
            time.sleep(0.05)
            action()

    thread = threading.Thread(target=graph)
    thread.start()
    took = stepped(lockstep, now)
    thread.join()
    return took


def test_the_clock_period_is_the_common_divisor_of_every_timer() -> None:
    assert Lockstep().expect(DRIVER, POLL, other_periods=(0.01, 1.0)) == 5_000_000
    assert Lockstep().expect(1 / 300, POLL) == 1  # 3333333 ns and 10 ms share only 1 ns: every step
    assert Lockstep().expect(None, None) == 0


def test_nothing_is_waited_for_before_a_participant_is_seen() -> None:
    lockstep = Lockstep(timeout=0.2)
    lockstep.expect(DRIVER, POLL)
    assert stepped(lockstep, 0.005) < 0.05 and stepped(lockstep, 0.010) < 0.05
    assert lockstep.late == 0 and lockstep.waits == 0


def test_a_due_driver_period_is_waited_for_until_its_stamp_comes() -> None:
    lockstep = Lockstep(timeout=2.0)
    lockstep.expect(DRIVER, None)
    assert stepped(lockstep, 0.005) < 0.05  # the driver not seen yet
    lockstep.driver_ran(0.005)
    assert stepped(lockstep, 0.006) < 0.05  # a clock of 1 ms: no driver period ends at 6 ms
    thread = answer_later(0.1, lambda: lockstep.driver_ran(0.010))
    took = stepped(lockstep, 0.010)
    thread.join()
    assert 0.09 <= took < 1.0 and lockstep.late == 0


def test_a_participant_that_does_not_answer_costs_one_timeout_then_is_not_expected() -> None:
    lockstep = Lockstep(timeout=0.1)
    lockstep.expect(DRIVER, None)
    stepped(lockstep, 0.005)
    lockstep.driver_ran(0.005)
    assert stepped(lockstep, 0.010) == pytest.approx(0.1, abs=0.08)
    assert lockstep.late == 1 and lockstep.driver.late == 1
    assert stepped(lockstep, 0.015) < 0.05  # not waited for again until it is seen
    lockstep.driver_ran(0.015)
    thread = answer_later(0.05, lambda: lockstep.driver_ran(0.020))
    assert stepped(lockstep, 0.020) >= 0.04
    thread.join()


STOPPED_CHILD = """
import sys, threading, time
from stepclimb_ros.sim.lockstep import Lockstep
lockstep = Lockstep(timeout=2.0)
lockstep.expect(0.005, None)
lockstep.advance(0.005)
lockstep.wait(0.005)
lockstep.driver_ran(0.005)

def answer_after_the_stop():
    last = time.monotonic()
    while time.monotonic() - last < 1.0:  # a gap of a second: the process was stopped
        last = time.monotonic()
        time.sleep(0.01)
    time.sleep(0.2)
    lockstep.driver_ran(0.010)

threading.Thread(target=answer_after_the_stop).start()
print("waiting", flush=True)
lockstep.advance(0.010)
lockstep.wait(0.010)
print(lockstep.late, lockstep.status()["lockstep wheel driver (wheel_states)"], flush=True)
"""


def test_a_stop_of_the_process_during_a_wait_does_not_count_against_its_deadline() -> None:
    """Ctrl-Z, SIGSTOP or a paused machine stops the nodes with the simulation: the answer comes
    0.2 s after the process continues and must still be waited for, though the stop (3 s) was
    longer than the deadline (2 s). On plain wall time the wait ended late at once."""
    child = subprocess.Popen(
        [sys.executable, "-c", STOPPED_CHILD], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout is not None and child.stdout.readline() == "waiting\n"
        stop_for(child, 3.0)
        out, err = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode == 0, err
    assert out.startswith("0 last 0.010 s"), out


def test_a_stamp_ahead_of_simulated_time_is_ignored() -> None:
    """A foreign publisher's future stamp would satisfy every wait that follows: it counts as nothing."""
    lockstep = Lockstep(timeout=0.1)
    lockstep.expect(DRIVER, None)
    lockstep.advance(0.005)
    lockstep.driver_ran(1e6)
    assert not lockstep.driver.expected


def test_the_joint_chain_waits_for_the_poll_the_joint_states_and_the_reference_in_turn() -> None:
    lockstep = Lockstep(timeout=2.0)
    lockstep.expect(None, POLL)
    lockstep.advance(0.010)
    lockstep.sensors_polled(0.010, 0.010)  # the first poll, and its answers: every participant now seen
    lockstep.joint_states_published(0.010)
    lockstep.reference_published(0.010)
    stepped(lockstep, 0.010)
    took = answered_in_turn(lockstep, 0.020, lambda: lockstep.sensors_polled(0.020, 0.020), 0.020, 0.020)
    assert 0.14 <= took < 1.5 and lockstep.late == 0


def test_close_ends_a_wait_at_once() -> None:
    lockstep = Lockstep(timeout=5.0)
    lockstep.expect(DRIVER, None)
    stepped(lockstep, 0.005)
    lockstep.driver_ran(0.005)
    thread = answer_later(0.05, lockstep.shutdown)
    assert stepped(lockstep, 0.010) < 1.0
    thread.join()
    assert lockstep.late == 0  # closing is not lateness


def test_a_timeout_must_be_positive() -> None:
    with pytest.raises(ValueError, match="lockstep timeout = 0"):
        Lockstep(timeout=0)


def test_published_imu_samples_are_waited_for_until_the_node_takes_the_newest() -> None:
    """Which IMU samples the estimator had seen at a poll once varied from run to run (they go
    over DDS, outside the lock), and with them the climb: now a step that published samples waits
    until the joint-state node's callback has taken the newest."""
    lockstep = Lockstep(timeout=2.0)
    lockstep.expect(None, None)
    lockstep.advance(0.010)
    lockstep.imu_sent(0.005)
    assert stepped(lockstep, 0.010) < 0.05  # the node has taken none yet: not expected
    lockstep.imu_taken(0.005)
    lockstep.advance(0.020)
    lockstep.imu_sent(0.015)
    thread = answer_later(0.1, lambda: lockstep.imu_taken(0.015))
    took = stepped(lockstep, 0.020)
    thread.join()
    assert 0.09 <= took < 1.0 and lockstep.late == 0
    assert stepped(lockstep, 0.021) < 0.05  # nothing new published: no wait
    lockstep.imu_taken(0.5)  # a stamp ahead of the simulation (a stranger's) is not the node's answer
    assert lockstep.imu.last == 0.015


def test_on_arrival_a_delivery_waits_for_the_node_to_take_it_and_a_published_joint_state_for_its_answer() -> None:
    """``publish_on: arrival``: a step that delivered board readings waits until the node has taken
    them; the node holding them back (the IMU's sample of that instant not in yet) ends the wait
    there. The step that delivers the IMU's sample waits for the node to take it, then for the
    joint state it reported published and the reference that answers it."""
    lockstep = Lockstep(timeout=2.0)
    lockstep.expect(None, None)  # no timer tick in this test: its polls are the other test's
    lockstep.advance(0.002)
    lockstep.sensors_polled(0.002, None)  # the node's first poll: it is seen
    lockstep.imu_taken(0.0)
    lockstep.joint_states_published(0.0)
    lockstep.reference_published(0.0)
    lockstep.advance(0.012)
    lockstep.delivered(0.012)
    thread = answer_later(0.1, lambda: lockstep.arrival_handled(0.012, None))  # taken, held back
    took = stepped(lockstep, 0.012)
    thread.join()
    assert 0.09 <= took < 1.0 and lockstep.late == 0
    lockstep.advance(0.015)
    lockstep.imu_sent(0.010)

    def imu_completes_the_reading() -> None:  # the node's imu callback: published, then taken
        lockstep.arrival_handled(None, 0.012)
        lockstep.imu_taken(0.010)

    took = answered_in_turn(lockstep, 0.015, imu_completes_the_reading, 0.012, 0.015)
    assert 0.14 <= took < 1.5 and lockstep.late == 0
    assert stepped(lockstep, 0.016) < 0.05  # nothing delivered, nothing new published: no wait
