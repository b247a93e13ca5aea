"""Joint calibration, validation and the rate filter: noise rejection and lag, measured."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stepclimb_ros.core import attitude
from stepclimb_ros.core.errors import JointInputError
from stepclimb_ros.core.joint_estimation import (
    DEFAULT_BANDWIDTH_HZ,
    SETTINGS,
    JointCalibration,
    JointEstimate,
    JointStateEstimator,
    JointStatus,
    PublicationRule,
    RateFilter,
)

DT = 0.01  # 100 Hz, the sensor board's rate
NOISE = 0.002  # rad: a potentiometer through a 12-bit ADC with some pick-up


def _run(signal: np.ndarray, bandwidth: float = DEFAULT_BANDWIDTH_HZ) -> np.ndarray:
    return _run_filter(signal, RateFilter(bandwidth))


def _run_filter(signal: np.ndarray, rate_filter: RateFilter) -> np.ndarray:
    rates = []
    for i, value in enumerate(signal):
        rate_filter.update(i * DT, float(value))
        rates.append(rate_filter.rate)
    return np.array(rates)


def test_noise_rejection_against_finite_differences() -> None:
    noise = np.random.default_rng(7).normal(0.0, NOISE, 2000)
    filtered = _run(noise)[200:].std()
    differenced = (np.diff(noise) / DT).std()
    # Measured: 0.049 vs 0.28 rad/s (ratio 6); the docstring of core/joint_estimation.py says so.
    assert differenced / filtered > 4.5
    assert filtered < 0.07


def test_rate_step_lag() -> None:
    t = np.arange(0.0, 2.0, DT)
    angle = np.maximum(0.0, t - 1.0)  # the joint starts turning at 1 rad/s at t = 1 s
    rates = _run(angle)
    outside = t[(np.abs(rates - 1.0) > 0.1) & (t > 1.0)]
    settle = outside.max() - 1.0
    assert 0.0 < settle <= 0.08  # measured 0.05 s
    assert rates[-1] == pytest.approx(1.0, abs=1e-6)  # type 2: no steady-state error on a ramp


def test_tracks_a_climbing_swing_better_than_differences() -> None:
    t = np.arange(0.0, 10.0, DT)
    true_rate = 0.3 * math.pi * np.cos(math.pi * t)  # 0.3 rad swing at 0.5 Hz
    measured = 0.3 * np.sin(math.pi * t) + np.random.default_rng(3).normal(0.0, NOISE, t.size)
    filtered_error = np.sqrt(np.mean((_run(measured) - true_rate)[100:] ** 2))
    differenced_error = np.sqrt(np.mean((np.diff(measured) / DT - true_rate[1:])[100:] ** 2))
    assert filtered_error < 0.5 * differenced_error  # measured 0.074 vs 0.27 rad/s


def test_irregular_samples_keep_the_rate() -> None:
    rate_filter = RateFilter()
    times = np.cumsum(np.random.default_rng(1).uniform(0.005, 0.015, 300))
    for time in times:
        rate_filter.update(float(time), 0.5 * float(time))
    assert rate_filter.rate == pytest.approx(0.5, rel=1e-6)
    rate_filter.update(float(times[-1]), 9.0)  # repeated time stamp: ignored
    assert rate_filter.rate == pytest.approx(0.5, rel=1e-6)


@pytest.mark.parametrize("bandwidth", [0.0, -1.0, math.nan, math.inf])
def test_bad_bandwidth_is_refused(bandwidth: float) -> None:
    with pytest.raises(JointInputError, match="rate_filter_bandwidth"):
        RateFilter(bandwidth)


POTENTIOMETER_NOISE = 0.001  # rad: simulation.potentiometer_noise, the default the gate is measured at
GATE = 0.004  # rad: the setting measured in doc/results.md, 4x that noise


def test_gate_restarts_the_filter_at_an_impact() -> None:
    """A joint turning at 5 rad/s stops dead (a link landing): with the gate the rate is the last
    two samples' from the first sample after the stop; the filter alone still reads 1.8-3.9 rad/s
    three samples later (measured)."""
    t = np.arange(0.0, 2.0, DT)
    angle = np.where(t < 1.0, 5.0 * t, 5.0) + np.random.default_rng(5).normal(0.0, POTENTIOMETER_NOISE, t.size)
    stop = int(round(1.0 / DT))  # the last sample of the turn
    gated = RateFilter(gate=GATE)
    gated_rates = _run_filter(angle, gated)
    plain_rates = _run(angle)
    assert gated.restarts >= 1
    assert np.abs(gated_rates[stop + 1 : stop + 11]).max() < 0.2  # measured 0.05: the differences' noise
    assert plain_rates[stop + 1 : stop + 4].min() > 1.5  # measured 3.91, 2.76, 1.82
    assert gated_rates[stop - 5 : stop].tolist() == pytest.approx(plain_rates[stop - 5 : stop].tolist(), abs=0.05)


def test_gate_costs_little_noise_at_rest() -> None:
    """At rest with the potentiometer's noise the gate restarts on under 2 % of the samples
    (measured 17 of 2000: a restart's rate is a difference, which makes the next prediction
    noisier) and the rate's noise stays under 0.06 rad/s (measured 0.043 against 0.023)."""
    noise = np.random.default_rng(7).normal(0.0, POTENTIOMETER_NOISE, 2000)
    gated = RateFilter(gate=GATE)
    gated_noise = _run_filter(noise, gated)[200:].std()
    assert gated.restarts < 0.02 * noise.size
    assert gated_noise < 0.06
    assert gated_noise < 2.5 * _run(noise)[200:].std()


