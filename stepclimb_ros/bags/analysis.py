"""The paper's figures from a bag (``stepclimb-analyze``): rotation error (Eq. 20) from
``wheel_reference`` and ``wheel_states``, and slip (Eq. 19) where the bag has the simulator's
``ground_truth/wheels``; computed by :func:`stepclimb_ros.core.metrics.run_figures`, the same code
the experiment runner scores its runs with.

Without ground truth, a vehicle-speed topic (``--speed-topic``: nav_msgs/Odometry,
geometry_msgs/TwistStamped or TwistWithCovarianceStamped, its horizontal linear speed) gives slip
with that speed as every wheel's ``v`` and the encoder speed as ``omega``: Eq. (19) as the paper
measured it, exact on the flat, blind to the carriers' rotation and to climbing on the step.

The samples are the ground truth's (or, without it, ``wheel_states``'s), each paired with the
latest ``wheel_reference`` and ``wheel_states`` stamped at or before it (header stamps; the bag's
receive stamp where a header stamp is zero). The climbing phase comes from the ground truth's
edge and last-surface flags, as in the runner; without ground truth, from the configuration: from
the first sample where a passive joint is more than ``CONFIGURATION_THRESHOLD`` from zero to the
first one after the last such sample. Without ground truth every wheel counts as in contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stepclimb_ros.bags.recording import BagError, mcap_ends
from stepclimb_ros.core.ground_truth import ODOMETRY_TOPIC, WHEELS_TOPIC, WheelTruth
from stepclimb_ros.core.metrics import run_figures

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import NDArray

    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.animation import ClimbFrames

CONFIGURATION_THRESHOLD = 0.05
"""rad: a passive joint this far from zero means the vehicle is on the step (no ground truth)."""
NEEDED = {
    "/wheel_reference": "the references omega_ref of Eq. (20)",
    "/wheel_states": "the measured wheel speeds omega of Eq. (20)",
}
USEFUL = {
    "/"
    + WHEELS_TOPIC: "slip (Eq. 19), sliding speed, torque and the climbing phase from the wheel positions (a simulated "
    "run)",
    "/joint_states": "the climbing phase from the configuration and the link-angle plot",
    "/" + ODOMETRY_TOPIC: "the time stopped in the climbing phase",
}


@dataclass
class Series:
    """One topic's samples: stamps (s) and one row of values per message."""

    times: list[float] = field(default_factory=list)
    rows: list[Any] = field(default_factory=list)

    def array(self) -> NDArray[np.float64]:
        return np.array(self.times, dtype=float)


@dataclass
class BagData:
    path: Path
    series: dict[str, Series]
    mode: str
    """The reference mode from reference_node's diagnostics in the bag, or "unknown"."""
    missing: dict[str, str]
    """Useful topics the bag lacks, and what each would have given."""
    speed_topic: str | None = None
    """The vehicle-speed topic read, if one was asked for."""
    body_pose: Series = field(default_factory=Series)
    """``ground_truth/odometry``'s poses: rows of (position (m), quaternion (w, x, y, z))."""


def _stamp(message: Any, bag_ns: int) -> float:
    stamp = message.header.stamp
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return (ns if ns else bag_ns) * 1e-9


def _ordered(names: list[str], values: Any, wanted: list[str], topic: str) -> NDArray[np.float64]:
    index = {name: i for i, name in enumerate(names)}
    missing = [name for name in wanted if name not in index]
    if missing or len(values) < len(names):
        raise BagError(f"{topic}: a message names {names} with {len(values)} values; needed {wanted}")
    return np.array([values[index[name]] for name in wanted], dtype=float)


def _speed(message: Any) -> float:
    """The horizontal speed of an Odometry, TwistStamped or TwistWithCovarianceStamped (m/s)."""
    twist = message.twist
    while hasattr(twist, "twist"):
        twist = twist.twist
    return math.hypot(twist.linear.x, twist.linear.y)


def _cut_short_hint(path: Path) -> str:
    """What to do about a bag whose MCAP file does not end with the magic (cut short), or ""."""
    for file in sorted(path.glob("*.mcap")) if path.is_dir() else []:
        starts, whole = mcap_ends(file)
        if starts and not whole:
            return (
                f"; {file.name} was cut short: `stepclimb-record --reindex {path}` recovers what its whole records hold"
            )
    return ""


