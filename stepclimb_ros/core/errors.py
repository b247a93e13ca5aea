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


class ProtocolError(StepclimbError):
    """The CAN protocol description, or a frame, does not fit what the project expects."""


class FrameEncodeError(ProtocolError, ValueError):
    """A value cannot be put in a frame: not finite, or outside the signal's range."""


class FrameDecodeError(ProtocolError, ValueError):
    """A received frame is unknown, too short or carries an impossible value."""


class SettingError(StepclimbError, ValueError):
    """A setting (a node parameter, a params-file key) has the wrong type or is out of its range."""


class ControlConfigError(StepclimbError, ValueError):
    """A controller gain, limit, timeout or choice (mode, body_velocity, policy) is impossible."""


class SimulationConfigError(StepclimbError, ValueError):
    """A simulation or experiment setting (terrain, friction, noise, motor model) is impossible."""


class SimulationInputError(StepclimbError, ValueError):
    """What the simulated hardware is given (a wheel torque) is not a finite number."""
