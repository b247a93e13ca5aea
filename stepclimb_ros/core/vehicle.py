"""The vehicle description: one validated, frozen object for the core, the simulator and the URDF.

Frame {4} (the paper's, Fig. 4(b)): origin at the axle centre of the reference wheel (wheel 4),
``x`` forward (the reference wheel's drive direction), ``y`` up (perpendicular to the ground),
``z = x × y`` to the vehicle's right. Every position and direction in the description is in this
frame, in metres, at the rest configuration (all passive joints at zero, all wheels on flat ground).

Frame {4} is ground-aligned, not body-fixed: the paper's wheel frames have their "y-axis
perpendicular to the ground" (Sec. 2.1). The links form a tree, and each link names its
``parent``:

* the **root** link has ``parent: ground``. Its joints are the tilt sensors on the back (Sec. 2.2):
  theta2 and gamma2 are the back's attitude in frame {4}. It is rigid with the body, so it
  carries the body wheels (``link: body``, among them the reference wheel 4) as well as its own,
  and it turns about wheel 4's axle (its joint point is the origin, its ``b`` is 0);
* every other link hangs from its parent on a 2-DOF joint: pitch ``theta`` about the parent's
  lateral axis ``z`` through the joint point (at axle height, as the paper's free joint point 1),
  then roll ``gamma`` about the link's own longitudinal axis, which passes ``roll_axis_height``
  (the paper's ``b``) above the joint point. Positive pitch lifts whatever lies ahead of the
  joint. Its angles (potentiometers) are relative to the parent, so they compose onto it.

The description is read from the ROS 2 params file (flat keys under ``vehicle.``, because ROS 2
parameters hold only scalars and arrays of scalars; the file's reader is
:mod:`stepclimb_ros.core.params_file`) and validated here, once; the rest of the core trusts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from stepclimb_ros.core.errors import StepclimbError, VehicleConfigError
from stepclimb_ros.core.params_file import load_params_file

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping
    from pathlib import Path

    from numpy.typing import NDArray

BODY = "body"
"""Name a wheel gives as its ``link`` when it is mounted on the body itself (rigid with the root link)."""
GROUND = "ground"
"""The ``parent`` of the root link: its joint angles are its attitude in ground-aligned frame {4}."""

LENGTHS = (1e-3, 10.0)
"""m: every length of the description (wheel radius and width, chassis, links), and every position
component within the upper bound: a vehicle of 1 mm to 10 m."""
MASSES = (1e-3, 1e4)
"""kg: every mass of the description."""
SENSOR_KINDS = ("potentiometer", "tilt")
WHEEL_GROUPS = ("front", "middle", "rear")
_UNIT_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Joint:
    """A passive joint angle and the sensor that measures it."""

    name: str
    sensor: str
    lower: float
    """Lowest angle the joint can reach (rad); a reading below it is a sensor fault."""
    upper: float


@dataclass(frozen=True)
class PassiveLink:
    """A link on a 2-DOF joint (pitch, then roll) attached to its parent (module docstring)."""

    name: str
    parent: str
    """``"ground"`` for the root link (the back, tilt sensors), else the name of the link it hangs from."""
    pitch_joint: str
    roll_joint: str
    joint_position: tuple[float, float, float]
    """Pitch joint point in frame {4} (m); at axle height, so its y is 0."""
    roll_axis_height: float
    """The paper's ``b``: height of the roll axis above the pitch joint point (m)."""
    mass: float
    length: float
    """Longitudinal distance from the joint point to the link's wheel axles (m), Table 1."""


@dataclass(frozen=True)
class Wheel:
    """A driven wheel: where it is at rest, what carries it, which way it pushes."""

    name: str
    link: str
    """Name of the passive link carrying the wheel, or ``"body"``."""
    position: tuple[float, float, float]
    """Axle centre in frame {4} at the rest configuration (m)."""
    drive_direction: tuple[float, float, float]
    """Unit vector, horizontal at rest, along which a positive omega pushes the vehicle."""
    group: str
    """Longitudinal row (front, middle or rear) for the paper's per-group metrics (Table 2)."""


@dataclass(frozen=True)
class Chassis:
    """Box that bounds the body, for collisions with a step edge (simulator, URDF)."""

    length: float
    width: float
    height: float
    clearance: float
    """Height of the chassis underside above the wheel axles (m)."""
    front_offset: float
    """x of the chassis front face in frame {4} (m)."""

    @property
    def centre(self) -> tuple[float, float, float]:
        """The box's centre in frame {4} at rest (m): where the back's inertia and its IMU sit
        (the simulator's, the URDF's)."""
        return (self.front_offset - self.length / 2.0, self.clearance + self.height / 2.0, 0.0)


