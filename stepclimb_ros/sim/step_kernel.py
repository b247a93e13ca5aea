"""World.step's bookkeeping around ``mj_step``, compiled with Numba: the drive torques onto the
bodies before the step, and after it the wheel axles, encoders, contacts and slip.

Why compiled: this arithmetic is a few hundred floating-point operations per millisecond of
simulated time, and in Python (numpy calls on arrays of seven rows, or Python floats) it cost
five times ``mj_step`` itself (``bench/bench_sim.py``). Numba compiles the same loops to machine
code when this module is imported; ``cache=True`` keeps the compiled code beside this file, so a
machine pays the compilation once (about 2.5 s; ``make`` does it after installing) and a process
then only the load (about 0.3 s).

Why the results do not move (issue 21: table2's and the default sweep's JSON equal to the bit):
every value is computed with the same IEEE double operations in the order of the numpy code it
replaces, and Numba, without ``fastmath``, neither reorders nor fuses them (no FMA contraction):

* ``np.einsum("nij,nj->ni", R, e)`` pairs the first and third terms (numpy's two-lane SIMD loop):
  ``(R0 e0 + R2 e2) + R1 e1``;
* ``(a * b).sum(1)`` over three columns adds in order: ``(a0 b0 + a1 b1) + a2 b2``;
* the incidence product ``I @ X`` (BLAS) accumulates over the wheels in order from +0.0, the
  zero entries included (they only decide the sign of a zero);
* the contact pass is the Python-float code of session 11 line for line.

``test/sim/test_world_contacts.py`` compares every step of a climb with the numpy code, byte for
byte, so a numpy or Numba that ordered differently would fail there and not in the results.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Each kernel's one signature, every array of any layout ("[:]"): MuJoCo's contact arrays are
# strided views, but C-contiguous when there are 0 or 1 contacts, and a kernel typed by its first
# call would compile again (seconds, in the middle of a run) when the count first falls that low.
# With the signatures given, Numba compiles (or loads) each kernel once, at import.
VECTOR, MATRIX, INDEX, INDEX_MATRIX, FLAGS = "f8[:]", "f8[:, :]", "i8[:]", "i8[:, :]", "b1[:]"


@njit(f"b1({VECTOR}, f8, {MATRIX}, {MATRIX}, {VECTOR}, {MATRIX})", cache=True)
def apply_torques(requested, limit, axes, incidence, torques, moments):  # type: ignore[no-untyped-def]
    """``torques = clip(requested, -limit, limit)``; each wheel gets +torque about its axle and
    its carrier the reaction: ``moments = incidence @ (torques * axes)`` (bodies x 3, written in
    place, ``data.xfrc_applied[:, 3:]``). Returns False, writing nothing, if a torque is not finite."""
    wheels = requested.shape[0]
    for k in range(wheels):
        if not math.isfinite(requested[k]):
            return False
    for k in range(wheels):
        value = requested[k]
        value = value if value > -limit else -limit  # np.maximum, then np.minimum
        torques[k] = value if value < limit else limit
    for body in range(incidence.shape[0]):
        for j in range(3):
            total = 0.0
            for k in range(wheels):
                total += incidence[body, k] * (torques[k] * axes[k, j])
            moments[body, j] = total
    return True


@njit(f"void({MATRIX}, {INDEX}, {MATRIX}, {MATRIX})", cache=True)
def axles(xmat, carriers, drive_axes, result):  # type: ignore[no-untyped-def]
    """Each wheel's positive rotation axis in the world into ``result`` (wheels x 3): its
    carrier's rotation times its axle at rest, ``np.einsum("nij,nj->ni")``'s order."""
    for k in range(carriers.shape[0]):
        m = xmat[carriers[k]]
        e0, e1, e2 = drive_axes[k, 0], drive_axes[k, 1], drive_axes[k, 2]
        for i in range(3):
            result[k, i] = (m[3 * i] * e0 + m[3 * i + 2] * e2) + m[3 * i + 1] * e1


TILT_OFF, TILT_START, TILT_FILTER = 0, 1, 2
"""``after_step``'s inclinometer: none, its first reading (the force as it is), a filter step."""


