"""Every fail-safe rule of the wheel driver, on the ROS-free core with a fake clock."""

from __future__ import annotations

import math

import pytest

from stepclimb_ros.core.can_protocol import WheelFeedback
from stepclimb_ros.core.errors import CommandError
from stepclimb_ros.core.pid import PidGains
from stepclimb_ros.core.wheel_control import COMMANDER_HOLD, DriverState, WheelDriverConfig, WheelDriverCore

WHEELS = ("wheel_1", "wheel_2")
GAINS = PidGains(kp=0.4, ki=2.0, kd=0.0, kff=0.0, output_limit=8.0)
DT = 0.005


def make(**overrides):
    config = WheelDriverConfig(wheels=WHEELS, gains=dict.fromkeys(WHEELS, GAINS), **overrides)
    return WheelDriverCore(config, now=0.0)


def feed(core, now, velocity=0.0, faults=frozenset(), wheels=WHEELS):
    for wheel in wheels:
        core.on_feedback(WheelFeedback(wheel, velocity, 0.0, True, faults, 0), now)


def enabled(commands) -> bool:
    return any(c.enable or c.torque != 0.0 for c in commands)


def run_until(core, start, stop, reference=None, feedback=True):
    now, commands = start, []
    while now < stop - 1e-12:
        now += DT
        if feedback:
            feed(core, now)
        if reference is not None:
            core.on_reference(reference, now)
        commands = core.step(now)
    return now, commands


def test_start_is_disabled_until_feedback_and_a_new_reference() -> None:
    core = make()
    assert not enabled(core.step(0.005))  # nothing yet
    core.on_reference({"wheel_1": 3.0, "wheel_2": 3.0}, 0.006)
    assert not enabled(core.step(0.01)) and core.state is DriverState.WAITING  # no feedback
    feed(core, 0.012, wheels=("wheel_1",))
    assert not enabled(core.step(0.015))  # one wheel still silent
    feed(core, 0.016)
    core.on_reference({"wheel_1": 3.0, "wheel_2": 3.0}, 0.017)
    commands = core.step(0.02)
    assert core.state is DriverState.RUNNING and all(c.enable for c in commands) and commands[0].torque > 0


def test_a_reference_from_before_the_start_never_moves_the_vehicle() -> None:
    core = make()
    core.on_reference({"wheel_1": 3.0, "wheel_2": 3.0}, -0.01)  # stale setpoint, older than the node
    _, commands = run_until(core, 0.0, 0.1)
    assert core.state is DriverState.WAITING and not enabled(commands)


def test_reference_timeout_ramps_to_zero_then_disables() -> None:
    core = make(reference_timeout=0.1, stop_deceleration=20.0)
    now, _ = run_until(core, 0.0, 0.2, reference={"wheel_1": 4.0, "wheel_2": 4.0})
    assert core.state is DriverState.RUNNING
    references, states = [], []
    while now < 0.7:
        now += DT
        feed(core, now)
        core.step(now)
        references.append(core.wheels["wheel_1"].reference)
        states.append(core.state)
    assert DriverState.STOPPING in states
    ramp = [r for r, s in zip(references, states) if s is DriverState.STOPPING]
    assert ramp[0] <= 4.0 and all(b <= a for a, b in zip(ramp, ramp[1:]))  # monotone ramp down at 20 rad/s^2
    assert core.state is DriverState.WAITING and not enabled(core.step(now + DT))
    # Ramp duration: 4 rad/s at 20 rad/s^2 = 0.2 s.
    assert len(ramp) * DT == pytest.approx(0.2, abs=2 * DT)


def test_silent_wheel_disables_all_and_recovers_only_after_a_new_reference() -> None:
    core = make(feedback_timeout=0.02)
    reference = {"wheel_1": 3.0, "wheel_2": 3.0}
    now, _ = run_until(core, 0.0, 0.1, reference=reference)
    for _ in range(6):  # wheel_2 stops answering
        now += DT
        feed(core, now, wheels=("wheel_1",))
        core.on_reference(reference, now)
        commands = core.step(now)
    assert core.state is DriverState.FAULT and not enabled(commands)
    assert "wheel_2: feedback silent" in core.state_reason
    feed(core, now + DT)  # wheel_2 is back, but no new reference yet
    assert not enabled(core.step(now + DT))
    core.on_reference(reference, now + 2 * DT)
    feed(core, now + 2 * DT)
    assert enabled(core.step(now + 2 * DT)) and core.state is DriverState.RUNNING


