"""The project's error tree: one base class, one branch per domain.

Every message names the offending key and value, so a user can fix the input without reading code.
"""

from __future__ import annotations


class StepclimbError(Exception):
    """Base of every error raised by stepclimb_ros."""


class ParamsFileError(StepclimbError, ValueError):
    """A ROS 2 params file cannot be read or has the wrong shape."""


class VehicleConfigError(StepclimbError, ValueError):
    """The vehicle description is missing a value or holds an impossible one."""


class JointInputError(StepclimbError, ValueError):
    """A joint name, angle or rate given to the core is unknown or not a finite number."""


class CommandError(StepclimbError, ValueError):
    """A body-twist command is not finite or outside its limits."""
