"""Lockstep between the simulated physics and the graph that controls it, ROS-free.

Under ``stepclimb-bringup --sim`` the simulator owns the clock (``/clock``) and every node runs on
it. Publishing the clock is not enough on its own: a node's timer fires when the clock passes its
period, but the node needs wall time to run its callback, and the physics must not run on while
it does, or a slow machine would see late commands and a fast one early ones. So after each
physics step the simulation thread waits (bounded in wall time) until the graph has done what
that simulated instant asked of it:

* **the wheel driver's control period**: its ``wheel_states`` carry the stamp of the period that
  produced them; when a period is due (the last stamp plus the driver's period), the simulation
  waits for that stamp. The command frames of that period are on the bus by then (the driver
  sends them before it publishes its states).
* **the IMU**: when the simulator has published IMU samples (``imu``), the simulation waits until
  the joint-state node's callback has taken the newest, so the poll that follows sees every one
  (without it, which samples the estimator had seen varied from run to run, and so did the climb).
* **the joint-state chain**: when the joint-state node's poll of the simulated sensor board is due,
  the simulation waits for the poll; after a poll that took samples, for the ``joint_states`` that
  carries them and then for the ``wheel_reference`` that answers it.
* **readings on arrival** (the joint-state node's ``publish_on: arrival``): the session makes every
  step that delivers a reading or an IMU sample a clock step (:meth:`Lockstep.delivered`), and
  the simulation waits until the node has taken the step's board readings and IMU samples; when
  the node then reports a joint state published (:meth:`Lockstep.arrival_handled`'s
  ``published``), for that ``joint_states`` and the ``wheel_reference`` that answers it.

A stamp ahead of the simulated time cannot come from the graph (a foreign publisher, say) and is
ignored. Every node of the simulated graph is built at simulated time zero, so its timers fire at exact
multiples of their periods (rclpy counts a timer from its creation): :meth:`Lockstep.expect` is
told the wheel driver's and the joint-state node's periods, and a tick of either is due at the
first step that reaches a multiple. A wait that times out is counted in
``late`` and that participant is not waited for again until it is seen again: a node that is not
running (``--only``) or has stopped costs one timeout, not one per step. Every wait of one step
shares one deadline, so the simulated clock never stands still for more than ``timeout`` of wall
time (:data:`LOCKSTEP_TIMEOUT`) because of the lockstep (the nodes' clock watchdogs see a stop of more than that as a
stalled simulator). That wall time is the process's running time
(:class:`~stepclimb_ros.core.running_time.RunningTime`): a stop of the process (Ctrl-Z, SIGSTOP, a
paused machine) stops the nodes it waits for as well, and does not count.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from typing import TYPE_CHECKING

from stepclimb_ros.core.running_time import RunningTime

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

LOCKSTEP_TIMEOUT = 2.0
"""s of wall time (the process's running time: module docstring) one step may wait for the graph.
One DDS hop and a callback take about a millisecond on an idle machine, but a wait that reaches the
deadline breaks the lock (the run then depends on the machine). At 0.45 s, two drives side by side
on this 2-core machine broke it in 2 of 6 runs (2026-12-17: the reference node slow to its first
answer, and one driver period at 11 s of a drive), so the deadline is far above any hiccup seen,
and a 2.5x slower machine's. Shorter than the nodes' clock watchdog (3 s:
stepclimb_ros.nodes.clock.CLOCK_TIMEOUT), which must never take a slow step for a stopped
simulator. On plain wall time a CI machine once broke the lock with one wait late in two drives
side by side (2026-12-18, its cause not caught: 6 such pairs here on one core beside a CPU burner,
at 0.43-0.54x real time, and 8 on two cores beside two, had none), and a drive stopped for 4 s
(SIGSTOP) lost a sensor poll in 1 of 4 runs: a stop no longer counts."""
CHECK_PERIOD = 0.05
"""s of wall time between two looks at the deadline while a wait lasts (an answer ends it at once)."""
MAX_GAP = 0.25
"""s: the most one gap between two of those looks adds to a wait (:class:`RunningTime`): a process
stopped for longer resumes with its deadline where it was, plus this."""
EPSILON = 1e-6
"""s: stamps and clock times are compared with this slack (the clock is published in ns)."""


def _nanoseconds(period: float | None) -> int:
    """A timer period as rclpy counts it (``int(seconds * 1e9)``); 0 for None."""
    return int(period * 1e9) if period else 0


class Participant:
    """One output of the graph that the simulation waits for."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.last = -math.inf
        """Simulated time of the last observation."""
        self.period_ns = 0
        """Its timer's period (ns, as rclpy counts it); 0: not a timer the lockstep knows."""
        self.expected = False
        """Seen since the last timeout: worth waiting for."""
        self.late = 0

    def observe(self, stamp: float) -> None:
        self.last = max(self.last, stamp)
        self.expected = True

    def due(self, now_ns: int, previous_ns: int) -> bool:
        """A tick of this participant's timer falls in (previous, now] and it is worth waiting for."""
        return self.expected and self.period_ns > 0 and now_ns // self.period_ns > previous_ns // self.period_ns


class Lockstep:
    """What the simulation thread waits for after each step (module docstring). Thread-safe: the
    observations come from the nodes' threads, the waits from the simulation thread."""

    def __init__(self, timeout: float = LOCKSTEP_TIMEOUT) -> None:
        if not timeout > 0:
            raise ValueError(f"lockstep timeout = {timeout!r} s: expected > 0")
        self.timeout = timeout
        self.running = RunningTime(MAX_GAP)
        """The deadlines' clock; read by the simulation thread alone (the session paces on it)."""
        self.driver = Participant("wheel driver (wheel_states)")
        self.poll = Participant("joint-state node (sensor poll)")
        self.joint_states = Participant("joint_states")
        self.reference = Participant("reference (wheel_reference)")
        self.imu = Participant("joint-state node (imu)")
        self._participants = (self.driver, self.poll, self.joint_states, self.reference, self.imu)
        self._imu_sent = -math.inf
        """Stamp of the newest IMU sample the simulator published."""
        self._condition = threading.Condition()
        self._polled_sample = -math.inf
        """Newest sample time the last poll took (-inf: that poll took none)."""
        self._taken = -math.inf
        """On arrival: the newest board reading any poll took (its delivery's time)."""
        self._published = -math.inf
        """On arrival: the newest sample time of a joint state the node reported published."""
        self._delivered = -math.inf
        """On arrival: the time of the step that last delivered board readings."""
        self._reference_after_joints = True
        self._now = 0.0
        """Simulated time of the latest step: no stamp of the graph can be later."""
        self._previous_ns = 0
        self.waits = 0
        self.wait_time = 0.0
        """Wall seconds spent waiting, in total."""
        self._closed = False

    def expect(
        self, driver_period: float | None, poll_period: float | None, other_periods: Sequence[float] = ()
    ) -> int:
        """The wheel driver's control period and the joint-state node's poll period (s; None for a
        node that is not in the graph), and the graph's other timer periods. Returns the clock
        period (ns): the largest that every one of those periods is a multiple of, so the clock
        needs publishing only that often for every timer to fire at its exact tick."""
        with self._condition:
            self.driver.period_ns = _nanoseconds(driver_period)
            self.poll.period_ns = _nanoseconds(poll_period)
            periods = [self.driver.period_ns, self.poll.period_ns, *(_nanoseconds(p) for p in other_periods)]
            return functools.reduce(math.gcd, [p for p in periods if p > 0], 0)

    # -- observations (any thread) ----------------------------------------------------------------
    def driver_ran(self, stamp: float) -> None:
        """The wheel driver published ``wheel_states`` stamped ``stamp`` (its control period)."""
        with self._condition:
            if stamp <= self._now + EPSILON:
                self.driver.observe(stamp)
                self._condition.notify_all()

    def sensors_polled(self, now: float, newest_sample: float | None) -> None:
        """The joint-state node polled the sensor board at ``now``; ``newest_sample`` is the time of
        the newest sample it took, None if it took none."""
        with self._condition:
            self.poll.observe(now)
            self._polled_sample = newest_sample if newest_sample is not None else -math.inf
            self._condition.notify_all()

    def arrival_handled(self, taken: float | None, published: float | None) -> None:
        """On arrival: the joint-state node handled a reading (its arrival task or an ``imu``
        sample): ``taken`` the newest board reading it took (None for none), ``published`` the
        newest sample time in the joint state it published (None: it held it back)."""
        with self._condition:
            if taken is not None:
                self._taken = max(self._taken, taken)
            if published is not None and published <= self._now + EPSILON:
                self._published = max(self._published, published)
            self._condition.notify_all()

    def delivered(self, now: float) -> None:
        """On arrival: the step at ``now`` delivered board readings, which the node must take before
        the physics goes on (from the simulation thread, before this step's :meth:`wait`)."""
        with self._condition:
            self._delivered = now

    def imu_sent(self, stamp: float) -> None:
        """The simulator published an IMU sample stamped ``stamp`` (from the simulation thread,
        before this step's :meth:`wait`)."""
        with self._condition:
            self._imu_sent = max(self._imu_sent, stamp)

    def imu_taken(self, stamp: float) -> None:
        """The joint-state node's callback took an IMU message stamped ``stamp`` (used or refused)."""
        with self._condition:
            if stamp <= self._now + EPSILON:
                self.imu.observe(stamp)
                self._condition.notify_all()

    def joint_states_published(self, stamp: float) -> None:
        with self._condition:
            if stamp > self._now + EPSILON:
                return
            if stamp > self.joint_states.last + EPSILON:
                self._reference_after_joints = False
            self.joint_states.observe(stamp)
            self._condition.notify_all()

    def reference_published(self, stamp: float) -> None:
        with self._condition:
            if stamp <= self._now + EPSILON:
                self._reference_after_joints = True
                self.reference.observe(stamp)
                self._condition.notify_all()

    def shutdown(self) -> None:
        """End every wait now (the simulation is shutting down); idempotent."""
        with self._condition:
            self._closed = True
            self._condition.notify_all()

    # -- the simulation thread ----------------------------------------------------------------------
    def advance(self, now: float) -> None:
        """The physics reached simulated time ``now``: called before the clock says so, since the
        graph may answer the new time before :meth:`wait` runs."""
        with self._condition:
            self._now = now

    def wait(self, now: float) -> None:
        """Block until the graph has done what simulated time ``now`` (given to :meth:`advance`
        before the clock was published) asked of it, or the step's deadline (``timeout`` of running
        time) passed."""
        now_ns = round(now * 1e9)
        with self._condition:
            previous_ns, self._previous_ns = self._previous_ns, now_ns
            driver_due, poll_due = self.driver.due(now_ns, previous_ns), self.poll.due(now_ns, previous_ns)
            sent = self._imu_sent
            imu_due = self.imu.expected and sent > self.imu.last + EPSILON
            delivery_due = self.poll.expected and self._delivered >= now - EPSILON
            if not (driver_due or poll_due or imu_due or delivery_due):
                return
            start = time.monotonic()
            deadline = self.running.now() + self.timeout
            self.waits += 1
            try:
                if imu_due and not self._wait_for(self.imu, lambda: self.imu.last >= sent - EPSILON, deadline):
                    return
                if delivery_due and not self._wait_for(self.poll, lambda: self._taken >= now - EPSILON, deadline):
                    return
                if self._published > self.joint_states.last + EPSILON and self.joint_states.expected:
                    # On arrival: the joint state the node published at this step, and its answer.
                    published = self._published
                    if not self._wait_for(
                        self.joint_states, lambda: self.joint_states.last >= published - EPSILON, deadline
                    ):
                        return
                    if self.reference.expected:
                        self._wait_for(self.reference, lambda: self._reference_after_joints, deadline)
                if poll_due:
                    if not self._wait_for(self.poll, lambda: self.poll.last >= now - EPSILON, deadline):
                        return
                    newest = self._polled_sample
                    if newest > -math.inf and self.joint_states.expected:
                        if not self._wait_for(
                            self.joint_states, lambda: self.joint_states.last >= newest - EPSILON, deadline
                        ):
                            return
                        if self.reference.expected:
                            self._wait_for(self.reference, lambda: self._reference_after_joints, deadline)
                if driver_due:
                    self._wait_for(self.driver, lambda: self.driver.last >= now - EPSILON, deadline)
            finally:
                self.wait_time += time.monotonic() - start

    def _wait_for(self, participant: Participant, condition: Callable[[], bool], deadline: float) -> bool:
        """Wait (the condition's lock held) until ``condition()``; on the deadline (running time)
        count the participant late and stop expecting it until it is seen again."""
        while not condition():
            remaining = deadline - self.running.now()
            if self._closed or remaining <= 0:
                if not self._closed:
                    participant.late += 1
                    participant.expected = False
                return False
            self._condition.wait(min(remaining, CHECK_PERIOD))
        return True

    @property
    def late(self) -> int:
        """Waits that ended on the deadline, over every participant."""
        return sum(p.late for p in self._participants)

    def late_by_participant(self) -> str:
        """Who the late waits waited for, e.g. ``"reference (wheel_reference) 1"``; "" for none."""
        return ", ".join(f"{p.name} {p.late}" for p in self._participants if p.late)

    def status(self) -> dict[str, str]:
        values = {
            "lockstep_waits": str(self.waits),
            "lockstep_wait_s": f"{self.wait_time:.2f}",
            "lockstep_late": str(self.late),
        }
        for participant in self._participants:
            seen = f"last {participant.last:.3f} s" if math.isfinite(participant.last) else "not seen"
            values[f"lockstep {participant.name}"] = f"{seen}, late {participant.late}"
        return values
