"""The simulated vehicle: MuJoCo physics with motor torques in and wheel and joint states out.

A context manager with an idempotent :meth:`World.shutdown`, like every resource of the project.
Deterministic: the same model, time step and torque sequence give the same trajectory (MuJoCo is
deterministic on one thread; sensor noise is drawn elsewhere, from a seeded generator).

**Static and dynamic friction.** MuJoCo has one Coulomb coefficient per contact. Before every
step each wheel's contact pairs get the static coefficient if the wheel's contact point slid
slower than ``slip_speed`` in the previous step, else the dynamic one (``static *
dynamic_friction_ratio``). A slipping wheel so keeps slipping more easily until it grips again,
which is the drop in friction that Table 1's 0.3 / 0.25 describes; the threshold is needed because
MuJoCo's soft contacts always creep a little.

**Step edges.** While a wheel touches a step's box with a contact normal leaning more than
``EDGE_TILT`` from vertical (on the corner or the face), its pair gets ``edge_friction`` instead of
the top's coefficient: an omni wheel's rollers catch an edge (doc/simulator.md, where the
value is derived from the rim's geometry).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from stepclimb_ros.core.attitude import frame4_axes, frame4_rates, pitch_and_roll, tilt_of
from stepclimb_ros.core.errors import SimulationInputError
from stepclimb_ros.core.ground_truth import WheelInstant, WheelTruth
from stepclimb_ros.core.metrics import wheel_phase_flags
from stepclimb_ros.core.vehicle import BODY
from stepclimb_ros.sim import step_kernel
from stepclimb_ros.sim.model import (
    GYRO,
    TILT_SITE,
    UP,
    build_mjcf,
    contact_surfaces,
    passive_links,
    rigid_links,
    step_edges,
    terrain_surfaces,
    to_world,
)
from stepclimb_ros.sim.perturbation import SYMMETRIC

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.config import SimulationConfig
    from stepclimb_ros.sim.perturbation import Perturbation


EDGE_TILT = math.radians(20.0)
"""A contact whose normal leans more than this from vertical is on a step's edge (or its face)."""
EDGE_COS = math.cos(EDGE_TILT)


@dataclass(frozen=True)
class WheelState(WheelInstant):
    """One instant of every wheel as the simulator has it: the shared motion, and what only the
    simulator knows (rows in the vehicle's wheel order)."""

    speed: NDArray[np.float64]
    """Wheel rotation about its axle relative to its carrier (rad/s), what an encoder measures;
    positive pushes along the drive direction."""
    angle: NDArray[np.float64]
    """Integrated encoder angle (rad)."""
    slipping: NDArray[np.bool_]
    """Contact point sliding faster than ``slip_speed``: dynamic friction in use."""


@dataclass(frozen=True)
class TrueMotion:
    """Ground truth at one instant, in frame {4} (origin at wheel 4, x the heading, y up, z right),
    rows in the vehicle's wheel (or joint) order: what the kinematics harness and the metrics
    compare the references with."""

    joint_angles: NDArray[np.float64]
    """rad: the front hinges, and the back's pitch and roll for the tilt-sensed joints."""
    joint_rates: NDArray[np.float64]
    """rad/s, the same joints."""
    yaw_rate: float
    """rad/s about y."""
    velocity: NDArray[np.float64]
    """Wheel-centre velocities (m/s), wheels x 3; the reference wheel's is ``^4 v_4``."""
    carrier_rotation: NDArray[np.float64]
    """Rotation vector of each wheel's carrier (rad/s): the paper's ``sigma_i``."""
    axle: NDArray[np.float64]
    """Each wheel's positive axle ``e`` (unit)."""
    normal: NDArray[np.float64]
    """Contact normal into each wheel (unit; zero without contact)."""
    in_contact: NDArray[np.bool_]
    sliding_speed: NDArray[np.float64]
    """Speed of the contact point over the terrain (m/s; 0 without contact): true slip."""
    encoder: NDArray[np.float64]
    """Wheel speed relative to its carrier (rad/s)."""


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Row-wise cross product of (n, 3) arrays, as numpy's general ``cross`` computes it at a
    quarter of its cost (the columns of each array repeated, then two products of shifted slices)."""
    a2, b2 = np.concatenate((a, a), axis=1), np.concatenate((b, b), axis=1)
    cross: NDArray[np.float64] = a2[:, 1:4] * b2[:, 2:5] - a2[:, 2:5] * b2[:, 1:4]
    return cross


def terrain_edges(config: SimulationConfig) -> tuple[float, float, float]:
    """The first step's edge (x, m), the last surface's height and the last edge: the climbing
    phase's landmarks (:func:`~stepclimb_ros.core.metrics.wheel_phase_flags`)."""
    edges = step_edges(config)
    return min(edges, default=math.inf), terrain_surfaces(config)[-1].top, max(edges, default=0.0)


