"""``stepclimb-bringup``: every node of the vehicle in one process, spun by one executor on one thread.

Examples::

    stepclimb-bringup --params config/stepclimb.yaml                 # the robot: CAN on can0
    stepclimb-bringup --params config/stepclimb.yaml --sim           # the simulated vehicle
    stepclimb-bringup --sim --step-height 0.065 --step-distance 0.5
    stepclimb-bringup --params my.yaml --only reference_node wheel_driver_node
    stepclimb-bringup --sim --record runs/sim1                       # and record it, ground truth included

Anything after ``--ros-args`` goes to rclpy unchanged (remaps, a namespace, ``-p NAME:=VALUE`` for
every node, ``-p NODE:NAME:=VALUE`` for one, e.g. ``-p reference_node:mode:=fixed``). An override
that no node declares is refused with exit status 2.
SIGINT and SIGTERM stop every node in order: reference_node publishes zero references, the wheel
driver sends zero torque and disables the drives, then the process exits with 0.

With --sim, the simulator owns the clock, as under Gazebo: its node (``simulator``) publishes
``/clock`` and every node runs with ``use_sim_time``, in lockstep with the physics, so a machine too
slow for real time runs the same experiment slower instead of a different one. ``--real-time-factor
F`` paces it (1 by default; 0 runs as fast as the machine can); the factor achieved is on
``/diagnostics`` and in the exit summary. The simulator node also publishes the ground truth
(ground_truth/wheels, ground_truth/odometry). With --record DIR, the recorder (as stepclimb-record) writes every topic
of the package into a rosbag2 bag at DIR, the zeros of the shutdown included.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stepclimb_ros.core.errors import StepclimbError
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.settings import error_line, plain_text
from stepclimb_ros.nodes.process import run_nodes
from stepclimb_ros.share import default_params_path

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.node import Node

NODE_ORDER = ("reference_node", "wheel_driver_node", "joint_state_node")
"""Construction and shutdown order: the reference stops first, so the driver's last input is zero."""


def _node_class(name: str) -> Callable[..., Node]:
    if name == "joint_state_node":
        from stepclimb_ros.nodes.joint_state_node import JointStateNode

        return JointStateNode
    if name == "reference_node":
        from stepclimb_ros.nodes.reference_node import ReferenceNode

        return ReferenceNode
    if name == "simulator":
        from stepclimb_ros.nodes.simulator_node import SimulatorNode

        return SimulatorNode
    if name == "stepclimb_recorder":
        from stepclimb_ros.nodes.recorder_node import RecorderNode

        return RecorderNode
    from stepclimb_ros.nodes.wheel_driver_node import WheelDriverNode

    return WheelDriverNode


def _executor_factory(name: str) -> Callable[[], Any]:
    """rclpy's EventsExecutor (rclpy.experimental in Jazzy) spends far less Python per callback
    than SingleThreadedExecutor: with --sim, the three nodes and the physics thread need 83 % of a
    core with it and could not keep real time without it (joint_states at 79 Hz instead of 100)."""
    if name == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor


