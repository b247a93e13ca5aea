"""Bounded waits for graph tests: spin an explicit executor until a condition holds, else pytest.fail."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.executors import Executor


def spin_until(
    executor: Executor, condition: Callable[[], bool], timeout: float, what: str, every: Callable[[], None] | None = None, period: float = 0.01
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


def statuses(arrays: list, name: str) -> list:  # type: ignore[type-arg]
    """DiagnosticStatus entries named ``name`` from received DiagnosticArrays, oldest first."""
    return [status for array in arrays for status in array.status if status.name == name]


def value(status, key: str) -> str:  # type: ignore[no-untyped-def]
    return {kv.key: kv.value for kv in status.values}[key]
