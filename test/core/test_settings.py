"""The settings schemas: checks that name the value, and config/stepclimb.yaml in step with them."""

from __future__ import annotations

import pytest

from stepclimb_ros.core import joint_estimation, reference_control, wheel_control
from stepclimb_ros.core.errors import SettingError
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.pid import DRIVING_REFERENCE, GAINS, PidGains
from stepclimb_ros.core.reference import BodyVelocity, Mode
from stepclimb_ros.core.settings import Schema, Setting


def node_schemas(vehicle) -> dict[str, Schema]:
    return {
        "reference_node": reference_control.SETTINGS,
        "joint_state_node": joint_estimation.node_settings(vehicle.joint_names),
        "wheel_driver_node": wheel_control.node_settings(vehicle.wheel_names),
    }


@pytest.mark.parametrize("node", ["reference_node", "joint_state_node", "wheel_driver_node"])
def test_the_params_file_carries_every_setting_with_its_default(params_path, vehicle, node) -> None:
    """The file's section for each node holds exactly the node's settings, at their defaults, so
    `ros2 param dump` of a node started with it and the file agree."""
    parameters = load_params_file(params_path, node)
    own = {name: value for name, value in parameters.items() if not name.startswith(("vehicle.", "simulation."))}
    schema = node_schemas(vehicle)[node]
    assert set(own) == set(schema.settings)
    assert schema.values(own) == schema.defaults()


@pytest.mark.parametrize(
    ("setting", "value", "message"),
    [
        (Setting("cmd_vel_timeout", 0.5, "", "s", (0.01, 10.0)), 20.0, "cmd_vel_timeout = 20.0: outside 0.01 .. 10 s"),
        (
            Setting("cmd_vel_timeout", 0.5, "", "s", (0.01, 10.0)),
            float("nan"),
            "cmd_vel_timeout = nan: expected a finite number",
        ),
        (Setting("cmd_vel_timeout", 0.5, "", "s", (0.01, 10.0)), "fast", "cmd_vel_timeout = 'fast': expected a number"),
        (Setting("cmd_vel_timeout", 0.5, "", "s", (0.01, 10.0)), True, "expected a number"),
        (Setting("sign", 1, "", "", (-1, 1)), 0.5, "sign = 0.5: expected a whole number"),
        (
            Setting("mode", "configuration", "", choices=("configuration", "fixed")),
            "fast",
            "mode = 'fast': expected one of ['configuration', 'fixed']",
        ),
        (Setting("fault_stops_all", True, ""), 1, "fault_stops_all = 1: expected true or false"),
        (Setting("command_ids", [257], "", "", (0, 0x7FF)), [257, 4000], "command_ids = 4000: outside 0 .. 2047"),
        (Setting("command_ids", [257], "", "", (0, 0x7FF)), ["a"], "expected a list of whole numbers"),
    ],
)
def test_a_value_that_does_not_fit_is_refused_by_name_and_value(setting, value, message) -> None:
    with pytest.raises(
        SettingError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[").replace("]", r"\]")
    ):
        setting.check(value)


def test_cores_build_from_settings_and_the_defaults_are_the_dataclasses() -> None:
    assert reference_control.ControllerConfig.from_settings({}) == reference_control.ControllerConfig()
    config = reference_control.ControllerConfig.from_settings(
        {"mode": "fixed", "body_velocity": "eq13", "cmd_vel_timeout": 2}
    )
    assert config.mode is Mode.FIXED and config.body_velocity is BodyVelocity.EQ13 and config.cmd_vel_timeout == 2.0
    gains = PidGains.from_settings({"torque_limit": 5.0})
    assert gains.output_limit == 5.0 and gains.kp == GAINS["kp"].default
    core = wheel_control.WheelDriverConfig.from_settings(["w"], {"max_torque_spread": 0.0}, {"w": gains})
    assert (
        core.max_torque_spread == float("inf")
        and core.reference_timeout == wheel_control.SETTINGS["reference_timeout"].default
    )
    assert DRIVING_REFERENCE == 0.5
    with pytest.raises(SettingError, match="cmd_vel_timeout = -1"):
        reference_control.ControllerConfig.from_settings({"cmd_vel_timeout": -1})


def test_settings_that_contradict_each_other_are_refused() -> None:
    with pytest.raises(
        SettingError,
        match=r"joint_state_timeout = 0.005 s is shorter than two control periods \(2 / control_rate = 0.02 s\)",
    ):
        reference_control.ControllerConfig.from_settings({"joint_state_timeout": 0.005})
    assert (
        reference_control.ControllerConfig.from_settings(
            {"joint_state_timeout": 0.005, "control_rate": 500.0}
        ).joint_state_timeout
        == 0.005
    )
