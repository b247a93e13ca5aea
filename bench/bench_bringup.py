"""Benchmark: peak memory of stepclimb-bringup with and without the simulator, and the real-time
factor ``stepclimb-bringup --sim`` achieves over a long drive (simulated time, in lockstep with the graph).

* Peak memory is the process's high-water resident set (``VmHWM`` in /proc) after 10 s of
  running, beside a bare rclpy process with one node (the floor any ROS 2 Python process pays):
  the robot's graph (every node, CAN on a virtual channel where no drive answers) and the
  simulated graph driving at 0.1 m/s.
* CPU at standstill: ``stepclimb-bringup --sim`` with nobody on ``cmd_vel``, its process's CPU
  time (user + system, /proc) over ``--standstill-seconds`` (default 30) after 10 s to settle, as
  a fraction of one core (issue 21: under half a core; another machine of this kind measured 1.06),
  and each thread's share by its name (the physics ``stepclimb-sim``, ``spin-<node>`` per node,
  Fast DDS's ``dds.*``). Beside it, the same figure in units of ``mj_step`` alone at real time
  (its real-time factor measured in this process just before and after, ``bench_sim.py``'s):
  machines of this kind differ 2-3x in speed, and so does the core fraction. The target in those
  units: half a core where ``mj_step`` runs at 68x, the fastest of these machines, is 34.
* The factor is what the simulation reports at exit (simulated over wall seconds, asked for 1),
  with the share of wall time it spent waiting for the graph in lockstep, after ``--duration``
  seconds of wall time (default 600) of driving at 0.1 m/s on a flat floor. A factor below 1 is
  a slower run, not a different one (the nodes run on the simulated clock).

Prints figures, asserts nothing; merges them into bench/results.json.

    .venv/bin/python bench/bench_bringup.py [--duration 600]
    .venv/bin/python bench/bench_bringup.py --standstill-only --ros-args -p reference_node:body_velocity:=row_median
    .venv/bin/python bench/bench_bringup.py --standstill-only --bringup-option=--threads=per-node

``--standstill-only`` measures the standstill alone. Anything after ``--ros-args``, and every
``--bringup-option``, goes to the standstill's bringup, to compare a setting with the default:
then only the standstill is measured, and nothing is recorded.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "SHM")

import rclpy
from bench_sim import mj_step_factor  # bench/ is on sys.path when run as a script
from geometry_msgs.msg import Twist
from results import entry, record

ROOT = Path(__file__).resolve().parents[1]
BRINGUP = [sys.executable, "-m", "stepclimb_ros.tools.bringup", "--params", str(ROOT / "config" / "stepclimb.yaml")]
BARE = [sys.executable, "-c", "import time, rclpy; rclpy.init(); node = rclpy.create_node('bare'); time.sleep(60)"]
V0 = 0.1


def peak_rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmHWM for pid {pid}")


def run(argv: list[str], seconds: float, drive: bool) -> tuple[float, str]:
    """Start ``argv``, drive it through cmd_vel for ``seconds``, read its peak memory, SIGINT it;
    returns (peak MiB, stderr)."""
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    node = rclpy.create_node("bench_teleop")
    publisher = node.create_publisher(Twist, "cmd_vel", 10)
    twist = Twist()
    twist.linear.x = V0
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end and process.poll() is None:
            if drive:
                publisher.publish(twist)
            time.sleep(0.05)
        if process.poll() is not None:
            raise RuntimeError(f"{argv} exited early: {process.communicate()[1][-500:]}")
        peak = peak_rss_mib(process.pid)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=30)
        return peak, err
    finally:
        if process.poll() is None:
            process.kill()
        node.destroy_node()


def _stat_cpu_seconds(stat: Path) -> float:
    """User + system CPU time in a /proc ``stat`` file (fields 14 and 15), of a process or a thread."""
    fields = stat.read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process."""
    return _stat_cpu_seconds(Path(f"/proc/{pid}/stat"))


def thread_cpu_seconds(pid: int) -> dict[str, float]:
    """CPU seconds of each of a process's threads, summed by name (``/proc/PID/task/*/comm``: the
    package names its own threads, stepclimb_ros.native_thread; the rest are ``python``, DDS's
    ``dds.*`` and the like)."""
    totals: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            name, seconds = (task / "comm").read_text().strip(), _stat_cpu_seconds(task / "stat")
        except FileNotFoundError:  # a thread that ended meanwhile
            continue
        totals[name] = totals.get(name, 0.0) + seconds
    return totals


def standstill_cpu(argv: list[str], settle: float, window: float) -> tuple[float, dict[str, float]]:
    """Fraction of one core ``argv`` uses over ``window`` s, ``settle`` s after it started, with
    nobody on cmd_vel; and each named thread's fraction."""
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(settle)
        if process.poll() is not None:
            raise RuntimeError(f"{argv} exited early")
        start, cpu, threads = time.monotonic(), cpu_seconds(process.pid), thread_cpu_seconds(process.pid)
        time.sleep(window)
        elapsed = time.monotonic() - start
        after = thread_cpu_seconds(process.pid)
        shares = {name: (seconds - threads.get(name, 0.0)) / elapsed for name, seconds in after.items()}
        return (cpu_seconds(process.pid) - cpu) / elapsed, shares
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()


