"""``stepclimb-motor-emulator``: the emulated motor drivers on any python-can bus, standing alone.

Answers the wheel driver exactly as ``config/PROTOCOL.md`` specifies (watchdog included), so a
bench with real drivers can be compared with it. Prints one JSON object per line on stdout (a
torque change, or the answer to an injected fault), each line written whole under one lock,
stamped with the system-wide monotonic clock (comparable across processes)::

    stepclimb-motor-emulator --interface remote --channel ws://127.0.0.1:54701/ --watchdog-ms 15

Faults are injected on standard input, a line each (for fault campaigns on a bench)::

    silent wheel_7              stop answering (a drive gone quiet)
    talk wheel_7                answer again
    fault wheel_3 overcurrent   report a fault bit (overcurrent, overtemperature, watchdog, encoder)
    clear wheel_3               report no injected fault
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from typing import TYPE_CHECKING

import can

from stepclimb_ros.core.can_protocol import FAULT_SIGNALS, MotorProtocol, default_ids
from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.core.settings import error_line, plain_text
from stepclimb_ros.share import dbc_path
from stepclimb_ros.sim.motor_emulator import EmulatedWheel, MotorDriverEmulator

if TYPE_CHECKING:
    from collections.abc import Sequence
    from typing import Any, TextIO

_OUTPUT_LOCK = threading.Lock()


def emit(event: dict[str, Any], stream: TextIO | None = None) -> None:
    """One JSON line, written in one call under a lock: the emulation loop and the fault-injection
    thread both report, and ``print`` writes the text and the newline separately, so two threads
    could share a line."""
    line = json.dumps(event) + "\n"
    out = sys.stdout if stream is None else stream
    with _OUTPUT_LOCK:
        out.write(line)
        out.flush()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="stepclimb-motor-emulator", description=plain_text(__doc__ or "").splitlines()[0]
    )
    parser.add_argument("--interface", default="virtual", help="python-can interface (default virtual)")
    parser.add_argument("--channel", required=True, help="python-can channel")
    parser.add_argument("--dbc", help="DBC file (default: the package's config/stepclimb.dbc)")
    parser.add_argument("--wheels", type=int, default=7, help="emulate wheel_1 .. wheel_N (default 7)")
    parser.add_argument("--watchdog-ms", type=float, default=15.0, help="command watchdog (default 15 ms)")
    parser.add_argument("--period-ms", type=float, default=1.0, help="emulation step (default 1 ms)")
    args = parser.parse_args(argv)
    if not args.watchdog_ms > 0 or not args.period_ms > 0:
        parser.exit(
            2,
            f"stepclimb-motor-emulator: error: --watchdog-ms {args.watchdog_ms} and --period-ms {args.period_ms} must "
            "be > 0\n",
        )
    wheels = tuple(f"wheel_{i}" for i in range(1, args.wheels + 1))
    try:
        protocol = MotorProtocol(dbc_path(args.dbc), default_ids(wheels, 0x100), default_ids(wheels, 0x180))
        bus = can.Bus(interface=args.interface, channel=args.channel)
    except (StepclimbError, can.CanError, OSError, ValueError) as exc:
        parser.exit(2, error_line("stepclimb-motor-emulator", exc) + "\n")
    stop = False

    def request_stop(*_: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    emulator = MotorDriverEmulator(
        bus, protocol, [EmulatedWheel(w) for w in wheels], watchdog=args.watchdog_ms / 1000.0
    )
    threading.Thread(target=_inject_faults, args=(emulator,), name="fault-injection", daemon=True).start()
    emit({"event": "ready", "t": time.monotonic(), "wheels": list(wheels)})
    try:
        emulator.send_feedback_all()
        last = {w: 0.0 for w in wheels}
        while not stop:
            now = time.monotonic()
            emulator.step(now)
            for name, wheel in emulator.wheels.items():
                if wheel.torque != last[name]:
                    last[name] = wheel.torque
                    emit({
                        "event": "torque", "t": now, "wheel": name, "torque": wheel.torque,
                        "last_command": wheel.last_command_time, "faults": sorted(wheel.latched_faults),
                    })  # fmt: skip
            time.sleep(max(0.0, args.period_ms / 1000.0 - (time.monotonic() - now)))
    finally:
        emulator.shutdown()
        bus.shutdown()
    return 0


def _inject_faults(emulator: MotorDriverEmulator) -> None:
    """The standard-input commands of the module docstring; a bad line is reported and skipped."""
    for line in sys.stdin:
        words = line.split()
        if not words:
            continue
        wheel = emulator.wheels.get(words[1]) if len(words) > 1 else None
        if (
            wheel is None
            or words[0] not in ("silent", "talk", "fault", "clear")
            or (words[0] == "fault" and (len(words) < 3 or words[2] not in FAULT_SIGNALS.values()))
        ):
            emit({"event": "error", "t": time.monotonic(), "line": line.strip()})
            continue
        if words[0] in ("silent", "talk"):
            emulator.set_silent(wheel.name, words[0] == "silent")
        else:
            emulator.inject_fault(wheel.name, words[2] if words[0] == "fault" else None)
        emit({"event": words[0], "t": time.monotonic(), "wheel": wheel.name})


if __name__ == "__main__":
    sys.exit(main())