def test_fault_bit_disables_the_wheel_and_others_run_on_when_configured() -> None:
    core = make(fault_stops_all=False)
    reference = {"wheel_1": 3.0, "wheel_2": 3.0}
    now, _ = run_until(core, 0.0, 0.1, reference=reference)
    now += DT
    feed(core, now, wheels=("wheel_1",))
    feed(core, now, faults=frozenset({"overcurrent"}), wheels=("wheel_2",))
    core.on_reference(reference, now)
    commands = {c.wheel: c for c in core.step(now)}
    assert core.state is DriverState.FAULT and "overcurrent" in core.state_reason
    assert commands["wheel_1"].enable and not commands["wheel_2"].enable and commands["wheel_2"].torque == 0.0


def test_fault_bit_stops_every_wheel_by_default() -> None:
    core = make()
    reference = {"wheel_1": 3.0, "wheel_2": 3.0}
    now, _ = run_until(core, 0.0, 0.1, reference=reference)
    feed(core, now + DT, faults=frozenset({"overtemperature"}), wheels=("wheel_1",))
    assert not enabled(core.step(now + DT)) and core.counters.faults == 1


def test_bus_loss_is_a_fault_of_every_wheel() -> None:
    core = make()
    now, _ = run_until(core, 0.0, 0.1, reference={"wheel_1": 3.0, "wheel_2": 3.0})
    core.bus_lost("send failed: Network is down")
    now, commands = run_until(core, now, now + 0.05, reference={"wheel_1": 3.0, "wheel_2": 3.0})
    assert core.state is DriverState.FAULT and not enabled(commands)
    core.bus_restored()
    now, commands = run_until(core, now, now + 0.02, reference={"wheel_1": 3.0, "wheel_2": 3.0})
    assert core.state is DriverState.RUNNING


@pytest.mark.parametrize(
    ("reference", "message"),
    [
        ({"wheel_1": math.nan, "wheel_2": 1.0}, "wheel_1 = nan: not a finite number"),
        ({"wheel_1": 1.0}, "missing ['wheel_2']"),
        ({"wheel_1": 1.0, "wheel_2": 1.0, "wheel_9": 1.0}, "unknown ['wheel_9']"),
    ],
)
def test_bad_references_are_refused_and_counted(reference, message) -> None:
    core = make()
    with pytest.raises(CommandError, match=message.replace("[", r"\[").replace("]", r"\]")):
        core.on_reference(reference, 0.01)
    assert core.counters.references_rejected == 1 and message.split(" ")[0] in core.counters.last_rejection


def test_non_finite_feedback_is_dropped() -> None:
    core = make()
    core.on_feedback(WheelFeedback("wheel_1", math.nan, 0.0, True, frozenset(), 0), 0.01)
    assert core.counters.feedback_rejected == 1 and core.wheels["wheel_1"].feedback_time is None


def test_counters_roll_over_modulo_16() -> None:
    core = make()
    counters = [core.step(0.005 * (i + 1))[0].counter for i in range(20)]
    assert counters == [i % 16 for i in range(20)]


def test_reference_lists_of_different_lengths_are_refused() -> None:
    core = make()
    with pytest.raises(CommandError, match="has 2 names but 1 velocities"):
        core.on_reference_lists(["wheel_1", "wheel_2"], [1.0], 0.01)
    assert core.counters.references_rejected == 1 and "2 names" in core.counters.last_rejection
    core.on_reference_lists(["wheel_1", "wheel_2"], [1.0, 2.0], 0.02)
    assert core.counters.references_accepted == 1


