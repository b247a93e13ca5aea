"""Suite-wide set-up: DDS stays on this host, in a domain of this run's own.

Set before anything imports rclpy, so every node in this process and every subprocess a test
starts inherits it: localhost-only discovery, shared-memory transport (no multicast, no traffic to
any non-loopback address).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = "SHM"
os.environ.pop("ROS_STATIC_PEERS", None)
# One domain per test run: pid-derived, in the range Fast DDS maps to free ports (0-232).
os.environ["ROS_DOMAIN_ID"] = str(100 + os.getpid() % 100)

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "config" / "stepclimb.yaml"


@pytest.fixture(scope="session")
def params_path() -> Path:
    return PARAMS


@pytest.fixture(scope="session")
def vehicle():
    from stepclimb_ros.core.vehicle import load_vehicle

    return load_vehicle(PARAMS)


@pytest.fixture(scope="session")
def python_bin() -> str:
    return sys.executable


@pytest.fixture
def ros():
    """rclpy initialised for one test, shut down after it."""
    import rclpy

    rclpy.init()
    yield
    rclpy.shutdown()


@pytest.fixture(autouse=True)
def no_virtual_bus_left_open(request):
    """Fail any test that leaves a python-can virtual channel open (a bus not shut down), as
    python-can's own suite does: a leaked bus is a leaked thread and a motor that may still
    listen."""
    import can.interfaces.virtual as virtual

    before = set(virtual.channels)
    yield
    import gc

    gc.collect()  # a bus dropped on the floor closes in its finaliser; one still referenced does not
    left = sorted(set(virtual.channels) - before)
    if left:
        pytest.fail(f"{request.node.nodeid} left python-can virtual channels open: {left}")


@pytest.fixture(autouse=True)
def no_node_left_open(request, monkeypatch):
    """Fail any test that builds an rclpy node in this process and does not destroy it."""
    import weakref

    from rclpy.node import Node

    live: weakref.WeakSet[Node] = weakref.WeakSet()
    original_init, original_destroy = Node.__init__, Node.destroy_node

    def init(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        live.add(self)

    def destroy(self):
        live.discard(self)
        return original_destroy(self)

    monkeypatch.setattr(Node, "__init__", init)
    monkeypatch.setattr(Node, "destroy_node", destroy)
    yield
    left = sorted(node.get_name() for node in live)
    if left:
        pytest.fail(f"{request.node.nodeid} left rclpy nodes undestroyed: {left}")


DOCS_WRONG = pytest.StashKey[list]()


def pytest_sessionfinish(session, exitstatus) -> None:
    """A run whose fault campaign ran whole fails where the docs give another count of its cases:
    the docs must say what the suite does."""
    from campaign import documented_count_errors

    errors = documented_count_errors(REPO)
    session.config.stash[DOCS_WRONG] = errors
    if errors and exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter) -> None:
    """The fault campaign's counts (test_fault_campaign.py), when it ran, and where the docs
    disagree with them."""
    from campaign import summary_lines

    lines = summary_lines()
    if lines:
        terminalreporter.section("fault campaign")
        for line in lines:
            terminalreporter.write_line(line)
    for error in terminalreporter.config.stash.get(DOCS_WRONG, []):
        terminalreporter.write_line(error, red=True)
