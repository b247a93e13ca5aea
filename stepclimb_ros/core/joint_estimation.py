"""Passive-joint state from raw sensor samples: calibration, validation and rate estimation.

The reference (Eqs. 7-12) needs the joint rates ``theta_dot`` and ``gamma_dot`` as well as the
angles, and the sensors only give angles. Differencing potentiometer samples amplifies their
noise by ``sqrt(2) / dt`` (at 100 Hz, 1 mrad of noise becomes 0.14 rad/s of rate noise, more
than the rates that matter while climbing), so every joint has a tracking filter instead:

**Critically damped alpha-beta filter** (the "g-h" or fading-memory filter of order 2), per joint,
with state angle ``x`` and rate ``v``. For a sample ``z`` after ``dt``::

    x_pred = x + v dt;   e = z - x_pred
    x = x_pred + (1 - theta^2) e;   v = v + (1 - theta)^2 e / dt;   theta = exp(-2 pi f dt)

``f`` is the filter bandwidth (Hz, parameter ``rate_filter_bandwidth``). ``theta`` from ``dt``
keeps the bandwidth the same when samples arrive irregularly. The filter is of type 2: a joint
turning at a constant rate is tracked with zero steady-state error in both angle and rate, so the
lag is a transient, not a constant offset. Measured (test/core/test_joint_estimation.py) at the
default 10 Hz with 100 Hz samples and 2 mrad of sensor noise: rate noise 6x lower than finite
differences (0.049 vs 0.28 rad/s standard deviation); a rate step settles to within 10 % in 0.05 s;
on a 0.3 rad, 0.5 Hz swing the rms rate error is 0.074 rad/s against 0.27 for differences. 5 Hz
rejects 16x but settles in 0.11 s; 2 Hz rejects 59x but lags the swing worse than differencing.

**Restarted at an impact** (``rate_filter_gate``, rad; 0, the default, never): a sample farther
than the gate from the filter's prediction restarts it, the angle at the sample and the rate the
difference of the last two samples, which has no lag, only noise (``sqrt(2) sigma / dt``). A
link that lands, or a back that stops on the floor, changes its rate within one sample; the
filter alone takes 50-80 ms to follow, overshooting on the way (type 2). Only the
potentiometers' filters restart, and the ground-frame ones of ``link_rates_from_imu``: a tilt
sensor is an inclinometer, which reads the back's acceleration at an impact as tilt, and a
restart would pass it on unfiltered. Measured (test/core/test_joint_estimation.py, 1 mrad of
noise, a 4 mrad gate): a joint stopping dead from 5 rad/s reads within 0.05 rad/s of zero from
the first sample after, where the filter alone still reads 3.9, 2.8 and 1.8 rad/s; at rest it
restarts on 17 of 2000 samples (a restart's rate is a difference, which makes the next
prediction noisier) and the rate's noise is 0.043 rad/s against 0.023. What it changes in the
simulator, against the wheels' true no-slip rates and in closed loop: doc/results.md ("A restart
at the impact").

A sample is never used when it is not finite or outside the joint's declared range (after
calibration); a joint whose last valid sample is older than the sensor timeout is ``silent``.

**With an IMU on the back** (:mod:`stepclimb_ros.core.attitude`), the back's two tilt-sensed
joints come from the AHRS instead while its samples are fresh: the angle from the fused
attitude, the rate from the gyro itself (no differentiating). Without one, or while it is silent
or refused, they come from the tilt sensor through the filter above, and :meth:`imu_attitude`
says why.

**Links hung from the back, with an IMU** (``link_rates_from_imu``, off by default): a
potentiometer between the back and a link (the front link's theta1 and gamma1) measures the
link's angle relative to the back, so its rate is the link's own motion minus the back's. The
back's part, which the gyro measures without lag, changes fastest at each impact. With the
setting on, each such joint has a second filter of the same bandwidth on the link's angle in the
ground frame (the potentiometer's angle plus the back's fused angle about the same axis at the
sample's time), and the joint's rate is that filter's rate minus the gyro's: only the link's own
motion goes through the filter's lag. The angle stays the potentiometer's own filter's (the
ground angle carries the attitude's error). While the IMU is not fresh, the rate is the
potentiometer filter's, as without the setting. Measured (``stepclimb-experiment kinematics
--repeats 3``, wheel 4's true speed with the sensed joint state, front / middle / rear rows, RMS
rad/s): 0.70 / 0.19 / 0.61 off, 0.61 / 0.19 / 0.51 on, at the default 10 Hz.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from stepclimb_ros.core import attitude as attitude_settings
from stepclimb_ros.core import odometry, velocity_fusion
from stepclimb_ros.core.attitude import Attitude, AttitudeEstimator, AttitudeStatus
from stepclimb_ros.core.can_protocol import CAN_LINK
from stepclimb_ros.core.errors import JointInputError
from stepclimb_ros.core.settings import Schema, Setting, input_source

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from stepclimb_ros.core.attitude import ImuSample
    from stepclimb_ros.core.vehicle import Joint, Vehicle

SETTINGS = Schema(
    Setting(
        "source",
        "can",
        "where the readings come from: can (the sensor board's frames) or sim (the simulator)",
        choices=("can", "sim"),
        read_only=True,
    ),
    Setting("publish_rate", 100.0, "joint_states rate", "Hz", (1.0, 1000.0), read_only=True),
    Setting(
        "publish_on",
        "timer",
        "when joint_states goes out: timer (each publish_rate tick, with whatever is new) or arrival (as soon as "
        "every joint has a reading newer than in the last message, taken within half a period of each other: the "
        "sensor board's frames and, while the imu is fresh, its sample; a period and a half after the last "
        "message, with whatever is new)",
        choices=("timer", "arrival"),
        read_only=True,
    ),
    Setting("sensor_timeout", 0.1, "time without a valid reading before a joint is silent", "s", (0.005, 5.0)),
    Setting("rate_filter_bandwidth", 10.0, "bandwidth of the joint-rate filter (module docstring)", "Hz", (0.1, 100.0)),
    Setting(
        "rate_filter_gate",
        0.0,
        "a sample this far from the rate filter's prediction restarts it from its last two samples "
        "(an impact; module docstring); 0: never",
        "rad",
        (0.0, 1.0),
    ),
    Setting(
        "link_rates_from_imu",
        False,
        "the rates of the links hung from the back filtered in the ground frame, the gyro's share taken out "
        "(module docstring); used while the imu is fresh",
    ),
)
"""The joint-state estimation's settings (``joint_state_node``'s parameters, with the CAN link)."""
CALIBRATION = Schema(
    Setting("offset", 0.0, "raw reading at the joint's zero", "rad", (-math.pi, math.pi)),
    Setting("gain", 1.0, "scale from raw reading to angle", "", (0.01, 100.0)),
    Setting("sign", 1, "+1 or -1: the sensor's mounting direction", "", (-1, 1)),
)
"""One joint's calibration, under ``calibration.<joint>.``."""
DEFAULT_BANDWIDTH_HZ = SETTINGS.number("rate_filter_bandwidth")
DEFAULT_GATE = SETTINGS.number("rate_filter_gate")


