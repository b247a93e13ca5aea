"""The nodes' time: one clock per node, the system's or the simulator's, and a watchdog for a
simulated clock that stops.

On the robot a node's cores run on ``time.monotonic()`` (immune to the system clock being
stepped) and stamps are system time. With ``use_sim_time`` (``stepclimb-bringup --sim``, or any
node told so) both are the ROS clock, which follows ``/clock``: timers, timeouts, ramps, stamps
and diagnostics then advance with the simulation, however fast or slow the machine runs it.

A simulated clock can stop: no ``/clock`` publisher yet, or a simulator that hangs. The node's
ROS timers stop with it, so without a watchdog the last torque would stay on the wheels until
the drives' own watchdog cut them, and nothing would be reported. :class:`ClockWatchdog` runs on
the steady (wall) clock and calls the node back when the ROS clock has not advanced for
``CLOCK_TIMEOUT`` s of wall time, again every check while it stays stopped, and once when it
moves again. That wall time is the node process's running time
(:class:`~stepclimb_ros.core.running_time.RunningTime`): a stop of the process itself (Ctrl-Z of a
``stepclimb-bringup --sim``, which holds the simulator too) is not a stopped simulator.
"""

from __future__ import annotations

import statistics
import time
from collections import deque
from typing import TYPE_CHECKING

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType

from stepclimb_ros.core.running_time import RunningTime

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.node import Node
    from rclpy.parameter import Parameter

CLOCK_TIMEOUT = 3.0
"""s of wall time without the simulated clock advancing before the node holds the wheels at zero
and reports it (checked every ``CLOCK_CHECK_PERIOD``: noticed within 3.1 s). Longer than the
simulator's lockstep deadline (2 s), so a slow step of a running simulation never trips it. Only
simulated wheels stand behind it (a stopped simulator moves nothing): it is there to say so and to
take the torque off, not to race a crash."""
CLOCK_CHECK_PERIOD = 0.1
"""s of wall time between two checks of the simulated clock."""
MAX_CHECK_GAP = 2.5 * CLOCK_CHECK_PERIOD
"""s: the most one gap between two checks counts (a check may come late on a loaded machine; a
longer gap is the process stopped)."""
REPORT_EVERY = 10
"""Checks between two diagnostics reports while the clock stands (1 s: the nodes' diagnostics rate)."""


def uses_sim_time(node: Node) -> bool:
    return bool(node.get_parameter("use_sim_time").value)


class NodeTime:
    """Seconds on the node's clock: ``time.monotonic()`` on the system clock, the ROS clock (the
    simulator's) under ``use_sim_time``. Fixed at construction: :func:`refuse_sim_time_change`
    keeps ``use_sim_time`` from changing under a running node."""

    def __init__(self, node: Node) -> None:
        self.simulated = uses_sim_time(node)
        self._clock = node.get_clock()

    def now(self) -> float:
        if self.simulated:
            return self._clock.now().nanoseconds * 1e-9
        return time.monotonic()


def refuse_sim_time_change(node: Node, parameters: Sequence[Parameter]) -> SetParametersResult | None:
    """A set-parameters answer refusing a change of ``use_sim_time`` on a running node (its
    timeouts and the times its cores hold would jump between two clocks), or None."""
    for parameter in parameters:
        if parameter.name == "use_sim_time" and bool(parameter.value) != uses_sim_time(node):
            return SetParametersResult(
                successful=False,
                reason=f"use_sim_time = {parameter.value!r}: the clock cannot change while the node runs; restart it "
                "with the value",
            )
    return None


