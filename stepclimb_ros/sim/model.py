"""The MuJoCo model of a vehicle description on a terrain with steps, generated as MJCF.

One description (``config/stepclimb.yaml``) gives the core and the simulator the same vehicle:
every position, mass and joint here comes from :class:`~stepclimb_ros.core.vehicle.Vehicle`.

World frame: ``x`` forward, ``y`` left, ``z`` up. The vehicle's frame {4} (x forward, y up,
z right) maps to it as ``(x, y, z)_4 -> (x, -z, y)``, a proper rotation, so cross products carry
over.

Modelling choices (each is a parameter or stated in doc/simulator.md):

* **Body** on a free joint, with the chassis box as a collision geometry (it is what meets a
  step edge when the step is higher than the clearance). Its mass is ``body_mass`` less the
  wheels it carries, centred in the chassis box.
* **The back.** A link whose joints are measured by tilt sensors (``sensor: tilt``) is part of
  the body here. The paper measures theta2 and gamma2 "from tilt sensors on the back" (Sec. 2.2),
  that is the attitude of the back relative to gravity, and Table 1 weighs two bodies: front
  7.8 kg and back 13.8 kg. The prototype's back is the body carrying the middle and rear rows.
  A body on one row of wheels, with both links free in pitch, could not stand: a free hinge
  carries only the link's own weight, so nothing would hold the body's pitch. The sensor
  emulation reports the back's pitch and roll as those joints' angles
  (:mod:`stepclimb_ros.sim.sensors`).
* **Passive links** (potentiometer joints) hang on two hinges at the joint point (axle height): pitch about the body's
  lateral axis (positive lifts what lies ahead of the joint, as in the core), then roll about the
  link's own longitudinal axis ``b`` above it. The joint limits are the description's. The links'
  beams are drawn but do not collide: a real link passes above a step edge its wheels climb.
* **Wheels** are the paper's omnidirectional wheels ("12 cylindrical rollers apply traction only
  in the direction of travel"), idealised: a sphere of the wheel radius on a ball joint, driven
  about its axle by a torque applied in Python and free to roll about every other axis. That
  gives traction along the drive direction only, whatever the carrier's attitude. The ball
  joint's armature is the motor's reflected inertia; MuJoCo applies it to all three rotations,
  so the free rolling direction has it too (0.46 kg of apparent mass along the free direction per
  wheel at the defaults, stated in doc/simulator.md).
* **Contacts** between wheels and terrain are explicit pairs, one per wheel and surface, so the
  floor and the step have their own friction and the simulation can switch each between static
  and dynamic friction (:mod:`stepclimb_ros.sim.world`). MuJoCo's rule of taking the larger
  coefficient of two geoms does not apply to explicit pairs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stepclimb_ros.core.vehicle import BODY

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from stepclimb_ros.core.vehicle import PassiveLink, Vehicle
    from stepclimb_ros.sim.config import SimulationConfig

STEP_LENGTH_AFTER = 3.0
"""m of flat top after the last step edge."""
PLATFORM_LENGTH_BEFORE = 3.0
"""m of start platform behind the first edge, when the terrain starts high (a step down)."""
PASSIVE_JOINT_DAMPING = 0.05
"""N m s on the passive joints: bearing friction, and it keeps the links from ringing."""
TILT_SITE = "tilt_sensor"
"""The site, at the body's centre, and the accelerometer sensor on it that an inclinometer reads."""
GYRO = "imu_gyro"
"""The gyro sensor on the same site: with the accelerometer, the back's IMU."""
WORLD_FROM_4 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""Rotation taking frame {4} coordinates to world coordinates."""
UP = np.array([0.0, 0.0, 1.0])


def to_world(vector: tuple[float, float, float] | NDArray[np.float64]) -> NDArray[np.float64]:
    world: NDArray[np.float64] = WORLD_FROM_4 @ np.asarray(vector, dtype=float)
    return world


@dataclass(frozen=True)
class TerrainSurface:
    name: str
    kind: str
    """``floor`` or ``step``: which friction it has."""
    edge_x: float
    """World x where the surface begins, at a step edge (m); -inf for the floor and the start platform."""
    top: float
    """World z of the surface (m)."""


def _fmt(values: NDArray[np.float64] | tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def start_x(vehicle: Vehicle) -> float:
    """World x of frame {4}'s origin at the start: the foremost wheel touches the ground at x = 0."""
    return -max(wheel.position[0] for wheel in vehicle.wheels)


