"""Eqs. 19-20 and how samples are counted and grouped."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stepclimb_ros.core.metrics import group_means, rotation_error_ratio, slip_ratio, wheel_metrics

GROUPS = ["rear", "middle", "front"]


def test_slip_ratio_eq19() -> None:
    # r omega = 0.066 * 4 = 0.264 m/s at the rim, centre at 0.198 m/s: 25 % slip.
    assert slip_ratio(0.066, np.array([4.0]), np.array([0.198]))[0] == pytest.approx(0.25)
    assert slip_ratio(0.066, np.array([4.0]), np.array([0.264]))[0] == pytest.approx(0.0)


def test_rotation_error_ratio_eq20() -> None:
    assert rotation_error_ratio(np.array([3.0]), np.array([4.0]))[0] == pytest.approx(-0.25)


def test_group_means_average_the_groups_as_table2() -> None:
    values = np.array([[0.1, 0.2, 0.4], [-0.3, 0.2, 0.4]])
    figures = group_means(values, np.ones_like(values, dtype=bool), GROUPS)
    assert (figures.rear, figures.middle, figures.front) == pytest.approx((0.2, 0.2, 0.4))  # mean of |values|
    assert figures.average == pytest.approx((0.2 + 0.2 + 0.4) / 3)


def test_samples_out_of_contact_slow_or_out_of_phase_do_not_count() -> None:
    omega = np.array([[4.0, 4.0, 0.1], [4.0, 4.0, 4.0], [4.0, 4.0, 4.0]])
    path = np.full((3, 3), 0.198)
    contact = np.array([[True, False, True], [True, True, True], [True, True, True]])
    phase = np.array([True, True, False])
    slip, error, counted = wheel_metrics(0.066, omega, omega, path, contact, phase, GROUPS)
    assert counted == 4  # row 0: wheel 2 airborne, wheel 3 below the omega floor; row 2 out of phase
    assert slip.rear == pytest.approx(0.25) and slip.front == pytest.approx(0.25)
    assert error.average == pytest.approx(0.0)


def test_a_group_with_no_sample_is_nan_and_left_out_of_the_average() -> None:
    figures = group_means(np.array([[0.5, 0.1, 0.3]]), np.array([[True, False, True]]), GROUPS)
    assert math.isnan(figures.middle)
    assert figures.average == pytest.approx(0.4)
