"""Tally of the fault campaign (test_fault_campaign.py): every hostile case is tried inside
:meth:`Campaign.case`, which records whether it held instead of stopping at the first that did not.
conftest.py prints the counts at the end of every pytest run that tried any."""

from __future__ import annotations

import re
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from pathlib import Path


@dataclass
class Campaign:
    group: str
    tried: int = 0
    failures: list[str] = field(default_factory=list)
    worst_stop_s: dict[str, float] = field(default_factory=dict)
    """Per kind of stop, the longest measured time from the fault to the motors told zero."""

    @contextmanager
    def case(self, name: str):
        self.tried += 1
        try:
            yield
        except (Exception, pytest.fail.Exception) as exc:  # any failure of a case is a case that did not hold
            self.failures.append(f"{name}: {type(exc).__name__}: {str(exc).splitlines()[0][:300] if str(exc) else ''}")

    def stopped_after(self, kind: str, seconds: float, bound: float) -> None:
        """A measured time to zero, asserted against its stated bound and kept if it is the worst."""
        self.worst_stop_s[kind] = max(self.worst_stop_s.get(kind, 0.0), seconds)
        assert seconds <= bound, (
            f"{kind}: motors told zero {seconds * 1e3:.0f} ms after the fault, bound {bound * 1e3:.0f} ms"
        )

    @property
    def held(self) -> int:
        return self.tried - len(self.failures)

    def finish(self) -> None:
        RESULTS.append(self)
        if self.failures:
            pytest.fail(
                f"{self.group}: {len(self.failures)} of {self.tried} cases did not hold:\n" + "\n".join(self.failures)
            )


RESULTS: list[Campaign] = []


def summary_lines() -> list[str]:
    lines = []
    for campaign in RESULTS:
        worst = ", ".join(f"{kind} {seconds * 1e3:.0f} ms" for kind, seconds in sorted(campaign.worst_stop_s.items()))
        lines.append(
            f"{campaign.group}: {campaign.tried} cases tried, {campaign.held} held"
            + (f"; worst time to zero: {worst}" if worst else "")
        )
    if len(RESULTS) > 1:
        lines.append(
            f"fault campaign: {sum(c.tried for c in RESULTS)} cases tried, {sum(c.held for c in RESULTS)} held"
        )
    return lines


DOCUMENTED = {
    "README.md": r"fault campaign of (\d+) hostile cases",
    "doc/overview.md": r"the fault campaign: (\d+) hostile cases",
}
"""Where the docs state the campaign's size, and how."""


def documented_count_errors(root: Path) -> list[str]:
    """Where the docs' count of cases is not what the campaign tried, once every group of it ran and
    held (one test function per group in test_fault_campaign.py); nothing otherwise."""
    module = sys.modules.get("test_fault_campaign")
    groups = [name for name in dir(module) if name.startswith("test_campaign_")] if module else []
    if not groups or len(RESULTS) != len(groups) or any(c.failures for c in RESULTS):
        return []
    tried = sum(c.tried for c in RESULTS)
    errors = []
    for path, pattern in DOCUMENTED.items():
        found = re.search(pattern, (root / path).read_text(encoding="utf-8"))
        if found is None or int(found.group(1)) != tried:
            said = f"says {found.group(1)} cases" if found else f"has no /{pattern}/"
            errors.append(f"{path} {said}; the campaign tried {tried}: update it")
    return errors
