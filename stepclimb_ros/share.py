"""The package's own files (the params file, the DBC): the installed share directory, found
through the ament index where the package was built with colcon, else the source tree's
``config/``. The one place that looks; the core takes paths."""

from __future__ import annotations

from pathlib import Path

from stepclimb_ros.core.errors import ParamsFileError

PACKAGE = "stepclimb_ros"
SOURCE_CONFIG = Path(__file__).resolve().parent.parent / "config"
"""``config/`` of the source tree (an editable install, the tests)."""


def _share_config() -> Path | None:
    """``share/stepclimb_ros/config`` of a colcon install, None without one."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # no ROS install's ament_index_python: the source tree only
        return None
    try:
        return Path(get_package_share_directory(PACKAGE)) / "config"
    except (
        PackageNotFoundError,
        OSError,
    ):  # not installed on AMENT_PREFIX_PATH, or no ROS environment sourced (it is unset)
        return None


def package_file(name: str) -> Path:
    """The package's ``config/NAME``: installed first, else the source tree's; a
    :class:`ParamsFileError` names where it looked."""
    share = _share_config()
    candidates = ([share / name] if share is not None else []) + [SOURCE_CONFIG / name]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise ParamsFileError(f"no {name} found; looked in {[str(c) for c in candidates]}")


def default_params_path() -> Path:
    """The prototype's params file, ``config/stepclimb.yaml``."""
    return package_file("stepclimb.yaml")


def default_dbc_path() -> Path:
    """The drives' and the sensor board's DBC, ``config/stepclimb.dbc``."""
    return package_file("stepclimb.dbc")


def dbc_path(dbc_file: str | Path | None) -> Path:
    """``dbc_file`` (the ``dbc_file`` parameter, ``--dbc``), or the package's DBC when it is empty."""
    return Path(dbc_file) if dbc_file else default_dbc_path()
