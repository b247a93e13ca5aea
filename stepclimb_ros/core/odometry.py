"""Wheel 4's velocity from the drives' encoders: the odometry ``joint_state_node`` publishes on ``odom``.

Without slip, each forward-driving wheel's encoder speed is what the configuration reference
(Eqs. 7-17, c = 1) gives for the vehicle's actual motion. Its centre moves at ``s u + w_i``, with
``s`` wheel 4's speed along the direction ``u`` of the ``row_median`` estimate
(:class:`~stepclimb_ros.core.reference.BodyVelocity`) and ``w_i`` the joints' own share (the
carriers' motion), and its rim turns at ``|s u + w_i| / r`` plus Eq. 17's sigma term (the axle of
a forward-driving wheel is across its motion, so the rim's speed is the centre's; a rolled link's
axle is not quite, which costs 0.2 % at 0.02 rad of roll: test/core/test_odometry.py). The reference's
kinematics for a 1 m/s command at the measured joint state give ``u``, ``w_i`` and sigma
(:meth:`~stepclimb_ros.core.reference.ReferenceGenerator.unit_motion`), and each wheel gives
``s_i`` from ``|s_i u + w_i| = r (omega_i - sigma_i)``, a quadratic (the root on the side of the
wheel's own sense of turning). A wheel that slips turns faster than its contact moves, never
slower, and a wheel pushed against a wall stops with the vehicle, so the estimate is the slowest
wheel's (the smallest ``|s_i|``): diff_drive_controller's mean of the wheels would carry every
wheel that spins out.

With ``velocity_fusion`` on and a fresh IMU, the velocity is the back's IMU fused with that
estimate (:mod:`stepclimb_ros.core.velocity_fusion`): the encoders' velocity corrects the
integrated accelerometer, which carries the velocity through the wheels' sudden wrong readings
(a smooth surge they miss only in part); the encoders' estimate stays in
:attr:`OdometryEstimate.encoder_velocity`.

The pose is integrated from that: the heading from the yaw rate (the IMU's, where there is one;
without it the heading is held and its covariance says it is unknown), the position along the
heading and up. Frame {4} is ground-aligned (x forward along the heading, y up), at wheel 4's
axle (DESIGN.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from stepclimb_ros.core.errors import JointInputError
from stepclimb_ros.core.reference import BodyVelocity, ReferenceGenerator
from stepclimb_ros.core.settings import Schema, Setting

if TYPE_CHECKING:
    from collections.abc import Sequence

    from stepclimb_ros.core.attitude import ImuSample
    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.core.velocity_fusion import FusedVelocity, VelocityFusion

SETTINGS = Schema(
    Setting("wheel_state_timeout", 0.1, "time without a wheel_states message before odom stops", "s", (0.005, 5.0)),
)
"""The odometry's settings (``joint_state_node``'s parameters)."""
FORWARD = 0.5
"""A wheel counts when its drive direction's forward part is at least this: a sideways-driving
wheel's rollers carry the forward motion, so its encoder says nothing of it."""


@dataclass(frozen=True)
class OdometryEstimate:
    time: float
    """s, of the wheel speeds it comes from."""
    speed: float
    """Wheel 4's speed along ``velocity`` (m/s, negative backwards)."""
    velocity: tuple[float, float, float]
    """``^4 v_4`` (m/s, frame {4}: x forward along the heading, y up, z right)."""
    position: tuple[float, float, float]
    """Wheel 4's axle in the odometry frame (m: x and y on the ground where it started, z up)."""
    yaw: float
    """Heading in the odometry frame (rad)."""
    heading_known: bool
    """The heading was integrated from a measured yaw rate (an IMU); without one it is held."""
    wheel: str
    """The wheel whose speed gave the estimate (the slowest)."""
    direction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """``u``: the ``row_median`` direction of ``^4 v_4`` the speed is along (unit, frame {4})."""
    candidates: tuple[float, ...] = ()
    """Each forward-driving wheel's own solution for the speed (m/s, NaN where its quadratic has
    none), in the vehicle's wheel order: the encoders' estimate is the smallest in size."""
    encoder_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The encoders' estimate of ``^4 v_4`` alone (m/s, frame {4}): ``velocity`` without the fusion."""
    fused: bool = False
    """``velocity`` is the IMU's fused with the encoders' (:mod:`stepclimb_ros.core.velocity_fusion`)."""
    velocity_variance: tuple[float, float, float] | None = None
    """The fused velocity's variance per axis of frame {4} (m^2/s^2); None unfused."""


