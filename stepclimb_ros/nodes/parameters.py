"""Parameters from the core's settings schemas: descriptors with ranges and read-only flags,
declaration, validation on every set, integers taken for doubles, and the check that every
command-line override names a parameter some node declares."""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter

from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.vehicle import Vehicle
from stepclimb_ros.share import default_params_path

if TYPE_CHECKING:
    from stepclimb_ros.core.settings import Schema, Setting

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.node import Node


def describe(
    description: str,
    *,
    float_range: tuple[float, float] | None = None,
    int_range: tuple[int, int] | None = None,
    read_only: bool = False,
) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float(float_range[0]), to_value=float(float_range[1]))
        ]
    if int_range is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(int_range[0]), to_value=int(int_range[1]))]
    return descriptor


def declare(node: Node, name: str, default: Any, descriptor: ParameterDescriptor) -> Any:
    return node.declare_parameter(name, default, descriptor).value


def descriptor_of(setting: Setting) -> ParameterDescriptor:
    """A ROS parameter descriptor from a core setting: its text, range and read-only flag."""
    default = setting.default
    integer = (
        isinstance(default, int)
        and not isinstance(default, bool)
        or (isinstance(default, list) and default and isinstance(default[0], int))
    )
    bounds = setting.range
    return describe(
        setting.text,
        float_range=bounds if bounds is not None and not integer else None,
        int_range=(int(bounds[0]), int(bounds[1]))
        if bounds is not None and integer and not isinstance(default, list)
        else None,
        read_only=setting.read_only,
    )


def declare_settings(node: Node, schema: Schema) -> dict[str, Any]:
    """Declare every setting of ``schema`` on ``node`` and return the values, checked: a params-file
    value of the wrong type or out of range is a SettingError naming it (exit 2). The node's
    set-parameters services are bounded too (:func:`bound_parameter_requests`)."""
    values = {
        setting.name: node.declare_parameter(setting.name, setting.default, descriptor_of(setting)).value
        for setting in schema
    }
    bound_parameter_requests(node)
    if node not in _TAKING_INTEGERS:  # one callback per node, however many schemas it declares
        node.add_pre_set_parameters_callback(lambda parameters: integers_as_doubles(node, parameters))
        _TAKING_INTEGERS.add(node)
    return schema.values(values)


def integers_as_doubles(node: Node, parameters: list[Parameter]) -> list[Parameter]:
    """A pre-set callback: an integer given for a floating-point parameter becomes that number as
    a double (``ros2 param set /wheel_driver_node max_wheel_speed 30`` was refused as "expected
    Type.DOUBLE got Type.INTEGER"); the range checks then apply as to any double."""
    converted = []
    for parameter in parameters:
        if (
            parameter.type_ == Parameter.Type.INTEGER
            and node.has_parameter(parameter.name)
            and node.get_parameter(parameter.name).type_ == Parameter.Type.DOUBLE
        ):
            parameter = Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
        converted.append(parameter)
    return converted


def bound_parameter_requests(node: Node) -> None:
    """A SetParameters (or SetParametersAtomically) request with more entries than the node has
    parameters is refused whole, before any is looked at: rclpy's service sets them one by one on
    the node's executor thread, and one request of 10,000 held the wheel driver's control loop for
    3 s. Idempotent."""
    for service in node.services:
        if getattr(service.callback, "bounded", False):
            continue
        atomically = service.srv_name.endswith("/set_parameters_atomically")
        if not (atomically or service.srv_name.endswith("/set_parameters")):
            continue

        def bounded(
            request: Any,
            response: Any,
            original: Callable[[Any, Any], Any] = service.callback,
            atomically: bool = atomically,
        ) -> Any:
            limit = len(node.get_parameters_by_prefix(""))
            if len(request.parameters) <= limit:
                return original(request, response)
            refused = SetParametersResult(
                successful=False,
                reason=f"{len(request.parameters)} parameters in one request: this node has {limit}, refused unread",
            )
            if atomically:
                response.result = refused
            else:
                response.results = [refused] * len(request.parameters)
            return response

        setattr(bounded, "bounded", True)  # noqa: B010 (a marker on a function, so a second call wraps nothing twice)
        service.callback = bounded


def check_settings(schema: Schema, parameters: Sequence[Any]) -> SetParametersResult:
    """A set-parameters callback's answer: refused with the reason where a value does not fit."""
    for parameter in parameters:
        if parameter.name in schema:
            try:
                schema[parameter.name].check(parameter.value)
            except StepclimbError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
    return SetParametersResult(successful=True)


def current_settings(node: Node, schema: Schema) -> dict[str, Any]:
    """Every setting's value on ``node`` now."""
    return {setting.name: node.get_parameter(setting.name).value for setting in schema}


def declare_vehicle(node: Node) -> Vehicle:
    """Declare the vehicle description read-only and build it.

    The description comes from the params file the node was started with (``vehicle.*`` under
    ``/**``); without one, from the package's ``config/stepclimb.yaml``. Every key is declared, so
    ``ros2 param dump`` shows the vehicle the node actually uses.
    """
    overrides = {name: p.value for name, p in node._parameter_overrides.items() if name.startswith("vehicle.")}
    if not overrides:
        overrides = {k: v for k, v in load_params_file(default_params_path()).items() if k.startswith("vehicle.")}
    values = {}
    for name, value in overrides.items():
        values[name] = node.declare_parameter(
            name, value, describe("vehicle description (see config/stepclimb.yaml)", read_only=True)
        ).value
    return Vehicle.from_parameters(values)


def check_overrides(nodes: Sequence[Node], ignored_prefixes: Sequence[str] = ("simulation.",)) -> None:
    """Refuse a parameter override (``-p NAME:=VALUE``, a params-file key) that no node in this
    process declares: rclpy ignores it silently, so a typo, or ``node.name`` for ``node:name``,
    would leave a setting at its default without a word. ``simulation.*`` belongs to the
    simulator, which reads it from the same file, and ``vehicle.*`` to the nodes that read the
    description."""
    declared = {name for node in nodes for name in node._parameters}
    ignored = tuple(ignored_prefixes)
    if not any(name.startswith("vehicle.") for name in declared):
        ignored += ("vehicle.",)  # the shared description, for nodes that do not read it (the wheel driver)
    unknown = sorted(
        {
            name
            for node in nodes
            for name in node._parameter_overrides
            if name not in declared and not name.startswith(ignored)
        }
    )
    if unknown:
        names = [node.get_name() for node in nodes]
        hints = [
            f"{name.split('.', 1)[0]}:{name.split('.', 1)[1]}" for name in unknown if name.split(".", 1)[0] in names
        ]
        raise StepclimbError(
            f"parameter override {unknown} is declared by no node here ({names})"
            + (f"; for one node write NODE:NAME:=VALUE, e.g. -p {hints[0]}:=..." if hints else "")
        )


_TAKING_INTEGERS: weakref.WeakSet[Node] = weakref.WeakSet()
