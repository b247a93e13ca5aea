"""bench/results.json: every benchmark's figures as ``{"name", "value", "unit", "baseline", "ratio"}``,
merged by name, so `make bench` leaves the whole set in one file."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping

PATH = Path(__file__).resolve().parent / "results.json"


def entry(name: str, value: float, unit: str, baseline: float | None = None) -> dict[str, object]:
    """One figure; ``ratio`` is value / baseline where there is a baseline."""
    ratio = value / baseline if baseline and math.isfinite(baseline) else None
    return {"name": name, "value": value, "unit": unit, "baseline": baseline, "ratio": ratio}


def record(entries: list[dict[str, object]]) -> None:
    existing = json.loads(PATH.read_text()) if PATH.is_file() else []
    names = {e["name"] for e in entries}
    PATH.write_text(json.dumps([e for e in existing if e["name"] not in names] + entries, indent=2) + "\n")
    print(f"written to {PATH}")


def measure(call: Callable[[], object], batch: int = 200, samples: int = 300) -> list[float]:
    """Microseconds per call of ``call``: ``samples`` batches of ``batch`` calls each, after 2000
    calls to warm up (the interpreter's caches, the allocator)."""
    return measure_together({"": call}, batch, samples)[""]


def measure_together(
    calls: Mapping[str, Callable[[], object]], batch: int = 200, samples: int = 300
) -> dict[str, list[float]]:
    """:func:`measure` for every call, the batches taken in turn (one of each, then the next
    round), so that all of them see the machine alike: on 2026-12-24 the same case's median was
    14 us in one run and 22 us in the next, taken one case after another, as this shared machine
    changed speed for seconds at a time."""
    for call in calls.values():
        for _ in range(2000):
            call()
    per_call: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(samples):
        for name, call in calls.items():
            start = time.perf_counter_ns()
            for _ in range(batch):
                call()
            per_call[name].append((time.perf_counter_ns() - start) / batch / 1000.0)
    return per_call