class WheelOdometry:
    """Wheel 4's velocity and pose from the encoders and the joint state (module docstring)."""

    def __init__(self, vehicle: Vehicle, fusion: VelocityFusion | None = None) -> None:
        """``fusion``: the back's IMU fused into the velocity (None: the encoders alone)."""
        self.vehicle = vehicle
        self.fusion = fusion
        self.generator = ReferenceGenerator(vehicle, BodyVelocity.ROW_MEDIAN)
        self._names = vehicle.wheel_names
        self._forward = tuple(i for i, w in enumerate(vehicle.wheels) if abs(w.drive_direction[0]) > FORWARD)
        self.reset()

    def reset(self) -> None:
        self._time = math.nan
        self._position = [0.0, 0.0, 0.0]
        self._yaw = 0.0
        self._heading_known = True

    def update_imu(self, sample: ImuSample) -> None:
        """One sample of the back's IMU, for the fusion (nothing without one)."""
        if self.fusion is not None:
            self.fusion.predict(sample)

    def update(
        self,
        time: float,
        wheel_speeds: Sequence[float],
        angles: Sequence[float],
        rates: Sequence[float],
        yaw_rate: float | None = None,
    ) -> OdometryEstimate:
        """One estimate from the encoder speeds (rad/s, the vehicle's wheel order) and the joint
        state (the reference's order and units) at ``time``; ``yaw_rate`` (rad/s) from an IMU."""
        speeds = [float(v) for v in wheel_speeds]
        if len(speeds) != len(self.vehicle.wheels) or not all(math.isfinite(v) for v in speeds):
            raise JointInputError(
                f"wheel speeds {speeds}: expected {len(self.vehicle.wheels)} finite values for "
                f"{list(self.vehicle.wheel_names)}"
            )
        # The motion at 1 m/s: its row-median direction u (|u| = 1), and each wheel's centre
        # velocity w_i + u, so the joints' share w_i is that minus u; sigma does not depend on u.
        direction, rows = self.generator.unit_motion(angles, rates, self._forward)
        radius = self.vehicle.wheel_radius
        ux, uy, uz = direction
        best, wheel = math.inf, ""
        candidates = []
        for index, (vx, vy, vz, sigma) in zip(self._forward, rows):
            wx, wy, wz = vx - ux, vy - uy, vz - uz
            rim = radius * (speeds[index] - sigma)  # |s u + w| for a wheel turning forward, minus that backwards
            along = ux * wx + uy * wy + uz * wz
            discriminant = along * along - (wx * wx + wy * wy + wz * wz) + rim * rim
            if discriminant < 0.0:
                candidates.append(math.nan)
                continue  # no motion along u explains this wheel (it slips sideways or is lifted)
            estimate = -along + math.copysign(math.sqrt(discriminant), rim)
            candidates.append(estimate)
            if abs(estimate) < abs(best):
                best, wheel = estimate, self._names[index]
        speed = 0.0 if math.isinf(best) else best
        encoder_velocity = velocity = (speed * direction[0], speed * direction[1], speed * direction[2])
        fused = self._fused(time, velocity)
        if fused is not None:
            velocity = fused.velocity
            along = velocity[0] * ux + velocity[1] * uy + velocity[2] * uz
            speed = math.copysign(math.sqrt(sum(v * v for v in velocity)), along)
        if not math.isnan(self._time) and time > self._time:
            dt = time - self._time
            if yaw_rate is not None and math.isfinite(yaw_rate):
                self._yaw += yaw_rate * dt
            else:
                self._heading_known = False
            # Frame {4}'s x is the heading and z points right: the ground-plane motion is x cos - z sin.
            forward, right = velocity[0], velocity[2]
            self._position[0] += (forward * math.cos(self._yaw) + right * math.sin(self._yaw)) * dt
            self._position[1] += (forward * math.sin(self._yaw) - right * math.cos(self._yaw)) * dt
            self._position[2] += velocity[1] * dt
        self._time = time if math.isnan(self._time) else max(self._time, time)
        return OdometryEstimate(
            time,
            speed,
            velocity,
            (self._position[0], self._position[1], self._position[2]),
            self._yaw,
            self._heading_known,
            wheel,
            direction,
            tuple(candidates),
            encoder_velocity,
            fused is not None,
            None if fused is None else fused.variance,
        )

    def _fused(self, time: float, velocity: tuple[float, float, float]) -> FusedVelocity | None:
        """The fusion's velocity after it takes the encoders' ``velocity`` at ``time``; None
        without a fusion, before it runs, or with its IMU silent for more than its timeout."""
        fusion = self.fusion
        if fusion is None or math.isnan(fusion.time) or abs(time - fusion.time) > fusion.imu_timeout:
            return None
        fusion.correct(velocity)
        return fusion.estimate()


def rep103(vector_4: tuple[float, float, float]) -> tuple[float, float, float]:
    """A frame {4} vector (x forward, y up, z right) on REP-103 axes (x forward, y left, z up): the
    ``frame_4`` link of the URDF."""
    return vector_4[0], -vector_4[2], vector_4[1]