def read_bag(
    path: str | Path,
    vehicle: Vehicle,
    progress: Callable[[int, int], None] | None = None,
    speed_topic: str | None = None,
) -> BagData:
    """Every topic the analysis uses, from a rosbag2 bag (mcap or sqlite3) read with rosbags.
    ``progress(done, total)`` is called as messages are read; ``speed_topic`` names a
    vehicle-speed topic (module docstring)."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2.errors import ReaderError

    path = Path(path)
    if not path.exists():
        raise BagError(f"{path} does not exist")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise BagError(
            f"{path} has no metadata.yaml: it was not closed (was the recorder killed?); `stepclimb-record --reindex "
            f"{path}` recovers it"
        )
    wheels, joints = list(vehicle.wheel_names), list(vehicle.joint_names)
    speed = "/" + speed_topic.lstrip("/") if speed_topic else None
    series = {topic: Series() for topic in (*NEEDED, *USEFUL, *([speed] if speed else []))}
    body_pose = Series()
    mode = "unknown"
    try:
        with AnyReader([path]) as reader:
            topics = {c.topic for c in reader.connections}
            for topic, why in NEEDED.items():
                if topic not in topics:
                    raise BagError(f"{path} has no {topic} topic, needed for {why}; it has {sorted(topics)}")
            if speed and speed not in topics:
                raise BagError(
                    f"{path} has no {speed} topic (--speed-topic), needed for slip without ground truth; it has "
                    f"{sorted(topics)}"
                )
            wanted = [c for c in reader.connections if c.topic in series or c.topic == "/diagnostics"]
            total = sum(c.msgcount for c in wanted)
            for done, (connection, bag_ns, raw) in enumerate(reader.messages(connections=wanted), start=1):
                message: Any = reader.deserialize(raw, connection.msgtype)
                topic = connection.topic
                if topic == "/diagnostics":
                    for status in message.status:
                        if status.name.endswith("reference_node: reference"):
                            mode = {kv.key: kv.value for kv in status.values}.get("mode", mode)
                    continue
                rows = series[topic]
                rows.times.append(_stamp(message, bag_ns))
                if topic in ("/wheel_reference", "/wheel_states"):
                    speeds = _ordered(list(message.name), message.velocity, wheels, topic)
                    effort = (
                        _ordered(list(message.name), message.effort, wheels, topic)
                        if len(message.effort)
                        else np.full(len(wheels), math.nan)
                    )
                    rows.rows.append((speeds, effort))
                elif topic == "/joint_states":
                    rows.rows.append(_ordered(list(message.name), message.position, joints, topic))
                elif topic == "/" + WHEELS_TOPIC:
                    rows.rows.append(
                        WheelTruth.unpack(
                            bytes(message.data), int(message.width) * int(message.height), int(message.point_step)
                        )
                    )
                else:  # the odometry, or the vehicle-speed topic
                    rows.rows.append(_speed(message))
                    if topic == "/" + ODOMETRY_TOPIC:
                        pose = message.pose.pose
                        place, turn = pose.position, pose.orientation
                        body_pose.times.append(rows.times[-1])
                        body_pose.rows.append(((place.x, place.y, place.z), (turn.w, turn.x, turn.y, turn.z)))
                if progress is not None and done % 1000 == 0:
                    progress(done, total)
            if progress is not None:
                progress(total, total)
    except BagError:
        raise
    except (AnyReaderError, ReaderError, ValueError, KeyError, OSError, EOFError) as exc:
        raise BagError(f"{path} cannot be read: {type(exc).__name__}: {exc}{_cut_short_hint(path)}") from exc
    for topic in NEEDED:
        if not series[topic].times:
            raise BagError(f"{path}: {topic} has no message; it is needed for {NEEDED[topic]}")
    missing = {topic: why for topic, why in USEFUL.items() if not series[topic].times}
    if speed and not series[speed].times:
        raise BagError(f"{path}: {speed} (--speed-topic) has no message")
    return BagData(path, series, mode, missing, speed, body_pose)


def _latest(times: NDArray[np.float64], at: NDArray[np.float64]) -> NDArray[np.intp]:
    """Index of the latest sample at or before each of ``at`` (the first one before any)."""
    index: NDArray[np.intp] = np.clip(np.searchsorted(times, at, side="right") - 1, 0, max(0, times.size - 1))
    return index


@dataclass(frozen=True)
class Analysis:
    summary: dict[str, Any]
    """The JSON document: what ``stepclimb-experiment``'s RUN objects hold, where the bag has it."""
    time: NDArray[np.float64]
    omega: NDArray[np.float64]
    omega_ref: NDArray[np.float64]
    ground_rate: NDArray[np.float64] | None
    path_speed: NDArray[np.float64] | None
    joint_time: NDArray[np.float64]
    joints: NDArray[np.float64]
    in_phase: NDArray[np.bool_]


