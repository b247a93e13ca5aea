"""``stepclimb-urdf``: the vehicle as a URDF, for robot_state_publisher, RViz and Foxglove.

Example::

    stepclimb-urdf --params config/stepclimb.yaml > stepclimb.urdf

Written from the same vehicle description the core and the simulator use. URDF frames follow
REP-103 (x forward, y left, z up); frame {4} (x forward, y up, z right) maps to them as
``(x, y, z)_4 -> (x, -z, y)``, as in the simulator. The tree:

* ``frame_4``: ground-aligned, at wheel 4's axle (the root; a ``base_footprint``-like frame);
* the back's attitude, the tilt-sensed joints ``rear_pitch`` (about -y: nose up positive) then
  ``rear_roll`` (about x), into link ``rear``, which carries the chassis, the body wheels and
  the rear row;
* the front link's ``front_pitch`` and ``front_roll`` at its joint point on the back, into link
  ``front``;
* every wheel on a continuous joint named as on ``wheel_states`` (``wheel_1`` ...), about its
  positive axle (a positive angle pushes along its drive direction).

Joint names are those of ``joint_states`` and ``wheel_states``, so robot_state_publisher draws the
configuration the sensors measure. Exit status 2 with one line for a bad params file.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

import numpy as np

from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.core.settings import error_line, plain_text
from stepclimb_ros.core.vehicle import BODY, GROUND, Vehicle, load_vehicle
from stepclimb_ros.share import default_params_path

if TYPE_CHECKING:
    from collections.abc import Sequence

    from stepclimb_ros.core.vehicle import PassiveLink

URDF_FROM_4 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""Frame {4} coordinates to URDF (REP-103) coordinates."""
PITCH_AXIS = "0 -1 0"
ROLL_AXIS = "1 0 0"


def _v(vector: Sequence[float] | np.ndarray) -> str:
    return " ".join(f"{float(x) + 0.0:.6g}" for x in URDF_FROM_4 @ np.asarray(vector, dtype=float))


def _box_inertia(mass: float, x: float, y: float, z: float) -> str:
    return (
        f'<inertia ixx="{mass * (y * y + z * z) / 12:.6g}" ixy="0" ixz="0" iyy="{mass * (x * x + z * z) / 12:.6g}" '
        f'iyz="0" izz="{mass * (x * x + y * y) / 12:.6g}"/>'
    )


