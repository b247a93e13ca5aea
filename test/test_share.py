"""The package's own files, found outside the core (stepclimb_ros.share)."""

from __future__ import annotations

import pytest

from stepclimb_ros.core.errors import ParamsFileError
from stepclimb_ros.share import SOURCE_CONFIG, default_dbc_path, default_params_path, package_file


def test_without_a_ros_environment_the_source_tree_is_used(monkeypatch) -> None:
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    assert default_params_path() == SOURCE_CONFIG / "stepclimb.yaml"
    assert default_dbc_path() == SOURCE_CONFIG / "stepclimb.dbc"


def test_an_installed_share_directory_comes_first(monkeypatch, tmp_path) -> None:
    """A colcon install's share/stepclimb_ros/config, found through the ament index."""
    (tmp_path / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (tmp_path / "share" / "ament_index" / "resource_index" / "packages" / "stepclimb_ros").write_text("")
    config = tmp_path / "share" / "stepclimb_ros" / "config"
    config.mkdir(parents=True)
    (config / "stepclimb.yaml").write_text("/**:\n  ros__parameters: {}\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    assert default_params_path() == config / "stepclimb.yaml"
    assert default_dbc_path() == SOURCE_CONFIG / "stepclimb.dbc"  # not installed there: the source tree's


def test_a_file_found_nowhere_is_named_with_where_it_looked(monkeypatch) -> None:
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    with pytest.raises(ParamsFileError, match="no absent.yaml found; looked in"):
        package_file("absent.yaml")