INPUT_SOURCES = Schema(
    *input_source(
        "imu_source",
        "accept_foreign_imu",
        "",
        "imu is used; empty: none (stepclimb-bringup --sim names its simulator)",
        "the back's joints come from the tilt sensor, with WARN",
    ),
    *input_source(
        "wheel_state_source",
        "accept_foreign_wheel_states",
        "wheel_driver_node",
        "wheel_states odom is computed from",
        "no odom, with WARN",
    ),
)
"""Who may publish the joint-state node's optional inputs (a stranger's plausible IMU would tilt
every reference; its wheel speeds would drive odom)."""


def node_settings(joint_names: Sequence[str]) -> Schema:
    """Every setting of ``joint_state_node``: the estimation, its inputs' sources, the CAN link,
    each joint's calibration."""
    return (
        SETTINGS
        + attitude_settings.SETTINGS
        + odometry.SETTINGS
        + velocity_fusion.SETTINGS
        + INPUT_SOURCES
        + CAN_LINK
        + Schema.each(CALIBRATION, (f"calibration.{joint}" for joint in joint_names))
    )


@dataclass(frozen=True)
class RawSample:
    """Readings of one sensor frame as a source delivers them."""

    time: float
    """Receive time, ``time.monotonic()`` (s)."""
    values: dict[str, float]
    """Raw reading per joint name (sensor units, rad before calibration)."""