def test_an_implausible_reference_is_refused_and_the_wheels_ramp_to_zero_at_once() -> None:
    """A wheel_reference of 50 rad/s (beyond max_wheel_speed, 25) from another node: refused, the
    previous reference is not kept, the wheels ramp down as after a timeout, ERROR with the value."""
    core = make(reference_timeout=0.5, stop_deceleration=20.0)
    now, _ = run_until(core, 0.0, 0.2, reference={"wheel_1": 4.0, "wheel_2": 4.0})
    assert core.state is DriverState.RUNNING
    with pytest.raises(CommandError, match="wheel_reference wheel_2 = 50.0 rad/s is beyond max_wheel_speed = 25 rad/s"):
        core.on_reference({"wheel_1": 4.0, "wheel_2": 50.0}, now)
    now += DT
    feed(core, now)
    core.step(now)
    assert core.state is DriverState.STOPPING  # at once, not after reference_timeout
    level, message, _ = core.status()
    assert level == "error" and "50.0 rad/s" in message
    now, commands = run_until(core, now, now + 0.3)
    assert not enabled(commands) and max(abs(c.torque) for c in commands) == 0.0
    with pytest.raises(CommandError, match="names a wheel twice"):
        core.on_reference_lists(["wheel_1", "wheel_1"], [1.0, 2.0], now)
    core.on_reference({"wheel_1": 1.0, "wheel_2": 1.0}, now)
    assert core.status()[0] != "error"


@pytest.mark.parametrize(
    ("age", "message"), [(2.0, "stamped 2.000 s ago is older than reference_timeout"), (-1e6, "in the future")]
)
def test_a_stale_or_future_stamped_reference_is_refused(age, message) -> None:
    """References queued while the driver was stopped (SIGSTOP) carry old stamps: they must not
    restart the wheels when it runs again. A stamp far ahead of this clock is refused too."""
    core = make()
    feed(core, 0.0)
    with pytest.raises(CommandError, match=message):
        core.on_reference_lists(list(WHEELS), [3.0, 3.0], 0.0, stamp_age=age)
    _, commands = run_until(core, 0.0, 0.1)
    assert not enabled(commands)
    core.on_reference_lists(list(WHEELS), [3.0, 3.0], 0.1, stamp_age=0.01)  # fresh: taken
    assert core.counters.references_accepted == 1


def test_a_starved_period_is_counted_and_does_not_wind_the_integrator_up() -> None:
    """A control period of 40 ms at 200 Hz (a frozen or starved process) is an overrun, counted
    with the worst period; the PID integrates at most OVERRUN_FACTOR nominal periods of it."""
    from stepclimb_ros.core.wheel_control import OVERRUN_FACTOR

    core = make(reference_timeout=0.25, feedback_timeout=0.1)
    reference = {"wheel_1": 3.0, "wheel_2": 3.0}
    now, commands = run_until(core, 0.0, 0.1, reference)  # a stalled wheel: measured 0, the integral grows each period
    assert core.state is DriverState.RUNNING and core.counters.overruns == 0
    _, before = run_until(core, now, now + DT, reference)
    step_torque = before[0].torque - commands[0].torque  # what one nominal period adds
    now += DT
    gap = 0.04
    feed(core, now + gap)
    core.on_reference(reference, now + gap)
    after = core.step(now + gap)
    assert core.counters.overruns == 1 and core.counters.worst_period == pytest.approx(gap)
    added = after[0].torque - before[0].torque
    assert added == pytest.approx(GAINS.ki * 3.0 * OVERRUN_FACTOR * DT), (
        f"the gap added {added:.3f} N m (one period adds {step_torque:.3f})"
    )
    assert core.status()[2]["loop_overruns"] == "1" and core.status()[2]["loop_period_worst_ms"] == "40.000"


