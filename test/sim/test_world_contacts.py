"""World's contact pass (Python floats) against the numpy code it replaced, step by step over a
climb: the same contacts, normals, slip and edge flags to the bit, so the experiments' results do
not move (issue 21: table2's JSON equal before and after)."""

from __future__ import annotations

import numpy as np

from stepclimb_ros.sim.config import SimulationConfig, Step
from stepclimb_ros.sim.perturbation import Perturbation
from stepclimb_ros.sim.world import EDGE_COS, World, _cross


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
    torques = np.full(len(vehicle.wheels), 2.5)
    edges_seen = slipping_seen = 0
    for step in range(2500):  # 2.5 s at 1 ms: the front wheels reach the 90 mm step and press on its edge
        world.step(torques)
        expected = _numpy_contacts(world)
        got = (world._contact, world._normals, world._pair_at_edge, world._sliding)
        for name, want, have in zip(("contact", "normals", "at_edge", "slip"), expected, got):
            assert want.dtype == have.dtype and want.shape == have.shape, name
            assert want.tobytes() == have.tobytes(), f"step {step}: {name} {have} != {want}"
        edges_seen += int(world._pair_at_edge.any())
        slipping_seen += int(world._slipping.any())
    assert edges_seen > 0 and slipping_seen > 0, "the drive met no edge or never slipped: it compared too little"