@dataclass(frozen=True)
class JointCalibration:
    """``angle = sign * gain * (raw - offset)``: the sensor's zero, scale and mounting direction."""

    offset: float = 0.0
    """Raw reading at the joint's zero (rad, sensor units)."""
    gain: float = 1.0
    sign: int = 1

    def __post_init__(self) -> None:
        if self.sign not in (-1, 1):
            raise JointInputError(f"calibration sign = {self.sign!r}: expected -1 or 1")
        if not (math.isfinite(self.gain) and self.gain > 0.0):
            raise JointInputError(f"calibration gain = {self.gain!r}: expected a positive finite number")
        if not math.isfinite(self.offset):
            raise JointInputError(f"calibration offset = {self.offset!r}: expected a finite number")

    def apply(self, raw: float) -> float:
        return self.sign * self.gain * (raw - self.offset)


class RateFilter:
    """Critically damped alpha-beta filter for one joint, restarted at an impact where ``gate`` is
    set (see the module docstring)."""

    def __init__(self, bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ, gate: float = DEFAULT_GATE) -> None:
        self.bandwidth_hz = check_bandwidth(bandwidth_hz)
        self.gate = check_gate(gate)
        """rad: a sample farther than this from the prediction restarts the filter; 0: never."""
        self.angle = math.nan
        self.rate = 0.0
        self.time = math.nan
        self.sample = math.nan
        """The last sample taken, rad."""
        self.restarts = 0
        """How many samples restarted the filter since it was made."""

    def reset(self) -> None:
        self.angle, self.rate, self.time, self.sample = math.nan, 0.0, math.nan, math.nan

    def update(self, time: float, angle: float) -> None:
        """Take one sample (s, rad). The first sample after a reset starts the filter at rest there."""
        if math.isnan(self.time):
            self.angle, self.rate, self.time, self.sample = angle, 0.0, time, angle
            return
        dt = time - self.time
        if dt <= 0.0:
            return  # a repeated or reordered sample carries no rate information
        predicted = self.angle + self.rate * dt
        error = angle - predicted
        if 0.0 < self.gate < abs(error):
            # An impact: the filter's memory of the motion before it is wrong now. Start again
            # from the last two samples (their difference has no lag, only noise).
            self.rate = (angle - self.sample) / dt
            self.angle = angle
            self.restarts += 1
        else:
            theta = math.exp(-2.0 * math.pi * self.bandwidth_hz * dt)
            self.angle = predicted + (1.0 - theta * theta) * error
            self.rate += (1.0 - theta) ** 2 * error / dt
        self.time, self.sample = time, angle


def check_bandwidth(bandwidth_hz: float) -> float:
    if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0.0):
        raise JointInputError(f"rate_filter_bandwidth = {bandwidth_hz!r}: expected a positive number of Hz")
    return float(bandwidth_hz)


def check_gate(gate: float) -> float:
    if not (math.isfinite(gate) and gate >= 0.0):
        raise JointInputError(f"rate_filter_gate = {gate!r}: expected 0 (never) or a positive angle in rad")
    return float(gate)


