"""Wheel 4's direction from the front row's remembered path (core/front_path.py), and
body_velocity: front_path in the controller."""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
import pytest
from scipy.optimize import brentq

from stepclimb_ros.core.front_path import SETTINGS, FrontRowPath
from stepclimb_ros.core.kinematics import KinematicModel
from stepclimb_ros.core.params_file import load_params_file
from stepclimb_ros.core.reference import BodyVelocity
from stepclimb_ros.core.reference_control import SETTINGS as CONTROLLER
from stepclimb_ros.core.reference_control import ControllerConfig, ReferenceController
from stepclimb_ros.core.vehicle import Vehicle
from stepclimb_ros.share import default_params_path

if TYPE_CHECKING:
    from collections.abc import Callable

STEP = 0.065
"""m: the README's step."""
WALL = 0.5
"""m: wheel 4's distance when the front row's centres reach the wall (and where wheel 4 meets it)."""
PERIOD = 0.01
"""s between joint states (reference_node's 100 Hz)."""


@pytest.fixture(scope="module")
def vehicle() -> Vehicle:
    return Vehicle.from_parameters(load_params_file(default_params_path()))


def _angles(vehicle: Vehicle, front: float, wheel_4: float) -> list[float]:
    """Joint angles with the front row ``front`` m above the rear row and wheel 4 ``wheel_4`` m
    above it (the back level)."""
    model = KinematicModel(vehicle)
    front_wheels = [i for i, w in enumerate(vehicle.wheels) if w.group == "front"]
    rear_wheels = [i for i, w in enumerate(vehicle.wheels) if w.group == "rear"]

    def heights(front_pitch: float, rear_pitch: float) -> tuple[float, float]:
        p = model.wheel_positions([front_pitch, 0.0, rear_pitch, 0.0])
        return float(p[front_wheels, 1].mean()), float(p[rear_wheels, 1].mean())

    rear_pitch = brentq(lambda a: -heights(0.0, a)[1] - wheel_4, -1.0, 1.0) if wheel_4 else 0.0
    front_pitch = brentq(lambda a: heights(a, rear_pitch)[0] - heights(a, rear_pitch)[1] - front, -1.0, 1.0)
    return [front_pitch, 0.0, rear_pitch, 0.0]


class _Drive:
    """A vehicle driving straight at a wall: the front row's centres rise on it at ``WALL`` minus
    the front row's reach, then wheel 4's at ``WALL``."""

    def __init__(self, vehicle: Vehicle, path: FrontRowPath, floor: Callable[[int], float] = lambda _: 0.0) -> None:
        self.vehicle, self.path, self.time = vehicle, path, 0.0
        self.floor = floor
        """The front row's sensed height on the floor at each update (m): the rows' offset, a ripple."""
        self.updates = 0
        self._model = KinematicModel(vehicle)
        self._front_wheels = [i for i, w in enumerate(vehicle.wheels) if w.group == "front"]
        self.reach = float(self._model.wheel_positions([0.0] * 4)[self._front_wheels, 0].mean())

    def front_x(self, front: float, wheel_4: float) -> float:
        """The front row's distance ahead of wheel 4 with the rows at those heights (m): less than
        ``reach`` where the front link pitches."""
        positions = self._model.wheel_positions(_angles(self.vehicle, front, wheel_4))
        return float(positions[self._front_wheels, 0].mean())

    def go(self, speed: float, front: float, wheel_4: float) -> tuple[float, float] | None:
        self.time += PERIOD
        return self.path.update(self.time, _angles(self.vehicle, front, wheel_4), speed)

    def front_climbs(self) -> None:
        """Drive to where the front row meets the wall, stand while it climbs, drive on."""
        while self.path.distance + self.reach < WALL - 0.1 * PERIOD:
            self.updates += 1
            assert self.go(0.1, self.floor(self.updates), 0.0) is None  # flat: no rise ahead of wheel 4
        for rise in np.linspace(0.0, STEP, 14):  # the front row's centres go up the wall, wheel 4 stands
            self.go(0.0, max(float(rise), self.floor(self.updates)), 0.0)
        while self.path.distance < WALL - 0.1:
            assert self.go(0.1, STEP, 0.0) is None  # the rise is 0.1 m ahead: not wheel 4's yet