@dataclass(frozen=True)
class Vehicle:
    """A validated vehicle description. Build it with :meth:`from_parameters` or :func:`load_vehicle`."""

    wheel_radius: float
    wheel_width: float
    wheel_mass: float
    reference_wheel: str
    body_mass: float
    chassis: Chassis
    links: tuple[PassiveLink, ...]
    wheels: tuple[Wheel, ...]
    joints: tuple[Joint, ...]

    @property
    def wheel_names(self) -> tuple[str, ...]:
        return tuple(wheel.name for wheel in self.wheels)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(joint.name for joint in self.joints)

    def joint(self, name: str) -> Joint:
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise VehicleConfigError(f"unknown joint {name!r}; the vehicle has {list(self.joint_names)}")

    def link(self, name: str) -> PassiveLink:
        for link in self.links:
            if link.name == name:
                return link
        raise VehicleConfigError(f"unknown link {name!r}; the vehicle has {[k.name for k in self.links]}")

    def wheel(self, name: str) -> Wheel:
        for wheel in self.wheels:
            if wheel.name == name:
                return wheel
        raise VehicleConfigError(f"unknown wheel {name!r}; the vehicle has {list(self.wheel_names)}")

    @property
    def root_link(self) -> PassiveLink:
        """The link whose parent is the ground: the back, rigid with the body."""
        return next(link for link in self.links if link.parent == GROUND)

    def carrier_link(self, wheel: Wheel) -> PassiveLink:
        """The link that carries ``wheel``: its own, or the root link for a body wheel."""
        return self.root_link if wheel.link == BODY else self.link(wheel.link)

    def rest_positions(self) -> NDArray[np.float64]:
        """Axle centres at rest, shape (wheels, 3), frame {4} (m)."""
        return np.array([wheel.position for wheel in self.wheels], dtype=float)

    def drive_directions(self) -> NDArray[np.float64]:
        """Drive directions, shape (wheels, 3), frame {4}."""
        return np.array([wheel.drive_direction for wheel in self.wheels], dtype=float)

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, Any], prefix: str = "vehicle") -> Vehicle:
        """Build and validate a vehicle from flat ROS 2 parameter names (``vehicle.wheel_radius``, ...).

        Raises :class:`VehicleConfigError` naming the key and value of the first problem found.
        """
        reader = ParameterReader(parameters, prefix)
        radius = reader.length("wheel_radius")
        link_names = reader.names("links")
        wheel_names = reader.names("wheels")
        joint_names = reader.names("joints")

        joints = tuple(_read_joint(reader, name) for name in joint_names)
        links = tuple(_read_link(reader, name, set(joint_names)) for name in link_names)
        _check_joints_used_once(links, joint_names)
        _check_link_tree(reader, links, joints)
        wheels = tuple(_read_wheel(reader, name, set(link_names)) for name in wheel_names)

        reference = reader.string("reference_wheel")
        if reference not in wheel_names:
            raise VehicleConfigError(
                f"{prefix}.reference_wheel = {reference!r} is not in {prefix}.wheels {wheel_names}"
            )
        reference_wheel = next(w for w in wheels if w.name == reference)
        if reference_wheel.link != BODY:
            raise VehicleConfigError(
                f"{prefix}.{reference}.link = {reference_wheel.link!r}: the reference wheel must be on the body"
            )
        if any(abs(c) > 1e-9 for c in reference_wheel.position):
            raise VehicleConfigError(
                f"{prefix}.{reference}.position = {list(reference_wheel.position)}: frame {{4}} has its origin "
                "at the reference wheel, so its position must be [0, 0, 0]"
            )
        for link in links:
            if not any(w.link == link.name for w in wheels):
                raise VehicleConfigError(f"{prefix}.links: link {link.name!r} carries no wheel")

        chassis = Chassis(
            length=reader.length("chassis.length"),
            width=reader.length("chassis.width"),
            height=reader.length("chassis.height"),
            clearance=reader.non_negative("chassis.clearance"),
            front_offset=reader.number("chassis.front_offset"),
        )
        return cls(
            wheel_radius=radius,
            wheel_width=reader.length("wheel_width"),
            wheel_mass=reader.mass("wheel_mass"),
            reference_wheel=reference,
            body_mass=reader.mass("body_mass"),
            chassis=chassis,
            links=links,
            wheels=wheels,
            joints=joints,
        )