@pytest.mark.parametrize("gate", [-0.001, math.nan, math.inf])
def test_bad_gate_is_refused(gate: float) -> None:
    with pytest.raises(JointInputError, match="rate_filter_gate"):
        RateFilter(gate=gate)


def test_gate_reaches_the_potentiometers_only(vehicle) -> None:
    """``rate_filter_gate`` from the settings and at run time: the potentiometers' filters and the
    ground-frame ones (``link_rates_from_imu``) restart, the tilt sensors' never (an inclinometer
    reads the back's acceleration at an impact as tilt)."""
    values = {**attitude.SETTINGS.values({}), **SETTINGS.values({"rate_filter_gate": GATE})}
    estimator = JointStateEstimator.from_settings(vehicle, values)
    sensors = {joint.name: joint.sensor for joint in vehicle.joints}
    gates = {name: f.gate for name, f in estimator.filters.items()}
    assert gates == {name: (0.0 if sensors[name] == "tilt" else GATE) for name in gates}
    assert {f.gate for f in estimator.ground_filters.values()} == {GATE}
    estimator.set_gate(0.0)
    assert {f.gate for f in (*estimator.filters.values(), *estimator.ground_filters.values())} == {0.0}
    with pytest.raises(JointInputError, match="rate_filter_gate"):
        estimator.set_gate(-1.0)
    estimator.set_gate(GATE)
    for i in range(20):  # front_pitch starts turning at 2 rad/s, then stops dead
        estimator.update(i * DT, {"front_pitch": 0.02 * min(i, 10)})
    assert estimator.restarts == 2  # the start and the stop
    front = {e.name: e for e in estimator.estimates(19 * DT)}["front_pitch"]
    assert front.rate == pytest.approx(0.0, abs=1e-9)


def test_calibration_offset_gain_sign() -> None:
    assert JointCalibration(offset=0.1, gain=2.0, sign=-1).apply(0.3) == pytest.approx(-0.4)
    with pytest.raises(JointInputError, match="sign = 0"):
        JointCalibration(sign=0)
    with pytest.raises(JointInputError, match="gain = -1"):
        JointCalibration(gain=-1.0)


def test_invalid_readings_are_reported_not_estimated(vehicle) -> None:
    estimator = JointStateEstimator(vehicle.joints, sensor_timeout=0.1)
    assert {e.status for e in estimator.estimates(0.0)} == {JointStatus.WAITING}
    assert estimator.update(0.0, {"front_pitch": 0.2, "front_roll": 0.0, "rear_pitch": 0.0, "rear_roll": 0.0}) == []
    problems = estimator.update(0.01, {"front_pitch": 1.5, "front_roll": math.nan, "unknown": 3.0})
    assert len(problems) == 2
    assert "front_pitch = 1.5000 rad" in problems[0] and "[-1.0, 1.0]" in problems[0]
    assert "front_roll reading = nan" in problems[1]
    by_name = {e.name: e for e in estimator.estimates(0.02)}
    assert by_name["front_pitch"].status is JointStatus.OUT_OF_RANGE
    assert by_name["front_roll"].status is JointStatus.NOT_FINITE
    assert by_name["rear_pitch"].status is JointStatus.OK
    assert {e.name: e.status for e in estimator.estimates(0.5)}["rear_pitch"] is JointStatus.SILENT
    # A valid reading again: valid, and the filter restarted at rest (no rate across the gap).
    estimator.update(0.6, {"front_pitch": 0.3})
    again = {e.name: e for e in estimator.estimates(0.6)}["front_pitch"]
    assert again.status is JointStatus.OK and again.angle == 0.3 and again.rate == 0.0


