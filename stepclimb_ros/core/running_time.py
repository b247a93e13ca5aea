"""Wall time this process was running, ROS-free: the measure of the simulated graph's deadlines.

A deadline on ``time.monotonic()`` also runs while the process does not: stopped (SIGSTOP,
Ctrl-Z in a terminal, a debugger), or its machine paused (a virtual machine's host busy). When it
resumes, every wait that was under way finds its deadline passed, although nothing it waited for
had a chance to run. The simulated graph has two such deadlines, both in one process with the
nodes they wait on: the lockstep's (:mod:`stepclimb_ros.sim.lockstep`), which then stopped
waiting for a node and broke the lock (reproduced: a drive stopped for 4 s at 6 s of simulated
time, one of four drives lost a sensor poll), and the nodes' clock watchdog
(:mod:`stepclimb_ros.nodes.clock`), which would take a pause of the whole process for a stopped
simulator.

:class:`RunningTime` reads the monotonic clock at every check and adds the gap since the last
reading, capped at ``max_gap``: a caller that checks at least that often measures wall time while
it runs, and a stop of any length counts as ``max_gap`` at most. The simulation's pacing to a
real-time factor (:mod:`stepclimb_ros.sim.session`) runs on the lockstep's: after a stop the
simulation goes on at the factor asked, instead of racing to make up the time it stood. A
simulator stopped in another process still counts in full: the checking process keeps running.
"""

from __future__ import annotations

import time


class RunningTime:
    """A clock (s, from an arbitrary origin) that advances with ``time.monotonic()`` but by at most
    ``max_gap`` between two readings. Not thread-safe: one reader per instance."""

    def __init__(self, max_gap: float) -> None:
        if not max_gap > 0:
            raise ValueError(f"max_gap = {max_gap!r} s: expected > 0")
        self.max_gap = max_gap
        self._last = time.monotonic()
        self._now = 0.0

    def now(self) -> float:
        """Running time (s), read now."""
        wall = time.monotonic()
        self._now += min(max(wall - self._last, 0.0), self.max_gap)
        self._last = wall
        return self._now
