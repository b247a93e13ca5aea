"""Ensemble statistics for repeated runs: means with Student-t intervals, success rates with
Wilson intervals, and paired differences between two references run on the same draws (of slip,
and of success: McNemar's exact test).

An experiment whose runs vary (start pose, grip, sensor noise) reports these, never one run: a
difference between two references means something only where its interval excludes zero.
scipy gives the quantiles, the binomial interval and the signed-rank test (``scipy.stats``), so
nothing here is a hand-made approximation.

A climb's slip is bimodal: most draws pass a wall in under a second, a few stand at it for
seconds and slip three times as much. A mean and its t interval follow those few; so every
estimate carries the median too, and a paired difference Wilcoxon's signed-rank p-value, which
weighs each draw by its rank, not its size (doc/results.md, "What each part of the sensing
changes").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy import stats

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

CONFIDENCE = 0.95


@dataclass(frozen=True)
class Estimate:
    """The mean of ``count`` values with their sample standard deviation and the two-sided
    ``confidence`` interval of the mean (Student's t); NaN where too few values."""

    mean: float
    sd: float
    low: float
    high: float
    count: int
    median: float = math.nan

    @property
    def excludes_zero(self) -> bool:
        """The interval lies wholly on one side of zero."""
        return self.count >= 2 and (self.low > 0.0 or self.high < 0.0)

    def as_dict(self) -> dict[str, float | int]:
        return {
            "mean": self.mean, "sd": self.sd, "low": self.low, "high": self.high, "count": self.count,
            "median": self.median,
        }  # fmt: skip


@dataclass(frozen=True)
class PairedEstimate(Estimate):
    """A paired difference: the :class:`Estimate` of ``first - second`` and Wilcoxon's two-sided
    signed-rank p-value that its median is zero (NaN with fewer than two non-zero differences)."""

    signed_rank_p: float = math.nan

    def as_dict(self) -> dict[str, float | int]:
        return {**super().as_dict(), "signed_rank_p": self.signed_rank_p}


def mean_interval(values: Iterable[float], confidence: float = CONFIDENCE) -> Estimate:
    """Mean, sd (``ddof=1``) and the t interval of the mean of the finite ``values``."""
    data = np.array([v for v in values if math.isfinite(v)], dtype=float)
    count = int(data.size)
    if count == 0:
        return Estimate(math.nan, math.nan, math.nan, math.nan, 0)
    mean, median = float(data.mean()), float(np.median(data))
    if count == 1:
        return Estimate(mean, math.nan, math.nan, math.nan, 1, median)
    sd = float(data.std(ddof=1))
    half = float(stats.t.ppf(0.5 + confidence / 2.0, count - 1)) * sd / math.sqrt(count)
    return Estimate(mean, sd, mean - half, mean + half, count, median)


@dataclass(frozen=True)
class Rate:
    """``successes`` of ``runs`` with the Wilson score interval of the rate."""

    successes: int
    runs: int
    low: float
    high: float

    @property
    def rate(self) -> float:
        return self.successes / self.runs if self.runs else math.nan

    def as_dict(self) -> dict[str, float | int]:
        return {"successes": self.successes, "runs": self.runs, "rate": self.rate, "low": self.low, "high": self.high}


def success_rate(successes: int, runs: int, confidence: float = CONFIDENCE) -> Rate:
    """The rate with its Wilson interval, which stays inside [0, 1] and is honest at 0/n and n/n."""
    if runs < 0 or not 0 <= successes <= runs:
        raise ValueError(f"success_rate: {successes} successes of {runs} runs")
    if runs == 0:
        return Rate(0, 0, math.nan, math.nan)
    interval = stats.binomtest(successes, runs).proportion_ci(confidence_level=confidence, method="wilson")
    return Rate(successes, runs, float(interval.low), float(interval.high))


@dataclass(frozen=True)
class PairedOutcome:
    """Two references' outcomes on the same draws: how many draws only the first passed, only the
    second, both and neither, and McNemar's exact two-sided p-value that neither passes more
    often than the other (the binomial test of the discordant draws at one half; NaN without
    discordant draws). Each rate's own Wilson interval (:func:`success_rate`) ignores the pairing;
    this test uses it, as :func:`paired_difference` does for slip."""

    first_only: int
    second_only: int
    both: int
    neither: int
    p: float

    def as_dict(self) -> dict[str, float | int]:
        return {
            "first_only": self.first_only, "second_only": self.second_only, "both": self.both,
            "neither": self.neither, "p": self.p,
        }  # fmt: skip


def paired_success(first: Mapping[int, bool], second: Mapping[int, bool]) -> PairedOutcome:
    """:class:`PairedOutcome` over the draws (keys) both have."""
    keys = first.keys() & second.keys()
    first_only = sum(1 for k in keys if first[k] and not second[k])
    second_only = sum(1 for k in keys if second[k] and not first[k])
    both = sum(1 for k in keys if first[k] and second[k])
    discordant = first_only + second_only
    p = float(stats.binomtest(first_only, discordant, 0.5).pvalue) if discordant else math.nan
    return PairedOutcome(first_only, second_only, both, len(keys) - discordant - both, p)


def paired_difference(
    first: Mapping[int, float], second: Mapping[int, float], confidence: float = CONFIDENCE
) -> PairedEstimate:
    """``first - second`` over the draws (keys) where both have a finite value: the paired
    comparison of two references run on the same draws, which cancels what the draws share."""
    keys = sorted(k for k in first.keys() & second.keys() if math.isfinite(first[k]) and math.isfinite(second[k]))
    differences = [first[k] - second[k] for k in keys]
    estimate = mean_interval(differences, confidence)
    p = math.nan
    if sum(d != 0.0 for d in differences) >= 2:  # scipy drops zero differences ("wilcox")
        p = float(stats.wilcoxon(differences).pvalue)
    return PairedEstimate(**vars(estimate), signed_rank_p=p)
