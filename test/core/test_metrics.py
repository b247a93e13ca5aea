"""Eqs. 19-20 and how samples are counted and grouped."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stepclimb_ros.core.metrics import group_means, no_slip_rate, rotation_error_ratio, slip_ratio, wheel_metrics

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
    figures = wheel_metrics(0.066, omega, omega, omega, path, contact, phase, GROUPS)
    assert figures.samples == 4  # row 0: wheel 2 airborne, wheel 3 below the omega floor; row 2 out of phase
    assert figures.slip.rear == pytest.approx(0.25) and figures.slip.front == pytest.approx(0.25)
    assert figures.rotation_error.average == pytest.approx(0.0)
    assert math.isnan(figures.sliding_speed.average)


def test_a_wheel_rolling_on_a_pitching_carrier_does_not_slip() -> None:
    """Eq. (2): the encoder reads v / r + sigma_z. A wheel rolling at 0.25 m/s on a carrier that
    pitches at 1 rad/s reads 0.25 / 0.066 + 1 on its encoder; relative to the ground it turns at
    v / r, so Eq. (19) on the ground rate is 0, where on the encoder speed it would be 21 %."""
    v, r, sigma_z = 0.25, 0.066, 1.0
    encoder = np.array([[v / r + sigma_z]])
    ground = encoder - sigma_z
    figures = wheel_metrics(
        r,
        encoder,
        encoder,
        ground,
        np.array([[v]]),
        np.array([[True]]),
        np.array([True]),
        ["front"],
        sliding_speed=np.array([[0.0]]),
    )
    assert figures.slip.front == pytest.approx(0.0, abs=1e-12)
    assert figures.sliding_speed.front == 0.0
    assert abs(slip_ratio(r, encoder, np.array([[v]]))[0, 0]) == pytest.approx(0.2088, abs=1e-4)


def test_no_slip_rate_rolls_along_the_contact_tangent() -> None:
    """A forward wheel (axle e = -z) climbing an edge whose normal leans back 30 degrees, centre
    moving along the tangent at 0.2 m/s, on a carrier pitching at 0.5 rad/s: v / r + sigma_z. A
    sideways wheel (e = -x) rising over the same edge gets 0: its rollers carry the motion."""
    lean = math.radians(30.0)
    normal = np.array([-math.sin(lean), math.cos(lean), 0.0])
    tangent = np.array([math.cos(lean), math.sin(lean), 0.0])
    velocity = np.array([0.2 * tangent, 0.2 * tangent])
    rotation = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.5]])
    axle = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    rates = no_slip_rate(0.066, velocity, rotation, axle, np.array([normal, normal]))
    assert rates[0] == pytest.approx(0.2 / 0.066 + 0.5)
    assert rates[1] == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(no_slip_rate(0.066, velocity[:1], rotation[:1], axle[:1], np.zeros((1, 3))))[0]


def test_a_group_with_no_sample_is_nan_and_left_out_of_the_average() -> None:
    figures = group_means(np.array([[0.5, 0.1, 0.3]]), np.array([[True, False, True]]), GROUPS)
    assert math.isnan(figures.middle)
    assert figures.average == pytest.approx(0.4)
