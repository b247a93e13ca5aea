"""Benchmark: real-time factor of the simulated vehicle at 1 ms steps, and of the experiment loop.

Prints figures; asserts nothing (shared, noisy machines). Three figures, each the median of 5
repetitions of 3 simulated seconds on a flat floor at V0 = 0.25 m/s:

* ``mj_step`` alone: MuJoCo's own cost for this model;
* ``World.step``: physics plus the torque application, friction switching and contact bookkeeping
  (what ``stepclimb-bringup --sim`` runs per millisecond, besides the emulator);
* ``run_climb``: the whole experiment loop (sensors through the CAN codec, rate filter, reference
  controller, wheel-driver core, CAN frames on a virtual bus, emulator, physics).

    make bench            # or: .venv/bin/python bench/bench_sim.py
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import mujoco
import numpy as np
from results import entry, record  # bench/ is on sys.path when run as a script

from stepclimb_ros.core.reference import Mode
from stepclimb_ros.core.vehicle import Vehicle, load_vehicle
from stepclimb_ros.sim.config import SimulationConfig, Step
from stepclimb_ros.sim.experiment import run_climb
from stepclimb_ros.sim.world import World

PARAMS = Path(__file__).resolve().parents[1] / "config" / "stepclimb.yaml"
SIMULATED = 3.0
REPEATS = 5


def real_time_factor(run) -> float:
    factors = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        run()
        factors.append(SIMULATED / (time.perf_counter() - start))
    return statistics.median(factors)


def flat_floor() -> tuple[Vehicle, SimulationConfig, int]:
    """The package's vehicle on a flat floor, and the physics steps in :data:`SIMULATED` s."""
    config = SimulationConfig(steps=(Step(0.3, 0.0),))
    return load_vehicle(PARAMS), config, round(SIMULATED / config.timestep)


def mj_step_factor() -> float:
    """``mj_step`` alone on this model: its real-time factor, the median of :data:`REPEATS` runs of
    :data:`SIMULATED` s (the floor under every other figure, and the unit bench_bringup.py
    measures the standstill's CPU in)."""
    vehicle, config, steps = flat_floor()

    def raw() -> None:
        world = World(vehicle, config)
        for _ in range(steps):
            mujoco.mj_step(world.model, world.data)

    return real_time_factor(raw)


def main() -> None:
    vehicle, config, steps = flat_floor()
    torques = np.full(len(vehicle.wheels), 0.5)

    def stepped() -> None:
        world = World(vehicle, config)
        for _ in range(steps):
            world.wheel_state()
            world.step(torques)

    def loop() -> None:
        run_climb(vehicle, config, Mode.CONFIGURATION, time_limit=SIMULATED)

    print(f"real-time factor at {1000 * config.timestep:g} ms steps (median of {REPEATS} x {SIMULATED:g} s simulated):")
    factors = {
        "mj_step": mj_step_factor(),
        "world_step": real_time_factor(stepped),
        "experiment_loop": real_time_factor(loop),
    }
    print(f"  mj_step alone                     {factors['mj_step']:7.1f}x")
    print(f"  World.step + wheel_state          {factors['world_step']:7.1f}x")
    loop_share = factors["experiment_loop"] / factors["mj_step"]
    print(f"  run_climb (the experiment loop)   {factors['experiment_loop']:7.1f}x")
    print(f"the loop at {loop_share:.3f} of mj_step's factor; target (issue 21): at least 0.15")
    # Each beside MuJoCo's own cost for the model, the floor under all of them.
    record([entry(f"real_time_factor_{name}", value, "x", factors["mj_step"]) for name, value in factors.items()])


if __name__ == "__main__":
    main()
