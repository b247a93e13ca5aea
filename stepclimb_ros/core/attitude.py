"""The back's attitude and rates from an IMU: gyro and accelerometer fused by imufusion's AHRS.

The tilt sensor on the back is an accelerometer-based inclinometer: it reads the direction of the
specific force, which is gravity only while the back does not accelerate. At a wall impact the
back decelerates by several m/s^2 and the inclinometer's pitch is off by tens of mrad, and the
rate the joint filter differentiates from it (Eq. 17's sigma term) is worse. An IMU on the back
(``imu``, sensor_msgs/Imu, REP-145: angular velocity in rad/s and specific force in m/s^2 in the
IMU's frame, mounted with the back's axes: x forward, y left, z up) gives the rates directly, and
the attitude from integrating them, which the accelerometer only corrects slowly.

**The fusion** is `imufusion <https://github.com/xioTechnologies/Fusion>`_ (x-io Technologies'
Fusion AHRS, C with Python bindings, MIT; ``update`` costs about 1.4 us): a complementary filter
on the rotation with

* ``attitude_gain``: how strongly the accelerometer corrects the gyro's attitude (Fusion's
  default 0.5: a time constant of about 2 s at 100 Hz, measured in test/core/test_attitude.py);
* ``acceleration_rejection``: while the accelerometer's gravity disagrees with the attitude by
  more than this angle (a wall impact) it is ignored, for at most ``rejection_timeout``, after
  which Fusion recovers on the accelerometer;
* the gyro's offset (a MEMS gyro's zero-rate offset is about 1 deg/s) estimated by Fusion's
  ``Bias`` while the back is still (below 3 deg/s for ``gyro_bias_period``), with a time constant
  of about 8 s after that (97 % after 30 s still: test/core/test_attitude.py), and taken off
  every rate. A robot that drives off sooner than that carries part of the offset in its rates
  (at most 1 deg/s, 0.017 rad/s); the simulated runs do (they drive after 0.3 s).

The first sample at rest (specific force within 5 % of g) starts the attitude at the
accelerometer's, without
Fusion's 3 s start-up ramp of high gain, which would make the estimate an inclinometer's for the
first climb.

The back's pitch and roll are the tilt-sensed joints (theta2, gamma2) of the core's conventions
(:func:`pitch_and_roll`, :func:`frame4_rates`): the simulator's ground truth uses the same two
functions, so the estimate and the truth are compared like with like.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import imufusion
import numpy as np

from stepclimb_ros.core.settings import Schema, Setting

if TYPE_CHECKING:
    from collections.abc import Mapping

    from numpy.typing import NDArray

SETTINGS = Schema(
    Setting(
        "imu_timeout",
        0.05,
        "time without an imu message before the back's attitude comes from the tilt sensor again",
        "s",
        (0.005, 5.0),
    ),
    Setting(
        "attitude_gain",
        0.5,
        "imufusion AHRS gain: how strongly the accelerometer corrects the gyro's attitude",
        "",
        (0.01, 10.0),
    ),
    Setting(
        "acceleration_rejection",
        10.0,
        "the accelerometer is ignored while its gravity disagrees with the attitude by more (a wall impact)",
        "deg",
        (1.0, 90.0),
    ),
    Setting(
        "rejection_timeout",
        1.0,
        "longest time the accelerometer is ignored before the AHRS recovers on it",
        "s",
        (0.01, 10.0),
    ),
    Setting(
        "gyro_bias_period",
        3.0,
        "time the back must be still (below 3 deg/s) before the gyro's offset is re-estimated",
        "s",
        (0.1, 60.0),
    ),
)
"""The IMU fusion's settings (``joint_state_node``'s parameters)."""
GRAVITY = 9.80665
"""m/s^2: imufusion takes the accelerometer in g."""
IMU_RATE = 100.0
"""Hz the AHRS assumes until it has seen two samples (imufusion's sample rate setting)."""
DEGREES = 180.0 / math.pi
START_TOLERANCE = 0.05
"""The first attitude is taken from a sample whose specific force is within 5 % of g (at rest);
until then there is none, and the tilt sensor gives the back's joints."""


@dataclass(frozen=True)
class ImuSample:
    """One IMU reading (REP-145), in the IMU's frame: the back's axes, x forward, y left, z up."""

    time: float
    """s, the receiver's clock (the message's stamp)."""
    angular_velocity: tuple[float, float, float]
    """rad/s."""
    linear_acceleration: tuple[float, float, float]
    """m/s^2, the specific force: (0, 0, +9.81) at rest, level."""


def pitch_and_roll(rotation: NDArray[np.float64]) -> tuple[float, float]:
    """The back's pitch (nose up positive) and roll (left side up positive) of a body-to-world
    rotation matrix, rad: the tilt-sensed joints theta2 and gamma2. Independent of the heading."""
    pitch = math.atan2(float(rotation[2, 0]), math.hypot(float(rotation[0, 0]), float(rotation[1, 0])))
    roll = math.atan2(float(rotation[2, 1]), float(rotation[2, 2]))
    return pitch, roll


def tilt_of(fx: float, fy: float, fz: float) -> tuple[float, float]:
    """Pitch (nose up) and roll (left side up) of the body whose specific force, in its own frame,
    is ``(fx, fy, fz)``: what an accelerometer at rest, or an inclinometer at any time, reads as
    the attitude (rad)."""
    return math.atan2(fx, math.hypot(fy, fz)), math.atan2(fy, fz)


def frame4_axes(rotation: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows: frame {4}'s x (the heading, horizontal), y (up) and z (x cross y: right) in the world,
    for a body-to-world ``rotation``."""
    heading = np.array([rotation[0, 0], rotation[1, 0], 0.0])
    heading /= np.linalg.norm(heading)
    x, y = float(heading[0]), float(heading[1])
    # heading x up = (y, -x, 0) exactly, written out: np.cross costs 40 us here.
    return np.array([[x, y, 0.0], [0.0, 0.0, 1.0], [y, -x, 0.0]])


def frame4_rates(rotation: NDArray[np.float64], angular_velocity: NDArray[np.float64]) -> tuple[float, float, float]:
    """The back's pitch rate, roll rate and yaw rate (rad/s) of a world-frame angular velocity,
    as the kinematics reads them: sigma_back = (gamma_dot cos theta, yaw_rate + gamma_dot sin
    theta, theta_dot) in frame {4} (core.kinematics)."""
    in_4 = frame4_axes(rotation) @ angular_velocity
    pitch, _ = pitch_and_roll(rotation)
    roll_rate = float(in_4[0]) / math.cos(pitch)
    return float(in_4[2]), roll_rate, float(in_4[1]) - roll_rate * math.sin(pitch)


class AttitudeStatus(str, enum.Enum):
    OK = "ok"
    NONE = "none"
    """No IMU sample yet: the tilt sensor gives the back's attitude."""
    SILENT = "silent"
    """No IMU sample within ``imu_timeout``."""
    REJECTED = "rejected"
    """The last sample was not a finite reading."""


@dataclass(frozen=True)
class Attitude:
    status: AttitudeStatus
    pitch: float = math.nan
    roll: float = math.nan
    pitch_rate: float = math.nan
    roll_rate: float = math.nan
    yaw_rate: float = math.nan
    """rad/s about the vertical (frame {4}'s y)."""
    time: float = math.nan
    accelerometer_ignored: bool = False
    """The AHRS is riding the gyro alone (the accelerometer disagrees: an impact)."""
    detail: str = ""


class AttitudeEstimator:
    """imufusion's AHRS on the back's IMU (module docstring); ``update`` per sample, ``attitude`` now."""

    @classmethod
    def from_settings(cls, values: Mapping[str, Any]) -> AttitudeEstimator:
        """The IMU fusion from ``joint_state_node``'s settings (:data:`SETTINGS`)."""
        return cls(
            gain=float(values["attitude_gain"]),
            acceleration_rejection=float(values["acceleration_rejection"]),
            rejection_timeout=float(values["rejection_timeout"]),
            gyro_bias_period=float(values["gyro_bias_period"]),
            timeout=float(values["imu_timeout"]),
        )

    def __init__(
        self,
        gain: float = SETTINGS.number("attitude_gain"),
        acceleration_rejection: float = SETTINGS.number("acceleration_rejection"),
        rejection_timeout: float = SETTINGS.number("rejection_timeout"),
        gyro_bias_period: float = SETTINGS.number("gyro_bias_period"),
        timeout: float = SETTINGS.number("imu_timeout"),
    ) -> None:
        self.gain, self.acceleration_rejection, self.rejection_timeout = gain, acceleration_rejection, rejection_timeout
        self.gyro_bias_period, self.timeout = gyro_bias_period, timeout
        self.samples_accepted = 0
        self.samples_rejected = 0
        self.last_rejection = ""
        self.reset()

    def reset(self) -> None:
        self._ahrs = imufusion.Ahrs()
        self._bias = imufusion.Bias()
        self._rate = IMU_RATE
        self._configure()
        self._time = math.nan
        self._gyro: Any = (0.0, 0.0, 0.0)
        """deg/s, offset taken off (imufusion's units)."""
        self._worked_out = -1
        self._state = (math.nan, math.nan, math.nan, math.nan, math.nan, False)
        self._rejected = ""

    def _configure(self) -> None:
        # imufusion counts its timeouts in samples at the sample rate it is told.
        self._ahrs.set_settings(
            imufusion.AhrsSettings(
                convention=imufusion.CONVENTION_NWU,
                gain=self.gain,
                gyroscope_range=2000.0,
                acceleration_rejection=self.acceleration_rejection,
                magnetic_rejection=0.0,
                rejection_timeout=max(1, round(self.rejection_timeout * self._rate)),
                sample_rate=self._rate,
            )
        )
        self._bias.set_settings(
            imufusion.BiasSettings(
                sample_rate=self._rate, stationary_threshold=3.0, stationary_period=self.gyro_bias_period
            )
        )

    def configure(self, **settings: float) -> None:
        """Change settings by name (``attitude_gain``, ``acceleration_rejection``, ``rejection_timeout``,
        ``gyro_bias_period``, ``imu_timeout``); the attitude is kept."""
        names = {"attitude_gain": "gain", "imu_timeout": "timeout"}
        for name, value in settings.items():
            SETTINGS[name].check(value)
            setattr(self, names.get(name, name), float(value))
        self._configure()

    @property
    def gyro_offset(self) -> NDArray[np.float64]:
        """The gyro offset taken off every rate (rad/s), as estimated at rest."""
        offset: NDArray[np.float64] = np.radians(np.asarray(self._bias.get_offset(), dtype=float))
        return offset

    def update(self, sample: ImuSample) -> str:
        """Take one sample; returns why it was refused ("" when taken). A sample that is not
        finite is refused and restarts the attitude: what happened across it is unknown. Plain
        floats on this path (about 5 us); the attitude is worked out when asked for."""
        try:
            gx, gy, gz = (float(v) for v in sample.angular_velocity)
            fx, fy, fz = (float(v) for v in sample.linear_acceleration)
            finite = math.isfinite(gx + gy + gz + fx + fy + fz + float(sample.time))
        except (TypeError, ValueError):
            finite = False
        if not finite:
            problem = (
                f"imu sample angular_velocity = {list(sample.angular_velocity)}, linear_acceleration = "
                f"{list(sample.linear_acceleration)} at {sample.time!r}: not three finite numbers each"
            )
            self.reset()
            self._rejected = self.last_rejection = problem
            self.samples_rejected += 1
            return problem
        if not math.isnan(self._time):
            period = sample.time - self._time
            if period <= 0.0:
                return ""  # a repeated or reordered sample adds nothing
            self._ahrs.set_sample_period(period)
        elif abs(math.sqrt(fx * fx + fy * fy + fz * fz) - GRAVITY) > START_TOLERANCE * GRAVITY:
            return ""  # not at rest (dropped, or moving): no attitude to start from yet
        else:
            self._start_at(fx, fy, fz)
        self._rejected = ""
        self._gyro = self._bias.update(np.array((gx * DEGREES, gy * DEGREES, gz * DEGREES)))
        self._ahrs.update_no_magnetometer(self._gyro, np.array((fx / GRAVITY, fy / GRAVITY, fz / GRAVITY)))
        self._time = sample.time
        self.samples_accepted += 1
        return ""

    def _start_at(self, fx: float, fy: float, fz: float) -> None:
        """The attitude whose gravity is the specific force ``(fx, fy, fz)`` (heading north),
        without the start-up ramp."""
        pitch, roll = tilt_of(fx, fy, fz)
        # Body-to-world as yaw 0, pitch about -y (nose up), roll about x: q = q_pitch * q_roll.
        half_pitch, half_roll = -pitch / 2.0, roll / 2.0
        q_pitch = np.array([math.cos(half_pitch), 0.0, math.sin(half_pitch), 0.0])
        q_roll = np.array([math.cos(half_roll), math.sin(half_roll), 0.0, 0.0])
        self._ahrs.set_quaternion(_multiply(q_pitch, q_roll))
        self._ahrs.skip_startup()

    def attitude(self, now: float) -> Attitude:
        """The back's attitude as of the last sample, and whether it may be used at ``now``."""
        if self._rejected:
            return Attitude(AttitudeStatus.REJECTED, detail=self._rejected)
        if math.isnan(self._time):
            return Attitude(AttitudeStatus.NONE, detail="no imu sample yet")
        if self._worked_out != self.samples_accepted:  # once per sample, however often asked
            rotation = np.asarray(imufusion.quaternion_to_matrix(self._ahrs.get_quaternion()), dtype=float)
            rates = frame4_rates(rotation, rotation @ np.radians(np.asarray(self._gyro, dtype=float)))
            self._state = (
                *pitch_and_roll(rotation),
                *rates,
                bool(self._ahrs.get_internal_states().accelerometer_ignored),
            )
            self._worked_out = self.samples_accepted
        pitch, roll, pitch_rate, roll_rate, yaw_rate, ignored = self._state
        age = now - self._time
        if age > self.timeout:
            return Attitude(
                AttitudeStatus.SILENT,
                pitch,
                roll,
                pitch_rate,
                roll_rate,
                yaw_rate,
                self._time,
                ignored,
                f"imu silent: no sample for {age:.3f} s",
            )
        return Attitude(AttitudeStatus.OK, pitch, roll, pitch_rate, roll_rate, yaw_rate, self._time, ignored)


def _multiply(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hamilton product of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw,
    ])  # fmt: skip
