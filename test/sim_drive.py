"""One Table-2-like drive through the real simulated graph: ``stepclimb-bringup --sim --record``
over a step (65 mm unless told), cmd_vel from a teleop on the simulated clock, the bag analysed by the
package's own analysis (what ``stepclimb-analyze`` prints).

The teleop runs in a private rclpy context on a domain of its own, so two drives can run side by
side. Also a script, for the ensembles in doc/simulated_time.md::

    .venv/bin/python test/sim_drive.py --real-time-factor 0 --seed 3
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Sequence

REPO = Path(__file__).resolve().parents[1]
V0 = 0.25
"""m/s: the paper's Table 2 speed."""
SETTLE = 4.0
"""s of simulated time standing before cmd_vel starts. Not the experiment runner's 1 s: the teleop
must have found the reference node first (DDS discovery runs on the wall clock; beside a second
drive it took until 2.3-3.5 s of simulated time), or the drive starts whenever discovery ends and
the same seed meets its sensor noise at another point of the climb."""
DRIVE = 10.0
"""s of simulated time driving at V0."""
STEP_HEIGHT = 0.065
WALL_LIMIT = 600.0
"""s of wall time after which a drive has failed (0.02x real time: far slower than any machine)."""


def stop_for(process: subprocess.Popen, seconds: float) -> None:
    """Stop ``process`` (SIGSTOP, as Ctrl-Z in its terminal would) for ``seconds`` of wall time."""
    process.send_signal(signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        process.send_signal(signal.SIGCONT)


def drive(
    bag: Path,
    real_time_factor: float,
    seed: int,
    domain_id: int,
    step_height: float = STEP_HEIGHT,
    params: Path | None = None,
    pauses: Sequence[tuple[float, float]] = (),
) -> dict[str, Any]:
    """Run the drive, record it into ``bag``, return the analysis summary with the simulation's
    exit line under ``simulation`` and the bringup's reports of a stopped clock under
    ``clock_stalls``. ``pauses``: ``(at, seconds)`` pairs; once the simulated clock passes ``at``, the
    bringup is stopped (SIGSTOP, as Ctrl-Z would) for ``seconds`` of wall time, then continued."""
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from stepclimb_ros.bags.analysis import analyze, read_bag
    from stepclimb_ros.core.vehicle import load_vehicle

    environment = {**os.environ, "ROS_DOMAIN_ID": str(domain_id)}
    params = params or REPO / "config" / "stepclimb.yaml"
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "stepclimb_ros.tools.bringup",
            "--params",
            str(params),
            "--sim",
            "--step-height",
            str(step_height),
            "--seed",
            str(seed),
            "--real-time-factor",
            str(real_time_factor),
            "--record",
            str(bag),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=environment,
    )
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node("sim_drive_teleop", context=context, parameter_overrides=[Parameter("use_sim_time", value=True)])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    publisher = node.create_publisher(Twist, "cmd_vel", 10)

    def now() -> float:
        return node.get_clock().now().nanoseconds * 1e-9

    def command() -> None:
        twist = Twist()
        twist.linear.x = V0 if SETTLE <= now() < SETTLE + DRIVE else 0.0
        publisher.publish(twist)

    node.create_timer(0.02, command)  # 50 Hz of simulated time, as a teleop would on this clock
    try:
        deadline = time.monotonic() + WALL_LIMIT + sum(seconds for _, seconds in pauses)
        found, pending = None, sorted(pauses)
        while now() < SETTLE + DRIVE + 0.5:
            if process.poll() is not None or time.monotonic() > deadline:
                # Killed first: reading a live process's stderr to its end waits for ever (a run past
                # its deadline on a loaded machine once hung the suite and left the bringup behind).
                if process.poll() is None:
                    process.kill()
                _, err = process.communicate(timeout=60)
                raise RuntimeError(
                    f"the drive did not reach {SETTLE + DRIVE + 0.5} s of simulated time (at {now():.2f} s) within "
                    f"{WALL_LIMIT:g} s of wall time: {err[-2000:]}"
                )
            executor.spin_once(timeout_sec=0.01)
            if pending and now() >= pending[0][0]:
                stop_for(process, pending.pop(0)[1])
            if found is None and publisher.get_subscription_count() > 0:
                found = now()
                if found >= SETTLE:
                    raise RuntimeError(
                        f"the teleop found a cmd_vel subscriber only at {found:.2f} s of simulated time, after the "
                        f"drive's start ({SETTLE} s)"
                    )
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    if process.returncode != 0:
        raise RuntimeError(f"stepclimb-bringup exited {process.returncode}: {err[-2000:]}")
    vehicle = load_vehicle(params)
    data = read_bag(bag, vehicle)
    summary = analyze(data, vehicle).summary
    summary["simulation"] = next((line for line in err.splitlines() if line.startswith("simulation:")), "")
    summary["clock_stalls"] = [line for line in err.splitlines() if "the simulated clock stopped" in line]
    references = data.series["/wheel_reference"]
    summary["drive_start"] = next(
        (stamp for stamp, (speeds, _) in zip(references.times, references.rows) if any(abs(v) > 0.0 for v in speeds)),
        math.nan,
    )  # s of simulated time: the first reference that moves a wheel, when the teleop's cmd_vel took effect
    from stepclimb_ros.core.params_file import load_params_file
    from stepclimb_ros.sim.config import SimulationConfig

    latency = SimulationConfig.from_parameters(load_params_file(params)).sensor_latency
    summary["ticks"] = tick_accounting(
        data.series["/wheel_states"].times,
        data.series["/joint_states"].times,
        data.series["/wheel_reference"].times,
        sample_latency=latency,
    )
    return summary