def test_calibration_decides_the_range_check(vehicle) -> None:
    estimator = JointStateEstimator(vehicle.joints, {"front_pitch": JointCalibration(offset=2.0)})
    assert estimator.update(0.0, {"front_pitch": 2.5}) == []
    assert estimator.estimates(0.0)[0].angle == pytest.approx(0.5)


def _joints(**times: float) -> list[JointEstimate]:
    return [JointEstimate(name, JointStatus.OK, 0.0, 0.0, time) for name, time in times.items()]


def test_on_arrival_a_joint_state_waits_for_every_joint_and_at_most_a_period_and_a_half() -> None:
    """``publish_on: arrival``: the board's front frame alone is not a message, the back's sample
    (the IMU's, 3 ms later) completes it; readings more than half a period apart are not one
    message; a joint whose reading stays old holds the next one back a period and a half at most.
    On a timer, anything new goes out at the tick."""
    rule = PublicationRule("arrival", 0.01)
    assert not rule.due([], 0.0)
    assert rule.due(_joints(front=0.002, back=0.0), 0.005)  # the first: every joint is new
    rule.published(_joints(front=0.002, back=0.0), 0.005)
    assert not rule.due(_joints(front=0.012, back=0.0), 0.012)  # the board's frame, the IMU's not yet
    assert rule.due(_joints(front=0.012, back=0.010), 0.015)  # the IMU's sample of the same instant
    rule.published(_joints(front=0.012, back=0.010), 0.015)
    assert not rule.due(_joints(front=0.012, back=0.010), 0.03)  # nothing new, however late
    assert not rule.due(_joints(front=0.022, back=0.010), 0.0299)  # the IMU silent: the board's waits...
    assert rule.due(_joints(front=0.022, back=0.010), 0.030)  # ...until 1.5 periods after the last message
    # The IMU's sample of the period before does not complete the board's next reading: 12 ms
    # apart, where half a period is 5; its own sample does.
    rule.published(_joints(front=0.022, back=0.010), 0.030)
    assert (rule.messages, rule.by_bound, rule.last_bound) == (3, 1, "no new reading of ['back']")
    assert not rule.due(_joints(front=0.022, back=0.020), 0.035)  # the IMU's, the board's not yet
    assert not rule.due(_joints(front=0.042, back=0.030), 0.042)
    assert rule.due(_joints(front=0.042, back=0.040), 0.045)
    rule.published(_joints(front=0.052, back=0.100), 0.101)  # an IMU stamped on another clock: by the bound
    assert rule.status() == (
        "arrival: 2 of 4 messages by the bound (the last with its readings taken 0.048 s apart (more than half a "
        "period, 0.005 s))"
    )
    timer = PublicationRule("timer", 0.01)
    timer.published(_joints(front=0.002, back=0.0), 0.01)
    assert timer.due(_joints(front=0.012, back=0.0), 0.02) and not timer.due(_joints(front=0.002, back=0.0), 0.02)
    assert timer.status() == "timer"
    # The back's joints going from the tilt sensor (the board's 0.012) to the IMU (its 0.010): new
    # for them, but no newer than the last message's stamp, so no message of that stamp again.
    timer.published(_joints(front=0.012, back=0.012), 0.02)
    assert not timer.due(_joints(front=0.012, back=0.010), 0.03)


@pytest.mark.parametrize(
    ("publish_on", "period", "message"),
    [("event", 0.01, "publish_on = 'event': expected 'timer' or 'arrival'"), ("arrival", 0.0, "period = 0.0 s")],
)
def test_a_bad_publication_rule_is_refused(publish_on: str, period: float, message: str) -> None:
    with pytest.raises(JointInputError, match=message):
        PublicationRule(publish_on, period)
    assert SETTINGS["publish_on"].choices == ("timer", "arrival") and SETTINGS["publish_on"].read_only
