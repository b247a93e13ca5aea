"""The Jazzy ``main()`` of this package's programs: rclpy init with the params files checked
first, the nodes built and spun (one executor for all, or one per node on a thread each), and
stopped the safe way on every signal that would end the process, on external shutdown and on an
exception."""

from __future__ import annotations

import signal
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from stepclimb_ros import ENDING_ON_INTERRUPT, INTERRUPTED, INTERRUPTS_BEFORE_RUN
from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.core.params_file import check_rcl_lists, read_params_document
from stepclimb_ros.core.settings import error_line, plain_text
from stepclimb_ros.native_thread import name_this_thread
from stepclimb_ros.nodes.parameters import check_overrides

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.executors import Executor
    from rclpy.node import Node


LINGER = 0.2
"""s to wait after the zeros are published, so they reach other processes before the nodes go."""


def usage(name: str, doc: str | None, args: Sequence[str]) -> str | None:
    """The usage text when ``args`` (before ``--ros-args``) ask for help, else None."""
    own = list(args)[1:]
    if "--ros-args" in own:
        own = own[: own.index("--ros-args")]
    if not {"-h", "--help"} & set(own):
        return None
    summary = plain_text(doc or "").strip().split("\n\n")[0]
    return (
        f"usage: {name} [--ros-args [--params-file FILE] [-p NAME:=VALUE] [-r FROM:=TO] ...]\n\n{summary}\n\n"
        f"Parameters: doc/parameters.md, or `ros2 param describe /{name} <name>` while it runs; "
        "every one is in config/stepclimb.yaml."
    )


STOPPING_SIGNALS = (
    "SIGINT",
    "SIGTERM",
    "SIGHUP",
    "SIGQUIT",
    "SIGUSR1",
    "SIGUSR2",
    "SIGALRM",
    "SIGVTALRM",
    "SIGPROF",
    "SIGXCPU",
    "SIGIO",
    "SIGPWR",
)
"""Every catchable signal whose default action ends the process (signal(7)), but for the errors a
program raises itself (SIGSEGV, SIGFPE, ...) and SIGPIPE and SIGXFSZ, which Python ignores."""
ALWAYS_STOPPING = (signal.SIGINT, signal.SIGTERM)
"""Taken even when the process inherited them ignored: a shell starts a background job (``cmd &``)
with SIGINT ignored, and a robot's process must still stop the safe way when asked."""


def stopping_signals() -> list[signal.Signals]:
    """The signals of :data:`STOPPING_SIGNALS` this platform has, each of which then ends the nodes
    the safe way (zero references, zero torque, disable frames) instead of killing the process with
    the last torque on the wheels. Beyond :data:`ALWAYS_STOPPING`, one the process inherited ignored
    stays ignored (``nohup`` ignores SIGHUP so that the job outlives the terminal)."""
    found = [getattr(signal, name) for name in STOPPING_SIGNALS if hasattr(signal, name)]
    return [signum for signum in found if signum in ALWAYS_STOPPING or signal.getsignal(signum) is not signal.SIG_IGN]


def run_node(factory: Callable[[], Node], args: list[str] | None = None, name: str = "", doc: str | None = None) -> int:
    """The Jazzy ``main()`` of one node (``-h`` / ``--help`` print its usage); see :func:`run_nodes`."""
    text = usage(name, doc, args if args is not None else sys.argv)
    if text is not None:
        print(text)
        return 0
    return run_nodes([factory], args, prog=name)


def ros_params_files(argv: Sequence[str]) -> list[str]:
    """The files of every ``--params-file FILE`` inside ``--ros-args`` ... ``--`` of ``argv``."""
    files, inside = [], False
    for index, token in enumerate(argv):
        if token == "--ros-args":
            inside = True
        elif token == "--":
            inside = False
        elif inside and token == "--params-file" and index + 1 < len(argv):
            files.append(argv[index + 1])
    return files


def run_nodes(
    factories: Sequence[Callable[[], Node]],
    args: list[str] | None = None,
    executor_factory: Callable[[], Executor] = SingleThreadedExecutor,
    prog: str = "",
    on_built: Callable[[Sequence[Node]], None] | None = None,
    one_executor: bool = False,
) -> int:
    """The Jazzy ``main()`` shape for one or more nodes in this process: init, build the nodes in
    order, spin, and on every way out (SIGINT, SIGTERM, external shutdown, exception) call each
    node's ``shutdown()`` in order (zero references, zero torque), linger ``LINGER`` s so the
    zeros reach other processes, then destroy the nodes.

    ``on_built(nodes)`` is called once every node is built, before they spin (the bringup starts
    the simulation's clock there). With ``one_executor`` every node is added to one executor from
    ``executor_factory``, spun on one thread: under the GIL the nodes' callbacks never ran side by
    side anyway, and one thread spares the hand-overs between threads. Otherwise every node has its
    own executor; one node spins in the calling thread, several on a thread each. rclpy 7.1's
    MultiThreadedExecutor is not used: it busy-waits while a callback sits in its pool (rclpy issues
    #1452, #1223), and with the three nodes it held a core at 100 %, which starved the simulation
    thread.

    Returns the exit code: 0 for a signal or shutdown, 2 for a configuration error (printed as one
    line ``PROG: error: ...`` naming the value, an override that no node declares included), 1 for
    any other exception (traceback printed).

    SIGINT, SIGTERM and every other signal that would end the process (:func:`stopping_signals`:
    SIGHUP, SIGUSR1, ...) only set a flag that the spin loops check between bounded ``spin_once``
    calls (at most 50 ms apart). Neither rclpy's handler (it shuts the context down mid-spin, and
    the shutdown needs a live context to publish zeros) nor an exception raised from a Python
    handler (it can land inside a pybind call in the executor and surface as a RuntimeError) is
    used.
    """
    argv = list(args if args is not None else sys.argv)
    name = prog or Path(sys.argv[0]).name
    if _interrupted_before_run(name):
        return INTERRUPTED
    refused = _init(argv, name)
    if refused is not None:
        return refused
    stop = threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop.set()) for signum in stopping_signals()}
    graph = _Graph(executor_factory, stop, one_executor)
    status = 0
    try:
        if _interrupted_before_run(name):  # one that came during rclpy's init
            return INTERRUPTED
        graph.build(factories, on_built)
        graph.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (StepclimbError, ValueError, ParameterException) as exc:
        print(error_line(name, exc), file=sys.stderr)
        status = 2
    except Exception:
        traceback.print_exc()
        status = 1
    finally:
        try:
            graph.stop()
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
            rclpy.try_shutdown()
    return status


