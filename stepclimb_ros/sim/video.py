"""MuJoCo's own view of a run as an MP4 (``--video DIR``), where the machine has an OpenGL stack.

A camera follows the body from the right-hand side (a side view, as the GIFs of
:mod:`stepclimb_ros.sim.animation`), slightly from above; MuJoCo renders the physics model
itself: the terrain, the chassis, the links and the wheels, with their shadows. Frames are
taken from the running world at ``fps`` of simulated time (at the first reference period at or
after each frame's time) and encoded with H.264 by PyAV (FFmpeg's libraries in the wheel, no
system ffmpeg).

Rendering needs an OpenGL context without a screen: ``MUJOCO_GL=egl`` (Debian: libegl1 and
libgl1-mesa-dri, software rendering included) or ``MUJOCO_GL=osmesa`` (libosmesa6). MuJoCo picks
the backend when it is imported, so the variable is set before the program starts;
:func:`check_rendering` says what is missing before any run.
"""

from __future__ import annotations

import os
import subprocess
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco

from stepclimb_ros.core.errors import SimulationConfigError

if TYPE_CHECKING:
    from collections.abc import Iterator, Mapping, Sequence
    from pathlib import Path

    from stepclimb_ros.core.joint_estimation import JointEstimate
    from stepclimb_ros.core.reference_control import ControlOutput
    from stepclimb_ros.sim.experiment import Observer
    from stepclimb_ros.sim.world import World

FPS = 25
"""Frames per second of simulated time (every fourth reference period at 100 Hz)."""
WIDTH, HEIGHT = 640, 480
CAMERA_DISTANCE = 1.5
"""m from the body's centre of mass: the whole vehicle and a step's edge in the frame."""
CAMERA_ELEVATION = -20.0
"""Degrees: from above, so the step's top is seen and little of the empty sky."""
CAMERA_AZIMUTH = 90.0
"""Degrees: looking along +y, from the vehicle's right-hand side."""
SHADOW_SIZE = 2048
"""Texels of the shadow map: MuJoCo's default 4096 took 93 ms a frame in software (llvmpipe),
2048 56 ms, 1024 49 ms with visibly blocky shadows; without shadows 26 ms."""

_PROBE = """
import sys
import warnings

sys.unraisablehook = lambda unraisable: None  # a half-built Renderer's __del__ fails once more
warnings.simplefilter("ignore")  # GLFW's warnings say again what the exception says
try:
    import mujoco

    with mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16) as renderer:
        renderer.render()
except Exception as exc:
    print(f"{type(exc).__name__}: {exc}")
    sys.exit(1)
"""


@dataclass(frozen=True)
class Views:
    """What is made of each run to be watched: its GIF (``--animation DIR``,
    :mod:`stepclimb_ros.sim.animation`) and its MP4 (``--video DIR``), each named after the run."""

    animation: Path | None = None
    video: Path | None = None


NO_VIEWS = Views()
"""Nothing but the run's figures."""


class VideoUnavailableError(SimulationConfigError):
    """MuJoCo cannot render here: no OpenGL context without a screen."""


def _backend(environment: Mapping[str, str]) -> str:
    value = environment.get("MUJOCO_GL")
    return "with MUJOCO_GL unset (GLFW, which needs a screen)" if value is None else f"MUJOCO_GL={value!r}"


def check_rendering(environment: Mapping[str, str] | None = None, timeout: float = 60.0) -> None:
    """Raise :class:`VideoUnavailableError` unless MuJoCo can render offscreen with ``environment``
    (default: this process's).

    Tried in a child process: a context made here would be inherited by the forked workers of a
    study, a failed try leaves MuJoCo's renderer half-built, and MuJoCo reads ``MUJOCO_GL`` only
    when it is imported."""
    environment = dict(os.environ if environment is None else environment)
    try:
        probe = subprocess.run(
            [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=timeout, env=environment
        )
    except subprocess.TimeoutExpired:
        raise VideoUnavailableError(f"--video: MuJoCo's renderer did not start within {timeout:g} s") from None
    if probe.returncode != 0:
        lines = [line for line in (probe.stdout + probe.stderr).strip().splitlines() if line.strip()]
        raise VideoUnavailableError(
            "--video needs MuJoCo's offscreen OpenGL rendering: start the program with MUJOCO_GL=egl "
            f"(Debian: libegl1, libgl1-mesa-dri) or MUJOCO_GL=osmesa (libosmesa6), not {_backend(environment)}; "
            "MuJoCo said: " + (lines[0] if lines else f"exit status {probe.returncode}")
        )


class Film:
    """An observer of :func:`~stepclimb_ros.sim.experiment.run_climb` that films the run into
    ``path`` (an MP4), then calls ``then`` (another observer) if given."""

    def __init__(self, path: Path, fps: float = FPS, then: Observer | None = None) -> None:
        import av  # only here: PyAV's FFmpeg libraries load only for a video

        self.path, self.fps, self.then = path, fps, then
        path.parent.mkdir(parents=True, exist_ok=True)
        self._container: Any = av.open(str(path), mode="w")
        self._stream: Any = self._container.add_stream("libx264", rate=round(fps))
        self._stream.width, self._stream.height, self._stream.pix_fmt = WIDTH, HEIGHT, "yuv420p"
        self._frame = av.VideoFrame.from_ndarray
        self._renderer: mujoco.Renderer | None = None
        self._camera = mujoco.MjvCamera()
        self._next = 0.0
        self.frames = 0

    def __call__(self, now: float, world: World, estimates: Sequence[JointEstimate], output: ControlOutput) -> None:
        if now >= self._next - 1e-9:
            self._next = (self.frames + 1) / self.fps
            self._shoot(world)
        if self.then is not None:
            self.then(now, world, estimates, output)

    def _shoot(self, world: World) -> None:
        if self._renderer is None:
            quality = world.model.vis.quality  # read when the renderer's context is made, not after
            size, quality.shadowsize = quality.shadowsize, SHADOW_SIZE
            try:
                self._renderer = mujoco.Renderer(world.model, HEIGHT, WIDTH)
            finally:
                quality.shadowsize = size
            camera = self._camera
            camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            camera.trackbodyid = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, "body")
            camera.distance, camera.azimuth, camera.elevation = CAMERA_DISTANCE, CAMERA_AZIMUTH, CAMERA_ELEVATION
        self._renderer.update_scene(world.data, self._camera)
        frame = self._frame(self._renderer.render(), format="rgb24")
        self._container.mux(self._stream.encode(frame))
        self.frames += 1

    def close(self) -> Path:
        """Flush the encoder, write the file's index, free the OpenGL context; returns the path."""
        try:
            if self._container is not None:
                self._container.mux(self._stream.encode(None))
                self._container.close()
        finally:
            self._container = None
            if self._renderer is not None:
                self._renderer.close()
                self._renderer = None
        return self.path


@contextmanager
def filming(directory: Path | None, name: str, then: Observer | None = None) -> Iterator[Observer | None]:
    """The observer to run with: one that films into ``directory/name.mp4`` (closed on the way
    out, also after an error), or ``then`` unchanged where ``directory`` is None."""
    if directory is None:
        yield then
        return
    film = Film(directory / f"{name}.mp4", then=then)
    try:
        yield film
    finally:
        film.close()
