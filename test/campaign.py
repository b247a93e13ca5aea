"""Tally of the fault campaign (test_fault_campaign.py): every hostile case is tried inside
:meth:`Campaign.case`, which records whether it held instead of stopping at the first that did not.
conftest.py prints the counts at the end of every pytest run that tried any."""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field

import pytest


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
