"""What the package's three nodes share: a node built from one core's settings schema.

:class:`SettingsNode` declares the vehicle and the schema's parameters, keeps the node's clock,
checks every set (``use_sim_time`` fixed while running, each value in its range, then the whole
set as the core would take it) before rclpy applies it, publishes diagnostics with the problems
merged the same way everywhere, and stops its outputs once, on :meth:`shutdown` or when the node is
destroyed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.nodes.clock import NodeTime, refuse_sim_time_change
from stepclimb_ros.nodes.diagnostics import create_diagnostics_publisher, publish_status
from stepclimb_ros.nodes.parameters import check_settings, current_settings, declare_settings, declare_vehicle

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from stepclimb_ros.core.settings import Schema
    from stepclimb_ros.core.vehicle import Vehicle


class SettingsNode(Node):
    """A node whose parameters are one core's :class:`~stepclimb_ros.core.settings.Schema`.

    Subclasses override :meth:`check_values` (raise :class:`StepclimbError` for a set the core
    would refuse: it is refused with that message), :meth:`apply_values` (take the set the
    parameters now hold) and :meth:`stop_outputs` (zero whatever the node commands)."""

    def __init__(self, name: str, schema: Callable[[Vehicle], Schema], **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.vehicle = declare_vehicle(self)
        self.schema = schema(self.vehicle)
        self.values = declare_settings(self, self.schema)
        """The settings as declared at start; :meth:`apply_values` gets them as they are now."""
        self.time = NodeTime(self)
        self.diagnostics_publisher = create_diagnostics_publisher(self)
        self._stopped = False
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

    # -- parameters ---------------------------------------------------------------------------
    def check_values(self, values: dict[str, Any]) -> object:
        """Raise :class:`StepclimbError` if the core would refuse these settings; what it returns
        (a core's config, built from them) is the subclass's."""
        return None

    def apply_values(self, values: dict[str, Any], changed: list[Any]) -> None:
        """Take the settings the parameters hold now (``changed``: the parameters just set)."""

    def _validate_parameters(self, parameters: list[Any]) -> SetParametersResult:
        refused = refuse_sim_time_change(self, parameters)
        if refused is not None:
            return refused
        result = check_settings(self.schema, parameters)
        if not result.successful:
            return result
        try:
            self.check_values({**current_settings(self, self.schema), **{p.name: p.value for p in parameters}})
        except StepclimbError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return result

    def _apply_parameters(self, parameters: list[Any]) -> None:
        self.apply_values(current_settings(self, self.schema), parameters)
        for parameter in parameters:
            self.get_logger().info(f"{parameter.name} -> {parameter.value}")

    # -- diagnostics --------------------------------------------------------------------------
    def report(
        self,
        level: str,
        name: str,
        message: str,
        values: dict[str, Any],
        problems: Iterable[str] = (),
        hardware_id: str = "",
    ) -> None:
        """Publish one status: each non-empty problem is appended to the message and makes an OK a
        WARN (an ERROR stays one)."""
        found = [problem for problem in problems if problem]
        if found and level == "ok":
            level = "warn"
        message += "".join(f"; {problem}" for problem in found)
        publish_status(self, self.diagnostics_publisher, level, name, message, hardware_id, values)

    # -- safe stop ----------------------------------------------------------------------------
    def stop_outputs(self) -> None:
        """Zero what the node commands (once, from :meth:`shutdown`)."""

    def shutdown(self) -> None:
        """Stop the node's outputs; idempotent."""
        if self._stopped:
            return
        self._stopped = True
        self.stop_outputs()

    def destroy_node(self) -> None:
        self.shutdown()
        super().destroy_node()
