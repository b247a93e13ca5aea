"""``stepclimb-record``: record the package's topics into a rosbag2 bag, without the rosbag2 CLI.

Examples::

    stepclimb-record runs/climb1                                  # every topic of the package, mcap
    stepclimb-record runs/climb1 --storage sqlite3
    stepclimb-record runs/climb1 --topics joint_states wheel_reference wheel_states
    stepclimb-record --reindex runs/climb1                        # recover a bag whose recorder was killed

DIR must not exist. Topics are relative names (resolved in the node's namespace), except
``/diagnostics``. SIGINT or SIGTERM closes the bag and prints what it holds. If the recorder is
killed instead, at most the last second is lost; ``--reindex`` rewrites what is left as a closed
bag. Anything after ``--ros-args`` goes to rclpy (a namespace, remaps).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from stepclimb_ros.bags.recording import STORAGES, BagError, BagWriter, reindex
from stepclimb_ros.core.settings import error_line, plain_text

if TYPE_CHECKING:
    from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:
        index = argv.index("--ros-args")
        argv, ros_args = argv[:index], argv[index:]
    from stepclimb_ros.nodes.recorder_node import DEFAULT_TOPICS

    parser = argparse.ArgumentParser(
        prog="stepclimb-record",
        description=plain_text(__doc__ or ""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("dir", type=Path, help="the bag directory to create (or, with --reindex, to recover)")
    parser.add_argument(
        "--topics",
        nargs="+",
        default=list(DEFAULT_TOPICS),
        metavar="TOPIC",
        help=f"topics to record (default: {' '.join(DEFAULT_TOPICS)})",
    )
    parser.add_argument("--storage", choices=sorted(STORAGES), default="mcap", help="rosbag2 storage (default mcap)")
    parser.add_argument(
        "--reindex", action="store_true", help="rewrite DIR, left unclosed by a killed recorder, as a closed bag"
    )
    args = parser.parse_args(argv)
    try:
        if args.reindex:
            result = reindex(args.dir)
            total = sum(result.messages.values())
            print(
                f"stepclimb-record: {args.dir}: recovered {total} messages ({result.note}): "
                + ", ".join(f"{t} {n}" for t, n in sorted(result.messages.items()))
            )
            return 0
        bag = BagWriter(args.dir, args.storage)
    except (BagError, OSError) as exc:
        print(error_line("stepclimb-record", exc), file=sys.stderr)
        return 2
    from stepclimb_ros.nodes.process import run_nodes
    from stepclimb_ros.nodes.recorder_node import RecorderNode

    try:
        status = run_nodes(
            [lambda: RecorderNode(bag, args.topics)], ["stepclimb-record", *ros_args], prog="stepclimb-record"
        )
    finally:
        bag.shutdown()
    print(f"stepclimb-record: {args.dir}: {bag.describe()}", file=sys.stderr)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
