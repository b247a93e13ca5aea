"""World.step's compiled bookkeeping (:mod:`stepclimb_ros.sim.step_kernel`) against the numpy code
it replaced, step by step over a climb: the same clamped torques, applied moments, friction,
axles, encoder speeds and angles, contacts, normals, slip and edge flags to the bit, so the
experiments' results do not move (issue 21: table2's JSON equal before and after)."""

from __future__ import annotations

import numpy as np
import pytest

from stepclimb_ros.core.errors import SimulationInputError
from stepclimb_ros.sim import step_kernel
from stepclimb_ros.sim.config import SimulationConfig, Step
from stepclimb_ros.sim.perturbation import Perturbation
from stepclimb_ros.sim.world import EDGE_COS, World, _cross


def _numpy_axes(world: World) -> np.ndarray:
    rotations = world.data.xmat[world._carriers].reshape(-1, 3, 3)
    return np.einsum("nij,nj->ni", rotations, world._drive_axes)


def _numpy_speeds(world: World, axes: np.ndarray) -> np.ndarray:
    cvel = world.data.cvel
    return ((cvel[world._wheel_bodies, :3] - cvel[world._carriers, :3]) * axes).sum(1)


def _numpy_friction(world: World) -> np.ndarray:
    """The contact pairs' friction as session 12's World.step wrote it before the step."""
    scale = np.where(world._slipping, world.config.dynamic_friction_ratio, 1.0)[world._pair_wheel]
    return np.where(world._pair_at_edge, world._pair_edge_static, world._pair_static) * scale