def _read_joint(reader: ParameterReader, name: str) -> Joint:
    sensor = reader.string(f"{name}.sensor")
    if sensor not in SENSOR_KINDS:
        raise VehicleConfigError(f"{reader.key(name + '.sensor')} = {sensor!r}: expected one of {list(SENSOR_KINDS)}")
    lower, upper = reader.vector(f"{name}.limits", 2)
    if not lower < upper:
        raise VehicleConfigError(f"{reader.key(name + '.limits')} = {[lower, upper]}: lower limit must be below upper")
    if lower < -math.pi / 2 or upper > math.pi / 2:
        raise VehicleConfigError(
            f"{reader.key(name + '.limits')} = {[lower, upper]}: a passive joint beyond ±pi/2 rad is not a vehicle"
        )
    return Joint(name=name, sensor=sensor, lower=lower, upper=upper)


def _read_link(reader: ParameterReader, name: str, joint_names: set[str]) -> PassiveLink:
    parent = reader.string(f"{name}.parent")
    pitch = reader.string(f"{name}.pitch_joint")
    roll = reader.string(f"{name}.roll_joint")
    for key, joint in ((f"{name}.pitch_joint", pitch), (f"{name}.roll_joint", roll)):
        if joint not in joint_names:
            raise VehicleConfigError(
                f"{reader.key(key)} = {joint!r} is not in {reader.key('joints')} {sorted(joint_names)}"
            )
    position = reader.vector(f"{name}.joint_position", 3)
    if abs(position[1]) > 1e-9:
        raise VehicleConfigError(
            f"{reader.key(name + '.joint_position')} = {list(position)}: the joint point is at axle height, so y must "
            "be 0"
        )
    return PassiveLink(
        name=name,
        parent=parent,
        pitch_joint=pitch,
        roll_joint=roll,
        joint_position=(position[0], position[1], position[2]),
        roll_axis_height=reader.number(f"{name}.roll_axis_height"),
        mass=reader.mass(f"{name}.mass"),
        length=reader.length(f"{name}.length"),
    )


def _check_joints_used_once(links: Iterable[PassiveLink], joint_names: list[str]) -> None:
    used: dict[str, str] = {}
    for link in links:
        for joint in (link.pitch_joint, link.roll_joint):
            if joint in used:
                raise VehicleConfigError(f"joint {joint!r} is used by both link {used[joint]!r} and link {link.name!r}")
            used[joint] = link.name
    unused = [name for name in joint_names if name not in used]
    if unused:
        raise VehicleConfigError(f"joints {unused} are listed in vehicle.joints but no link uses them")


def _check_link_tree(reader: ParameterReader, links: tuple[PassiveLink, ...], joints: tuple[Joint, ...]) -> None:
    """One root (``parent: ground``, tilt sensors, turning about wheel 4's axle); every other
    link's parent is a link (potentiometers), and following parents always ends at the root."""
    by_name = {link.name: link for link in links}
    sensor = {joint.name: joint.sensor for joint in joints}
    roots = [link.name for link in links if link.parent == GROUND]
    if len(roots) != 1:
        raise VehicleConfigError(
            f"{reader.key('links')}: exactly one link needs parent {GROUND!r} (the back, measured by tilt sensors); "
            f"found {roots}"
        )
    for link in links:
        key = reader.key(f"{link.name}.parent")
        kinds = {sensor[link.pitch_joint], sensor[link.roll_joint]}
        if link.parent == GROUND:
            if kinds != {"tilt"}:
                raise VehicleConfigError(
                    f"{key} = {GROUND!r}: the root link's joints must be tilt sensors (its attitude), got "
                    f"{sorted(kinds)}"
                )
            if any(abs(c) > 1e-9 for c in link.joint_position) or abs(link.roll_axis_height) > 1e-9:
                raise VehicleConfigError(
                    f"{reader.key(link.name + '.joint_position')} = {list(link.joint_position)}, roll_axis_height = "
                    f"{link.roll_axis_height}: "
                    "the root link turns about the reference wheel's axle (frame {4}'s origin), so both must be 0"
                )
            continue
        if link.parent not in by_name:
            raise VehicleConfigError(
                f"{key} = {link.parent!r}: expected {GROUND!r} or one of {reader.key('links')} {sorted(by_name)}"
            )
        if "tilt" in kinds:
            raise VehicleConfigError(
                f"{key} = {link.parent!r}: a link measured by tilt sensors hangs from the ground, not from a link"
            )
        seen = {link.name}
        parent = link.parent
        while parent != GROUND:
            if parent in seen:
                raise VehicleConfigError(f"{key} = {link.parent!r}: the parents form a loop through {sorted(seen)}")
            seen.add(parent)
            parent = by_name[parent].parent


