"""The Jazzy main() of the package's programs (nodes/process.py), without a graph."""

from __future__ import annotations

import functools
import signal
from typing import TYPE_CHECKING

import rclpy

from stepclimb_ros import ENDING_ON_INTERRUPT, INTERRUPTED, INTERRUPTS_BEFORE_RUN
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
        ending = list(ENDING_ON_INTERRUPT)
        INTERRUPTS_BEFORE_RUN.clear()
        ENDING_ON_INTERRUPT.clear()
    assert ending, "the program's end on the interrupt not marked (what fails after it prints nothing)"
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


def _probe_node(name: str, ran_on: dict[str, str]) -> Node:
    """A node whose 10 ms timer records the thread it first ran on; once two have, SIGINT."""
    import os
    import threading

    from rclpy.node import Node as RclpyNode

    node = RclpyNode(name)

    def tick() -> None:
        if name not in ran_on:
            ran_on[name] = threading.current_thread().name
            if len(ran_on) == 2:
                os.kill(os.getpid(), signal.SIGINT)  # run_nodes' handler: the stop the user asks for

    node.create_timer(0.01, tick)
    return node


def test_a_program_ending_on_a_start_up_interrupt_prints_nothing_after_its_line(tmp_path) -> None:
    """Once ``run_nodes`` ends a program on a SIGINT whose interrupt was lost at start-up, a
    destructor or a thread that fails over what the interrupt left half done prints nothing after
    the one line; before that, both print as Python prints them."""
    import subprocess
    import sys

    probe = tmp_path / "stepclimb-probe"
    probe.write_text(
        "import signal, sys, threading\n"
        "import stepclimb_ros\n"
        "from stepclimb_ros.nodes.process import run_nodes\n"
        "class Broken:\n"
        "    def __del__(self):\n"
        "        raise ValueError('a destructor that fails')\n"
        "def fail():\n"
        "    raise RuntimeError('a thread that fails')\n"
        "if sys.argv[1] == 'interrupted':\n"
        "    stepclimb_ros.INTERRUPTS_BEFORE_RUN.append(signal.SIGINT)\n"
        "    status = run_nodes([], ['stepclimb-probe'], prog='stepclimb-probe')\n"
        "else:\n"
        "    status = 0\n"
        "Broken()\n"
        "thread = threading.Thread(target=fail)\n"
        "thread.start()\n"
        "thread.join()\n"
        "sys.exit(status)\n"
    )
    ended = subprocess.run([sys.executable, str(probe), "interrupted"], capture_output=True, text=True, timeout=60)
    assert ended.returncode == INTERRUPTED, ended.stderr
    assert ended.stderr.splitlines() == ["stepclimb-probe: interrupted (SIGINT) before it ran"], ended.stderr
    ran = subprocess.run([sys.executable, str(probe), "ran"], capture_output=True, text=True, timeout=60)
    assert ran.returncode == 0, ran.stderr
    assert "a destructor that fails" in ran.stderr and "a thread that fails" in ran.stderr, ran.stderr


def test_the_nodes_spin_in_one_executor_or_each_in_its_own() -> None:
    """``one_executor`` (the bringup's default, ``--threads one``) puts every node in one executor
    on the thread ``spin-nodes``; without it each node spins on ``spin-<node>``."""
    from rclpy.experimental import EventsExecutor

    cases = ((True, {"a": "spin-nodes", "b": "spin-nodes"}), (False, {"a": "spin-a", "b": "spin-b"}))
    for one_executor, expected in cases:
        ran_on: dict[str, str] = {}
        status = run_nodes(
            [functools.partial(_probe_node, "a", ran_on), functools.partial(_probe_node, "b", ran_on)],
            ["probe"],
            executor_factory=EventsExecutor,
            prog="probe",
            one_executor=one_executor,
        )
        assert status == 0 and ran_on == expected, (one_executor, status, ran_on)


def test_a_node_shut_down_runs_no_callback_while_the_recorder_drains_its_executor() -> None:
    """The recorder, shut down last, spins its executor to take the zeros the others sent on their
    way out. In one executor with the others, that ran their timers after their shutdown (a
    joint-state poll after the simulation had stopped, in 3 of 4 drives): a node that spins its
    executor at its shutdown (``SPINS_AT_SHUTDOWN``) gets one of its own. (In the shared one, the
    commander's timer ran 41 times in the drainer's 0.2 s.)"""
    import time

    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node as RclpyNode

    after_shutdown: list[float] = []
    drained: list[int] = []
    ran_on: dict[str, str] = {}

    class Commander(RclpyNode):
        def __init__(self) -> None:
            super().__init__("commander")
            self.stopped = False
            self.create_timer(0.005, lambda: after_shutdown.append(time.monotonic()) if self.stopped else None)

        def shutdown(self) -> None:
            self.stopped = True

    class Drainer(RclpyNode):
        SPINS_AT_SHUTDOWN = True

        def __init__(self) -> None:
            super().__init__("drainer")
            self.create_timer(0.005, lambda: drained.append(1))

        def shutdown(self) -> None:
            assert self.executor is not None
            end = time.monotonic() + 0.2
            while time.monotonic() < end:
                self.executor.spin_once(timeout_sec=0.02)

    status = run_nodes(
        [Commander, functools.partial(_probe_node, "a", ran_on), functools.partial(_probe_node, "b", ran_on), Drainer],
        ["probe"],
        executor_factory=EventsExecutor,
        prog="probe",
        one_executor=True,
    )
    assert status == 0 and ran_on == {"a": "spin-nodes", "b": "spin-nodes"}
    assert drained, "the drainer's own timer did not run"
    assert not after_shutdown, f"the commander's timer ran {len(after_shutdown)} times after its shutdown"