def test_flat_ground_gives_no_direction(vehicle) -> None:
    path = FrontRowPath(vehicle)
    drive = _Drive(vehicle, path)
    for _ in range(3001):
        assert drive.go(0.1, 0.0, 0.0) is None
    assert path.distance == pytest.approx(3.0)
    # Forgotten behind wheel 4: what is kept spans the front row's reach and the tolerance behind.
    # A point per 1 mm driven at most (at 1 mm per update, the last one stays behind each time).
    assert len(path.points) <= (drive.reach + SETTINGS.number("front_path_tolerance") + 0.05) / 0.001 + 2


def test_at_the_wall_the_direction_is_up_until_wheel_4_is_on_top(vehicle) -> None:
    path = FrontRowPath(vehicle)
    drive = _Drive(vehicle, path)
    drive.front_climbs()
    early = WALL - SETTINGS.number("front_path_tolerance") + 0.005
    while path.distance < early:
        direction = drive.go(0.1, STEP, 0.0)
    assert direction is not None, "within the tolerance of the wall: wheel 4's rise"
    for _ in range(100):  # 1 s at the wall, the wheels spinning: the odometry counts 0.1 m on
        assert drive.go(0.1, STEP, 0.0) is not None
    # Held at the wall's foot, where the front row's centres left the floor (a millimetre's step
    # of the drive before WALL), not 0.1 m up the wall and past its window.
    assert WALL - 0.002 < path.distance <= WALL
    angles = []
    for rise in np.linspace(0.0, STEP, 14):  # wheel 4 goes up the wall, the front row stays on top
        direction = drive.go(0.0, STEP - float(rise), float(rise))
        angles.append(None if direction is None else math.degrees(math.atan2(direction[1], direction[0])))
    climbing = [a for a in angles if a is not None]
    assert len(climbing) >= 10, angles  # all but the last min_rise of it
    assert min(climbing) > 85.0, angles  # the ground's direction on a wall is straight up
    assert angles[-1] is None  # on top: the row median's
    on_top = path.distance
    for _ in range(10):  # on top, nothing ahead to hold it: the distance counts again
        drive.go(0.1, STEP, STEP)
    assert path.distance == pytest.approx(on_top + 0.01)


@pytest.mark.parametrize(
    "floor",
    [lambda _: 0.003, lambda k: 0.0005 * math.sin(0.7 * k)],
    ids=["traced 3 mm above wheel 4", "a 0.5 mm ripple on the floor"],
)
def test_a_floor_traced_off_wheel_4_s_height_still_leads_to_the_wall(vehicle, floor) -> None:
    """The sensed heights of the two rows on one floor differ by millimetres (1-6 mm in the
    simulator's paper profile), and the front row's trace wanders: wheel 4 at the wall's foot is
    still at the wall, and the direction there is the wall's, not a chord from the floor behind it."""
    path = FrontRowPath(vehicle)
    drive = _Drive(vehicle, path, floor)
    drive.front_climbs()
    while path.distance < WALL - 0.002:
        drive.go(0.1, STEP, 0.0)
    foot = path.distance
    for _ in range(50):  # standing at the wall, the wheels spinning
        direction = drive.go(0.1, STEP, 0.0)
        assert direction is not None
        assert math.degrees(math.atan2(direction[1], direction[0])) > 85.0, direction
    assert path.distance == pytest.approx(foot, abs=1e-3)


def test_wheels_spinning_while_wheel_4_climbs_keep_its_place_on_the_wall(vehicle) -> None:
    """The odometry's speed at a wall is the wheels' spin, not wheel 4's motion: the distance stays
    at the foot while wheel 4 climbs, so the direction stays the wall's all the way up."""
    path = FrontRowPath(vehicle)
    drive = _Drive(vehicle, path)
    drive.front_climbs()
    while path.distance < WALL - 0.002:
        drive.go(0.1, STEP, 0.0)
    foot = path.distance
    angles, held = [], []
    for rise in np.linspace(0.0, STEP, 40):  # 0.4 s up the wall at 0.1 m/s of spin: 0.04 m counted
        direction = drive.go(0.1, STEP - float(rise), float(rise))
        angles.append(None if direction is None else math.degrees(math.atan2(direction[1], direction[0])))
        if rise < STEP - SETTINGS.number("front_path_min_rise"):
            held.append(path.distance)
    # Up to the last min_rise, which is no longer a step ahead of wheel 4: from there it counts again.
    assert held == pytest.approx([foot] * len(held), abs=1e-3)
    climbing = [a for a in angles if a is not None]
    assert len(climbing) >= 30, angles  # all but the last min_rise of it
    assert min(climbing) > 85.0, angles


