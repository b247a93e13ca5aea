"""stepclimb-motor-emulator's output: one JSON object per line, whichever thread reports."""

from __future__ import annotations

import json
import threading
import time

from stepclimb_ros.tools.motor_emulator_cli import emit

EVENTS_PER_THREAD = 2_000


class YieldingStream:
    """A stdout that gives the other thread the interpreter after every write, as a pipe whose
    reader is slow does (the write blocks): a line written in two calls gets split."""

    def __init__(self) -> None:
        self.parts: list[str] = []

    def write(self, text: str) -> int:
        self.parts.append(text)
        time.sleep(0)
        return len(text)

    def flush(self) -> None:
        time.sleep(0)


def test_two_threads_never_share_a_line() -> None:
    """The emulation loop and the fault-injection thread report at once (the issue saw two objects
    on one line in 240 of 33,843 lines with print, which writes the text and the newline
    separately); every line must be one whole object, in each thread's order."""
    stream = YieldingStream()

    def report(kind: str) -> None:
        for i in range(EVENTS_PER_THREAD):
            emit({"event": kind, "i": i, "wheel": "wheel_1", "torque": 0.125 * i}, stream)  # type: ignore[arg-type]

    threads = [threading.Thread(target=report, args=(kind,)) for kind in ("torque", "silent")]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    lines = "".join(stream.parts).splitlines()
    assert len(lines) == 2 * EVENTS_PER_THREAD
    events = [json.loads(line) for line in lines]  # raises on a line with two objects or half of one
    for kind in ("torque", "silent"):
        assert [e["i"] for e in events if e["event"] == kind] == list(range(EVENTS_PER_THREAD))