def _real_time_factor(text: str) -> float:
    from stepclimb_ros.sim.session import check_real_time_factor

    try:
        return check_real_time_factor(float(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            str(exc) if "real-time factor" in str(exc) else f"{text!r} is not a number"
        ) from None


def parse_args(argv: Sequence[str]) -> tuple[argparse.Namespace, list[str]]:
    from stepclimb_ros.bags.recording import STORAGES  # the storages the recorder offers

    argv = list(argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:
        index = argv.index("--ros-args")
        argv, ros_args = argv[:index], argv[index:]
    parser = argparse.ArgumentParser(
        prog="stepclimb-bringup",
        description=plain_text(__doc__ or ""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--params", type=Path, default=None, help="ROS 2 params file (default: the package's config/stepclimb.yaml)"
    )
    parser.add_argument(
        "--only", nargs="+", choices=NODE_ORDER, metavar="NODE", help=f"start only these nodes, of {list(NODE_ORDER)}"
    )
    parser.add_argument(
        "--sim",
        action="store_true",
        help="run against the MuJoCo simulation: emulated sensors and motor drivers on a virtual CAN bus",
    )
    parser.add_argument(
        "--step-height", type=float, default=None, help="with --sim: step height (m); 0 is a flat floor"
    )
    parser.add_argument(
        "--step-distance",
        type=float,
        default=None,
        help="with --sim: distance from the front wheels to the step edge (m)",
    )
    parser.add_argument("--friction", type=float, default=None, help="with --sim: wheel-floor friction coefficient")
    parser.add_argument("--seed", type=int, default=None, help="with --sim: sensor-noise seed")
    parser.add_argument(
        "--profile",
        default=None,
        help="with --sim: named simulation settings over the params file's (stepclimb-experiment --help lists them)",
    )
    parser.add_argument(
        "--real-time-factor", type=_real_time_factor, default=None, metavar="F",
        help="with --sim: simulated seconds per wall second (default 1; 0 = as fast as the machine can)",
    )  # fmt: skip
    parser.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="DIR",
        help="record every topic into a new rosbag2 bag at DIR (as stepclimb-record)",
    )
    parser.add_argument(
        "--record-storage",
        choices=sorted(STORAGES),
        default="mcap",
        help="with --record: the bag's storage (default mcap)",
    )
    parser.add_argument(
        "--executor", choices=("events", "single"), default="events",
        help="the executor: rclpy's EventsExecutor (default; a third of the CPU) or SingleThreadedExecutor",
    )  # fmt: skip
    parser.add_argument(
        "--threads", choices=("one", "per-node"), default="one",
        help="spin every node in one executor on one thread (default: less CPU) or each node in an executor "
        "and a thread of its own",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if not args.sim:
        given = [
            f"--{name.replace('_', '-')}"
            for name in ("step_height", "step_distance", "friction", "seed", "real_time_factor", "profile")
            if getattr(args, name) is not None
        ]
        if given:
            parser.error(f"{', '.join(given)} only apply with --sim")
    return args, ros_args


def node_specific_overrides(ros_args: Sequence[str], names: Sequence[str]) -> list[str]:
    """``ros_args`` with every ``-p NAME:=VALUE`` for all nodes also given as ``-p NODE:NAME:=VALUE``
    for each of ``names``. rcl ranks a params file's node section above a ``-p`` for all nodes,
    and the bringup always passes the package's params file, so ``-p mode:=fixed`` was silently
    outranked by its ``reference_node: mode: configuration``; a node-specific ``-p`` outranks it."""
    result: list[str] = []
    index = 0
    while index < len(ros_args):
        token = ros_args[index]
        result.append(token)
        if token in ("-p", "--param") and index + 1 < len(ros_args):
            rule = ros_args[index + 1]
            result.append(rule)
            name = rule.split(":=", 1)[0]
            if ":=" in rule and ":" not in name:
                for node in names:
                    result += [token, f"{node}:{rule}"]
            index += 1
        index += 1
    return result


def main(argv: Sequence[str] | None = None) -> int:
    args, ros_args = parse_args(sys.argv[1:] if argv is None else argv)
    params = args.params or default_params_path()
    try:
        load_params_file(params)  # a clear error before any node starts
    except StepclimbError as exc:
        print(error_line("stepclimb-bringup", exc), file=sys.stderr)
        return 2
    names = [name for name in NODE_ORDER if args.only is None or name in args.only] + (
        ["simulator"] if args.sim else []
    )
    rclpy_args = [
        "stepclimb-bringup",
        "--ros-args",
        "--params-file",
        str(params),
        *node_specific_overrides(ros_args[1:], names),
    ]
    overrides: dict[str, dict[str, Any]] = {name: {} for name in names}
    handed: dict[str, dict[str, Any]] = {}
    """Objects a node is built with (the simulation's sensor source)."""
    session = None
    if args.sim:
        from stepclimb_ros.sim.session import SimulationSession  # MuJoCo only when asked for

        try:
            session = SimulationSession.from_params_file(
                params,
                step_height=args.step_height,
                step_distance=args.step_distance,
                friction=args.friction,
                seed=args.seed,
                real_time_factor=1.0 if args.real_time_factor is None else args.real_time_factor,
                profile=args.profile,
            )
        except StepclimbError as exc:
            print(error_line("stepclimb-bringup", exc), file=sys.stderr)
            return 2
        # Against the simulation instead of the robot: the drives on its virtual channel, the
        # sensors from its board (handed to the node, not found through a global), its clock.
        overrides.update(
            wheel_driver_node={"can_interface": "virtual", "can_channel": session.channel},
            joint_state_node={"source": "sim", "imu_source": "simulator"},
        )
        handed["joint_state_node"] = {"source": session.source}
        handed["simulator"] = {"session": session}
    bag = None
    if args.record is not None:
        from stepclimb_ros.bags.recording import BagError, BagWriter

        try:
            bag = BagWriter(args.record, args.record_storage)
        except BagError as exc:
            print(error_line("stepclimb-bringup", exc), file=sys.stderr)
            if session is not None:
                session.shutdown()
            return 2
        names.append("stepclimb_recorder")  # last: it takes the others' zeros at shutdown
        handed["stepclimb_recorder"] = {"bag": bag}
    from rclpy.parameter import Parameter

    if args.sim:
        for name in names:
            overrides.setdefault(name, {})["use_sim_time"] = True

    def factory(name: str) -> Callable[[], Node]:
        cls, extra, objects = _node_class(name), overrides.get(name, {}), handed.get(name, {})
        return lambda: cls(parameter_overrides=[Parameter(k, value=v) for k, v in extra.items()], **objects)

    def start_clock(nodes: Sequence[Node]) -> None:
        """Every node is built at simulated time zero: now the physics, and the clock, may run."""
        from stepclimb_ros.nodes.joint_state_node import JointStateNode
        from stepclimb_ros.nodes.reference_node import ReferenceNode
        from stepclimb_ros.nodes.simulator_node import GROUND_TRUTH_RATE, SimulatorNode
        from stepclimb_ros.nodes.wheel_driver_node import WheelDriverNode

        assert session is not None
        driver = next((1.0 / n.control_rate for n in nodes if isinstance(n, WheelDriverNode)), None)
        poll = next((1.0 / n.publish_rate for n in nodes if isinstance(n, JointStateNode)), None)
        others = [1.0 / n.control_rate for n in nodes if isinstance(n, ReferenceNode)] + [
            1.0 / GROUND_TRUTH_RATE,
            1.0,
        ]  # 1 s: diagnostics
        session.clock_period_ns = session.lockstep.expect(driver_period=driver, poll_period=poll, other_periods=others)
        for node in nodes:
            if isinstance(node, SimulatorNode):
                node.start()

    factories = [factory(name) for name in names]
    try:
        return run_nodes(
            factories,
            rclpy_args,
            executor_factory=_executor_factory(args.executor),
            prog="stepclimb-bringup",
            on_built=start_clock if args.sim else None,
            one_executor=args.threads == "one",
        )
    finally:
        if session is not None:
            session.shutdown()  # after the nodes sent their zeros and were destroyed
        if bag is not None:
            bag.shutdown()
            print(f"recorded into {bag.path}: {bag.describe()}", file=sys.stderr)


if __name__ == "__main__":
    raise SystemExit(main())
