"""What a real run never controls: the start pose, each wheel's grip and where the load sits.

The simulated vehicle is exactly symmetric left to right, and an exactly symmetric run stays so:
left and right wheels see the same contacts to the last bit. A real vehicle never starts like
that, and 0.001 rad of start yaw is enough to change whether a run climbs (issue 18). Every
repeated experiment therefore draws, per run, a :class:`Perturbation` from
:class:`PerturbationRanges` (uniform, seeded), and every reference is run on the same draws, so
their results pair up draw by draw.

The default ranges are what a careful operator leaves uncontrolled when placing the vehicle by
hand in front of a step, and what a floor and a load vary by:

* start yaw within +-0.5 degrees of square to the edge;
* start position within +-5 cm along the approach and +-2 cm across it;
* each wheel's friction coefficient within +-5 % of the setting's (wear, dust, tyre compound);
* the body's mass within +-5 % and its centre of mass within +-1 cm forward and sideways
  (battery, payload, cables).

On request (``sensing_phase``, ``stepclimb-experiment --sensing-phase drawn``) a draw also says
where in its period the sensor board and the IMU take their readings against the controllers'
ticks, uniformly: a board on its own clock starts at any phase. It is drawn from a stream of its
own, so the other parts of every draw stay what they were without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stepclimb_ros.core.errors import SimulationConfigError
from stepclimb_ros.sim.config import check_numbers


@dataclass(frozen=True)
class PerturbationRanges:
    """Half-widths of the uniform draws (:func:`draw_perturbations`)."""

    yaw: float = math.radians(0.5)
    """rad about the vertical, either way."""
    longitudinal: float = 0.05
    """m along the approach: the distance to the edge at the start."""
    lateral: float = 0.02
    """m across the approach."""
    friction: float = 0.05
    """Fraction of the static friction, per wheel and independently."""
    mass: float = 0.05
    """Fraction of the body's mass."""
    centre_of_mass: float = 0.01
    """m, forward and sideways, each independently."""
    sensing_phase: bool = False
    """Draw each run's :attr:`Perturbation.sensing_phase` (False: every run senses at the params
    file's ``simulation.sensor_phase`` and ``imu_phase``)."""

    def __post_init__(self) -> None:
        check_numbers(
            self, "perturbation range ", (), ("yaw", "longitudinal", "lateral", "friction", "mass", "centre_of_mass")
        )
        if self.friction >= 1.0 or self.mass >= 1.0:
            raise SimulationConfigError(
                f"perturbation ranges friction {self.friction} and mass {self.mass}: expected fractions below 1"
            )


@dataclass(frozen=True)
class Perturbation:
    """One run's draw. The default is the exactly symmetric run."""

    yaw: float = 0.0
    """rad, added to the run's start yaw."""
    longitudinal: float = 0.0
    """m, added to the run's start offset along x."""
    lateral: float = 0.0
    """m along y (to the left)."""
    friction_scale: tuple[float, ...] = ()
    """Per wheel, in the vehicle's wheel order, the factor on its static friction on every surface
    (empty: 1 for every wheel)."""
    mass_scale: float = 1.0
    """Factor on the body's mass and inertia."""
    centre_of_mass: tuple[float, float] = (0.0, 0.0)
    """m, the body's centre of mass moved forward and to the left."""
    sensing_phase: tuple[float, float] | None = None
    """Where in its period the sensor board and the IMU take a reading before each tick of the
    controllers' grid, as fractions of each period in [0, 1) (:func:`~stepclimb_ros.sim.plant.phased`;
    None: the params file's ``simulation.sensor_phase`` and ``imu_phase``)."""

    @property
    def symmetric(self) -> bool:
        return self == Perturbation()

    def summary(self) -> dict[str, object]:
        """For the JSON: what the run was given."""
        return {
            "yaw_rad": self.yaw,
            "longitudinal_m": self.longitudinal,
            "lateral_m": self.lateral,
            "friction_scale": list(self.friction_scale),
            "mass_scale": self.mass_scale,
            "centre_of_mass_m": list(self.centre_of_mass),
        } | ({} if self.sensing_phase is None else {"sensing_phase_fraction": list(self.sensing_phase)})


SYMMETRIC = Perturbation()
"""No perturbation: the vehicle square to the edge, every wheel alike, the load centred."""


def draw_perturbations(
    seed: int, count: int, wheels: int, ranges: PerturbationRanges | None = None
) -> list[Perturbation]:
    """``count`` draws from ``ranges`` with a generator seeded by ``seed``: draw k is the same
    whatever ``count`` is, so an ensemble of 20 starts with the ensemble of 10."""
    if count < 0 or wheels < 1:
        raise SimulationConfigError(
            f"draw_perturbations: count {count} and wheels {wheels}: expected count >= 0 and at least one wheel"
        )
    ranges = ranges or PerturbationRanges()
    draws = []
    for index in range(count):
        # One stream per draw (seed, index): independent of the number of draws.
        rng = np.random.default_rng([seed, index])
        yaw, longitudinal, lateral, mass, forward, left = rng.uniform(-1.0, 1.0, 6)
        friction = rng.uniform(-1.0, 1.0, wheels)
        # Its own stream (seed, index, 1): the draw's other parts are the same with it or without.
        phase = np.random.default_rng([seed, index, 1]).uniform(0.0, 1.0, 2) if ranges.sensing_phase else None
        draws.append(
            Perturbation(
                yaw=float(yaw * ranges.yaw),
                longitudinal=float(longitudinal * ranges.longitudinal),
                lateral=float(lateral * ranges.lateral),
                friction_scale=tuple(float(1.0 + f * ranges.friction) for f in friction),
                mass_scale=float(1.0 + mass * ranges.mass),
                centre_of_mass=(float(forward * ranges.centre_of_mass), float(left * ranges.centre_of_mass)),
                sensing_phase=None if phase is None else (float(phase[0]), float(phase[1])),
            )
        )
    return draws
