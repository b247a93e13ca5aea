"""Bounded waits for graph tests: spin an explicit executor until a condition holds, else pytest.fail."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    import subprocess
    from collections.abc import Callable

    from rclpy.executors import Executor


def spin_until(
    executor: Executor,
    condition: Callable[..., object],  # called with no arguments; `...` lets a lambda bind a loop's value as a default
    timeout: float,
    what: str,
    every: Callable[..., object] | None = None,
    period: float = 0.01,
) -> float:
    """Spin until ``condition()``; call ``every()`` each ``period`` s meanwhile (a publisher).
    Returns the seconds it took."""
    start = time.monotonic()
    next_call = start
    while time.monotonic() - start < timeout:
        if every is not None and time.monotonic() >= next_call:
            every()
            next_call += period
        executor.spin_once(timeout_sec=0.002)
        if condition():
            return time.monotonic() - start
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


RESEND_AFTER = 1.0
"""s of wall time before a service request is sent again (:func:`call_service`)."""


def call_service(
    executor: Executor,
    client,  # rclpy.client.Client
    request,
    timeout: float,
    what: str,
    every: Callable[..., object] | None = None,
    period: float = 0.01,
):
    """The first answer of ``client``'s service to ``request``, sent again every
    :data:`RESEND_AFTER` s until one comes, within ``timeout``. ``service_is_ready`` says the
    request can reach the server, not that the answer can come back: a server whose response
    writer has not yet matched the client's reader waits 100 ms for it and drops the answer
    (rmw_fastrtps's documented discovery race, ros2/ros2#1253), which a loaded machine met once in
    a fresh clone (5 s without an answer). Every request the tests send asks or sets the same
    thing again, so a second one changes nothing."""
    futures = [client.call_async(request)]
    last_sent = time.monotonic()

    def answered() -> bool:
        nonlocal last_sent
        if any(f.done() for f in futures):
            return True
        if time.monotonic() - last_sent >= RESEND_AFTER:
            futures.append(client.call_async(request))
            last_sent = time.monotonic()
        return False

    spin_until(executor, answered, timeout, what, every=every, period=period)
    return next(f for f in futures if f.done()).result()


def statuses(arrays: list, name: str) -> list:
    """DiagnosticStatus entries named ``name`` from received DiagnosticArrays, oldest first."""
    return [status for array in arrays for status in array.status if status.name == name]


def value(status, key: str) -> str:
    return {kv.key: kv.value for kv in status.values}[key]


def signal_and_wait(
    process: subprocess.Popen,
    signum: int,
    executor: Executor,
    every: Callable[[], None] | None = None,
    timeout: float = 15.0,
) -> str:
    """Send ``signum``, keep spinning (and calling ``every``) until the process exits, then spin
    0.5 s more for its last messages. Fails the test if it does not exit in ``timeout`` s or exits
    non-zero; returns its stderr."""
    process.send_signal(signum)
    deadline = time.monotonic() + timeout
    while process.poll() is None and time.monotonic() < deadline:
        if every is not None:
            every()
        executor.spin_once(timeout_sec=0.01)
    if process.poll() is None:
        pytest.fail(f"the process did not exit within {timeout} s of signal {signum}")
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    _, err = process.communicate(timeout=5)
    assert process.returncode == 0, err
    return err


def stop_and_expect_zero(
    process: subprocess.Popen,
    signum: int,
    executor: Executor,
    references: list,
    every: Callable[[], None] | None = None,
) -> None:
    """Signal the process; it must exit with 0 and the last wheel_reference it sent must be zero."""
    count = len(references)
    signal_and_wait(process, signum, executor, every=every)
    after = references[count:]
    assert after and not any(after[-1].velocity), (
        f"last reference after the signal: {list(after[-1].velocity) if after else None}"
    )


# -- the simulated graph: waits in simulated time ---------------------------------------------------
SLOWEST_FACTOR = 0.05
"""The slowest real-time factor at which a test of the simulated graph still waits for it: a wait
of S simulated seconds fails after S / SLOWEST_FACTOR + SIM_START_MARGIN s of wall time (a graph
that stopped or hung), never because the machine is slow. Measured here: 0.5-0.6x with the
lockstep on a 2-core machine, so 0.05 is ten times slower than that."""
SIM_START_MARGIN = 30.0
"""s of wall time on top, for start-up (MuJoCo, DDS discovery) and a loaded machine."""
DRAIN_WALL = 0.5
"""s of wall time a wait that ran out of simulated time still takes what the executor has queued
before it fails. The test's process is outside the lockstep: starved on a loaded machine, it may
take a /clock past the deadline before the messages the graph sent inside it. What it then finds
was at most this much wall time late (0.5 s of simulated time at 1x), the margin on every bound."""


def sim_seconds(node) -> float:
    """``node``'s clock in seconds: simulated time when it runs with use_sim_time."""
    return node.get_clock().now().nanoseconds * 1e-9


def _drained(executor: Executor, condition: Callable[[], bool]) -> bool:
    """Whether ``condition()`` holds once the executor has taken what it has queued (DRAIN_WALL)."""
    end = time.monotonic() + DRAIN_WALL
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
        if condition():
            return True
    return False


def spin_sim_until(
    executor: Executor,
    clock_node,
    condition: Callable[[], bool],
    sim_timeout: float,
    what: str,
    every: Callable[[], None] | None = None,
    period: float = 0.02,
) -> float:
    """Spin until ``condition()``, calling ``every()`` each ``period`` s of simulated time. Fails after
    ``sim_timeout`` s of simulated time (``clock_node`` runs with use_sim_time), or after the wall
    bound of :data:`SLOWEST_FACTOR` if the simulated clock crawls or stops. Returns the simulated
    seconds it took."""
    start = sim_seconds(clock_node)
    wall_end = time.monotonic() + sim_timeout / SLOWEST_FACTOR + SIM_START_MARGIN
    next_call = start
    while True:
        now = sim_seconds(clock_node)
        if now - start > sim_timeout:
            if _drained(executor, condition):
                return sim_seconds(clock_node) - start
            pytest.fail(f"timed out after {sim_timeout} s of simulated time waiting for {what}")
        if time.monotonic() > wall_end:
            pytest.fail(
                f"the simulated clock advanced only {now - start:.3f} s in "
                f"{sim_timeout / SLOWEST_FACTOR + SIM_START_MARGIN:.0f} s of wall time waiting for {what}"
            )
        if every is not None and now >= next_call:
            every()
            next_call = now + period
        executor.spin_once(timeout_sec=0.002)
        if condition():
            return sim_seconds(clock_node) - start


def spin_sim(
    executor: Executor, clock_node, seconds: float, every: Callable[[], None] | None = None, period: float = 0.02
) -> float:
    """Spin for ``seconds`` of simulated time (calling ``every`` as :func:`spin_sim_until` does);
    returns the simulated time it started at."""
    start = sim_seconds(clock_node)
    spin_sim_until(
        executor,
        clock_node,
        lambda: sim_seconds(clock_node) - start >= seconds,
        seconds + 1.0,
        f"{seconds} s of simulated time",
        every,
        period,
    )
    return start