@njit(
    f"Tuple((b1, b1, f8))({MATRIX}, {MATRIX}, {MATRIX}, {MATRIX}, {VECTOR}, i8, i4[:, :], {MATRIX}, {MATRIX}, "
    f"{VECTOR}, {INDEX}, {MATRIX}, {INDEX}, {INDEX}, {INDEX}, {INDEX_MATRIX}, i8, f8, f8, f8, i8, i8, f8, {VECTOR}, "
    f"{MATRIX}, {VECTOR}, {VECTOR}, {FLAGS}, {VECTOR}, {MATRIX}, {FLAGS}, {FLAGS})",
    cache=True,
)
def after_step(  # type: ignore[no-untyped-def]
    xmat,
    cvel,
    xpos,
    subtree_com,
    sensordata,
    ncon,
    geom,
    position,
    frame,
    dist,
    carriers,
    drive_axes,
    wheel_bodies,
    roots,
    wheel_of_geom,
    pair_row,
    chassis,
    edge_cos,
    slip_speed,
    timestep,
    accelerometer,
    tilt,
    smoothing,
    specific_force,
    axes,
    speeds,
    angles,
    contact,
    slip,
    normals,
    at_edge,
    slipping,
):
    """After ``mj_step``, into the arrays given (every one overwritten but ``angles``, which is
    integrated, and ``specific_force``, filtered):

    * the inclinometer's low-pass of the specific force at ``sensordata[accelerometer:+3]``
      (``tilt``: :data:`TILT_OFF`, :data:`TILT_START` or :data:`TILT_FILTER`);
    * the axles, and the encoders' speeds: each wheel's angular velocity relative to its carrier
      about its axle;
    * the contact pass: per wheel whether it touches, its slip (its fastest contact point's speed
      in the contact plane) and whether that passes ``slip_speed``, its deepest contact's normal
      into the wheel; per contact pair whether it is on an edge.

    Returns whether the chassis touches the terrain, whether a wheel's slipping or a pair's edge
    flag changed (the pairs' friction must be rewritten), and the rearmost wheel centre's x."""
    if tilt == TILT_START:
        for i in range(3):
            specific_force[i] = sensordata[accelerometer + i]
    elif tilt == TILT_FILTER:
        for i in range(3):
            specific_force[i] += smoothing * (sensordata[accelerometer + i] - specific_force[i])
    count = wheel_bodies.shape[0]
    axles(xmat, carriers, drive_axes, axes)
    for k in range(count):
        wheel, carrier = wheel_bodies[k], carriers[k]
        r0 = cvel[wheel, 0] - cvel[carrier, 0]
        r1 = cvel[wheel, 1] - cvel[carrier, 1]
        r2 = cvel[wheel, 2] - cvel[carrier, 2]
        speeds[k] = (r0 * axes[k, 0] + r1 * axes[k, 1]) + r2 * axes[k, 2]
        angles[k] += speeds[k] * timestep
    changed = False
    depth = np.full(count, np.inf)
    contact[:] = False
    slip[:] = 0.0
    normals[:] = 0.0
    edge_before = at_edge.copy()
    at_edge[:] = False
    chassis_touching = False
    for row in range(ncon):
        for side in range(2):
            touched = geom[row, side]
            if touched == chassis:
                chassis_touching = True
            wheel = wheel_of_geom[touched]
            if wheel < 0:
                continue
            body = wheel_bodies[wheel]
            w0, w1, w2 = cvel[body, 0], cvel[body, 1], cvel[body, 2]
            o0, o1, o2 = xpos[body, 0], xpos[body, 1], xpos[body, 2]
            root = roots[wheel]
            # The wheel centre's velocity from MuJoCo's com-based cvel (World._velocities).
            r0, r1, r2 = o0 - subtree_com[root, 0], o1 - subtree_com[root, 1], o2 - subtree_com[root, 2]
            l0 = cvel[body, 3] + (w1 * r2 - w2 * r1)
            l1 = cvel[body, 4] + (w2 * r0 - w0 * r2)
            l2 = cvel[body, 5] + (w0 * r1 - w1 * r0)
            # The contact point's velocity, then its part in the contact plane.
            p0, p1, p2 = position[row, 0] - o0, position[row, 1] - o1, position[row, 2] - o2
            s0, s1, s2 = l0 + (w1 * p2 - w2 * p1), l1 + (w2 * p0 - w0 * p2), l2 + (w0 * p1 - w1 * p0)
            n0, n1, n2 = frame[row, 0], frame[row, 1], frame[row, 2]
            along = s0 * n0 + s1 * n1 + s2 * n2
            t0, t1, t2 = s0 - along * n0, s1 - along * n1, s2 - along * n2
            speed = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            contact[wheel] = True
            if speed > slip[wheel]:  # the fastest contact of a wheel is its slip
                slip[wheel] = speed
            # The contact frame's normal points from geom1 to geom2; into the wheel it is
            # +normal where the wheel is geom2. The deepest contact wins (the later of two as deep).
            sign = 1.0 if side == 1 else -1.0
            if dist[row] <= depth[wheel]:
                depth[wheel] = dist[row]
                normals[wheel, 0], normals[wheel, 1], normals[wheel, 2] = sign * n0, sign * n1, sign * n2
            # On a step's edge the contact normal leans away from vertical (World's docstring).
            pair = pair_row[wheel, geom[row, 1 - side]]
            if pair >= 0:
                at_edge[pair] = abs(n2) < edge_cos
    for k in range(count):
        now_slipping = slip[k] > slip_speed
        changed = changed or now_slipping != slipping[k]
        slipping[k] = now_slipping
    for k in range(at_edge.shape[0]):
        changed = changed or at_edge[k] != edge_before[k]
    rearmost = xpos[wheel_bodies[0], 0]
    for k in range(1, count):
        rearmost = min(rearmost, xpos[wheel_bodies[k], 0])
    return chassis_touching, changed, rearmost
