"""Ensemble statistics for repeated runs: means with Student-t intervals, success rates with
Wilson intervals, and paired differences between two references run on the same draws.

An experiment whose runs vary (start pose, grip, sensor noise) reports these, never one run: a
difference between two references means something only where its interval excludes zero.
scipy gives the quantiles and the binomial interval (``scipy.stats``), so nothing here is a
hand-made approximation.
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

    @property
    def excludes_zero(self) -> bool:
        """The interval lies wholly on one side of zero."""
        return self.count >= 2 and (self.low > 0.0 or self.high < 0.0)

    def as_dict(self) -> dict[str, float | int]:
        return {"mean": self.mean, "sd": self.sd, "low": self.low, "high": self.high, "count": self.count}


def mean_interval(values: Iterable[float], confidence: float = CONFIDENCE) -> Estimate:
    """Mean, sd (``ddof=1``) and the t interval of the mean of the finite ``values``."""
    data = np.array([v for v in values if math.isfinite(v)], dtype=float)
    count = int(data.size)
    if count == 0:
        return Estimate(math.nan, math.nan, math.nan, math.nan, 0)
    mean = float(data.mean())
    if count == 1:
        return Estimate(mean, math.nan, math.nan, math.nan, 1)
    sd = float(data.std(ddof=1))
    half = float(stats.t.ppf(0.5 + confidence / 2.0, count - 1)) * sd / math.sqrt(count)
    return Estimate(mean, sd, mean - half, mean + half, count)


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


def paired_difference(
    first: Mapping[int, float], second: Mapping[int, float], confidence: float = CONFIDENCE
) -> Estimate:
    """``first - second`` over the draws (keys) where both have a finite value: the paired
    comparison of two references run on the same draws, which cancels what the draws share."""
    keys = sorted(k for k in first.keys() & second.keys() if math.isfinite(first[k]) and math.isfinite(second[k]))
    return mean_interval((first[k] - second[k] for k in keys), confidence)
