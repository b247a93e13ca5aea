"""The vehicle description: the prototype loads, and every impossible value is refused by name."""

from __future__ import annotations

import copy

import pytest

from stepclimb_ros.core.errors import ParamsFileError, VehicleConfigError
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.vehicle import Vehicle


@pytest.fixture
def parameters(params_path):
    return load_params_file(params_path)


def test_prototype_matches_table_1(vehicle) -> None:
    assert vehicle.wheel_radius == pytest.approx(0.132 / 2)
    assert vehicle.wheel_names == tuple(f"wheel_{i}" for i in range(1, 8))
    assert vehicle.joint_names == ("front_pitch", "front_roll", "rear_pitch", "rear_roll")
    assert vehicle.reference_wheel == "wheel_4"
    assert {w.name for w in vehicle.wheels if w.link == "front"} == {"wheel_5", "wheel_7"}
    assert {w.name for w in vehicle.wheels if w.link == "rear"} == {"wheel_1", "wheel_3"}
    front, rear = vehicle.link("front"), vehicle.link("rear")
    assert (front.length, rear.length) == (0.195, 0.215)
    assert front.mass == 7.8 and rear.mass + vehicle.body_mass == pytest.approx(13.8)
    # Wheel spacings: front-middle 255 mm, middle-rear 215 mm; link wheels one link length from the joint.
    assert vehicle.wheel("wheel_5").position[0] - vehicle.wheel("wheel_4").position[0] == pytest.approx(0.255)
    assert vehicle.wheel("wheel_4").position[0] - vehicle.wheel("wheel_1").position[0] == pytest.approx(0.215)
    assert vehicle.wheel("wheel_7").position[0] - front.joint_position[0] == pytest.approx(front.length)
    assert rear.joint_position[0] - vehicle.wheel("wheel_3").position[0] == pytest.approx(rear.length)
    assert vehicle.joint("front_pitch").sensor == "potentiometer" and vehicle.joint("rear_roll").sensor == "tilt"


def _with(parameters, key, value):
    changed = copy.deepcopy(parameters)
    if value is _MISSING:
        del changed[key]
    else:
        changed[key] = value
    return changed


_MISSING = object()


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("vehicle.wheel_radius", 0.0, "vehicle.wheel_radius = 0.0: must be > 0"),
        ("vehicle.wheel_radius", -0.066, "vehicle.wheel_radius = -0.066"),
        ("vehicle.wheel_radius", float("nan"), "vehicle.wheel_radius = nan: expected a finite number"),
        ("vehicle.wheel_radius", "big", "vehicle.wheel_radius = 'big'"),
        ("vehicle.wheel_radius", _MISSING, "missing parameter 'vehicle.wheel_radius'"),
        ("vehicle.wheel_3.link", "middle_link", "vehicle.wheel_3.link = 'middle_link'"),
        ("vehicle.wheels", ["wheel_1", "wheel_2", "wheel_2"], "duplicate name 'wheel_2'"),
        ("vehicle.wheel_5.drive_direction", [1.0, 0.0, 0.5], "must be a unit vector (norm is 1.11803)"),
        ("vehicle.wheel_5.drive_direction", [0.6, 0.8, 0.0], "must be horizontal"),
        (
            "vehicle.wheel_5.position",
            [0.255, 0.0],
            "vehicle.wheel_5.position = [0.255, 0.0]: expected 3 finite numbers",
        ),
        ("vehicle.wheel_5.position", [0.255, 0.01, 0.0], "y must be 0"),
        ("vehicle.wheel_5.group", "top", "vehicle.wheel_5.group = 'top'"),
        ("vehicle.reference_wheel", "wheel_9", "vehicle.reference_wheel = 'wheel_9'"),
        ("vehicle.reference_wheel", "wheel_5", "the reference wheel must be on the body"),
        ("vehicle.front.pitch_joint", "front_yaw", "vehicle.front.pitch_joint = 'front_yaw'"),
        ("vehicle.rear.roll_joint", "front_roll", "joint 'front_roll' is used by both link 'front' and link 'rear'"),
        ("vehicle.front_pitch.sensor", "camera", "vehicle.front_pitch.sensor = 'camera'"),
        ("vehicle.front_pitch.limits", [0.5, -0.5], "lower limit must be below upper"),
        ("vehicle.front_pitch.limits", [-2.0, 2.0], "beyond ±pi/2"),
        ("vehicle.front.mass", -1.0, "vehicle.front.mass = -1.0: must be > 0"),
        ("vehicle.chassis.clearance", -0.1, "vehicle.chassis.clearance = -0.1: must be >= 0"),
        # The link tree: one root on the ground (the back, tilt sensors), the rest hang from links.
        ("vehicle.front.parent", "ground", "exactly one link needs parent 'ground'"),
        (
            "vehicle.rear.parent",
            "front",
            "exactly one link needs parent 'ground' (the back, measured by tilt sensors); found []",
        ),
        ("vehicle.front.parent", "chassis", "vehicle.front.parent = 'chassis': expected 'ground' or one of"),
        ("vehicle.front.parent", _MISSING, "missing parameter 'vehicle.front.parent'"),
        ("vehicle.front.parent", "front", "the parents form a loop"),
        ("vehicle.front_pitch.sensor", "tilt", "a link measured by tilt sensors hangs from the ground"),
        ("vehicle.rear_pitch.sensor", "potentiometer", "the root link's joints must be tilt sensors"),
        ("vehicle.rear.joint_position", [0.1, 0.0, 0.0], "the root link turns about the reference wheel's axle"),
        ("vehicle.rear.roll_axis_height", 0.02, "roll_axis_height = 0.02: the root link turns about"),
    ],
)
def test_impossible_values_are_refused_by_key_and_value(parameters, key, value, message) -> None:
    with pytest.raises(VehicleConfigError) as excinfo:
        Vehicle.from_parameters(_with(parameters, key, value))
    assert message in str(excinfo.value)


def test_a_link_without_wheels_is_refused(parameters) -> None:
    changed = _with(parameters, "vehicle.wheel_5.link", "rear")
    changed["vehicle.wheel_7.link"] = "rear"
    with pytest.raises(VehicleConfigError, match="link 'front' carries no wheel"):
        Vehicle.from_parameters(changed)


def test_params_file_errors_name_the_file(tmp_path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ParamsFileError, match="nope.yaml"):
        load_params_file(missing)
    broken = tmp_path / "broken.yaml"
    broken.write_text("/**: [unclosed\n")
    with pytest.raises(ParamsFileError, match="not valid YAML"):
        load_params_file(broken)
    no_section = tmp_path / "empty.yaml"
    no_section.write_text("talker:\n  ros__parameters: {a: 1}\n")
    with pytest.raises(ParamsFileError, match="no '/\\*\\*' section"):
        load_params_file(no_section)


def test_node_section_overrides_the_wildcard(tmp_path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(
        "/**:\n  ros__parameters:\n    a: 1\n    n: {b: 2}\nreference_node:\n  ros__parameters:\n    a: 3\n"
    )
    assert load_params_file(path) == {"a": 1, "n.b": 2}
    assert load_params_file(path, "reference_node") == {"a": 3, "n.b": 2}
