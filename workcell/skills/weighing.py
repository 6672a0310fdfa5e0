"""Weighing a picked fruit on the wrist and grading it from vision and weight together.

The wrist's force sensor (:meth:`workcell.robot.hand.Hand.external_force_n`) reads the held fruit's weight to
about 1 %. A weight also says how big the fruit is, through the species' density or its published
mass-diameter line, less precisely than the camera (~0.5 mm) but with no gross errors: where vision and
weight disagree far beyond their spreads, vision is the outlier (a fruit measured across a leaf or a
neighbour) and the weight grades alone.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from perception.types import SpeciesPrior

log = logging.getLogger(__name__)

GRAVITY_M_S2 = 9.81
VISION_DIAMETER_SIGMA_M = 0.0002
"""Vision's diameter spread on the fruit it picks (docs/episodes.md gives the measured figures); the tail
beyond it is what the veto is for."""
WEIGHING_RELATIVE_SIGMA = 0.015
"""The wrist weighs a free held fruit to about 1.5 % (the detached stem's piece adds to it; docs/episodes.md)."""
VETO_SIGMAS = 3.0
"""Vision and weight further apart than this many combined standard deviations: vision is the outlier."""
PLAUSIBLE_SHARE = (0.3, 3.0)
"""A free fruit's weight lies within these shares of the vision estimate (wide: a fruit measured across a
leaf can look twice its volume, which is what the weighing is there to catch)."""
FREE_LOAD_TILT = 0.15
"""A free fruit pulls the wrist straight down: sideways load at most this share of the downward one (a
hand leaning on wood or a neighbour reads several times more)."""


def weighed_kg(load_n: np.ndarray) -> float:
    """The mass a load on the wrist (N, world frame) stands for: its downward part over g."""
    return -float(load_n[2]) / GRAVITY_M_S2


def is_free_load(load_n: np.ndarray, estimated_kg: float) -> bool:
    """Whether the wrist's load is a free fruit's weight: nearly straight down, of a plausible size."""
    kg = weighed_kg(load_n)
    return (PLAUSIBLE_SHARE[0] * estimated_kg < kg < PLAUSIBLE_SHARE[1] * estimated_kg
            and math.hypot(float(load_n[0]), float(load_n[1])) <= FREE_LOAD_TILT * -float(load_n[2]))


def weight_diameter_m(mass_kg: float, prior: SpeciesPrior) -> tuple[float, float]:
    """The diameter a weighed mass implies and its standard deviation (m), from the species alone.

    The species' nominal shape, not vision's box: where vision is far off, its box is usually off in
    shape as well (a lemon measured across a neighbour looks rounder), and a weight diameter from it
    comes out too large.
    """
    if prior.mass_line_kg is not None:  # the species' published mass-diameter line
        intercept_kg, slope_kg_per_m, residual_kg = prior.mass_line_kg
        d_m = (mass_kg - intercept_kg) / slope_kg_per_m
        return d_m, math.hypot(residual_kg, WEIGHING_RELATIVE_SIGMA * mass_kg) / slope_kg_per_m
    # mass over density is the volume; the diameter goes with its cube root (a third of the spreads)
    shape = prior.aspect_ratio * prior.equatorial_ratio
    d_m = (6.0 * mass_kg / (math.pi * prior.density_kg_m3 * shape)) ** (1.0 / 3.0)
    spread = math.sqrt(WEIGHING_RELATIVE_SIGMA ** 2 + prior.density_relative_std ** 2 + prior.shape_relative_std ** 2)
    return d_m, d_m * spread / 3.0


def fused_diameter_m(vision_m: float, mass_kg: float, prior: SpeciesPrior) -> tuple[float, str]:
    """The diameter to grade by and where it came from (``vision``, ``fused`` or ``weight``).

    A NaN mass (no free fruit's weight on the wrist) leaves vision alone.
    """
    if not (math.isfinite(mass_kg) and mass_kg > 0):
        return vision_m, "vision"
    d_mass, sd_mass = weight_diameter_m(mass_kg, prior)
    var_mass, var_vision = sd_mass ** 2, VISION_DIAMETER_SIGMA_M ** 2
    if abs(vision_m - d_mass) > VETO_SIGMAS * math.sqrt(var_mass + var_vision):
        log.info("%s: vision %.1f mm, the weight says %.1f mm; grading by weight", prior.name,
                 vision_m * 1000, d_mass * 1000)
        return float(d_mass), "weight"
    w = var_mass / (var_mass + var_vision)
    return float(w * vision_m + (1 - w) * d_mass), "fused"
