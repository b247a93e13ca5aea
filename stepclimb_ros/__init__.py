"""stepclimb_ros: configuration-based wheel control for step-climbing vehicles (Chugo et al.)."""

# First, before any other import: a SIGINT can arrive while the rest of the package loads.
import os
import signal
import sys
import threading
from types import TracebackType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Callable

__version__ = "0.1.0"

INTERRUPTED = 130
"""Exit status of a program of this package that a SIGINT ended before it ran (the shell's 128 + 2)."""


def _ours(program: str) -> bool:
    """A console script or node of this package (``ros2 run`` finds them by these names), or a
    module of it run with ``python -m`` (argv[0] is ``-m`` while the module is being found)."""
    name = os.path.basename(program)
    return (
        program == "-m"
        or name.startswith("stepclimb-")
        or name in ("joint_state_node", "reference_node", "wheel_driver_node")
    )


def _interrupted(error: "BaseException | None") -> bool:
    """A KeyboardInterrupt, or an error it caused (a C extension's import turns it into ImportError)."""
    seen: set[int] = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, KeyboardInterrupt):
            return True
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return False


def _quiet_interrupts() -> None:
    """A SIGINT while one of this package's programs starts (importing rclpy or MuJoCo, building a
    world) ends it with one line and exit status 130, not a KeyboardInterrupt traceback. Nothing
    runs a motor yet then; once the nodes run, ``nodes.process.run_nodes`` owns the signals and
    stops them the safe way. Only for this package's own programs: a program that imports the
    package keeps its own ``sys.excepthook``. The interpreter's own start-up, before this package
    is imported (``site``, the console script's first line), is Python's and keeps its traceback."""
    previous = sys.excepthook

    def hook(kind: type[BaseException], error: BaseException, trace: TracebackType | None) -> None:
        if not _interrupted(error):
            previous(kind, error, trace)
            return
        sys.stdout.flush()
        sys.stderr.write(f"{os.path.basename(sys.argv[0])}: interrupted (SIGINT) before it ran\n")
        sys.stderr.flush()
        os._exit(INTERRUPTED)  # not sys.exit: an interpreter ending on KeyboardInterrupt re-raises SIGINT

    sys.excepthook = hook
    sys.unraisablehook = _quiet_unraisable(sys.unraisablehook)
    threading.excepthook = _quiet_after_interrupt(threading.excepthook)
    signal.signal(signal.SIGINT, _remember_and_interrupt)


def _quiet_unraisable(previous: "Callable[[Any], object]") -> "Callable[[Any], None]":
    """``sys.unraisablehook`` for the start-up: a KeyboardInterrupt that lands in a destructor or a
    weakref callback (importing Numba's compiled step: llvmlite's ``__del__``, importlib's module
    lock callback) cannot propagate, and Python printed it as "Exception ignored in ..." with its
    traceback (a fresh clone, SIGINT 0.1 and 0.6 s after rclpy loaded in ``stepclimb-bringup
    --sim``). It is dropped here: the signal is in :data:`INTERRUPTS_BEFORE_RUN` already, and
    ``nodes.process.run_nodes`` ends the program on it with the one line. Anything else goes to
    the hook that was there, until the program ends on such an interrupt (:func:`_quiet_after_interrupt`)."""

    def hook(unraisable: Any) -> None:
        if not _interrupted(unraisable.exc_value) and not ENDING_ON_INTERRUPT:
            previous(unraisable)

    return hook


def _quiet_after_interrupt(previous: "Callable[[Any], object]") -> "Callable[[Any], None]":
    """``threading.excepthook`` (and, above, the unraisable hook) once the program is ending on a
    SIGINT that interrupted its start-up (:data:`ENDING_ON_INTERRUPT`): its one line is printed,
    the exit status is 130, and an error in a thread or a destructor over what the interrupt left
    half done is the interrupt's consequence. A fresh clone's fault campaign once had a short
    traceback after that line (``stepclimb-bringup --sim``, SIGINT 0.3 s after rclpy loaded; not
    reproduced in 200 tries since). Until then it prints as Python prints it."""

    def hook(arguments: Any) -> None:
        if not ENDING_ON_INTERRUPT:
            previous(arguments)

    return hook


INTERRUPTS_BEFORE_RUN: list[int] = []
"""Every SIGINT this package's program received before its nodes took the signals over. Once,
beside a CPU burner, a reference_node interrupted 0.1 s after rclpy loaded ran on for an hour,
spinning normally: the KeyboardInterrupt was lost. The likely way (not reproduced): one that lands
in a C extension's import surfaces as an ImportError, and a library's ``try: import ... except
ImportError`` goes on without it. ``nodes.process.run_nodes`` looks here before it starts
anything."""


ENDING_ON_INTERRUPT: list[bool] = []
"""Not empty once ``nodes.process.run_nodes`` ends the program on :data:`INTERRUPTS_BEFORE_RUN`
(its one line printed): what fails in a thread or a destructor from then on prints nothing."""


def _remember_and_interrupt(signum: int, frame: object) -> None:
    INTERRUPTS_BEFORE_RUN.append(signum)
    raise KeyboardInterrupt


if _ours(sys.argv[0] if getattr(sys, "argv", None) else ""):
    _quiet_interrupts()