class World:
    """The MuJoCo model of ``vehicle`` on ``config``'s terrain, stepped with wheel torques."""

    def __init__(
        self,
        vehicle: Vehicle,
        config: SimulationConfig,
        start_offset: float = 0.0,
        start_yaw: float = 0.0,
        perturbation: Perturbation | None = None,
    ) -> None:
        perturbation = perturbation or SYMMETRIC
        if perturbation.friction_scale and len(perturbation.friction_scale) != len(vehicle.wheels):
            raise SimulationInputError(
                f"perturbation friction_scale {list(perturbation.friction_scale)}: expected one factor per wheel "
                f"{list(vehicle.wheel_names)}"
            )
        self.perturbation = perturbation
        self.vehicle = vehicle
        self.config = config
        self.mjcf = build_mjcf(vehicle, config)
        self.model = mujoco.MjModel.from_xml_string(self.mjcf)
        self.data = mujoco.MjData(self.model)
        model = self.model
        body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "body")
        self._body = body_id
        wheel_bodies, carriers, drive_dirs = [], [], []
        for wheel in vehicle.wheels:
            wheel_bodies.append(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, wheel.name))
            carriers.append(
                body_id if wheel.link == BODY else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, wheel.link)
            )
            drive_dirs.append(to_world(wheel.drive_direction))
        self._wheel_bodies = np.array(wheel_bodies, dtype=np.int64)
        self._carriers = np.array(carriers, dtype=np.int64)
        self._drive_dirs = np.array(drive_dirs)
        self._drive_axes = np.cross(
            UP, self._drive_dirs
        )  # the positive rotation axis e = up x d, in the carrier's frame
        self._wheel_of_geom = np.full(model.ngeom, -1, dtype=np.int64)
        for index, wheel in enumerate(vehicle.wheels):
            self._wheel_of_geom[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, wheel.name)] = index
        hinges = {
            name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            for link in passive_links(vehicle)
            for name in (link.pitch_joint, link.roll_joint)
        }
        self._joint_qpos = {name: int(model.jnt_qposadr[joint]) for name, joint in hinges.items()}
        self._joint_dof = {name: int(model.jnt_dofadr[joint]) for name, joint in hinges.items()}
        self._tilt_joints = [(link.pitch_joint, link.roll_joint) for link in rigid_links(vehicle)]
        surfaces = {s.name: s for s in contact_surfaces(terrain_surfaces(config))}
        pairs: list[tuple[int, int, float, float]] = []
        self._pair_row = np.full((len(vehicle.wheels), model.ngeom), -1, dtype=np.int64)
        """(wheel, terrain geom) -> row of the pair arrays below."""
        for index, wheel in enumerate(vehicle.wheels):
            for surface in surfaces.values():
                pair = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PAIR, f"{wheel.name}:{surface.name}")
                self._pair_row[index, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, surface.name)] = len(pairs)
                grip = perturbation.friction_scale[index] if perturbation.friction_scale else 1.0
                top = grip * (config.floor_friction if surface.kind == "floor" else config.step_friction)
                # A box has edges; the floor plane has none.
                pairs.append((pair, index, top, grip * config.edge_static if surface.name != "floor" else top))
        self._pair_ids = np.array([p for p, _, _, _ in pairs])
        self._pair_wheel = np.array([w for _, w, _, _ in pairs])
        self._pair_static = np.array([f for _, _, f, _ in pairs])
        self._pair_edge_static = np.array([e for _, _, _, e in pairs])
        self._pair_at_edge = np.zeros(len(pairs), dtype=bool)
        count = len(vehicle.wheels)
        self.torques = np.zeros(count)
        self._angles = np.zeros(count)
        self._slipping = np.zeros(count, dtype=bool)
        self._contact = np.zeros(count, dtype=bool)
        self._normals = np.zeros((count, 3))
        self._sliding = np.zeros(count)
        self._velocity_time = math.nan
        self._axes_time = math.nan
        self._axes_cache = np.zeros((count, 3))
        self._speeds = np.zeros(count)
        self._incidence = np.zeros((model.nbody, count))
        for index, (wheel, carrier) in enumerate(zip(self._wheel_bodies, self._carriers)):
            self._incidence[wheel, index] += 1.0
            self._incidence[carrier, index] -= 1.0
        self._velocity_cache: tuple[NDArray[np.float64], NDArray[np.float64]] = (np.zeros((0, 3)), np.zeros((0, 3)))
        self._chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "chassis")
        self._contacts_time, self._chassis_touching = math.nan, False
        self._root_of_wheel = model.body_rootid[self._wheel_bodies].astype(np.int64)
        roots = set(self._root_of_wheel.tolist())
        self._root = roots.pop() if len(roots) == 1 else -1
        """The one tree every wheel hangs in (the vehicle's free body), or -1."""
        self.edges = terrain_edges(config)
        accelerometer = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, TILT_SITE)
        self._accelerometer = slice(int(model.sensor_adr[accelerometer]), int(model.sensor_adr[accelerometer]) + 3)
        gyro = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, GYRO)
        self._gyro = slice(int(model.sensor_adr[gyro]), int(model.sensor_adr[gyro]) + 3)
        # The inclinometer's sensing element: a first-order low-pass of the specific force.
        bandwidth = config.tilt_bandwidth
        self._tilt_smoothing = 1.0 - math.exp(-2.0 * math.pi * bandwidth * config.timestep) if bandwidth > 0.0 else 1.0
        self._tilt_filtered = bandwidth > 0.0
        self._specific_force = np.zeros(3)
        self._tilt_started = False
        """The inclinometer has its first reading (the specific force the first step ended with)."""
        self._friction_changed = True
        """The slipping or edge flags changed in the last step (and before the first): the
        contact pairs' friction must be rewritten."""
        # Views of what the compiled step reads and writes (MjData's arrays stay where they are).
        self._moments = self.data.xfrc_applied[:, 3:]
        self._xmat, self._cvel, self._xpos = self.data.xmat, self.data.cvel, self.data.xpos
        self._subtree_com, self._sensordata = self.data.subtree_com, self.data.sensordata
        self._slip_speed, self._timestep = config.slip_speed, float(self.model.opt.timestep)
        if perturbation.mass_scale != 1.0 or any(perturbation.centre_of_mass):
            # The body's own mass (not its links') scaled, its centre moved in its frame (world
            # axes at the start); mj_setConst recomputes what the compiler derived from them.
            model.body_mass[body_id] *= perturbation.mass_scale
            model.body_inertia[body_id] *= perturbation.mass_scale
            model.body_ipos[body_id, :2] += perturbation.centre_of_mass
            mujoco.mj_setConst(model, self.data)
        start_offset += perturbation.longitudinal
        start_yaw += perturbation.yaw
        if start_offset:
            self.data.qpos[0] += start_offset
        if perturbation.lateral:
            self.data.qpos[1] += perturbation.lateral
        if start_yaw:  # about the vertical through frame {4}'s origin: a diagonal approach
            self.data.qpos[3:7] = [math.cos(start_yaw / 2.0), 0.0, 0.0, math.sin(start_yaw / 2.0)]
        mujoco.mj_forward(model, self.data)
        self.rearmost_wheel_x = float(self.data.xpos[self._wheel_bodies, 0].min())
        """The smallest x of a wheel centre in the world (m), as of the last step."""

    # -- stepping -------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def step(self, torques: Sequence[float] | NDArray[np.float64] | None = None) -> None:
        """One physics step with ``torques`` (N m per wheel, clamped to ``drive_torque_limit``) held.

        The bookkeeping around ``mj_step`` is compiled (:mod:`stepclimb_ros.sim.step_kernel`)."""
        requested = self.torques if torques is None else np.asarray(torques, dtype=float)
        if requested.shape != self.torques.shape:
            raise SimulationInputError(
                f"wheel torques {requested.tolist()}: expected one per wheel {list(self.vehicle.wheel_names)}"
            )
        model, data = self.model, self.data
        # Friction changes only where a wheel starts or stops slipping or meets an edge.
        if self._friction_changed:
            scale = np.where(self._slipping, self.config.dynamic_friction_ratio, 1.0)[self._pair_wheel]
            static = np.where(self._pair_at_edge, self._pair_edge_static, self._pair_static)
            model.pair_friction[self._pair_ids, 0] = model.pair_friction[self._pair_ids, 1] = static * scale
        # Each wheel gets +torque about its axle, its carrier the reaction (the incidence matrix).
        clamped = np.empty(len(requested))
        if not step_kernel.apply_torques(
            requested, self.config.drive_torque_limit, self._axes(), self._incidence, clamped, self._moments
        ):
            raise SimulationInputError(f"wheel torques {requested.tolist()} are not finite")
        self.torques = clamped
        mujoco.mj_step(model, data)
        contacts = data.contact
        tilt = step_kernel.TILT_OFF
        if self._tilt_filtered:
            tilt = step_kernel.TILT_FILTER if self._tilt_started else step_kernel.TILT_START
            self._tilt_started = True
        self._chassis_touching, self._friction_changed, self.rearmost_wheel_x = step_kernel.after_step(
            self._xmat,
            self._cvel,
            self._xpos,
            self._subtree_com,
            self._sensordata,
            data.ncon,
            contacts.geom,
            contacts.pos,
            contacts.frame,
            contacts.dist,
            self._carriers,
            self._drive_axes,
            self._wheel_bodies,
            self._root_of_wheel,
            self._wheel_of_geom,
            self._pair_row,
            self._chassis,
            EDGE_COS,
            self._slip_speed,
            self._timestep,
            self._accelerometer.start,
            tilt,
            self._tilt_smoothing,
            self._specific_force,
            self._axes_cache,
            self._speeds,
            self._angles,
            self._contact,
            self._sliding,
            self._normals,
            self._pair_at_edge,
            self._slipping,
        )
        self._axes_time = self._contacts_time = float(data.time)

    def _axes(self) -> NDArray[np.float64]:
        """Each wheel's positive rotation axis in the world (wheels x 3); a step leaves them current."""
        if self._axes_time != self.data.time:
            step_kernel.axles(self._xmat, self._carriers, self._drive_axes, self._axes_cache)
            self._axes_time = float(self.data.time)
        return self._axes_cache

    def encoders(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Wheel speeds (rad/s) and integrated angles (rad) as of the last step: what the motor
        drivers' encoders report, without the rest of :meth:`wheel_state`. The next step
        overwrites both arrays in place: copy what is to be kept."""
        return self._speeds, self._angles

    def _velocities(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Angular and linear velocity of every body at its origin, world frame (bodies x 3).

        From MuJoCo's com-based ``cvel``, as ``mj_objectVelocity`` computes it, for all bodies at
        once (the per-call overhead of that function dominated the step time)."""
        data = self.data
        if self._velocity_time != data.time:
            angular = data.cvel[:, :3].copy()
            offset = data.xpos - data.subtree_com[self.model.body_rootid]
            self._velocity_cache = (angular, data.cvel[:, 3:] + _cross(angular, offset))
            self._velocity_time = float(data.time)
        return self._velocity_cache

    # -- state ----------------------------------------------------------------------------------
    def wheel_speeds(self) -> NDArray[np.float64]:
        """Each wheel's angular velocity relative to its carrier about its axle (rad/s), as of the
        last step: the encoders' speeds, which the step's kernel computes (a copy)."""
        return self._speeds.copy()

    def wheel_state(self) -> WheelState:
        angular, linear = self._velocities()
        axes = self._axes()
        velocity = linear[self._wheel_bodies]
        in_plane = velocity - np.sum(velocity * axes, axis=1)[:, None] * axes
        rotations = self.data.xmat[self._carriers].reshape(-1, 3, 3)
        drive = np.einsum("nij,nj->ni", rotations, self._drive_dirs)
        # Along the rim at the contact, t = e × n, where there is one; else the in-plane speed,
        # signed by the drive direction.
        tangent = _cross(axes, self._normals)
        norm = np.linalg.norm(tangent, axis=1)
        along_contact = np.sum(velocity * tangent, axis=1) / np.where(norm > 1e-9, norm, 1.0)
        free = np.copysign(np.linalg.norm(in_plane, axis=1), np.sum(velocity * drive, axis=1))
        speed = self.wheel_speeds()
        return WheelState(
            speed=speed,  # computed now, as are path_speed, centre and ground_rate: no copies needed
            angle=self._angles.copy(),
            path_speed=np.where(norm > 1e-9, along_contact, free),
            centre=self.wheel_centres(),
            in_contact=self._contact.copy(),
            slipping=self._slipping.copy(),
            ground_rate=speed + np.sum(angular[self._carriers] * axes, axis=1),
            sliding_speed=self._sliding.copy(),
            velocity=velocity.copy(),
        )

    def true_motion(self) -> TrueMotion:
        """The simulator's ground truth in frame {4} (module :class:`TrueMotion`), as of the last step."""
        rotation = self.data.xmat[self._body].reshape(3, 3)
        to_4 = frame4_axes(rotation)  # rows: {4}'s x, y, z in the world
        angular, linear = self._velocities()
        angles = self.joint_angles()
        rates = {name: float(self.data.qvel[address]) for name, address in self._joint_dof.items()}
        pitch_rate, roll_rate, yaw_rate = frame4_rates(rotation, angular[self._body])
        for pitch_joint, roll_joint in self._tilt_joints:
            rates[pitch_joint], rates[roll_joint] = pitch_rate, roll_rate
        names = self.vehicle.joint_names
        return TrueMotion(
            joint_angles=np.array([angles[n] for n in names]),
            joint_rates=np.array([rates[n] for n in names]),
            yaw_rate=yaw_rate,
            velocity=linear[self._wheel_bodies] @ to_4.T,
            carrier_rotation=angular[self._carriers] @ to_4.T,
            axle=self._axes() @ to_4.T,
            normal=self._normals @ to_4.T,
            in_contact=self._contact.copy(),
            sliding_speed=self._sliding.copy(),
            encoder=self._speeds.copy(),
        )

    def wheel_centres(self) -> NDArray[np.float64]:
        """World position of each wheel centre (m), wheels x 3."""
        return np.array(self.data.xpos[self._wheel_bodies], dtype=float)

    def joint_angles(self) -> dict[str, float]:
        """What the joint sensors see, noise-free (rad), in the core's sign conventions: the
        passive hinges' angles, and for the back (tilt-sensor joints) the body's pitch and roll."""
        angles = {name: float(self.data.qpos[address]) for name, address in self._joint_qpos.items()}
        pitch, roll = self.body_attitude()
        for pitch_joint, roll_joint in self._tilt_joints:
            angles[pitch_joint], angles[roll_joint] = pitch, roll
        return angles

    def sensed_angles(self) -> dict[str, float]:
        """What the joint sensors read before their noise: :meth:`joint_angles`, but for the
        tilt-sensed joints an inclinometer's angles where ``tilt_bandwidth`` is set (the angles of
        the low-passed specific force at the back's centre, in the body's frame), so the back's
        own acceleration shows in them as it does on a real one."""
        angles = self.joint_angles()
        if self._tilt_filtered and self._tilt_started:
            pitch, roll = tilt_of(*(float(v) for v in self._specific_force))
            for pitch_joint, roll_joint in self._tilt_joints:
                angles[pitch_joint], angles[roll_joint] = pitch, roll
        return angles

    def imu_reading(self, copy: bool = True) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The back's IMU without its noise and offset: angular velocity (rad/s) and specific force
        (m/s^2) at the body's centre, in the body's frame (MuJoCo's gyro and accelerometer).
        ``copy=False`` gives views of MuJoCo's sensor data, which the next step overwrites."""
        gyro, force = self._sensordata[self._gyro], self._sensordata[self._accelerometer]
        return (gyro.copy(), force.copy()) if copy else (gyro, force)

    def body_attitude(self) -> tuple[float, float]:
        """Body pitch (nose up positive) and roll (about forward, left side up positive), rad."""
        return pitch_and_roll(self.data.xmat[self._body].reshape(3, 3))

    def body_pose(self) -> tuple[NDArray[np.float64], float]:
        """World position of frame {4}'s origin (m) and the body's pitch (rad, nose up positive)."""
        return self.data.xpos[self._body].copy(), self.body_attitude()[0]

    def body_orientation(self) -> NDArray[np.float64]:
        """The body's orientation in the world, a unit quaternion (w, x, y, z)."""
        return np.array(self.data.xquat[self._body], dtype=float)

    def wheel_truth(self, torques: NDArray[np.float64]) -> WheelTruth:
        """Every wheel's ground truth now, with the ``torques`` the drives apply (the
        ``ground_truth/wheels`` topic, :mod:`stepclimb_ros.core.ground_truth`)."""
        state = self.wheel_state()
        first_edge, top, last_edge = self.edges
        reached, on_top = wheel_phase_flags(state.centre[None], self.vehicle.wheel_radius, first_edge, top, last_edge)
        return WheelTruth.of(state, np.asarray(torques, dtype=float), reached[0], on_top[0])

    def body_velocity(self) -> NDArray[np.float64]:
        """Linear velocity of frame {4}'s origin, world frame (m/s)."""
        return np.array(self._velocities()[1][self._body], dtype=float)

    def body_up(self) -> NDArray[np.float64]:
        return np.array(self.data.xmat[self._body].reshape(3, 3)[:, 2], dtype=float)

    def body_up_z(self) -> float:
        """``body_up()[2]``, the body's up axis' vertical part (1 level, 0 on its side), without
        the array."""
        return float(self._xmat[self._body, 8])

    def chassis_contact(self) -> bool:
        """The chassis box touches the terrain (a step edge)."""
        if self._contacts_time == self.data.time:
            return self._chassis_touching  # found by the step's contact pass
        return bool(self.data.ncon) and bool((self.data.contact.geom == self._chassis).any())

    def total_mass(self) -> float:
        return float(np.sum(self.model.body_mass))

    # -- resource ---------------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Zero torques; idempotent. MuJoCo frees the model and data with the objects."""
        self.torques = np.zeros(len(self._wheel_bodies))
        self.data.xfrc_applied[:] = 0.0

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()