def _read_wheel(reader: ParameterReader, name: str, link_names: set[str]) -> Wheel:
    link = reader.string(f"{name}.link")
    if link != BODY and link not in link_names:
        raise VehicleConfigError(
            f"{reader.key(name + '.link')} = {link!r}: expected {BODY!r} or one of {reader.key('links')} "
            f"{sorted(link_names)}"
        )
    position = reader.vector(f"{name}.position", 3)
    if abs(position[1]) > 1e-9:
        raise VehicleConfigError(
            f"{reader.key(name + '.position')} = {list(position)}: at rest every axle is at the reference wheel's "
            "height, so y must be 0"
        )
    direction = reader.vector(f"{name}.drive_direction", 3)
    norm = math.sqrt(sum(c * c for c in direction))
    if abs(norm - 1.0) > _UNIT_TOLERANCE:
        raise VehicleConfigError(
            f"{reader.key(name + '.drive_direction')} = {list(direction)}: must be a unit vector (norm is {norm:.6g})"
        )
    if abs(direction[1]) > _UNIT_TOLERANCE:
        raise VehicleConfigError(
            f"{reader.key(name + '.drive_direction')} = {list(direction)}: must be horizontal at rest (y = 0)"
        )
    group = reader.string(f"{name}.group")
    if group not in WHEEL_GROUPS:
        raise VehicleConfigError(f"{reader.key(name + '.group')} = {group!r}: expected one of {list(WHEEL_GROUPS)}")
    return Wheel(
        name=name,
        link=link,
        position=(position[0], position[1], position[2]),
        drive_direction=(direction[0], direction[1], direction[2]),
        group=group,
    )


class ParameterReader:
    """Typed access to flat parameters, with errors (of class ``error``) that name the full key and
    the bad value."""

    def __init__(
        self, parameters: Mapping[str, Any], prefix: str, error: type[StepclimbError] = VehicleConfigError
    ) -> None:
        self._parameters = parameters
        self._prefix = prefix
        self._error = error

    def has(self, name: str) -> bool:
        return self.key(name) in self._parameters

    def key(self, name: str) -> str:
        return f"{self._prefix}.{name}" if self._prefix else name

    def raw(self, name: str) -> Any:
        key = self.key(name)
        if key not in self._parameters:
            raise self._error(f"missing parameter {key!r}")
        return self._parameters[key]

    def string(self, name: str) -> str:
        value = self.raw(name)
        if not isinstance(value, str) or not value:
            raise self._error(f"{self.key(name)} = {value!r}: expected a non-empty string")
        return value

    def names(self, name: str) -> list[str]:
        value = self.raw(name)
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) and v for v in value):
            raise self._error(f"{self.key(name)} = {value!r}: expected a list of names")
        seen: set[str] = set()
        for item in value:
            if item in seen:
                raise self._error(f"{self.key(name)} = {list(value)}: duplicate name {item!r}")
            seen.add(item)
        return list(value)

    def number(self, name: str) -> float:
        value = self.raw(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self._error(f"{self.key(name)} = {value!r}: expected a finite number")
        return float(value)

    def positive(self, name: str) -> float:
        value = self.number(name)
        if value <= 0.0:
            raise self._error(f"{self.key(name)} = {value!r}: must be > 0")
        return value

    def length(self, name: str) -> float:
        """A positive length within LENGTHS (m): what the kinematics and the simulator can take
        (1e-300 m passed ``> 0`` and ended in a MuJoCo traceback)."""
        return self._within(name, self.positive(name), LENGTHS, "m")

    def mass(self, name: str) -> float:
        return self._within(name, self.positive(name), MASSES, "kg")

    def _within(self, name: str, value: float, bounds: tuple[float, float], unit: str) -> float:
        low, high = bounds
        if not low <= value <= high:
            raise self._error(
                f"{self.key(name)} = {value!r}: expected {low:g} .. {high:g} {unit} for a vehicle this package can "
                "simulate"
            )
        return value

    def non_negative(self, name: str) -> float:
        value = self.number(name)
        if value < 0.0:
            raise self._error(f"{self.key(name)} = {value!r}: must be >= 0")
        return value

    def vector(self, name: str, length: int) -> tuple[float, ...]:
        value = self.raw(name)
        if (
            not isinstance(value, (list, tuple))
            or len(value) != length
            or not all(not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) for v in value)
        ):
            raise self._error(f"{self.key(name)} = {value!r}: expected {length} finite numbers")
        if any(abs(v) > LENGTHS[1] for v in value):
            raise self._error(
                f"{self.key(name)} = {value!r}: every component within +-{LENGTHS[1]:g} (m or a unit vector)"
            )
        return tuple(float(v) for v in value)


def load_vehicle(path: str | Path) -> Vehicle:
    """Read and validate the vehicle description from a ROS 2 params file."""
    return Vehicle.from_parameters(load_params_file(path))