def _grid(stamps: list[float], period: float, offset: float = 0.0) -> dict[str, int]:
    """Stamps on a timer's grid (shifted by ``offset``): how many periods between the first and
    the last have no stamp, or more than one, and how many stamps are off the grid."""
    ticks = [round((stamp - offset) / period) for stamp in stamps]
    off = sum(abs(stamp - offset - tick * period) > 1e-6 for stamp, tick in zip(stamps, ticks))
    counts: dict[int, int] = {}
    for tick in ticks:
        counts[tick] = counts.get(tick, 0) + 1
    missing = (max(ticks) - min(ticks) + 1 - len(counts)) if ticks else 0
    return {"missing": missing, "repeated": sum(n > 1 for n in counts.values()), "off_grid": off}


def tick_accounting(
    wheel_states: list[float],
    joint_states: list[float],
    references: list[float],
    driver_period: float = 0.005,
    poll_period: float = 0.01,
    sample_latency: float = 0.0,
) -> dict[str, int]:
    """What the lockstep promises, read back from the bag's header stamps (simulated time): the
    wheel driver ran every control period once (``wheel_states``), the joint-state node polled every
    period once (``joint_states``), and a ``wheel_reference`` answered every ``joint_states`` at its
    own stamp. A graph out of lock misses periods and runs two at one instant: with the lockstep's
    deadline cut to 1 us, two drives' bags lacked 17 and 32 driver periods and held 3 and 5 twice,
    and up to 9 joint states went unanswered. A bag can also lack a message the graph did send (the
    recorder shares the executor and a reliable publisher keeps 10): of 39 drives with no wait late
    (the bags under /tmp on 2026-12-17 and one from a fresh clone's suite), 4 lacked one or two
    messages (one driver period or one answer, of 2,900 and 1,450), none held a period twice. The
    two drives with a wait late at the old 0.45 s deadline held one period twice each.

    ``joint_states`` carries its newest sample's stamp: the sensor board's reading arrives
    ``sample_latency`` after it is taken (``simulation.sensor_latency``) and is stamped then, so
    the polls' stamps lie on the grid shifted by it, and the reference node's timer answers a
    ``joint_states`` at the first period at or after its stamp."""
    answered = {round(stamp, 6) for stamp in references}
    driver, poll = _grid(wheel_states, driver_period), _grid(joint_states, poll_period, sample_latency % poll_period)
    answer = [round(math.ceil(stamp / poll_period - 1e-6) * poll_period, 6) for stamp in joint_states]
    return {
        **{f"driver_{k}": v for k, v in driver.items()},
        **{f"poll_{k}": v for k, v in poll.items()},
        "unanswered_joint_states": sum(stamp not in answered for stamp in answer),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real-time-factor", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--step-height", type=float, default=STEP_HEIGHT)
    parser.add_argument("--bag", type=Path, default=None, help="default: a new directory under /tmp")
    parser.add_argument("--params", type=Path, default=None, help="params file (default: the package's)")
    parser.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS_DOMAIN_ID of this drive (default: 100 + pid % 100); drives side by side need different ones",
    )
    args = parser.parse_args()
    bag = args.bag or Path(f"/tmp/sim_drive_{os.getpid()}_{args.seed}_{args.real_time_factor:g}")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "SHM")
    domain = args.domain_id if args.domain_id is not None else 100 + os.getpid() % 100
    summary = drive(
        bag, args.real_time_factor, args.seed, domain_id=domain, step_height=args.step_height, params=args.params
    )
    print(
        json.dumps(
            {k: summary[k] for k in ("slip", "rotation_error", "phase_s", "max_torque_nm", "simulation", "ticks")}
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