def _interrupted_before_run(name: str) -> bool:
    """A SIGINT came before the nodes took the signals over, and its KeyboardInterrupt was lost
    (``stepclimb_ros.INTERRUPTS_BEFORE_RUN``): the one line the package's excepthook prints."""
    if not INTERRUPTS_BEFORE_RUN:
        return False
    ENDING_ON_INTERRUPT.append(True)
    print(f"{name}: interrupted (SIGINT) before it ran", file=sys.stderr)
    return True


def _init(argv: list[str], name: str) -> int | None:
    """rclpy's init, the params files checked first; the exit code 2 with one line if refused."""
    try:
        for params_file in ros_params_files(argv):
            # rcl's own parse errors are a traceback and a log line, without the key.
            check_rcl_lists(params_file, read_params_document(params_file))
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except StepclimbError as exc:
        print(error_line(name, exc), file=sys.stderr)
        return 2
    except RCLError as exc:  # what rcl refuses that the YAML check passed (a mixed-type list, say)
        print(f"{name}: error: {str(exc).splitlines()[0][:500]}", file=sys.stderr)
        return 2
    return None


class _Graph:
    """The nodes of this process, in one executor or each in its own: built, spun until ``stop``
    is set, and stopped the safe way."""

    def __init__(self, executor_factory: Callable[[], Executor], stop: threading.Event, one_executor: bool) -> None:
        self._executor_factory, self._stop, self._one_executor = executor_factory, stop, one_executor
        self.nodes: list[Node] = []
        self._executors: list[Executor] = []
        self._thread_names: list[str] = []
        self._threads: list[threading.Thread] = []
        self._failures: list[BaseException] = []

    def build(self, factories: Sequence[Callable[[], Node]], on_built: Callable[[Sequence[Node]], None] | None) -> None:
        """Each node in order, added to its executor; then the overrides checked and ``on_built``.
        With ``one_executor``, a node that spins its executor in its shutdown (``SPINS_AT_SHUTDOWN``:
        the recorder, stopped last, takes the others' zeros) still gets one of its own: in the
        shared one it ran the timers of the nodes already stopped (a joint-state poll after the
        simulation had stopped, in 3 of 4 drives). Neither taking those nodes out of the executor
        nor destroying their timers drops the events an EventsExecutor has queued for them."""
        shared: Executor | None = None
        for factory in factories:
            node = factory()
            self.nodes.append(node)
            if self._one_executor and not getattr(node, "SPINS_AT_SHUTDOWN", False):
                if shared is None:
                    shared = self._new_executor("spin-nodes")
                shared.add_node(node)
            else:
                self._new_executor(f"spin-{node.get_name()}").add_node(node)
        check_overrides(self.nodes)
        if on_built is not None:
            on_built(self.nodes)

    def _new_executor(self, thread_name: str) -> Executor:
        """An executor from the factory, spun (with several nodes) on a thread named ``thread_name``."""
        executor = self._executor_factory()
        self._executors.append(executor)
        self._thread_names.append(thread_name)
        return executor

    def _spin_one(self, executor: Executor) -> None:
        if threading.current_thread() is not threading.main_thread():
            name_this_thread()  # spin-<node> in top -H and /proc, not "python"
        try:
            while not self._stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            self._stop.set()
        except BaseException as exc:
            self._failures.append(exc)
            self._stop.set()

    def spin(self) -> None:
        """Until a stopping signal, an external shutdown or an exception in a callback (raised
        here). One node spins in the calling thread; several on a thread per executor
        (``spin-nodes`` for all, ``spin-<node>`` for each: top -H and /proc show them)."""
        if len(self.nodes) == 1:
            self._spin_one(self._executors[0])
        else:
            self._threads = [
                threading.Thread(target=self._spin_one, args=(executor,), name=name, daemon=True)
                for executor, name in zip(self._executors, self._thread_names)
            ]
            for thread in self._threads:
                thread.start()
            while not self._stop.is_set() and rclpy.ok():
                self._stop.wait(0.05)
        if self._failures:
            raise self._failures[0]

    def stop(self) -> None:
        """Every node's ``shutdown()`` in order (zero references, zero torque), ``LINGER`` s for
        the zeros to reach other processes, then the executors and the nodes destroyed."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        for node in self.nodes:
            shutdown = getattr(node, "shutdown", None)
            if shutdown is not None:
                shutdown()
        if self.nodes:
            time.sleep(LINGER)  # Fast DDS delivers from its own threads; nothing needs spinning
        for executor in self._executors:
            executor.shutdown(timeout_sec=1.0)
        for node in reversed(self.nodes):
            node.destroy_node()