def test_the_chord_follows_a_slope(vehicle) -> None:
    """A ramp the front row drove up at 30 degrees: wheel 4 is given 30 degrees on it."""
    path = FrontRowPath(vehicle)
    drive = _Drive(vehicle, path)
    slope = math.tan(math.radians(30.0))

    def height(x: float) -> float:  # the ramp's centre path: its foot where wheel 4 meets it at WALL
        return min(STEP, max(0.0, (x - WALL) * slope))

    drive.go(0.1, 0.0, 0.0)  # the first update counts nothing: no period before it
    s = path.distance  # wheel 4's true distance, which the odometry's counts (the path holds it at most at its height)
    while s < WALL + 0.05:
        s += 0.1 * PERIOD
        front = height(s + drive.reach)
        for _ in range(4):  # where the front row is on the ramp depends on its height: a few iterations agree
            front = height(s + drive.front_x(front, height(s)))
        direction = drive.go(0.1, front, height(s))  # the rear row still on the floor
        assert path.distance == pytest.approx(s, abs=1e-3)
        if WALL + 0.01 < s < WALL + 0.05:
            assert direction is not None
            assert math.degrees(math.atan2(direction[1], direction[0])) == pytest.approx(30.0, abs=3.0)


def test_memory_is_bounded_while_the_front_link_rocks_in_place(vehicle) -> None:
    path = FrontRowPath(vehicle)
    drive = _Drive(vehicle, path)
    for k in range(6000):
        drive.go(0.0, 0.03 * (k % 2), 0.0)
    assert len(path.points) <= 4096


def _controller(vehicle: Vehicle) -> ReferenceController:
    config = dataclasses.replace(
        ControllerConfig.from_settings(CONTROLLER.defaults()), body_velocity=BodyVelocity.FRONT_PATH
    )
    return ReferenceController(vehicle, config, now=0.0)


def test_controller_drives_wheel_4_up_the_wall_at_the_commanded_speed(vehicle) -> None:
    """Through the controller, as reference_node runs it: odom places the path, joint_states
    move it, and at the wall wheel 4's velocity is straight up at V0; without odom, the row
    median's."""
    controller = _controller(vehicle)
    reach = _Drive(vehicle, FrontRowPath(vehicle)).reach
    now, distance = 0.0, 0.0

    def period(speed: float, front: float, wheel_4: float, odom: bool = True, command: float = 0.1):
        nonlocal now, distance
        now += PERIOD
        distance += speed * PERIOD
        controller.on_command(command, 0.0, 0.0, now)
        if odom:
            controller.on_body_velocity((speed, 0.0, 0.0), now)
        controller.on_joints(_angles(vehicle, front, wheel_4), [0.0] * 4, now)
        return controller.step(now)

    while distance + reach < WALL:
        output = period(0.1, 0.0, 0.0)
        assert output.references.body_velocity[1] == pytest.approx(0.0, abs=1e-12)
    for rise in np.linspace(0.0, STEP, 14):
        period(0.0, float(rise), 0.0)
    for _ in range(100):  # the teleop pauses for a second: the memory stays
        paused = period(0.0, STEP, 0.0, command=0.0)
    assert paused.applied.vx == 0.0 and len(controller.front_path.points) > 10
    while distance < WALL:
        period(0.1, STEP, 0.0)
    output = period(0.0, STEP, 0.0)
    assert output.applied.vx == pytest.approx(0.1)
    velocity = output.references.body_velocity
    assert velocity[1] == pytest.approx(0.1, rel=0.01), velocity  # up, at V0
    assert abs(velocity[0]) < 0.01, velocity
    assert controller.status(output)["body_velocity"] == "front_path"
    for _ in range(12):  # odom stops: after joint_state_timeout the memory is cleared
        output = period(0.0, STEP, 0.0, odom=False)
    assert output.references.body_velocity == pytest.approx((0.1, 0.0, 0.0))  # the row median's at rest joints
    assert len(controller.front_path.points) == 0


def test_a_step_down_gives_no_direction(vehicle) -> None:
    """The front row went down a step; wheel 4, following it down, is never sent up."""
    path = FrontRowPath(vehicle)
    drive = _Drive(vehicle, path)
    while path.distance + drive.reach < WALL:
        drive.go(0.1, 0.0, 0.0)
    for drop in np.linspace(0.0, STEP, 14):  # the front row's centres go down the edge
        assert drive.go(0.05, -float(drop), 0.0) is None
    while path.distance < WALL:
        assert drive.go(0.1, -STEP, 0.0) is None
    for drop in np.linspace(0.0, STEP, 14):  # wheel 4 goes down: it is below the rear row
        assert drive.go(0.05, float(drop) - STEP, -float(drop)) is None
