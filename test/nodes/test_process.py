"""The Jazzy main() of the package's programs (nodes/process.py), without a graph."""

from __future__ import annotations

import signal
from typing import TYPE_CHECKING

import rclpy

from stepclimb_ros import INTERRUPTED, INTERRUPTS_BEFORE_RUN
from stepclimb_ros.nodes.process import run_nodes

if TYPE_CHECKING:
    from rclpy.node import Node


def test_a_sigint_whose_interrupt_was_lost_before_the_nodes_ran_still_ends_the_program(capsys) -> None:
    """A KeyboardInterrupt raised in a C extension's import can surface as an ImportError that a
    library's optional import swallows; the program then went on and ran its node for an hour. The
    SIGINT is remembered, and run_nodes ends the program before it builds anything."""
    built: list[int] = []

    def build() -> Node:
        built.append(1)
        raise AssertionError("run_nodes built a node after a SIGINT")

    INTERRUPTS_BEFORE_RUN.append(signal.SIGINT)
    try:
        status = run_nodes([build], ["reference_node"], prog="reference_node")
    finally:
        INTERRUPTS_BEFORE_RUN.clear()
    assert status == INTERRUPTED and not built and not rclpy.ok()
    assert capsys.readouterr().err.splitlines() == ["reference_node: interrupted (SIGINT) before it ran"]


def test_an_interrupt_in_a_destructor_at_start_up_prints_nothing(tmp_path) -> None:
    """A SIGINT that lands in a destructor while a program starts (llvmlite's, importing Numba's
    compiled step) cannot propagate: Python printed "Exception ignored in ..." with a traceback.
    A program of the package (its name starts with ``stepclimb-``) prints nothing for it; any other
    error in a destructor is printed as Python prints it."""
    import subprocess
    import sys

    probe = tmp_path / "stepclimb-probe"
    probe.write_text(
        "import stepclimb_ros\n"
        "class Interrupted:\n"
        "    def __del__(self):\n"
        "        raise KeyboardInterrupt\n"
        "class Broken:\n"
        "    def __del__(self):\n"
        "        raise ValueError('a destructor that fails')\n"
        "Interrupted()\n"
        "Broken()\n"
    )
    done = subprocess.run([sys.executable, str(probe)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "KeyboardInterrupt" not in done.stderr and "Interrupted.__del__" not in done.stderr, done.stderr
    assert "Exception ignored in" in done.stderr and "a destructor that fails" in done.stderr, done.stderr