FASTEST_MJ_STEP = 68.0
"""x real time: the fastest ``mj_step`` issue 21 measured on machines of this kind (24-68x)."""
TARGET_UNITS = 0.5 * FASTEST_MJ_STEP
"""Half a core on that machine, in units of ``mj_step``'s cost at 1x: the standstill's target as a
ratio measured in one run, the way issue 21 turns its 10x loop into 0.15 of ``mj_step``'s factor."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="seconds of wall time driving (default 600)")
    parser.add_argument("--memory-seconds", type=float, default=10.0)
    parser.add_argument("--standstill-seconds", type=float, default=30.0)
    parser.add_argument("--standstill-only", action="store_true", help="measure the standstill alone")
    parser.add_argument(
        "--bringup-option", action="append", default=[], metavar="OPTION",
        help="an option for the standstill's stepclimb-bringup (--bringup-option=--threads=per-node); not recorded",
    )  # fmt: skip
    args, ros_args = parser.parse_known_args()
    if ros_args and ros_args[0] != "--ros-args":
        parser.error(f"unrecognized arguments: {' '.join(ros_args)} (only --ros-args ... may follow)")
    # mj_step's own factor just before and after, with nothing else running: the standstill's CPU
    # in units of the physics alone at real time, which machines 2-3x apart in speed share.
    before = mj_step_factor()
    compared = [*args.bringup_option, *ros_args]
    standstill, threads = standstill_cpu([*BRINGUP, "--sim", *compared], 10.0, args.standstill_seconds)
    mj_factor = (before + mj_step_factor()) / 2.0
    print(f"bringup --sim at standstill: {standstill:.2f} of a core over {args.standstill_seconds:g} s; by thread:")
    for name, share in sorted(threads.items(), key=lambda item: -item[1]):
        if share >= 0.005:
            print(f"  {name:<16} {share:.3f}")
    print(
        f"  mj_step alone {mj_factor:.1f}x real time around it (it would use {1 / mj_factor:.4f} of a core at 1x): "
        f"the standstill costs {standstill * mj_factor:.1f} times the physics alone"
        + (f" (with {' '.join(compared)}: not recorded)" if compared else "")
    )
    units = standstill * mj_factor
    print(
        f"  target: half a core where mj_step gives {FASTEST_MJ_STEP:g}x, {TARGET_UNITS:g} times the physics alone "
        f"(issue 21's 10x loop target is 0.15 by the same rule): {'met' if units < TARGET_UNITS else 'not met'}"
        f" ({units / TARGET_UNITS:.2f} of it); on this machine {standstill / 0.5:.2f} times half a core"
    )
    standstill_entries = [
        entry("bringup_sim_standstill_cpu", standstill, "cores", 0.5),
        entry("bringup_sim_standstill_in_mj_step_units", units, "x", TARGET_UNITS),
    ]
    if args.standstill_only or compared:
        if not compared:
            record(standstill_entries)
        return
    rclpy.init()
    try:
        bare, _ = run(BARE, args.memory_seconds, drive=False)
        robot, _ = run(
            [*BRINGUP, "--ros-args", "-p", "can_interface:=virtual", "-p", "can_channel:=bench-bringup"],
            args.memory_seconds,
            drive=True,
        )
        simulated, _ = run([*BRINGUP, "--sim", "--step-height", "0"], args.memory_seconds, drive=True)
        print(
            f"peak resident memory after {args.memory_seconds:g} s (MiB): bare rclpy node {bare:.1f}, bringup (robot "
            f"graph) {robot:.1f}, bringup --sim {simulated:.1f}"
        )
        start = time.monotonic()
        _, err = run([*BRINGUP, "--sim", "--step-height", "0"], args.duration, drive=True)
        wall = time.monotonic() - start
    finally:
        rclpy.shutdown()
    found = re.search(
        r"simulation: ([\d.]+) s simulated in ([\d.]+) s, ([\d.]+)x real time .*waited ([\d.]+) s for the graph, (\d+) "
        r"waits late",
        err,
    )
    if found is None:
        raise RuntimeError(f"no simulation summary in the bringup's stderr: {err[-500:]}")
    simulated_s, session_wall, factor, waited, late = (float(g) for g in found.groups())
    print(
        f"bringup --sim over {args.duration:g} s of wall time driving ({wall:.0f} s with start and stop): "
        f"{simulated_s:.1f} s simulated in {session_wall:.1f} s, "
        f"{factor:.2f}x real time (asked 1x); {waited:.1f} s of it waiting for the graph in lockstep, {late:.0f} waits "
        "late"
    )
    record(
        [
            *standstill_entries,
            entry("peak_memory_bringup", robot, "MiB", bare),
            entry("peak_memory_bringup_sim", simulated, "MiB", bare),
            entry("real_time_factor_bringup_sim", factor, "x", 1.0),
            entry("bringup_sim_lockstep_wait_fraction", waited / session_wall, "", 1.0),
        ]
    )


if __name__ == "__main__":
    main()
