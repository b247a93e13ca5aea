"""The per-wheel velocity PID and the traction coordination."""

from __future__ import annotations

import math

import pytest

from stepclimb_ros.core.errors import ControlConfigError
from stepclimb_ros.core.pid import PidController, PidGains, coordinate_torques

DT = 0.005


def simulate(gains: PidGains, reference: float, steps: int, load: float = 0.0, inertia: float = 0.02):
    pid, velocity, history = PidController(gains), 0.0, []
    for _ in range(steps):
        torque = pid.update(reference, velocity, DT)
        velocity += (torque - load - 0.01 * velocity) / inertia * DT
        history.append((velocity, torque, pid.integral))
    return history


def test_tracks_a_step_without_steady_error_under_load() -> None:
    history = simulate(PidGains(kp=0.4, ki=4.0, kd=0.0, kff=0.01, output_limit=8.0), 3.8, 400, load=1.0)
    assert history[-1][0] == pytest.approx(3.8, abs=1e-3)


def test_output_is_limited_and_the_integral_does_not_wind_up() -> None:
    gains = PidGains(kp=0.4, ki=4.0, kd=0.0, kff=0.0, output_limit=2.0)
    stalled = simulate(gains, 10.0, 400, load=50.0)  # the wheel cannot move: saturated throughout
    assert max(abs(t) for _, t, _ in stalled) <= 2.0
    assert max(abs(i) for _, _, i in stalled) <= 2.0
    # Released after saturating, it does not overshoot as a wound-up integral would.
    pid = PidController(gains)
    for _ in range(400):
        pid.update(10.0, 0.0, DT)
    velocity, peak = 0.0, 0.0
    for _ in range(2000):
        torque = pid.update(10.0, velocity, DT)
        velocity += (torque - 0.01 * velocity) / 0.02 * DT
        peak = max(peak, velocity)
    assert peak < 10.0 * 1.1


def test_derivative_acts_on_the_measurement_not_the_reference() -> None:
    pid = PidController(PidGains(kp=0.0, ki=0.0, kd=1.0, kff=0.0, output_limit=100.0))
    pid.update(0.0, 0.0, DT)
    assert pid.update(50.0, 0.0, DT) == 0.0  # a reference step gives no derivative kick
    assert pid.update(50.0, 1.0, DT) < 0.0  # a measured acceleration is damped


@pytest.mark.parametrize(("name", "value"), [("kp", -1.0), ("ki", math.nan), ("output_limit", 0.0), ("kd", math.inf)])
def test_bad_gains_are_refused_by_name(name, value) -> None:
    values = {"kp": 1.0, "ki": 0.0, "kd": 0.0, "kff": 0.0, "output_limit": 1.0, name: value}
    with pytest.raises(ControlConfigError, match=f"PID {name} = "):
        PidGains(**values)


def test_coordination_keeps_every_wheel_near_the_median() -> None:
    assert coordinate_torques([1.0, 1.2, 8.0, 0.9], 0.5) == pytest.approx([1.0, 1.2, 1.6, 0.9])  # median 1.1
    assert coordinate_torques([1.0, 8.0], math.inf) == [1.0, 8.0]


def test_coordination_counts_only_the_wheels_that_drive_along_the_motion() -> None:
    """Wheels 2 and 6 drive sideways: on a straight run their reference and torque are about 0.
    Counted, they would pull the median to 1.0 N m and cap wheel 4 at the wall at 3.0 N m; left
    out, the median of the five driving wheels is 1.2 and wheel 4 may take 3.2 N m."""
    torques = [1.0, 0.0, 1.2, 6.0, 1.5, 0.0, 0.9]
    references = [3.8, 0.0, 3.8, 3.8, 3.8, 0.0, 3.8]
    assert coordinate_torques(torques, 2.0)[3] == pytest.approx(3.0)
    coordinated = coordinate_torques(torques, 2.0, references)
    assert coordinated[3] == pytest.approx(3.2)
    assert coordinated[1] == 0.0 and coordinated[5] == 0.0
    assert coordinate_torques([1.0, 8.0], 1.0, [0.0, 0.0]) == [1.0, 8.0]  # nothing drives: nothing to coordinate
