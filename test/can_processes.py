"""A CAN bus that crosses processes over loopback only, and the motor-driver emulator as a process.

A python-can-remote server bound to 127.0.0.1 holds a virtual bus; every process joins it as a
``remote`` client. ``stepclimb-motor-emulator`` prints a JSON line per torque change, stamped with
the system-wide monotonic clock, which :class:`Emulator` reads on a thread: what the motors were
told, seen from outside the wheel driver.
"""

from __future__ import annotations

import json
import queue
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
WHEELS = tuple(f"wheel_{i}" for i in range(1, 8))


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class CanServer:
    """The python-can-remote server process on 127.0.0.1:``port``; stop and start it again to
    take the bus away and give it back."""

    def __init__(self, port: int | None = None) -> None:
        self.port = port or free_port()
        self.url = f"ws://127.0.0.1:{self.port}/"
        self.process: subprocess.Popen | None = None

    def start(self, timeout: float = 15.0) -> None:
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "can_remote",
                "-H",
                "127.0.0.1",
                "-p",
                str(self.port),
                "-i",
                "virtual",
                "-c",
                f"bus{self.port}",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                return
            except OSError:
                time.sleep(0.05)
        self.stop()
        pytest.fail("CAN server did not listen on 127.0.0.1")

    def stop(self) -> None:
        if self.process is not None:
            self.process.kill()
            self.process.wait(timeout=10)
            self.process = None


class Emulator:
    """The emulator process and its torque events, read by a thread."""

    def __init__(self, url: str, watchdog_ms: float, wheels: int = len(WHEELS)) -> None:
        self.process = subprocess.Popen(
            [
                str(BIN / "stepclimb-motor-emulator"),
                "--interface",
                "remote",
                "--channel",
                url,
                "--watchdog-ms",
                str(watchdog_ms),
                "--wheels",
                str(wheels),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        self.events: queue.Queue[dict] = queue.Queue()
        self.torque = dict.fromkeys(WHEELS[:wheels], 0.0)
        self.log: list[dict] = []
        """Every torque event handled by :meth:`wait`, oldest first."""
        self.unreadable: list[str] = []
        """Lines of its output that were not one JSON object (the emulator writes one per line)."""
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            try:
                self.events.put(json.loads(line))
            except json.JSONDecodeError:
                self.unreadable.append(line)

    def wait(self, condition, timeout: float, what: str) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.unreadable:
                pytest.fail(
                    f"the emulator wrote {len(self.unreadable)} lines that are not one JSON object, e.g. "
                    f"{self.unreadable[0][:200]!r}"
                )
            try:
                event = self.events.get(timeout=0.05)
            except queue.Empty:
                continue
            if event["event"] == "torque":
                self.torque[event["wheel"]] = event["torque"]
                self.log.append(event)
            if condition(event):
                return event
        pytest.fail(f"timed out after {timeout} s waiting for {what}; torques {self.torque}")

    def drain(self, seconds: float) -> list[dict]:
        """The torque events of the next ``seconds``."""
        start = len(self.log)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                self.wait(lambda e: True, max(0.01, end - time.monotonic()), "an event")
            except pytest.fail.Exception:
                break
        return self.log[start:]

    def wait_all_zero(self, timeout: float) -> tuple[float, float]:
        """(time the last wheel reached zero, latest command time the drivers had then)."""
        last_zero, last_command = 0.0, 0.0
        while any(t != 0.0 for t in self.torque.values()):
            event = self.wait(lambda e: e["event"] == "torque" and e["torque"] == 0.0, timeout, "every torque at zero")
            last_zero = max(last_zero, event["t"])
            last_command = max(last_command, event["last_command"] or 0.0)
        return last_zero, last_command

    def inject(self, line: str) -> None:
        """A fault-injection line (stepclimb-motor-emulator's docstring)."""
        assert self.process.stdin is not None
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()
        self.wait(lambda e: e["event"] == line.split()[0], 5.0, f"the emulator to take {line!r}")

    def stop(self) -> None:
        if self.process.stdin is not None:
            self.process.stdin.close()
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=10)