def build_urdf(vehicle: Vehicle) -> str:
    """The URDF text of ``vehicle`` (module docstring)."""
    root = vehicle.root_link
    chassis = vehicle.chassis
    lines = ['<?xml version="1.0"?>', '<robot name="stepclimb">', '  <link name="frame_4"/>']
    pitch_only = f"{root.name}_pitch_link"
    lines += [
        f'  <link name="{pitch_only}"/>',
        f'  <joint name="{root.pitch_joint}" type="revolute"><parent link="frame_4"/><child link="{pitch_only}"/>'
        f'<origin xyz="0 0 0"/><axis xyz="{PITCH_AXIS}"/>{_limit(vehicle, root.pitch_joint)}</joint>',
        f'  <joint name="{root.roll_joint}" type="revolute"><parent link="{pitch_only}"/><child link="{root.name}"/>'
        f'<origin xyz="0 0 0"/><axis xyz="{ROLL_AXIS}"/>{_limit(vehicle, root.roll_joint)}</joint>',
    ]
    body_wheels = [w for w in vehicle.wheels if w.link in (BODY, root.name)]
    back_mass = vehicle.body_mass + root.mass - vehicle.wheel_mass * len(body_wheels)
    centre = np.array(chassis.centre)
    box = f'<box size="{chassis.length:.6g} {chassis.width:.6g} {chassis.height:.6g}"/>'
    lines += [
        f'  <link name="{root.name}">',
        f'    <inertial><origin xyz="{_v(centre)}"/><mass '
        f'value="{back_mass:.6g}"/>{_box_inertia(back_mass, chassis.length, chassis.width, chassis.height)}</inertial>',
        f'    <visual><origin xyz="{_v(centre)}"/><geometry>{box}</geometry></visual>',
        f'    <collision><origin xyz="{_v(centre)}"/><geometry>{box}</geometry></collision>',
        "  </link>",
    ]
    for link in vehicle.links:
        if link.parent != GROUND:
            lines += _passive_link(vehicle, link)
    for wheel in vehicle.wheels:
        carrier = vehicle.carrier_link(wheel)
        origin = np.array(wheel.position) - (np.array(carrier.joint_position) if carrier.parent != GROUND else 0.0)
        if carrier.parent != GROUND:
            origin = origin - np.array([0.0, carrier.roll_axis_height, 0.0])
        axle = np.cross([0.0, 1.0, 0.0], wheel.drive_direction)
        radius, width = vehicle.wheel_radius, vehicle.wheel_width
        cylinder = f'<cylinder radius="{radius:.6g}" length="{width:.6g}"/>'
        # A URDF cylinder lies along z: turn it to the wheel's axle.
        turn = "1.5708 0 0" if abs(axle[2]) > 0.5 else "0 1.5708 0"
        # a solid disc's, about every axis: enough to draw and plan with
        disc = f"{vehicle.wheel_mass * radius**2 / 2.0:.6g}"
        inertia = f'<inertia ixx="{disc}" ixy="0" ixz="0" iyy="{disc}" iyz="0" izz="{disc}"/>'
        lines += [
            f'  <link name="{wheel.name}_link">',
            f'    <inertial><mass value="{vehicle.wheel_mass:.6g}"/>{inertia}</inertial>',
            f'    <visual><origin rpy="{turn}"/><geometry>{cylinder}</geometry></visual>',
            f'    <collision><origin rpy="{turn}"/><geometry>{cylinder}</geometry></collision>',
            "  </link>",
            f'  <joint name="{wheel.name}" type="continuous"><parent link="{carrier.name}"/><child '
            f'link="{wheel.name}_link"/>'
            f'<origin xyz="{_v(origin)}"/><axis xyz="{_v(axle)}"/></joint>',
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def _limit(vehicle: Vehicle, joint_name: str) -> str:
    joint = vehicle.joint(joint_name)
    return f'<limit lower="{joint.lower:.6g}" upper="{joint.upper:.6g}" effort="0" velocity="10"/>'


def _passive_link(vehicle: Vehicle, link: PassiveLink) -> list[str]:
    parent = vehicle.link(link.parent)
    joint_point = np.array(link.joint_position) - (np.array(parent.joint_position) if parent.parent != GROUND else 0.0)
    if parent.parent != GROUND:
        joint_point = joint_point - np.array([0.0, parent.roll_axis_height, 0.0])
    wheels = [w for w in vehicle.wheels if w.link == link.name]
    mass = link.mass - vehicle.wheel_mass * len(wheels)
    ends = np.mean([np.array(w.position) - np.array(link.joint_position) for w in wheels], axis=0) / 2.0
    pitch_only = f"{link.name}_pitch_link"
    return [
        f'  <link name="{pitch_only}"/>',
        f'  <joint name="{link.pitch_joint}" type="revolute"><parent link="{parent.name}"/><child link="{pitch_only}"/>'
        f'<origin xyz="{_v(joint_point)}"/><axis xyz="{PITCH_AXIS}"/>{_limit(vehicle, link.pitch_joint)}</joint>',
        f'  <joint name="{link.roll_joint}" type="revolute"><parent link="{pitch_only}"/><child link="{link.name}"/>'
        f'<origin xyz="{_v([0.0, link.roll_axis_height, 0.0])}"/><axis '
        f'xyz="{ROLL_AXIS}"/>{_limit(vehicle, link.roll_joint)}</joint>',
        f'  <link name="{link.name}">',
        f'    <inertial><origin xyz="{_v(ends - np.array([0.0, link.roll_axis_height, 0.0]))}"/><mass '
        f'value="{mass:.6g}"/>'
        f"{_box_inertia(mass, link.length, vehicle.chassis.width, 0.05)}</inertial>",
        f'    <visual><origin xyz="{_v(ends - np.array([0.0, link.roll_axis_height, 0.0]))}"/><geometry><box '
        f'size="{link.length:.6g} 0.03 0.03"/></geometry></visual>',
        "  </link>",
    ]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="stepclimb-urdf",
        description=plain_text(__doc__ or ""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--params", help="ROS 2 params file with the vehicle description (default: the package's)")
    args = parser.parse_args(argv)
    try:
        vehicle = load_vehicle(args.params or default_params_path())
    except StepclimbError as exc:
        parser.exit(2, error_line("stepclimb-urdf", exc) + "\n")
    sys.stdout.write(build_urdf(vehicle))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