def test_an_oscillating_loop_is_reported_with_its_wheel() -> None:
    """wheel_1's measured speed alternates about its reference every period, so its torque flips
    sign 200 times a second; wheel_2 tracks. WARN names wheel_1 and the threshold; a steady
    loop is OK."""
    core = make()
    feed(core, 0.0)
    core.on_reference({"wheel_1": 3.0, "wheel_2": 3.0}, 0.001)
    now = 0.0
    for i in range(300):  # 1.5 s
        now += DT
        core.on_feedback(WheelFeedback("wheel_1", 3.0 + (5.0 if i % 2 else -5.0), 0.0, True, frozenset(), 0), now)
        core.on_feedback(WheelFeedback("wheel_2", 3.0, 0.0, True, frozenset(), 0), now)
        core.on_reference({"wheel_1": 3.0, "wheel_2": 3.0}, now)
        core.step(now)
    level, message, values = core.status()
    assert level == "warn"
    assert "wheel_1 oscillates" in message and "threshold 45" in message and "wheel_2" not in message
    assert core.oscillating(now).keys() == {"wheel_1"}
    steady = make()
    run_until(steady, 0.0, 1.5, reference={"wheel_1": 0.0, "wheel_2": 0.0})
    assert steady.status()[0] == "ok" and not steady.oscillating(1.5)


def test_a_huge_reference_is_refused_unread_with_a_short_reason() -> None:
    core = make()
    names = [f"wheel_{i}" for i in range(100_000)]
    with pytest.raises(CommandError, match="refused unread") as refused:
        core.on_reference_lists(names, [3.0] * len(names), 0.0)
    assert len(str(refused.value)) < 200 and len(core.counters.last_rejection) < 200
    with pytest.raises(CommandError, match=r"unknown \['wheel_9'") as unknown:
        core.on_reference_lists([*(f"wheel_{i}" for i in range(9, 60)), "wheel_1", "wheel_2"], [0.0] * 53, 0.0)
    assert "and 43 more" in str(unknown.value) and len(str(unknown.value)) < 400


def test_another_commander_on_the_bus_holds_every_wheel_until_it_has_been_gone_a_while() -> None:
    """A frame with a wheel's command id that this driver did not send: a second driver, or a
    hand-sent frame. The drives would obey both, so every wheel is zero and disabled while they
    come, and for COMMANDER_HOLD after the last; then a new reference restarts them."""
    core = make()
    reference = {"wheel_1": 3.0, "wheel_2": 3.0}
    now, commands = run_until(core, 0.0, 0.1, reference=reference)
    assert core.state is DriverState.RUNNING and enabled(commands)
    assert core.on_foreign_command("wheel_2", 0x101, now) is True
    assert core.on_foreign_command("wheel_1", 0x100, now) is False  # the hold goes on, reported once
    now, commands = run_until(core, now, now + DT, reference=reference)
    assert core.state is DriverState.FAULT and not enabled(commands)
    assert "wheel_2's command frame (id 0x101) came from another sender" in core.state_reason
    assert core.status()[0] == "error" and core.status()[2]["foreign_command_frames"] == "2"
    # The other commander keeps sending (a second driver's zero frames, every period): held.
    last_foreign = now
    while now < 0.5:
        core.on_foreign_command("wheel_1", 0x100, now)
        last_foreign = now
        now, commands = run_until(core, now, now + DT, reference=reference)
        assert not enabled(commands)
    # Gone: held for COMMANDER_HOLD after its last frame, the references still coming.
    now, commands = run_until(core, now, last_foreign + COMMANDER_HOLD - 0.01, reference=reference)
    assert core.state is DriverState.FAULT and not enabled(commands) and core.blocked
    now, commands = run_until(core, now, last_foreign + COMMANDER_HOLD + 0.05, reference=reference)
    assert core.state is DriverState.RUNNING and enabled(commands) and not core.blocked


def test_after_another_commander_only_a_new_reference_restarts_the_wheels() -> None:
    core = make(reference_timeout=10.0)
    reference = {"wheel_1": 3.0, "wheel_2": 3.0}
    now, _ = run_until(core, 0.0, 0.1, reference=reference)
    core.on_foreign_command("wheel_1", 0x100, now)
    now, commands = run_until(core, now, now + COMMANDER_HOLD + 0.1)  # no reference meanwhile
    assert not core.blocked and core.state is DriverState.FAULT and not enabled(commands)
    now, commands = run_until(core, now, now + DT, reference=reference)
    assert core.state is DriverState.RUNNING and enabled(commands)
