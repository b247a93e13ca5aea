"""A climb you can watch: a side view of a run as an animated GIF (matplotlib and Pillow).

Above: the terrain, the chassis, the links from their joints to the wheels and the wheels at their
true positions, each wheel coloured by the speed its contact point slides over the terrain (the
simulator's slip; grey while it touches nothing). Below: each row's reference against the
encoder's rate, with the time of the frame marked; the simulated time is written on every frame.
Left and right wheels overlap in a side view: the one nearer the viewer (the right side, -y) is
drawn last.

The frames come from a run's record (:meth:`ClimbFrames.from_record`) or from a bag with the
simulator's ground truth (``stepclimb-analyze --animation``). The figure is drawn once; each frame
draws only what moves over that background (matplotlib's blitting) and Pillow writes the GIF:
matplotlib's PillowWriter redraws the whole figure for every frame, 3 times the cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")  # files only; no display on a robot computer or in CI
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.patches import Circle, Polygon
from PIL import Image
from scipy.spatial.transform import Rotation

from stepclimb_ros.sim.model import terrain_surfaces, to_world

if TYPE_CHECKING:
    from pathlib import Path

    from numpy.typing import NDArray

    from stepclimb_ros.core.vehicle import Vehicle
    from stepclimb_ros.sim.config import SimulationConfig
    from stepclimb_ros.sim.experiment import ClimbRecord

FPS = 10
"""Frames per second of simulated time: a 6 s climb is 60 frames."""
SLIDING_SCALE = 0.1
"""m/s at the top of the colour scale (faster is the same colour)."""
ROW_COLOURS = {"front": "tab:red", "middle": "tab:green", "rear": "tab:blue"}


@dataclass(frozen=True)
class ClimbFrames:
    """What a side view needs, sample by sample (rows are samples, wheels in the vehicle's order)."""

    time: NDArray[np.float64]
    centre: NDArray[np.float64]
    """World wheel centres (m), samples x wheels x 3."""
    sliding_speed: NDArray[np.float64]
    in_contact: NDArray[np.bool_]
    body_position: NDArray[np.float64]
    """World position of frame {4}'s origin (m), samples x 3."""
    body_orientation: NDArray[np.float64]
    """The body's unit quaternion (w, x, y, z), samples x 4."""
    omega_ref: NDArray[np.float64]
    omega: NDArray[np.float64]
    """The encoders' rates (rad/s)."""

    @classmethod
    def from_record(cls, record: ClimbRecord) -> ClimbFrames:
        data = record.arrays()
        return cls(
            time=data["time"], centre=data["centre"], sliding_speed=data["sliding_speed"],
            in_contact=data["in_contact"], body_position=data["body_position"],
            body_orientation=data["body_orientation"], omega_ref=data["omega_ref"], omega=data["omega"],
        )  # fmt: skip


def animate_run(
    record: ClimbRecord, vehicle: Vehicle, config: SimulationConfig, directory: Path, name: str, title: str
) -> Path:
    """``directory/name.gif`` of a run from its record."""
    return write_animation(ClimbFrames.from_record(record), vehicle, config, directory / f"{name}.gif", title)


def _terrain_outline(config: SimulationConfig, left: float, right: float) -> NDArray[np.float64]:
    """The terrain's side profile as a closed polygon from ``left`` to ``right`` (world x, m)."""
    surfaces = terrain_surfaces(config)
    height = max((s.top for s in surfaces if s.edge_x == -math.inf), default=0.0)
    points = [(left, -0.05), (left, height)]
    for surface in surfaces:
        if surface.edge_x == -math.inf:
            continue
        points += [(surface.edge_x, height), (surface.edge_x, surface.top)]
        height = surface.top
    points += [(right, height), (right, -0.05)]
    return np.array(points)


def _frame_indices(time: NDArray[np.float64], fps: float) -> list[int]:
    """The first sample at each frame time, ``1 / fps`` of simulated time apart, the last sample
    last. A microsecond's slack: a bag's stamps are the run's times rounded to the nanosecond."""
    wanted = np.arange(time[0], time[-1], 1.0 / fps)
    indices = np.searchsorted(time, wanted - 1e-6).clip(0, len(time) - 1).tolist()
    return list(dict.fromkeys([*indices, len(time) - 1]))


def write_animation(
    frames: ClimbFrames,
    vehicle: Vehicle,
    config: SimulationConfig,
    path: Path,
    title: str = "",
    fps: float = FPS,
    dpi: int = 72,
) -> Path:
    """The GIF of a run at ``path`` (its directory is made); returns the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    radius = vehicle.wheel_radius
    rotations = Rotation.from_quat(frames.body_orientation, scalar_first=True).as_matrix()
    chassis = vehicle.chassis
    corners_body = np.array(
        [
            [chassis.front_offset, 0.0, chassis.clearance],
            [chassis.front_offset, 0.0, chassis.clearance + chassis.height],
            [chassis.front_offset - chassis.length, 0.0, chassis.clearance + chassis.height],
            [chassis.front_offset - chassis.length, 0.0, chassis.clearance],
        ]
    )
    links = [
        (to_world(link.joint_position), [i for i, w in enumerate(vehicle.wheels) if w.link == link.name])
        for link in vehicle.links
    ]
    # Right side (-y) last: nearer the viewer of a side view from the right.
    order = sorted(range(len(vehicle.wheels)), key=lambda i: -frames.centre[0, i, 1])
    x_all = frames.centre[:, :, 0]
    left, right = float(x_all.min()) - 0.35, float(x_all.max()) + 0.35
    top = float(frames.centre[:, :, 2].max()) + chassis.clearance + chassis.height + 0.1

    figure, (side, rates) = plt.subplots(2, 1, figsize=(7.0, 5.6), gridspec_kw={"height_ratios": [1.4, 1.0]})
    side.add_patch(Polygon(_terrain_outline(config, left - 1.0, right + 1.0), closed=True, color="0.75", zorder=0))
    side.set_xlim(left, right)
    side.set_ylim(-0.05, top)
    side.set_aspect("equal")
    side.set_xlabel("x (m)")
    side.set_ylabel("z (m)")
    side.set_title(title or "side view", fontsize=10)
    body = Polygon(np.zeros((4, 2)), closed=True, facecolor=(0.2, 0.35, 0.6, 0.35), edgecolor="0.2", zorder=2)
    side.add_patch(body)
    beams = LineCollection([], colors="0.25", linewidths=2.0, zorder=3)
    side.add_collection(beams)
    colormap = plt.get_cmap("viridis")
    wheels = []
    for index in order:
        circle = Circle((0.0, 0.0), radius, edgecolor="black", linewidth=0.8, zorder=4)
        side.add_patch(circle)
        wheels.append((index, circle))
    clock = side.text(0.02, 0.88, "", transform=side.transAxes, fontsize=9, bbox={"facecolor": "white", "lw": 0})
    scale = plt.cm.ScalarMappable(norm=plt.Normalize(0.0, SLIDING_SCALE), cmap=colormap)
    bar = figure.colorbar(scale, cax=side.inset_axes((1.02, 0.0, 0.025, 1.0)))
    bar.set_label("contact sliding (m/s)", fontsize=8)
    bar.ax.tick_params(labelsize=7)

    for row, colour in ROW_COLOURS.items():
        # The row's wheel with the largest references (a sideways wheel has next to none on a straight run).
        members = [i for i, w in enumerate(vehicle.wheels) if w.group == row]
        if not members:
            continue
        index = max(members, key=lambda i: float(np.abs(frames.omega_ref[:, i]).mean()))
        rates.plot(frames.time, frames.omega_ref[:, index], color=colour, lw=1.0, ls="--", label=f"{row} reference")
        rates.plot(frames.time, frames.omega[:, index], color=colour, lw=1.0, label=f"{row} encoder")
    cursor = rates.axvline(frames.time[0], color="black", lw=0.8)
    rates.set_xlabel("simulated time (s)")
    rates.set_ylabel("wheel rate (rad/s)")
    rates.grid(alpha=0.3)
    rates.legend(fontsize=7, ncol=3, loc="upper left", framealpha=0.85)
    figure.tight_layout()

    def draw(sample: int) -> list[Any]:
        rotation, origin = rotations[sample], frames.body_position[sample]
        outline = origin + corners_body @ rotation.T
        body.set_xy(outline[:, [0, 2]])
        segments = []
        for joint, members in links:
            pivot = origin + rotation @ joint
            segments += [
                [(pivot[0], pivot[2]), (frames.centre[sample, i, 0], frames.centre[sample, i, 2])] for i in members
            ]
        beams.set_segments(segments)
        for index, circle in wheels:
            circle.center = (frames.centre[sample, index, 0], frames.centre[sample, index, 2])
            sliding = min(1.0, frames.sliding_speed[sample, index] / SLIDING_SCALE)
            circle.set_facecolor(colormap(sliding) if frames.in_contact[sample, index] else "0.85")
        clock.set_text(f"t = {frames.time[sample]:.2f} s")
        cursor.set_xdata([frames.time[sample]] * 2)
        return [body, beams, clock, cursor, *(c for _, c in wheels)]

    animated = [body, beams, clock, cursor, *(c for _, c in wheels)]
    for artist in animated:
        artist.set_animated(True)  # left out of the background, drawn per frame
    canvas = figure.canvas
    assert isinstance(canvas, FigureCanvasAgg)  # matplotlib.use("Agg") above
    figure.set_dpi(dpi)
    canvas.draw()
    background = canvas.copy_from_bbox(figure.bbox)
    images = []
    for sample in _frame_indices(frames.time, fps):
        canvas.restore_region(background)
        for artist in draw(sample):
            artist.axes.draw_artist(artist)
        rgb = Image.fromarray(np.asarray(canvas.buffer_rgba())[:, :, :3])
        images.append(rgb.quantize(colors=96, method=Image.Quantize.FASTOCTREE))
    plt.close(figure)
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    return path