def terrain_surfaces(config: SimulationConfig) -> list[TerrainSurface]:
    """The floor plane, the start platform when the terrain starts high (a step down), then one
    surface per step edge that is above the floor; the last is where a run ends."""
    start = config.start_height
    surfaces = [TerrainSurface("floor", "floor", -np.inf, 0.0)]
    if start > 0.0:
        surfaces.append(TerrainSurface("platform", "step", -np.inf, start))
    edge, top = 0.0, start
    for index, step in enumerate(config.steps):
        edge += step.distance
        top += step.height
        if step.height != 0.0 and top > 0.0:
            surfaces.append(TerrainSurface(f"step_{index + 1}", "step", edge, top))
        elif step.height != 0.0:  # back down on the floor: the floor is the surface after this edge
            surfaces.append(TerrainSurface(f"step_{index + 1}", "floor", edge, 0.0))
    return surfaces


def step_edges(config: SimulationConfig) -> list[float]:
    """World x of every step edge (m), in driving order."""
    edge, edges = 0.0, []
    for step in config.steps:
        edge += step.distance
        if step.height != 0.0:
            edges.append(edge)
    return edges


def build_mjcf(vehicle: Vehicle, config: SimulationConfig) -> str:
    """The MJCF text of ``vehicle`` on ``config``'s terrain."""
    radius = vehicle.wheel_radius
    surfaces = terrain_surfaces(config)
    lines = [
        '<mujoco model="stepclimb">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{config.timestep:.6g}" gravity="0 0 -9.81" cone="elliptic" impratio="10" '
        'integrator="implicitfast"/>',
        "  <visual><global offwidth='1280' offheight='720'/></visual>",
        "  <worldbody>",
        '    <geom name="floor" type="plane" size="0 0 0.05" rgba="0.75 0.75 0.72 1" '
        f'friction="{config.chassis_friction:.6g}"/>',
        '    <light pos="0 0 3" dir="0 0 -1" directional="true"/>',
    ]
    solid = [surface for surface in surfaces[1:] if surface.top > 0.0]
    next_edges = [next((s.edge_x for s in surfaces if s.edge_x > surface.edge_x), None) for surface in solid]
    for surface, next_edge in zip(solid, next_edges):
        begin = surface.edge_x if math.isfinite(surface.edge_x) else -PLATFORM_LENGTH_BEFORE
        box_end = (
            next_edge
            if next_edge is not None
            else begin + STEP_LENGTH_AFTER + (0.0 if math.isfinite(surface.edge_x) else PLATFORM_LENGTH_BEFORE)
        )
        half_length = (box_end - begin) / 2.0
        lines.append(
            f'    <geom name="{surface.name}" type="box" size="{half_length:.6g} 1.5 {surface.top / 2:.6g}" '
            f'pos="{begin + half_length:.6g} 0 {surface.top / 2:.6g}" rgba="0.55 0.5 0.45 1" '
            f'friction="{config.chassis_friction:.6g}"/>'
        )
    origin = np.array([start_x(vehicle), 0.0, config.start_height + radius])
    chassis = vehicle.chassis
    body_wheels = [w for w in vehicle.wheels if w.link == BODY]
    body_mass = vehicle.body_mass - vehicle.wheel_mass * len(body_wheels)
    centre = to_world(chassis.centre)
    lines += [
        f'    <body name="body" pos="{_fmt(origin)}">',
        '      <freejoint name="body_free"/>',
        f'      <inertial pos="{_fmt(centre)}" mass="{body_mass:.6g}" '
        f'diaginertia="{_fmt(_box_inertia(body_mass, chassis.length, chassis.width, chassis.height))}"/>',
        f'      <geom name="chassis" type="box" pos="{_fmt(centre)}" size="{chassis.length / 2:.6g} '
        f'{chassis.width / 2:.6g} {chassis.height / 2:.6g}" '
        f'rgba="0.2 0.35 0.6 1" friction="{config.chassis_friction:.6g}"/>',
        f'      <site name="{TILT_SITE}" pos="{_fmt(centre)}"/>',
    ]
    for wheel in body_wheels:
        lines += _wheel_lines(vehicle, wheel.name, to_world(wheel.position), config, indent="      ")
    for link in rigid_links(vehicle):
        wheels = [w for w in vehicle.wheels if w.link == link.name]
        joint = to_world(link.joint_position)
        ends = [to_world(w.position) for w in wheels]
        mass = link.mass - vehicle.wheel_mass * len(wheels)
        middle = (joint + np.mean(ends, axis=0)) / 2.0
        reach = float(abs(joint[0] - np.mean([e[0] for e in ends])))
        lines += [
            f'      <body name="{link.name}" pos="0 0 0">',
            f'        <inertial pos="{_fmt(middle)}" mass="{mass:.6g}" '
            f'diaginertia="{_fmt(_box_inertia(mass, reach, chassis.width, 0.05))}"/>',
        ]
        for end in ends:
            lines.append(
                f'        <geom type="capsule" fromto="{_fmt(joint)} {_fmt(end)}" size="0.012" contype="0" '
                'conaffinity="0" mass="0" rgba="0.3 0.3 0.3 1"/>'
            )
        for wheel, end in zip(wheels, ends):
            lines += _wheel_lines(vehicle, wheel.name, end, config, indent="        ")
        lines.append("      </body>")
    for link in passive_links(vehicle):
        joint = to_world(link.joint_position)
        wheels = [w for w in vehicle.wheels if w.link == link.name]
        mass = link.mass - vehicle.wheel_mass * len(wheels)
        ends = [to_world(w.position) - joint for w in wheels]
        centroid = np.mean(ends, axis=0) / 2.0  # half-way along the beam to the axle line
        reach = float(np.max(np.abs([e[0] for e in ends])))
        limits = {name: vehicle.joint(name) for name in (link.pitch_joint, link.roll_joint)}
        lines += [
            f'      <body name="{link.name}" pos="{_fmt(joint)}">',
            f'        <joint name="{link.pitch_joint}" type="hinge" axis="0 -1 0" '
            f'range="{limits[link.pitch_joint].lower:.6g} {limits[link.pitch_joint].upper:.6g}" '
            f'damping="{PASSIVE_JOINT_DAMPING}"/>',
            f'        <joint name="{link.roll_joint}" type="hinge" axis="1 0 0" pos="0 0 {link.roll_axis_height:.6g}" '
            f'range="{limits[link.roll_joint].lower:.6g} {limits[link.roll_joint].upper:.6g}" '
            f'damping="{PASSIVE_JOINT_DAMPING}"/>',
            f'        <inertial pos="{_fmt(centroid)}" mass="{mass:.6g}" '
            f'diaginertia="{_fmt(_box_inertia(mass, reach, chassis.width, 0.05))}"/>',
        ]
        for end in ends:
            lines.append(
                f'        <geom type="capsule" fromto="0 0 0 {_fmt(end)}" size="0.012" contype="0" conaffinity="0" '
                'mass="0" rgba="0.3 0.3 0.3 1"/>'
            )
        for wheel in wheels:
            lines += _wheel_lines(vehicle, wheel.name, to_world(wheel.position) - joint, config, indent="        ")
        lines.append("      </body>")
    lines += ["    </body>", "  </worldbody>", "  <contact>"]
    for wheel in vehicle.wheels:
        for surface in contact_surfaces(surfaces):
            friction = config.floor_friction if surface.kind == "floor" else config.step_friction
            lines.append(
                f'    <pair name="{wheel.name}:{surface.name}" geom1="{wheel.name}" geom2="{surface.name}" condim="3" '
                f'friction="{friction:.6g} {friction:.6g} 0.005 0.0001 0.0001" '
                f'solref="{config.contact_time_constant:.6g} {config.contact_damping_ratio:.6g}"/>'
            )
    lines += [
        "  </contact>",
        f'  <sensor><accelerometer name="{TILT_SITE}" site="{TILT_SITE}"/><gyro name="{GYRO}" '
        f'site="{TILT_SITE}"/></sensor>',
        "</mujoco>",
    ]
    return "\n".join(lines)


