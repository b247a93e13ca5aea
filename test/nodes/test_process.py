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
