"""bench/results.json: every benchmark's figures as ``{"name", "value", "unit", "baseline", "ratio"}``,
merged by name, so `make bench` leaves the whole set in one file."""

from __future__ import annotations

import json
import math
from pathlib import Path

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
