"""The hardware contract (config/PROTOCOL.md): when the computer stops talking, the drivers stop the wheels.

Three processes linked by a CAN bus that crosses processes over loopback only: a python-can-remote
server bound to 127.0.0.1 (a virtual bus inside it), the motor-driver emulator
(`stepclimb-motor-emulator`) and the wheel driver (`wheel_driver_node`). The test kills (SIGKILL)
or freezes (SIGSTOP) the wheel driver while the wheels turn, or resends one frame with a frozen
counter, and measures when every emulated wheel's torque reaches zero.

The watchdog here is 50 ms rather than the protocol's 15 ms default: three Python processes on a
shared 2-core machine jitter by more than 15 ms now and then, which would trip the watchdog in
normal running. The measured times are printed (pytest -s) and quoted in doc/wheel_driver.md.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

import can
import pytest
from can_processes import BIN, WHEELS, CanServer, Emulator

from stepclimb_ros.core.can_protocol import MotorProtocol, WheelCommand, default_ids

pytestmark = pytest.mark.graph
WATCHDOG_MS = float(os.environ.get("STEPCLIMB_WATCHDOG_MS", "50"))  # the protocol default is 15


@pytest.fixture
def bus_url():
    server = CanServer()
    server.start()
    yield server.url
    server.stop()


@pytest.fixture
def emulator(bus_url):
    emulator = Emulator(bus_url, WATCHDOG_MS)
    emulator.wait(lambda e: e["event"] == "ready", 30, "emulator ready")
    yield emulator
    emulator.stop()


def publish_references(stop: threading.Event) -> None:
    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import JointState

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("reference_node", context=context)  # the driver's reference_source
    publisher = node.create_publisher(JointState, "wheel_reference", 10)
    while not stop.is_set():
        publisher.publish(JointState(name=list(WHEELS), velocity=[3.8] * len(WHEELS)))
        time.sleep(0.02)
    node.destroy_node()
    rclpy.shutdown(context=context)


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGSTOP], ids=["SIGKILL", "SIGSTOP"])
def test_driver_process_stops_talking_torque_zero_within_the_watchdog(bus_url, emulator, signum) -> None:
    driver = subprocess.Popen(
        [str(BIN / "wheel_driver_node"), "--ros-args", "-p", "can_interface:=remote", "-p", f"can_channel:={bus_url}",
         "-p", "feedback_timeout:=0.3"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    stop = threading.Event()
    publisher = threading.Thread(target=publish_references, args=(stop,), daemon=True)
    publisher.start()
    try:
        emulator.wait(lambda e: all(t != 0.0 for t in emulator.torque.values()), 60, "every wheel driven")
        signalled = time.monotonic()
        os.kill(driver.pid, signum)
        zero_at, last_command = emulator.wait_all_zero(timeout=5)
    finally:
        stop.set()
        driver.kill()
        driver.wait(timeout=10)
        publisher.join(timeout=10)
    after_signal_ms = 1e3 * (zero_at - signalled)
    after_last_command_ms = 1e3 * (zero_at - last_command)
    print(f"\n{signal.Signals(signum).name}: torque zero {after_signal_ms:.1f} ms after the signal, "
          f"{after_last_command_ms:.1f} ms after the last command (watchdog {WATCHDOG_MS:.0f} ms)")  # fmt: skip
    assert after_last_command_ms <= WATCHDOG_MS + 5.0  # the watchdog plus one emulation step of margin
    assert after_signal_ms <= WATCHDOG_MS + 30.0


def test_frozen_counter_is_not_a_command(bus_url, emulator, params_path) -> None:
    """A live process resending one frame (same counter) stops the wheels as silence does."""
    protocol = MotorProtocol(
        params_path.parent / "stepclimb.dbc", default_ids(WHEELS, 0x100), default_ids(WHEELS, 0x180)
    )
    with can.Bus(interface="remote", channel=bus_url) as bus:
        counter = 0
        deadline = time.monotonic() + 30
        while any(t == 0.0 for t in emulator.torque.values()):
            for wheel in WHEELS:
                frame_id, data = protocol.encode_command(WheelCommand(wheel, 1.0, True, counter))
                bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
            counter = (counter + 1) % 16
            while not emulator.events.empty():
                emulator.wait(lambda e: True, 1, "event")
            time.sleep(0.005)
            if time.monotonic() > deadline:
                pytest.fail(f"wheels never driven: {emulator.torque}")
        frozen = [protocol.encode_command(WheelCommand(w, 1.0, True, counter)) for w in WHEELS]
        frozen_at = time.monotonic()
        result: dict[str, float] = {}

        def keep_resending() -> None:
            while "done" not in result:
                for frame_id, data in frozen:
                    bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
                time.sleep(0.005)

        sender = threading.Thread(target=keep_resending, daemon=True)
        sender.start()
        try:
            zero_at, _ = emulator.wait_all_zero(timeout=5)
        finally:
            result["done"] = 1.0
            sender.join(timeout=5)
    after_freeze_ms = 1e3 * (zero_at - frozen_at)
    print(
        f"\nfrozen counter: torque zero {after_freeze_ms:.1f} ms after the counter froze (watchdog {WATCHDOG_MS:.0f} "
        "ms)"
    )
    assert after_freeze_ms <= WATCHDOG_MS + 30.0