def analyze(data: BagData, vehicle: Vehicle) -> Analysis:
    """The run's figures (module docstring)."""
    series = data.series
    truth_series = series["/" + WHEELS_TOPIC]
    has_truth = bool(truth_series.times)
    time = truth_series.array() if has_truth else series["/wheel_states"].array()
    states, references = series["/wheel_states"], series["/wheel_reference"]
    state_index = _latest(states.array(), time)
    omega = np.array([states.rows[i][0] for i in state_index])
    omega_ref = np.array([references.rows[i][0] for i in _latest(references.array(), time)])
    joint_time = series["/joint_states"].array()
    joints = np.array(series["/joint_states"].rows) if joint_time.size else np.zeros((0, len(vehicle.joints)))
    count = len(vehicle.wheels)
    if has_truth:
        truths: list[WheelTruth] = truth_series.rows
        ground_rate = np.array([t.ground_rate for t in truths])
        path_speed = np.array([t.path_speed for t in truths])
        in_contact = np.array([t.in_contact for t in truths])
        sliding: NDArray[np.float64] | None = np.array([t.sliding_speed for t in truths])
        torque = np.array([t.torque for t in truths])
        reached = np.array([t.reached_edge for t in truths])
        on_top = np.array([t.on_last_surface for t in truths])
    else:
        ground_rate, path_speed = omega, np.full_like(omega, math.nan)
        if data.speed_topic:
            speeds = data.series[data.speed_topic]
            path_speed = np.repeat(
                np.array(speeds.rows)[_latest(speeds.array(), time)][:, None], omega.shape[1], axis=1
            )
        in_contact = np.ones(omega.shape, dtype=bool)
        sliding = None
        torque = np.array([states.rows[i][1] for i in state_index])
        if joint_time.size == 0:
            raise BagError(
                f"{data.path} has neither /{WHEELS_TOPIC} nor /joint_states: no climbing phase can be found "
                f"(/joint_states is needed for {USEFUL['/joint_states']})"
            )
        deviating = np.abs(joints[_latest(joint_time, time)]).max(axis=1) > CONFIGURATION_THRESHOLD
        last = int(np.flatnonzero(deviating)[-1]) if deviating.any() else -1
        reached = np.repeat(deviating[:, None], count, axis=1)
        on_top = np.repeat((np.arange(time.size) > last)[:, None], count, axis=1)
    odometry = series["/" + ODOMETRY_TOPIC]
    body_speed = (
        np.array(odometry.rows)[_latest(odometry.array(), time)] if odometry.times else np.full(time.size, math.inf)
    )
    ns = np.round(time * 1e9).astype(np.int64)
    rate = 1e9 / float(np.median(np.diff(ns))) if ns.size > 1 else None
    run = run_figures(
        time,
        vehicle.wheel_radius,
        [w.group for w in vehicle.wheels],
        omega,
        omega_ref,
        ground_rate,
        path_speed,
        in_contact,
        sliding,
        torque,
        body_speed,
        reached,
        on_top,
        rate=rate,
    )
    empty = {"front": math.nan, "middle": math.nan, "rear": math.nan, "average": math.nan}
    wheels = run.wheels
    first = float(time[0]) if time.size else 0.0  # times are reported from the first sample
    slip_from = (
        "ground truth"
        if has_truth
        else (f"{data.speed_topic}, the vehicle's speed for every wheel" if data.speed_topic else None)
    )
    summary: dict[str, Any] = {
        "bag": str(data.path),
        "mode": data.mode,
        "phase_from": "ground truth" if has_truth else "configuration",
        "slip_from": slip_from,
        "slip": wheels.slip.as_dict() if wheels and slip_from else dict(empty),
        "rotation_error": wheels.rotation_error.as_dict() if wheels else dict(empty),
        "sliding_speed": wheels.sliding_speed.as_dict() if wheels and has_truth else dict(empty),
        "stopped_s": run.stopped if odometry.times else math.nan,
        "max_torque_nm": run.max_torque,
        "samples": wheels.samples if wheels else 0,
        "per_wheel": {
            name: {
                "slip": float(wheels.wheel_slip[i]) if slip_from else math.nan,
                "rotation_error": float(wheels.wheel_rotation_error[i]),
            }
            for i, name in enumerate(vehicle.wheel_names)
        }
        if wheels
        else {},
        "phase_s": [t - first for t in run.phase],
        "start_time_s": first,
        "duration_s": float(time[-1] - first) if time.size else 0.0,
        "missing": data.missing,
    }
    start, end = run.phase
    in_phase = (time >= start) & (time <= end) if not math.isnan(start) else np.zeros(time.size, dtype=bool)
    return Analysis(
        summary,
        time,
        omega,
        omega_ref,
        ground_rate if slip_from else None,
        path_speed if slip_from else None,
        joint_time,
        joints,
        in_phase,
    )


def climb_frames(data: BagData, analysis: Analysis) -> ClimbFrames:
    """A side view's frames (:mod:`stepclimb_ros.sim.animation`) from a bag with the simulator's
    ground truth: the wheels' and the body's true poses, the references and the encoder speeds
    at the analysis's samples. Raises :class:`BagError` for a bag without them."""
    from stepclimb_ros.sim.animation import ClimbFrames

    truths: list[WheelTruth] = data.series["/" + WHEELS_TOPIC].rows
    if not truths or not data.body_pose.times:
        raise BagError(
            f"{data.path} has no /{WHEELS_TOPIC} and /{ODOMETRY_TOPIC}: an animation draws the simulator's ground "
            "truth (a bag of stepclimb-bringup --sim --record or stepclimb-experiment table2 --bag)"
        )
    poses = [data.body_pose.rows[i] for i in _latest(data.body_pose.array(), analysis.time)]
    return ClimbFrames(
        time=analysis.time, centre=np.array([t.centre for t in truths]),
        sliding_speed=np.array([t.sliding_speed for t in truths]), in_contact=np.array([t.in_contact for t in truths]),
        body_position=np.array([p for p, _ in poses]), body_orientation=np.array([q for _, q in poses]),
        omega_ref=analysis.omega_ref, omega=analysis.omega,
    )  # fmt: skip