class JointStatus(str, enum.Enum):
    OK = "ok"
    WAITING = "waiting"
    """No valid sample yet."""
    SILENT = "silent"
    """No valid sample within the sensor timeout."""
    OUT_OF_RANGE = "out_of_range"
    NOT_FINITE = "not_finite"


@dataclass
class JointEstimate:
    name: str
    status: JointStatus
    angle: float
    """rad, filtered, at ``time``."""
    rate: float
    """rad/s."""
    time: float
    """Time of the last valid sample (s, the source's clock)."""
    detail: str = ""


class PublicationRule:
    """When ``joint_state_node`` publishes a joint state (``publish_on``), from the estimates alone.

    A message's stamp is its newest reading's time, and it advances: nothing goes out unless some
    reading is newer than every one in the last message (a joint whose source changes, the back's
    from the tilt sensor to the IMU, can bring an older time that is still its own newest).
    ``timer``: at each tick of the ``publish_rate`` timer, when there is such a reading.
    ``arrival``: whenever every valid joint has a reading newer than in the
    last message and those readings were taken within half a period of each other (the board's
    frames and, with a fresh IMU, the back's sample of the same instant: the later of the two to
    arrive completes them), or when some joint has a newer reading and a period and a half has
    passed since the last message (a reading refused or late: nothing new waits longer). Without
    the half period a message would pair whichever readings came first after the one before, and
    with two streams at one rate either pairing, once taken, repeats for good: the board's frame
    with the IMU's sample of the period before (its age a period more) as readily as with its own.
    A reference computed on each message then reads the sensing at its latency alone, whatever the
    phase of the sensor board's clock to the computer's; on a timer it reads it up to a period
    later (doc/results.md, "The sensors' age at the reference's tick")."""

    def __init__(self, publish_on: str, period: float) -> None:
        if publish_on not in ("timer", "arrival"):
            raise JointInputError(f"publish_on = {publish_on!r}: expected 'timer' or 'arrival'")
        if not (math.isfinite(period) and period > 0.0):
            raise JointInputError(f"publication period = {period!r} s: expected a positive number")
        self.on_arrival = publish_on == "arrival"
        self.period = period
        self._times: dict[str, float] = {}
        """Each joint's sample time in the last message."""
        self._newest = -math.inf
        """The newest of them: the last message's stamp."""
        self.last = -math.inf
        """When the last message was published (s, the estimates' clock)."""
        self.messages = 0
        self.by_bound = 0
        """Messages on arrival that went out by the period-and-a-half bound, not paired."""
        self.last_bound = ""
        """Why the last of them was not paired: a joint with no new reading, or readings too far apart."""

    def due(self, valid: Sequence[JointEstimate], now: float) -> bool:
        """Whether a message carrying ``valid`` (the joints whose status is OK) goes out at
        ``now``: on a timer call it at each tick, on arrival whenever a reading arrives and at
        each tick (for the period-and-a-half bound)."""
        if not valid:
            return False
        times = [e.time for e in valid]
        newest = max(times)
        if newest <= self._newest:
            return False  # nothing newer than the last message's newest: its stamp would not advance
        if not self.on_arrival or now - self.last >= 1.5 * self.period - 1e-9:
            return True
        return self._unpaired(valid) is None

    def _unpaired(self, valid: Sequence[JointEstimate]) -> tuple[list[str], float] | None:
        """None when ``valid`` is one reading of every joint (the board's frames and the IMU's
        sample of one instant); else the joints with no reading newer than in the last message,
        and how far apart the readings were taken (s), more than half a period where none is."""
        old = [e.name for e in valid if e.time <= self._times.get(e.name, -math.inf)]
        times = [e.time for e in valid]
        spread = max(times) - min(times)
        return (old, spread) if old or spread > 0.5 * self.period + 1e-9 else None

    def published(self, valid: Sequence[JointEstimate], now: float) -> None:
        """A message carrying ``valid`` went out at ``now``; on arrival, counted in
        :attr:`by_bound` when the bound sent it (a reading refused or late, or an IMU stamped on
        another clock than the board's frames: readings apart by more than half a period)."""
        if self.on_arrival and valid and (unpaired := self._unpaired(valid)) is not None:
            old, spread = unpaired
            self.by_bound += 1
            self.last_bound = (
                f"no new reading of {old}"
                if old
                else f"its readings taken {spread:.3f} s apart (more than half a period, {0.5 * self.period:g} s)"
            )
        self.messages += 1
        self._times.update((e.name, e.time) for e in valid)
        self._newest = max((e.time for e in valid), default=self._newest)
        self.last = now

    def status(self) -> str:
        """For diagnostics: the rule, and on arrival how many messages the bound sent."""
        if not self.on_arrival:
            return "timer"
        last = f" (the last with {self.last_bound})" if self.by_bound else ""
        return f"arrival: {self.by_bound} of {self.messages} messages by the bound{last}"


