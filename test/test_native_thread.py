"""The package's threads carry their names to the operating system (top -H, /proc/PID/task)."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import pytest

from stepclimb_ros.native_thread import name_this_thread


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl(PR_SET_NAME) is Linux's")
def test_a_thread_is_named_in_proc_cut_to_15_bytes() -> None:
    seen: dict[str, object] = {}

    def run() -> None:
        seen["named"] = name_this_thread()
        seen["comm"] = Path(f"/proc/self/task/{threading.get_native_id()}/comm").read_text().strip()

    thread = threading.Thread(target=run, name="spin-joint_state_node")
    thread.start()
    thread.join(timeout=10)
    assert seen == {"named": True, "comm": "spin-joint_stat"}  # its Python name's first 15 bytes
