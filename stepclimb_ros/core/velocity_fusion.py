"""Wheel 4's velocity from the back's IMU and the encoders' odometry: an error-state Kalman filter.

The encoders' odometry (:mod:`stepclimb_ros.core.odometry`) is wrong exactly where the reference
needs it: while a row tops a wall the vehicle surges faster than its slowest wheel turns, and a
wheel whose centre moves off its rim's direction reads slow (``stepclimb-experiment kinematics``:
0.079 m/s RMS against wheel 4's true speed, 0.41 at most). The back's accelerometer integrated
gives every velocity change, an impact's included, but drifts: an attitude error of 10 mrad puts
0.1 m/s^2 of gravity into the forward axis, and imufusion's AHRS (:mod:`stepclimb_ros.core.attitude`),
corrected by an accelerometer that reads the vehicle's own accelerations, is off by that much on
these climbs. Fused, each corrects the other: the odometry's velocity makes the attitude and
the sensors' offsets observable (gravity in the wrong axis shows as a growing velocity
difference), and the IMU carries the velocity through the surges where the wheels read wrong.

**The filter** (the error-state form of an inertial navigation filter, written out in numpy: a
dozen states need no library, and filterpy's ``ExtendedKalmanFilter`` would still need every
Jacobian below). The nominal state is the IMU's orientation ``R`` (its axes to the fusion's
frame: z up, the heading 0 where it started), its velocity ``v`` in that frame, and the gyro's and
the accelerometer's offsets ``b_g``, ``b_a``; the error state is ``[dv, dtheta, db_g, db_a]``,
with the true orientation ``Exp(dtheta) R``.

* Each IMU sample (its mean over its period, REP-145: the back's axes, x forward, y left, z up)
  predicts: ``v += (R (f - b_a) - g) dt`` and ``R = R Exp((w - b_g) dt)``; the covariance by
  ``F = I + dt [[0, -[R f]x, 0, -R], [0, 0, -R, 0], [0, 0, 0, 0], [0, 0, 0, 0]]`` (rows
  ``dv, dtheta, db_g, db_a``) and white noise of the settings' densities.
* Each odometry estimate corrects: wheel 4's velocity (frame {4}, through the heading into the
  fusion's frame) minus the lever arm's ``w x R r`` (``r``: wheel 4's axle from the IMU, on the
  back) is a measurement of ``v``, with ``fusion_odometry_noise`` per axis.
* **Outliers**: a measurement whose squared Mahalanobis distance ``m`` exceeds ``fusion_gate``
  is a wheel that slips or a surge, not noise: its noise is inflated by ``m / gate`` times
  ``fusion_outlier_inflation``, so it still pulls, but weakly (a hard gate never recovered
  from a 9 s stall at the wall: the velocity ran to 1.8 m/s, measured on the kinematics runs),
  and it moves the velocity alone, never the attitude or the offsets (Joseph form), so a wrong
  reading is not learnt as a tilt. Outliers that go on for ``fusion_outlier_time`` are taken
  as they are, a full update: by then it is the IMU that has drifted.

What that gives (``test/core/test_velocity_fusion.py``): the encoders reading 0.1 m/s low for
0.2 s move the fused velocity by less than 0.02; but an error that grows smoothly is not an
outlier: encoders drifting off at 0.1 m/s per second are trailed by at most 0.06 s and then
followed exactly, the difference taken for the IMU's offsets (the settings' noises, tuned on the
kinematics runs), so a surge the encoders miss for half a second is only partly carried.

The IMU is where ``Chassis.centre`` is (the simulator's, the URDF's), with the back's axes. It
starts at the first sample whose specific force is within 5 % of g, attitude from the
accelerometer, and its velocity from the first odometry estimate after that. A sample that is not
finite, or one more than ``imu_timeout`` after the last, restarts it: what happened across it is
unknown, and until the restart has its first odometry estimate the encoders' odometry is used
alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stepclimb_ros.core.attitude import GRAVITY, START_TOLERANCE, tilt_of
from stepclimb_ros.core.attitude import SETTINGS as attitude_settings
from stepclimb_ros.core.settings import Schema, Setting

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from typing import Any

    from numpy.typing import NDArray

    from stepclimb_ros.core.attitude import ImuSample
    from stepclimb_ros.core.vehicle import Vehicle

SETTINGS = Schema(
    Setting(
        "velocity_fusion",
        False,
        "odom's velocity from the back's IMU fused with the encoders' odometry (core/velocity_fusion.py); "
        "the encoders alone without a fresh imu",
    ),
    Setting(
        "fusion_accelerometer_noise",
        0.02,
        "the fusion's accelerometer noise density (the datasheet's, plus what the model leaves out)",
        "m/s^2/sqrt(Hz)",
        (1e-4, 1.0),
    ),
    Setting(
        "fusion_gyro_noise",
        0.002,
        "the fusion's gyro noise density (the datasheet's, plus what the model leaves out)",
        "rad/s/sqrt(Hz)",
        (1e-5, 0.1),
    ),
    Setting("fusion_odometry_noise", 0.03, "the encoders' odometry's velocity noise, per axis", "m/s", (0.001, 1.0)),
    Setting(
        "fusion_gate",
        2.0,
        "squared Mahalanobis distance beyond which an odometry velocity is an outlier",
        "",
        (0.1, 100.0),
    ),
    Setting(
        "fusion_outlier_inflation",
        10.0,
        "an outlier's noise is inflated by its distance over the gate, times this",
        "",
        (1.0, 1e4),
    ),
    Setting(
        "fusion_outlier_time",
        0.3,
        "odometry velocities that stay outliers this long are taken as they are (the IMU drifted)",
        "s",
        (0.01, 10.0),
    ),
)
"""The velocity fusion's settings (``joint_state_node``'s parameters)."""

GYRO_OFFSET_WALK = 1e-4
"""rad/s/sqrt(s): how fast the gyro's offset may wander (a MEMS gyro's over minutes)."""
ACCELEROMETER_OFFSET_WALK = 1e-3
"""m/s^2/sqrt(s): the same for the accelerometer's offset."""
START_ATTITUDE = 0.02
"""rad, 1 sigma: the attitude taken from the accelerometer at the start."""
START_GYRO_OFFSET = 0.02
"""rad/s, 1 sigma: a MEMS gyro's zero-rate offset before it is estimated (1 deg/s is 0.017)."""
START_ACCELEROMETER_OFFSET = 0.05
"""m/s^2, 1 sigma: the same for the accelerometer."""
_UP = np.array([0.0, 0.0, GRAVITY])