class JointStateEstimator:
    """Every passive joint: calibrate, validate against the joint's range, filter.

    ``update`` takes raw samples as they come (any subset of the joints), ``estimates`` says what
    is valid now. Nothing invalid reaches the filter, so one bad reading cannot corrupt the rate.
    """

    @classmethod
    def from_settings(
        cls,
        vehicle: Vehicle,
        values: Mapping[str, Any],
        calibration: Mapping[str, JointCalibration] | None = None,
        bandwidth_hz: float | None = None,
    ) -> JointStateEstimator:
        """``joint_state_node``'s estimator from its settings (:func:`node_settings`'s names), as the
        node and the experiment loop build it: the joint filters, and the IMU fusion on the back's
        joints, which is used once IMU samples come."""
        back = vehicle.root_link
        carried = {}
        for link in vehicle.links:
            if link.parent == back.name:
                carried.update({link.pitch_joint: back.pitch_joint, link.roll_joint: back.roll_joint})
        return cls(
            vehicle.joints,
            calibration,
            float(values["rate_filter_bandwidth"]) if bandwidth_hz is None else bandwidth_hz,
            float(values["sensor_timeout"]),
            AttitudeEstimator.from_settings(values),
            (back.pitch_joint, back.roll_joint),
            carried,
            bool(values["link_rates_from_imu"]),
            float(values["rate_filter_gate"]),
        )

    def __init__(
        self,
        joints: Sequence[Joint],
        calibration: Mapping[str, JointCalibration] | None = None,
        bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ,
        sensor_timeout: float = SETTINGS.number("sensor_timeout"),
        attitude: AttitudeEstimator | None = None,
        back: tuple[str, str] | None = None,
        carried: Mapping[str, str] | None = None,
        link_rates_from_imu: bool = False,
        rate_filter_gate: float = DEFAULT_GATE,
    ) -> None:
        """``attitude`` and ``back`` (the back's pitch and roll joints): the IMU fusion that gives
        those two joints while its samples are fresh (module docstring). ``carried``: each joint
        between the back and a link hung from it, with the back's joint about the same axis, whose
        rates ``link_rates_from_imu`` takes from the ground frame (module docstring)."""
        self.joints = {joint.name: joint for joint in joints}
        if (attitude is None) != (back is None) or (back is not None and not set(back) <= set(self.joints)):
            raise JointInputError(
                f"an attitude estimator needs the back's pitch and roll joints among {list(self.joints)}, got {back!r}"
            )
        self.attitude, self.back = attitude, back
        self.calibration = {name: JointCalibration() for name in self.joints}
        for name, value in (calibration or {}).items():
            self.set_calibration(name, value)
        self.filters = {name: RateFilter(bandwidth_hz) for name in self.joints}
        self.carried = dict(carried or {})
        if not set(self.carried) | set(self.carried.values()) <= set(self.joints) or (self.carried and back is None):
            raise JointInputError(f"carried joints {self.carried!r} need the back's joints among {list(self.joints)}")
        self._link_rates_from_imu = link_rates_from_imu
        self.ground_filters = {name: RateFilter(bandwidth_hz) for name in self.carried}
        """Per carried joint, the link's angle in the ground frame (module docstring)."""
        self.set_gate(rate_filter_gate)
        self._ground_start: dict[str, float] = {}
        """Per carried joint, the time of its ground filter's first sample since it restarted."""
        self.sensor_timeout = sensor_timeout
        self._rejection: dict[str, tuple[JointStatus, str]] = {}
        self.samples_accepted = 0
        self.samples_rejected = 0
        self.last_rejection = ""

    @property
    def link_rates_from_imu(self) -> bool:
        """The carried joints' rates from the ground frame (module docstring); set at run time, the
        ground filters start afresh."""
        return self._link_rates_from_imu

    @link_rates_from_imu.setter
    def link_rates_from_imu(self, on: bool) -> None:
        if on != self._link_rates_from_imu:
            for ground_filter in self.ground_filters.values():
                ground_filter.reset()
        self._link_rates_from_imu = on

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.joints)

    def set_calibration(self, name: str, calibration: JointCalibration) -> None:
        if name not in self.joints:
            raise JointInputError(f"unknown joint {name!r}; joints are {list(self.joints)}")
        self.calibration[name] = calibration

    def set_bandwidth(self, bandwidth_hz: float) -> None:
        check_bandwidth(bandwidth_hz)
        for rate_filter in (*self.filters.values(), *self.ground_filters.values()):
            rate_filter.bandwidth_hz = bandwidth_hz

    def set_gate(self, gate: float) -> None:
        """``rate_filter_gate`` for the potentiometers' filters (0: never restart). A tilt sensor's
        never restart: an inclinometer reads the back's acceleration at an impact as tilt, and a
        restart would pass it on unfiltered (module docstring)."""
        check_gate(gate)
        gated = [self.filters[name] for name, joint in self.joints.items() if joint.sensor != "tilt"]
        for rate_filter in (*gated, *self.ground_filters.values()):
            rate_filter.gate = gate

    @property
    def restarts(self) -> int:
        """Samples that restarted a joint's rate filter (``rate_filter_gate``), over every joint."""
        return sum(f.restarts for f in (*self.filters.values(), *self.ground_filters.values()))

    def update(self, time: float, raw: Mapping[str, float]) -> list[str]:
        """Take raw readings (sensor units) sampled at ``time``; returns one line per rejected reading.

        Unknown joint names are ignored (a sensor frame may carry more than this vehicle uses).
        """
        problems = []
        # The back's attitude at ``time``, once, where a carried joint's ground filter needs it.
        back = self.imu_attitude(time) if self.link_rates_from_imu and not self.carried.keys().isdisjoint(raw) else None
        for name, value in raw.items():
            joint = self.joints.get(name)
            if joint is None:
                continue
            angle = self.calibration[name].apply(value) if math.isfinite(value) else math.nan
            if not math.isfinite(angle):
                status, detail = JointStatus.NOT_FINITE, f"{name} reading = {value!r} is not a number"
            elif not joint.lower <= angle <= joint.upper:
                status = JointStatus.OUT_OF_RANGE
                detail = f"{name} = {angle:.4f} rad (raw {value:.4f}) outside its range [{joint.lower}, {joint.upper}]"
            else:
                self._rejection.pop(name, None)
                self.filters[name].update(time, angle)
                if self.link_rates_from_imu and name in self.ground_filters:
                    self._update_ground(name, time, angle, back)
                self.samples_accepted += 1
                continue
            # A rejected reading also restarts the filter: the rate across a gap is unknown.
            self._rejection[name] = (status, detail)
            self.filters[name].reset()
            if name in self.ground_filters:
                self.ground_filters[name].reset()
            self.samples_rejected += 1
            self.last_rejection = detail
            problems.append(detail)
        return problems

    def _update_ground(self, name: str, time: float, angle: float, back: Attitude | None) -> None:
        """The link's angle in the ground frame at ``time``: the joint's plus the back's fused angle
        about the same axis; without a fresh attitude the ground filter restarts (its gap has no
        rate). Only while ``link_rates_from_imu`` is on (its cost, 5-10 us a sample, is not paid
        otherwise); a filter that restarted is used once it has run one time constant."""
        ground_filter = self.ground_filters[name]
        if back is None or back.status is not AttitudeStatus.OK:
            ground_filter.reset()
            return
        assert self.back is not None  # an attitude estimator comes with the back's joints
        if math.isnan(ground_filter.time):
            self._ground_start[name] = time
        back_angle = back.pitch if self.carried[name] == self.back[0] else back.roll
        ground_filter.update(time, angle + back_angle)

    def update_imu(self, sample: ImuSample) -> str:
        """Take one IMU sample; returns why it was refused ("" when taken). Without an attitude
        estimator, says so."""
        if self.attitude is None:
            return "no imu expected: this estimator has no attitude estimator"
        return self.attitude.update(sample)

    def imu_attitude(self, now: float) -> Attitude | None:
        """The IMU fusion's state at ``now``; None without an attitude estimator."""
        return None if self.attitude is None else self.attitude.attitude(now)

    def estimates(self, now: float) -> list[JointEstimate]:
        """Per joint, in the vehicle's order: the status and, when OK, the filtered angle and rate.
        The back's joints come from the IMU while it is fresh (module docstring)."""
        result = self._sensor_estimates(now)
        imu = self.imu_attitude(now)
        if imu is not None and imu.status is AttitudeStatus.OK and self.back is not None:
            pitch_joint, roll_joint = self.back
            from_imu = {pitch_joint: (imu.pitch, imu.pitch_rate), roll_joint: (imu.roll, imu.roll_rate)}
            if self.link_rates_from_imu:
                result = [self._carried_rate(e, from_imu) if e.name in self.carried else e for e in result]
            result = [self._from_imu(e.name, *from_imu[e.name], imu.time) if e.name in from_imu else e for e in result]
        return result

    def _carried_rate(self, estimate: JointEstimate, back: Mapping[str, tuple[float, float]]) -> JointEstimate:
        """A carried joint's rate from its ground-frame filter minus the back's gyro rate, where
        that filter took the joint's last sample (module docstring)."""
        ground_filter = self.ground_filters[estimate.name]
        settled = ground_filter.time - self._ground_start.get(estimate.name, math.inf) >= 1.0 / (
            2.0 * math.pi * ground_filter.bandwidth_hz
        )
        if estimate.status is not JointStatus.OK or ground_filter.time != estimate.time or not settled:
            return estimate
        return replace(estimate, rate=ground_filter.rate - back[self.carried[estimate.name]][1])

    def _from_imu(self, name: str, angle: float, rate: float, time: float) -> JointEstimate:
        joint = self.joints[name]
        if not joint.lower <= angle <= joint.upper:
            return JointEstimate(
                name,
                JointStatus.OUT_OF_RANGE,
                angle,
                rate,
                time,
                f"{name} = {angle:.4f} rad from the imu outside its range [{joint.lower}, {joint.upper}]",
            )
        return JointEstimate(name, JointStatus.OK, angle, rate, time)

    def _sensor_estimates(self, now: float) -> list[JointEstimate]:
        result = []
        for name, rate_filter in self.filters.items():
            rejection = self._rejection.get(name)
            if rejection is not None:
                status, detail = rejection
            elif math.isnan(rate_filter.time):
                status, detail = JointStatus.WAITING, f"{name}: no sample yet"
            elif now - rate_filter.time > self.sensor_timeout:
                status, detail = (
                    JointStatus.SILENT,
                    f"{name} silent: no valid sample for {now - rate_filter.time:.3f} s",
                )
            else:
                status, detail = JointStatus.OK, ""
            result.append(JointEstimate(name, status, rate_filter.angle, rate_filter.rate, rate_filter.time, detail))
        return result
