"""``stepclimb-reference``: the wheel references for one configuration, for commissioning.

Example::

    stepclimb-reference --params config/stepclimb.yaml --mode configuration --vx 0.25 \\
        --set front_pitch=0.3 --set front_pitch_rate=0.5 --json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING

import numpy as np

from stepclimb_ros.core.errors import JointInputError, StepclimbError
from stepclimb_ros.core.kinematics import BodyTwist, JointVector
from stepclimb_ros.core.reference import BodyVelocity, Mode, ReferenceGenerator
from stepclimb_ros.core.settings import error_line, plain_text
from stepclimb_ros.core.vehicle import load_vehicle
from stepclimb_ros.share import default_params_path
from stepclimb_ros.tools import command_line

if TYPE_CHECKING:
    from collections.abc import Sequence

    from stepclimb_ros.core.reference import WheelReferences

RATE_SUFFIX = "_rate"


def parse_assignments(
    assignments: Sequence[str], joint_names: Sequence[str]
) -> tuple[dict[str, float], dict[str, float]]:
    """``JOINT=ANGLE`` and ``JOINT_rate=RATE`` strings -> angle and rate mappings.

    Raises :class:`JointInputError` naming the assignment that is malformed, unknown or not finite.
    """
    angles: dict[str, float] = {}
    rates: dict[str, float] = {}
    for assignment in assignments:
        name, sep, text = assignment.partition("=")
        name = name.strip()
        if not sep or not name:
            raise JointInputError(f"--set {assignment!r}: expected JOINT=ANGLE or JOINT_rate=RATE")
        target, joint = (rates, name[: -len(RATE_SUFFIX)]) if name.endswith(RATE_SUFFIX) else (angles, name)
        if joint not in joint_names:
            raise JointInputError(
                f"--set {assignment!r}: unknown joint {joint!r}; joints are {list(joint_names)} "
                f"(append {RATE_SUFFIX!r} for a rate)"
            )
        try:
            value = float(text)
        except ValueError:
            raise JointInputError(f"--set {assignment!r}: {text!r} is not a number") from None
        if not math.isfinite(value):
            raise JointInputError(f"--set {assignment!r}: {text!r} is not finite")
        target[joint] = value
    return angles, rates


def as_json(result: WheelReferences) -> dict[str, object]:
    """The documented JSON shape: ``{"c", "mode", "body_velocity", "wheels": [{"name", "velocity", ...}]}``;
    ``sigma_term`` is Eq. (17)'s carrier rotation about the wheel's axle (rad/s)."""
    return {
        "c": _plain(result.c),
        "mode": result.mode.value,
        "body_velocity": [_plain(v) for v in result.body_velocity],
        "wheels": [
            {
                "name": name,
                "velocity": [_plain(v) for v in result.velocity[i]],
                "scaled_velocity": [_plain(v) for v in result.scaled_velocity[i]],
                "alpha": _plain(result.alpha[i]),
                "omega": _plain(result.omega[i]),
                "sigma_term": _plain(result.rows[i][5]),
            }
            for i, name in enumerate(result.names)
        ],
    }


def _plain(value: float) -> float:
    """A Python float without the sign of a zero (``-0.0`` reads as a bug in a JSON file)."""
    return float(value) + 0.0


def as_table(result: WheelReferences) -> str:
    def vector(values: Sequence[float]) -> str:
        return " ".join(f"{v:+8.4f}" for v in values)

    lines = [
        f"mode: {result.mode.value}    c = {result.c:.6f}    ^4v_4 = ({vector(result.body_velocity).strip()})    "
        "(frame {4}: ground-aligned, x forward, y up, z right; m/s, rad, rad/s)",
        f"{'wheel':<9} {'velocity ^4v_i (x y z)':>28} {'scaled c*^4v_i (x y z)':>28} {'alpha':>9} {'sigma':>9} "
        f"{'omega':>9}",
    ]
    for i, name in enumerate(result.names):
        lines.append(
            f"{name:<9} {vector(result.velocity[i]):>28} {vector(result.scaled_velocity[i]):>28} "
            f"{result.alpha[i]:+9.4f} {result.rows[i][5]:+9.4f} {result.omega[i]:+9.4f}"
        )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stepclimb-reference",
        description=plain_text(__doc__ or ""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--params", help="ROS 2 params file with the vehicle description (default: the prototype)")
    parser.add_argument("--mode", choices=[m.value for m in Mode], default=Mode.CONFIGURATION.value)
    parser.add_argument(
        "--body-velocity",
        choices=[b.value for b in BodyVelocity if not b.needs_odometry],  # one configuration, no odom
        default=BodyVelocity.ROW_MEDIAN.value,
        help="wheel 4's velocity (Eq. 13): row_median estimates its direction from the configuration, eq13 is the "
        "paper's (horizontal); reference_node's default, front_path, needs the odometry's history and is the row "
        "median's for one configuration",
    )
    parser.add_argument("--vx", type=float, required=True, help="forward speed (m/s)")
    parser.add_argument("--vy", type=float, default=0.0, help="speed to the left, REP-103 (m/s)")
    parser.add_argument("--wz", type=float, default=0.0, help="yaw rate, counter-clockwise (rad/s)")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="JOINT=VALUE",
        help="joint angle (rad) as JOINT=ANGLE or rate (rad/s) as JOINT_rate=RATE; repeat; unset joints are 0",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    return command_line(parser)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        vehicle = load_vehicle(args.params or default_params_path())
        angles, rates = parse_assignments(args.set, vehicle.joint_names)
        for name, angle in angles.items():
            joint = vehicle.joint(name)
            if not joint.lower <= angle <= joint.upper:
                raise JointInputError(
                    f"--set {name}={angle!r}: outside the joint's limits [{joint.lower}, {joint.upper}] rad"
                )
        twist = BodyTwist(args.vx, args.vy, args.wz)
        angle_array, rate_array = JointVector(vehicle).from_mapping(angles, rates)
        result = ReferenceGenerator(vehicle).compute(
            twist, angle_array, rate_array, Mode.parse(args.mode), BodyVelocity.parse(args.body_velocity)
        )
        if not (np.isfinite(result.omega).all() and np.isfinite(result.velocity).all()):
            raise JointInputError(
                f"the references overflow for --vx {args.vx} --vy {args.vy} --wz {args.wz} and {args.set}"
            )
    except StepclimbError as exc:
        parser.exit(2, error_line("stepclimb-reference", exc) + "\n")
    print(json.dumps(as_json(result), allow_nan=False) if args.json else as_table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