def contact_surfaces(surfaces: list[TerrainSurface]) -> list[TerrainSurface]:
    """The surfaces that are geoms of their own: the floor plane and every box above it."""
    return [surface for surface in surfaces if surface.name == "floor" or surface.top > 0.0]


def rigid_links(vehicle: Vehicle) -> list[PassiveLink]:
    """Links measured by tilt sensors: the back, rigid with the body in the simulation."""
    return [
        link
        for link in vehicle.links
        if vehicle.joint(link.pitch_joint).sensor == "tilt" and vehicle.joint(link.roll_joint).sensor == "tilt"
    ]


def passive_links(vehicle: Vehicle) -> list[PassiveLink]:
    rigid = {link.name for link in rigid_links(vehicle)}
    return [link for link in vehicle.links if link.name not in rigid]


def _wheel_lines(
    vehicle: Vehicle, name: str, position: NDArray[np.float64], config: SimulationConfig, indent: str
) -> list[str]:
    return [
        f'{indent}<body name="{name}" pos="{_fmt(position)}">',
        f'{indent}  <joint name="{name}_axle" type="ball" armature="{config.motor_inertia:.6g}" '
        f'damping="{config.wheel_damping:.6g}"/>',
        f'{indent}  <geom name="{name}" type="sphere" size="{vehicle.wheel_radius:.6g}" '
        f'mass="{vehicle.wheel_mass:.6g}" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1"/>',
        f"{indent}</body>",
    ]


def _box_inertia(mass: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    return (mass * (y * y + z * z) / 12.0, mass * (x * x + z * z) / 12.0, mass * (x * x + y * y) / 12.0)
