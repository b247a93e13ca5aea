"""Ensemble statistics against values worked out by hand and against scipy's own references."""

from __future__ import annotations

import math

import pytest

from stepclimb_ros.core.statistics import mean_interval, paired_difference, paired_success, success_rate


def test_the_mean_interval_is_students_t() -> None:
    # [1, 2, 3]: mean 2, sd 1, t(0.975, 2) = 4.3027: half-width 4.3027 / sqrt(3) = 2.4841.
    estimate = mean_interval([1.0, 2.0, 3.0])
    assert (estimate.mean, estimate.sd, estimate.count) == (2.0, 1.0, 3)
    assert estimate.low == pytest.approx(2.0 - 2.4841, abs=1e-4) and estimate.high == pytest.approx(
        2.0 + 2.4841, abs=1e-4
    )
    assert not estimate.excludes_zero
    assert mean_interval([1.0, 1.1, 0.9, 1.0]).excludes_zero


def test_too_few_values_give_nan_not_a_made_up_interval() -> None:
    empty, one = mean_interval([]), mean_interval([0.3, math.nan])
    assert empty.count == 0 and math.isnan(empty.mean)
    assert one.count == 1 and one.mean == 0.3 and math.isnan(one.sd) and math.isnan(one.low) and not one.excludes_zero


def test_the_success_interval_is_wilsons() -> None:
    # Wilson at 95 %: 0/10 -> [0, 0.2775], 10/10 -> [0.7225, 1], 5/10 -> [0.2366, 0.7634].
    none, every, half = success_rate(0, 10), success_rate(10, 10), success_rate(5, 10)
    assert (
        none.rate == 0.0 and none.low == pytest.approx(0.0, abs=1e-9) and none.high == pytest.approx(0.2775, abs=1e-4)
    )
    assert every.low == pytest.approx(0.7225, abs=1e-4) and every.high == pytest.approx(1.0)
    assert (half.low, half.high) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert math.isnan(success_rate(0, 0).rate)
    with pytest.raises(ValueError, match="11 successes of 10 runs"):
        success_rate(11, 10)


def test_the_paired_difference_pairs_by_draw_and_skips_the_unpaired() -> None:
    first = {0: 0.30, 1: 0.10, 2: 0.20, 3: 0.5}
    second = {0: 0.28, 1: 0.082, 2: 0.178, 4: 0.1}
    difference = paired_difference(first, second)
    assert difference.count == 3 and difference.mean == pytest.approx(0.02)
    # Unpaired, the spreads (sd 0.1) swamp a 0.02 difference; paired, its interval excludes zero.
    assert difference.excludes_zero and difference.low > 0.0
    assert paired_difference({0: math.nan}, {0: 1.0}).count == 0


def test_estimates_carry_the_median() -> None:
    assert mean_interval([1.0, 2.0, 3.0, 100.0]).median == 2.5
    assert mean_interval([0.3]).median == 0.3 and math.isnan(mean_interval([]).median)
    assert set(mean_interval([1.0, 2.0]).as_dict()) == {"mean", "sd", "low", "high", "count", "median"}


def test_a_paired_difference_has_wilcoxons_signed_rank_p() -> None:
    # [1, 2, 3, -0.5, 20]: W- = 1 (the rank of |-0.5|); exactly, P(W- <= 1) = 2 / 32, two-sided 0.125.
    worked = paired_difference(dict(enumerate([1.0, 2.0, 3.0, -0.5, 20.0])), dict.fromkeys(range(5), 0.0))
    assert worked.signed_rank_p == pytest.approx(0.125) and worked.median == 2.0
    # A bimodal difference: 14 draws a little lower, one far higher. The mean is +1 with an
    # interval across zero; the ranks say the typical draw is lower (exact p 0.0084).
    values = [-float(k) for k in range(1, 15)] + [120.0]
    bimodal = paired_difference(dict(enumerate(values)), dict.fromkeys(range(15), 0.0))
    assert bimodal.mean == pytest.approx(1.0) and not bimodal.excludes_zero
    assert bimodal.signed_rank_p == pytest.approx(0.008362, abs=1e-5) and bimodal.median == -7.0
    assert set(bimodal.as_dict()) == {"mean", "sd", "low", "high", "count", "median", "signed_rank_p"}
    # Fewer than two non-zero differences: no test.
    assert math.isnan(paired_difference({0: 1.0, 1: 2.0}, {0: 0.0, 1: 2.0}).signed_rank_p)


def test_paired_success_is_mcnemars_exact_test_over_the_shared_draws() -> None:
    """9 draws only the first climbed, 2 only the second: p = 2 (C(11,9) + C(11,10) + C(11,11)) / 2^11
    = 134 / 2048 (worked by hand); a draw only one side has is left out."""
    first = {k: k < 9 or k >= 13 for k in range(20)}
    second = {k: k >= 9 for k in range(20)} | {99: True}
    outcome = paired_success(first, second)
    assert (outcome.first_only, outcome.second_only, outcome.both, outcome.neither) == (9, 4, 7, 0)
    outcome = paired_success({k: k < 9 for k in range(13)}, {k: k in (9, 10) for k in range(13)})
    assert (outcome.first_only, outcome.second_only, outcome.both, outcome.neither) == (9, 2, 0, 2)
    assert outcome.p == pytest.approx(134 / 2048, rel=1e-12)
    assert math.isnan(paired_success({0: True, 1: False}, {0: True, 1: False}).p)