class PeriodTimer:
    """A timer that runs ``callback`` once per ``period`` of the node's clock, on the grid of
    multiples of ``period`` from its creation. rclpy's EventsExecutor waits for a ROS-time timer
    on the wall clock (as rclcpp's TimersManager does, ros2/rclcpp#2480), and on a simulated clock
    it can call the timer before the clock reached its tick: that period then ran at an earlier
    tick's time, and rcl moved the next call past the tick it should have run at. Measured beside a
    CPU burner: a driver period stamped twice at 3.005 s and none at 3.010 s, the lockstep waiting
    its full 2 s for it, twice in one drive; and with every node in one executor, the joint-state
    node's 10 ms poll called at 3.005 s for its 3.010 s tick (the clock steps by 5 ms). A call
    that finds no new tick of the grid reached since the last call is such an early call: it is
    skipped, counted in ``early_calls``, and the timer re-armed for the tick it skipped. On the
    system clock no call is early and nothing changes. A clock gone back (a new simulation) runs.
    The CPU time of the last 2000 calls is kept for diagnostics (:meth:`status`)."""

    def __init__(self, node: Node, period: float, callback: Callable[[], None]) -> None:
        self._clock = node.get_clock()
        self._callback = callback
        self._period_ns = int(period * 1e9)
        self._origin_ns = self._clock.now().nanoseconds
        """rcl counts a timer's calls from its creation: the grid's zero."""
        self._last_ns: int | None = None
        self._last_tick = 0
        self.early_calls = 0
        self.cpu: deque[float] = deque(maxlen=2000)
        """s of CPU time per call, the last 2000 calls."""
        self.timer = node.create_timer(period, self._fire)

    def _fire(self) -> None:
        now = self._clock.now().nanoseconds
        tick = (now - self._origin_ns) // self._period_ns
        if self._last_ns is not None and now >= self._last_ns and tick <= self._last_tick:
            self.early_calls += 1
            self._rearm(self._origin_ns + (self._last_tick + 1) * self._period_ns - now)
            return
        self._last_ns, self._last_tick = now, tick
        start = time.process_time()
        try:
            self._callback()
        finally:
            self.cpu.append(time.process_time() - start)

    def _rearm(self, delay_ns: int) -> None:
        """The next call ``delay_ns`` from this clock's now, then every period again: rcl's reset
        counts one period from now, so the period is ``delay_ns`` for the reset alone (changing a
        timer's period leaves its next call where it was)."""
        self.timer.timer_period_ns = delay_ns
        self.timer.reset()
        self.timer.timer_period_ns = self._period_ns

    def status(self) -> dict[str, str]:
        cpu = f"{1e6 * statistics.fmean(self.cpu):.1f}" if self.cpu else "n/a"
        return {"timer_early_calls": str(self.early_calls), "loop_cpu_mean_us": cpu}


class ClockWatchdog:
    """Under ``use_sim_time``, a wall-clock timer that notices the ROS clock standing still
    (module docstring). ``on_stalled(reason, report)`` is called on every check while the clock
    stands (the node holds its outputs at zero), with ``report`` true on the first and then once a
    second (the node publishes its diagnostics: its own diagnostics timer runs on the stopped
    clock); when it moves again it logs so once. On the system clock it does nothing."""

    def __init__(self, node: Node, on_stalled: Callable[[str, bool], None], timeout: float = CLOCK_TIMEOUT) -> None:
        self.enabled = uses_sim_time(node)
        self.timeout = timeout
        self.stalls = 0
        """Times the clock was found stopped."""
        self.stalled = False
        self.reason = ""
        self._node, self._on_stalled = node, on_stalled
        self._last_time = node.get_clock().now().nanoseconds
        self._running = RunningTime(MAX_CHECK_GAP)
        self._last_change = self._running.now()
        self._checks_stalled = 0
        if self.enabled:
            node.create_timer(CLOCK_CHECK_PERIOD, self._check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _check(self) -> None:
        now = self._node.get_clock().now().nanoseconds
        if now != self._last_time:
            self._last_time, self._last_change = now, self._running.now()
            if self.stalled:
                self.stalled, self.reason = False, ""
                self._node.get_logger().info("the simulated clock moves again")
            return
        standing = self._running.now() - self._last_change
        if standing < self.timeout:
            return
        if not self.stalled:
            self.stalled = True
            self.stalls += 1
            self._checks_stalled = 0
        self.reason = (
            f"the simulated clock stopped at {now * 1e-9:.3f} s: use_sim_time is true and /clock has not advanced for "
            f"{standing:.1f} s of wall time"
            " (is the simulator running?); wheels held at zero"
        )
        self._on_stalled(self.reason, self._checks_stalled % REPORT_EVERY == 0)
        self._checks_stalled += 1

    def status(self) -> dict[str, str]:
        if not self.enabled:
            return {"clock": "system"}
        return {"clock": "simulated (/clock)" + (" STOPPED" if self.stalled else ""), "clock_stalls": str(self.stalls)}