@dataclass(frozen=True)
class FusedVelocity:
    time: float
    """s, of the last IMU sample."""
    velocity: tuple[float, float, float]
    """Wheel 4's velocity in frame {4} (m/s: x forward along the heading, y up, z right)."""
    yaw_rate: float
    """rad/s about the vertical, the gyro's offset taken off."""
    variance: tuple[float, float, float]
    """The velocity's variance per axis of frame {4} (m^2/s^2)."""
    outlier: bool
    """The last odometry velocity was an outlier (its noise inflated)."""


def _skew(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a x b`` written out: ``np.cross`` costs 23 us on a pair of 3-vectors."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _exp(rotation_vector: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rodrigues' formula: the rotation matrix of a rotation vector, ``I + s K + c K^2`` written
    out in scalars (``K^2 = k k^T - |k|^2 I``)."""
    x, y, z = (float(v) for v in rotation_vector)
    angle_sq = x * x + y * y + z * z
    if angle_sq < 1e-18:
        s, c = 1.0, 0.5
    else:
        angle = math.sqrt(angle_sq)
        s, c = math.sin(angle) / angle, (1.0 - math.cos(angle)) / angle_sq
    return np.array(
        [
            [1.0 - c * (y * y + z * z), c * x * y - s * z, c * x * z + s * y],
            [c * x * y + s * z, 1.0 - c * (x * x + z * z), c * y * z - s * x],
            [c * x * z - s * y, c * y * z + s * x, 1.0 - c * (x * x + y * y)],
        ]
    )


def _from_tilt(pitch: float, roll: float) -> NDArray[np.float64]:
    """IMU axes to the fusion's frame at heading 0: pitch (nose up) about -y, then roll about x,
    as :class:`~stepclimb_ros.core.attitude.AttitudeEstimator` starts."""
    cp, sp, cr, sr = math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
    pitched = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
    rolled = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    rotation: NDArray[np.float64] = pitched @ rolled
    return rotation


class VelocityFusion:
    """The filter of the module docstring: :meth:`predict` per IMU sample, :meth:`correct` per
    odometry velocity."""

    @classmethod
    def from_settings(cls, vehicle: Vehicle, values: Mapping[str, Any]) -> VelocityFusion | None:
        """The fusion from ``joint_state_node``'s settings (:data:`SETTINGS` and ``imu_timeout``);
        None unless ``velocity_fusion`` is on."""
        if not values["velocity_fusion"]:
            return None
        numbers = {s.name.removeprefix("fusion_"): float(values[s.name]) for s in SETTINGS if s.range is not None}
        return cls(vehicle, imu_timeout=float(values["imu_timeout"]), **numbers)

    def __init__(
        self,
        vehicle: Vehicle,
        accelerometer_noise: float = SETTINGS.number("fusion_accelerometer_noise"),
        gyro_noise: float = SETTINGS.number("fusion_gyro_noise"),
        odometry_noise: float = SETTINGS.number("fusion_odometry_noise"),
        gate: float = SETTINGS.number("fusion_gate"),
        outlier_inflation: float = SETTINGS.number("fusion_outlier_inflation"),
        outlier_time: float = SETTINGS.number("fusion_outlier_time"),
        imu_timeout: float = attitude_settings.number("imu_timeout"),
    ) -> None:
        for name, value in (
            ("fusion_accelerometer_noise", accelerometer_noise),
            ("fusion_gyro_noise", gyro_noise),
            ("fusion_odometry_noise", odometry_noise),
            ("fusion_gate", gate),
            ("fusion_outlier_inflation", outlier_inflation),
            ("fusion_outlier_time", outlier_time),
        ):
            SETTINGS[name].check(value)
        self.accelerometer_noise, self.gyro_noise, self.odometry_noise = accelerometer_noise, gyro_noise, odometry_noise
        self.gate, self.outlier_inflation, self.outlier_time = gate, outlier_inflation, outlier_time
        self.imu_timeout = imu_timeout
        x, y, z = vehicle.chassis.centre  # frame {4} at rest: x forward, y up, z right
        self._lever = np.array([-x, z, -y])
        """Wheel 4's axle from the IMU in the IMU's axes (x forward, y left, z up)."""
        self._noise = np.repeat(
            [accelerometer_noise**2, gyro_noise**2, GYRO_OFFSET_WALK**2, ACCELEROMETER_OFFSET_WALK**2], 3
        )
        """The process noise's spectral densities, the error state's order."""
        self._transition = np.eye(12)
        self.outliers = 0
        """Odometry velocities taken as outliers since the start."""
        self.restarts = 0
        """Restarts after a sample that was not finite or came after a gap."""
        self.reset()

    def reset(self) -> None:
        """Forget everything: the next sample at rest starts the filter again."""
        self._rotation: NDArray[np.float64] | None = None
        self._velocity: NDArray[np.float64] | None = None
        self._gyro_offset = np.zeros(3)
        self._accelerometer_offset = np.zeros(3)
        self._covariance = np.diag(
            [0.0] * 3 + [START_ATTITUDE**2] * 3 + [START_GYRO_OFFSET**2] * 3 + [START_ACCELEROMETER_OFFSET**2] * 3
        )
        self._time = math.nan
        self._rate = np.zeros(3)
        """The last angular velocity, offset off, in the fusion's frame."""
        self._outlier = False
        self._outliers_since = math.nan

    @property
    def time(self) -> float:
        """The last IMU sample's stamp (s; NaN before the start)."""
        return self._time

    @property
    def covariance(self) -> NDArray[np.float64]:
        """The error state's covariance, ``[dv, dtheta, db_g, db_a]`` (a copy)."""
        return self._covariance.copy()

    @property
    def running(self) -> bool:
        """It has an attitude and a velocity: :meth:`estimate` gives one."""
        return self._velocity is not None

    def predict(self, sample: ImuSample) -> None:
        """One IMU sample (its stamp, angular velocity in rad/s, specific force in m/s^2)."""
        gyro = np.array(sample.angular_velocity, dtype=float)
        force = np.array(sample.linear_acceleration, dtype=float)
        if not (np.isfinite(gyro).all() and np.isfinite(force).all() and math.isfinite(sample.time)):
            self._restart()
            return
        if self._rotation is None:
            if abs(float(np.linalg.norm(force)) - GRAVITY) <= START_TOLERANCE * GRAVITY:
                self._rotation = _from_tilt(*tilt_of(*(float(v) for v in force)))
                self._time = sample.time
                self._rate = self._rotation @ (gyro - self._gyro_offset)
            return
        dt = sample.time - self._time
        if dt <= 0.0:
            return  # a repeated or reordered sample adds nothing
        if dt > self.imu_timeout:
            self._restart()
            self.predict(sample)
            return
        rate = gyro - self._gyro_offset
        specific = self._rotation @ (force - self._accelerometer_offset)
        if self._velocity is not None:
            self._velocity = self._velocity + (specific - _UP) * dt
        transition = self._transition  # the identity but for these three blocks, set every sample
        transition[0:3, 3:6] = _skew(specific * -dt)
        transition[0:3, 9:12] = self._rotation * -dt
        transition[3:6, 6:9] = self._rotation * -dt
        covariance = transition @ self._covariance @ transition.T
        covariance.flat[::13] += self._noise * dt  # the diagonal
        self._covariance = covariance
        self._rotation = self._rotation @ _exp(rate * dt)
        self._rate = self._rotation @ rate
        self._time = sample.time

    def correct(self, velocity_4: Sequence[float]) -> None:
        """One odometry velocity of wheel 4 (frame {4}, m/s), compared with the velocity as of
        the last sample. Before the first sample at rest it is not used; the first one after it
        starts the velocity. (Carrying the last sample's velocity forward to the odometry's time
        at its acceleration, here and in :meth:`estimate`, was worse on the kinematics runs:
        0.056-0.070 m/s RMS against 0.042; an impact's acceleration carried past its end.)"""
        if self._rotation is None:
            return
        heading, up, right = self._axes_4()
        wheel = velocity_4[0] * heading + velocity_4[1] * up + velocity_4[2] * right
        measured = wheel - self._lever_velocity()
        if self._velocity is None:
            self._take_velocity(measured)
            return
        innovation = measured - self._velocity
        noise = self.odometry_noise**2
        spread = self._covariance[0:3, 0:3].copy()
        spread.flat[::4] += noise
        inverse = np.linalg.inv(spread)
        distance = float(innovation @ inverse @ innovation)
        self._outlier = distance > self.gate
        if not self._outlier:
            self._outliers_since = math.nan
        elif math.isnan(self._outliers_since):
            self._outliers_since = self._time
        elif self._time - self._outliers_since > self.outlier_time:
            # The encoders have disagreed for so long that it is the IMU that drifted: a full
            # update. (Setting the velocity to theirs instead: 0.068 m/s RMS against 0.038 on the
            # 12 kinematics runs of seed 100.)
            self._outlier = False
        if self._outlier:
            self.outliers += 1
            spread.flat[::4] += noise * (distance / self.gate * self.outlier_inflation - 1.0)
            inverse = np.linalg.inv(spread)
        gain = self._covariance[:, 0:3] @ inverse
        if self._outlier:
            # An outlier moves the velocity only: a surge the encoders miss for half a second must
            # not be learnt as a tilt or an offset (it was, and the velocity undershot after it).
            gain[3:, :] = 0.0
            keep = np.eye(12)
            keep[:, 0:3] -= gain
            measurement = np.eye(3) * (spread[0, 0] - self._covariance[0, 0])
            covariance = keep @ self._covariance @ keep.T + gain @ measurement @ gain.T  # Joseph form
        else:
            covariance = self._covariance - gain @ self._covariance[0:3, :]
        self._covariance = (covariance + covariance.T) / 2.0  # keep it symmetric
        error = gain @ innovation
        self._velocity = self._velocity + error[0:3]
        self._rotation = _exp(error[3:6]) @ self._rotation
        self._gyro_offset = self._gyro_offset + error[6:9]
        self._accelerometer_offset = self._accelerometer_offset + error[9:12]

    def _take_velocity(self, measured: NDArray[np.float64]) -> None:
        """The IMU's velocity set to the encoders' measurement, with its noise and uncorrelated
        with the rest (keeping the cross terms the samples built before it made the covariance
        indefinite, and the velocity ran to 5 m/s with ``fusion_odometry_noise`` 0.05)."""
        self._velocity = measured
        self._covariance[0:3, :] = 0.0
        self._covariance[:, 0:3] = 0.0
        self._covariance[0:3, 0:3] = np.eye(3) * self.odometry_noise**2
        self._outlier, self._outliers_since = False, math.nan

    def estimate(self) -> FusedVelocity | None:
        """Wheel 4's velocity as of the last sample (None until it runs)."""
        if self._velocity is None:
            return None
        heading, _, right = self._axes_4()
        wheel = self._velocity + self._lever_velocity()
        horizontal = self._covariance[0:2, 0:2]
        return FusedVelocity(
            self._time,
            (float(wheel @ heading), float(wheel[2]), float(wheel @ right)),
            float(self._rate[2]),
            (
                float(heading[0:2] @ horizontal @ heading[0:2]),
                float(self._covariance[2, 2]),
                float(right[0:2] @ horizontal @ right[0:2]),
            ),
            self._outlier,
        )

    def _axes_4(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Frame {4}'s x (the heading), y (up) and z (right) in the fusion's frame."""
        assert self._rotation is not None
        heading = np.array([self._rotation[0, 0], self._rotation[1, 0], 0.0])
        heading /= np.linalg.norm(heading)
        return heading, np.array([0.0, 0.0, 1.0]), np.array([heading[1], -heading[0], 0.0])

    def _lever_velocity(self) -> NDArray[np.float64]:
        """``w x R r``: wheel 4's velocity relative to the IMU's."""
        assert self._rotation is not None
        return _cross(self._rate, self._rotation @ self._lever)

    def _restart(self) -> None:
        self.restarts += 1
        self.reset()
