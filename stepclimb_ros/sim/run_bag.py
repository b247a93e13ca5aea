"""An experiment run as a rosbag2 bag (``stepclimb-experiment table2 --bag DIR``): the samples the
runner scored, as the topics a simulated graph publishes, so ``stepclimb-analyze`` reads the very
run the runner reported and must give its numbers (one metrics implementation, two readers).

Per sample (the runner's 100 Hz), stamped with the simulated time: ``joint_states`` (the true
link angles), ``wheel_reference`` (the omega_i the drives were given), ``wheel_states`` (encoder
speeds; ``effort`` the applied torque), ``ground_truth/wheels`` and ``ground_truth/odometry``
(:mod:`stepclimb_ros.core.ground_truth`); once a second ``/diagnostics`` names the reference
mode, as reference_node's status does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from stepclimb_ros.bags.recording import BagWriter, typestore
from stepclimb_ros.core.ground_truth import (
    BODY_FRAME,
    FLOAT64,
    FRAME,
    ODOMETRY_TOPIC,
    POINT_STEP,
    WHEELS_TOPIC,
    WheelTruth,
    field_offsets,
)
from stepclimb_ros.core.metrics import wheel_phase_flags

if TYPE_CHECKING:
    from pathlib import Path

    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.experiment import ClimbResult

TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/wheel_reference": "sensor_msgs/msg/JointState",
    "/wheel_states": "sensor_msgs/msg/JointState",
    "/" + WHEELS_TOPIC: "sensor_msgs/msg/PointCloud2",
    "/" + ODOMETRY_TOPIC: "nav_msgs/msg/Odometry",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
DIAGNOSTICS_NAME = "reference_node: reference"


def write_run_bag(
    path: str | Path, result: ClimbResult, vehicle: Vehicle, edges: tuple[float, float, float], storage: str = "mcap"
) -> int:
    """Write ``result``'s record to a new bag at ``path``; ``edges`` are the terrain's (first edge,
    last surface height, last edge), as :attr:`World.edges`. Returns the messages written."""
    types = typestore().types
    header, stamp_type = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    joint_state, point_cloud, point_field = (
        types["sensor_msgs/msg/JointState"],
        types["sensor_msgs/msg/PointCloud2"],
        types["sensor_msgs/msg/PointField"],
    )
    odometry, diagnostic_array, diagnostic_status, key_value = (
        types["nav_msgs/msg/Odometry"],
        types["diagnostic_msgs/msg/DiagnosticArray"],
        types["diagnostic_msgs/msg/DiagnosticStatus"],
        types["diagnostic_msgs/msg/KeyValue"],
    )
    geometry = {
        name: types[f"geometry_msgs/msg/{name}"]
        for name in ("Point", "Quaternion", "Pose", "PoseWithCovariance", "Vector3", "Twist", "TwistWithCovariance")
    }
    data = result.record.arrays()
    wheels, joints = list(vehicle.wheel_names), list(vehicle.joint_names)
    reached, on_top = wheel_phase_flags(data["centre"], vehicle.wheel_radius, *edges)
    fields = [point_field(name=name, offset=offset, datatype=FLOAT64, count=1) for name, offset in field_offsets()]
    no_covariance = np.zeros(36)
    empty = np.zeros(0)
    written = 0
    with BagWriter(path, storage) as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)

        def write(topic: str, ns: int, message: Any) -> None:
            nonlocal written
            bag.serialize_and_write(topic, ns, message)
            written += 1

        last_status = -1
        for k, t in enumerate(data["time"]):
            ns = round(float(t) * 1e9)
            stamp = stamp_type(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

            def head(frame: str = "", stamp: Any = stamp) -> Any:
                return header(stamp=stamp, frame_id=frame)

            write(
                "/joint_states",
                ns,
                joint_state(
                    header=head(), name=joints, position=data["joints"][k].astype(float), velocity=empty, effort=empty
                ),
            )
            write(
                "/wheel_reference",
                ns,
                joint_state(
                    header=head(),
                    name=wheels,
                    position=empty,
                    velocity=data["omega_ref"][k].astype(float),
                    effort=empty,
                ),
            )
            write(
                "/wheel_states",
                ns,
                joint_state(
                    header=head(),
                    name=wheels,
                    position=empty,
                    velocity=data["omega"][k].astype(float),
                    effort=data["torque"][k].astype(float),
                ),
            )
            truth = WheelTruth(
                centre=data["centre"][k], velocity=data["centre_velocity"][k], ground_rate=data["ground_rate"][k],
                path_speed=data["path_speed"][k], sliding_speed=data["sliding_speed"][k],
                in_contact=data["in_contact"][k], torque=data["torque"][k], reached_edge=reached[k],
                on_last_surface=on_top[k],
            )  # fmt: skip
            write(
                "/" + WHEELS_TOPIC,
                ns,
                point_cloud(
                    header=head(FRAME),
                    height=1,
                    width=len(wheels),
                    fields=fields,
                    is_bigendian=False,
                    point_step=POINT_STEP,
                    row_step=POINT_STEP * len(wheels),
                    data=np.frombuffer(truth.pack(), dtype=np.uint8),
                    is_dense=True,
                ),
            )
            position, orientation, linear = (
                data["body_position"][k],
                data["body_orientation"][k],
                data["body_linear"][k],
            )
            pose = geometry["Pose"](
                position=geometry["Point"](x=float(position[0]), y=float(position[1]), z=float(position[2])),
                orientation=geometry["Quaternion"](
                    x=float(orientation[1]), y=float(orientation[2]), z=float(orientation[3]), w=float(orientation[0])
                ),
            )
            twist = geometry["Twist"](
                linear=geometry["Vector3"](x=float(linear[0]), y=float(linear[1]), z=float(linear[2])),
                angular=geometry["Vector3"](x=0.0, y=0.0, z=0.0),
            )
            write(
                "/" + ODOMETRY_TOPIC,
                ns,
                odometry(
                    header=head(FRAME),
                    child_frame_id=BODY_FRAME,
                    pose=geometry["PoseWithCovariance"](pose=pose, covariance=no_covariance),
                    twist=geometry["TwistWithCovariance"](twist=twist, covariance=no_covariance),
                ),
            )
            if int(t) != last_status:
                last_status = int(t)
                status = diagnostic_status(
                    level=0,
                    name=DIAGNOSTICS_NAME,
                    message=f"{result.mode.value} (stepclimb-experiment)",
                    hardware_id="",
                    values=[key_value(key="mode", value=result.mode.value)],
                )
                write("/diagnostics", ns, diagnostic_array(header=head(), status=[status]))
    return written