def _numpy_contacts(world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The numpy version (session 10's World._update_contacts), as the reference."""
    data = world.data
    count = len(world._wheel_bodies)
    contact, normals = np.zeros(count, dtype=bool), np.zeros((count, 3))
    at_edge, slip = np.zeros(len(world._pair_ids), dtype=bool), np.zeros(count)
    if data.ncon:
        contacts = data.contact
        geoms = contacts.geom
        wheel_of = world._wheel_of_geom[geoms]
        rows, sides = np.nonzero(wheel_of >= 0)
        if rows.size:
            wheels = wheel_of[rows, sides]
            bodies = world._wheel_bodies[wheels]
            velocity = data.cvel[bodies]
            angular = velocity[:, :3]
            origin = data.xpos[bodies]
            com = data.subtree_com[world._root_of_wheel[wheels]]
            linear = velocity[:, 3:] + _cross(angular, origin - com)
            sliding = linear + _cross(angular, contacts.pos[rows] - origin)
            normal = contacts.frame[rows, :3]
            tangential = sliding - (sliding * normal).sum(1)[:, None] * normal
            contact[wheels] = True
            speeds = np.sqrt((tangential * tangential).sum(1))
            by_speed = np.argsort(speeds, kind="stable")
            slip[wheels[by_speed]] = speeds[by_speed]
            into_wheel = np.where(sides[:, None] == 1, normal, -normal)
            order = np.argsort(-contacts.dist[rows])
            normals[wheels[order]] = into_wheel[order]
            pair_rows = world._pair_row[wheels, geoms[rows, 1 - sides]]
            known = pair_rows >= 0
            at_edge[pair_rows[known]] = np.abs(into_wheel[known, 2]) < EDGE_COS
    return contact, normals, at_edge, slip


def test_the_contact_pass_equals_the_numpy_one_to_the_bit(vehicle) -> None:
    config = SimulationConfig(steps=(Step(0.3, 0.09),), floor_friction=1.2)
    world = World(vehicle, config, perturbation=Perturbation(yaw=0.004, lateral=0.02))
    limit = config.drive_torque_limit
    rng = np.random.default_rng(7)
    angles = np.zeros(len(vehicle.wheels))
    edges_seen = slipping_seen = clamped_seen = 0
    for step in range(2500):  # 2.5 s at 1 ms: the front wheels reach the 90 mm step and press on its edge
        # 2.5 N m with a spread that passes the limit now and then, both ways (the clamp).
        requested = 2.5 + rng.normal(0.0, 4.0, len(vehicle.wheels))
        torques = np.minimum(np.maximum(requested, -limit), limit)
        moments = world._incidence @ (torques[:, None] * _numpy_axes(world))
        friction = _numpy_friction(world)
        world.step(requested)
        angles += _numpy_speeds(world, _numpy_axes(world)) * config.timestep
        axes = _numpy_axes(world)
        contact, normals, at_edge, slip = _numpy_contacts(world)
        pair_friction = world.model.pair_friction[world._pair_ids]
        compared = {  # name: (numpy's, the world's)
            "torques": (torques, world.torques),
            "moments": (moments, world.data.xfrc_applied[:, 3:]),
            "friction, first tangent": (friction, pair_friction[:, 0]),
            "friction, second tangent": (friction, pair_friction[:, 1]),
            "axes": (axes, world._axes_cache),
            "speeds": (_numpy_speeds(world, axes), world._speeds),
            "angles": (angles, world._angles),
            "contact": (contact, world._contact),
            "normals": (normals, world._normals),
            "at_edge": (at_edge, world._pair_at_edge),
            "slip": (slip, world._sliding),
            "slipping": (slip > config.slip_speed, world._slipping),
            "rearmost wheel": (
                world.data.xpos[world._wheel_bodies, 0].min(keepdims=True),
                np.array([world.rearmost_wheel_x]),
            ),
        }
        for name, (want, have) in compared.items():
            assert want.dtype == have.dtype and want.shape == have.shape, name
            assert np.ascontiguousarray(want).tobytes() == np.ascontiguousarray(have).tobytes(), (
                f"step {step}: {name} {have} != {want}"
            )
        edges_seen += int(world._pair_at_edge.any())
        slipping_seen += int(world._slipping.any())
        clamped_seen += int((np.abs(requested) > limit).any())
    assert edges_seen > 0 and slipping_seen > 0 and clamped_seen > 0, (
        f"the drive met an edge in {edges_seen} steps, slipped in {slipping_seen} and passed the limit in "
        f"{clamped_seen}: it compared too little"
    )


def test_bad_torques_are_refused_naming_them(vehicle) -> None:
    world = World(vehicle, SimulationConfig())
    with pytest.raises(SimulationInputError, match=r"not finite"):
        world.step([0.0, float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(SimulationInputError, match=r"\[1.0, 2.0\]: expected one per wheel"):
        world.step([1.0, 2.0])
    assert not world.data.xfrc_applied.any() and world.time == 0.0, "a refused step moved the world"


def test_the_kernels_order_their_sums_as_numpy_on_any_axle() -> None:
    """The prototype's axles lie along the world axes, where the order of a sum does not show:
    random rotations and axles, and random incidence, do."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        xmat, axles = rng.normal(size=(11, 9)), rng.normal(size=(7, 3))
        carriers = rng.integers(0, 11, 7)
        want = np.einsum("nij,nj->ni", xmat[carriers].reshape(-1, 3, 3), axles)
        got = np.empty((7, 3))
        step_kernel.axles(xmat, carriers, axles, got)
        assert got.tobytes() == want.tobytes()
        incidence = rng.integers(-1, 2, (11, 7)).astype(float)
        torques, moments = np.empty(7), np.empty((11, 6))[:, 3:]
        assert step_kernel.apply_torques(rng.normal(size=7), 10.0, axles, incidence, torques, moments)
        assert np.ascontiguousarray(moments).tobytes() == (incidence @ (torques[:, None] * axles)).tobytes()


def test_the_kernels_never_compile_during_a_run(vehicle) -> None:
    """Compiled at import for arrays of any layout: MuJoCo's contact views are C-contiguous at 0 or 1
    contacts and strided above, and a kernel typed by its calls would compile again mid-run."""
    world = World(vehicle, SimulationConfig())
    world.data.qpos[2] += 0.5  # in the air: no contact, then all of them on landing
    counts = set()
    for _ in range(400):
        world.step(np.full(len(vehicle.wheels), 0.5))
        counts.add(world.data.ncon)
    assert 0 in counts and max(counts) > 1, f"contact counts {sorted(counts)}: the test needs none and several"
    for name in ("apply_torques", "axles", "after_step"):
        versions = len(getattr(step_kernel, name).signatures)
        assert versions == 1, f"{name} compiled {versions} versions"
    with pytest.raises(TypeError):  # locked to its signature: a wrong type is refused, not compiled
        step_kernel.axles(
            np.zeros((3, 9), dtype=np.float32), np.zeros(1, dtype=np.int64), np.zeros((1, 3)), np.zeros((1, 3))
        )
