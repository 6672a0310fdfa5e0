"""Grading from vision and weight together: the free-load test and the fusion with its veto."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.types import SpeciesPrior
from workcell.core.scenario import load_scenario
from workcell.skills.sensing import species_priors
from workcell.skills.weighing import GRAVITY_M_S2, fused_diameter_m, is_free_load, weighed_kg

APPLE = SpeciesPrior("apple", (0.8, 0.1, 0.1), 850.0, 0.05, 0.10, density_relative_std=0.03, shape_relative_std=0.03)
LEMON = SpeciesPrior("lemon", (0.9, 0.8, 0.1), 980.0, 0.05, 0.09, aspect_ratio=1.3, equatorial_ratio=0.975,
                     density_relative_std=0.04, shape_relative_std=0.046)
ORANGE_LINE = (-0.2128, 5.344, 0.008)
ORANGE = SpeciesPrior("orange", (1.0, 0.5, 0.0), 960.0, 0.05, 0.10, mass_line_kg=ORANGE_LINE)


def sphere_kg(diameter_m: float, density_kg_m3: float) -> float:
    return density_kg_m3 * math.pi / 6.0 * diameter_m ** 3


def load(kg: float, sideways_n: float = 0.0) -> np.ndarray:
    return np.array([sideways_n, 0.0, -kg * GRAVITY_M_S2])


def test_a_free_fruit_pulls_straight_down():
    assert weighed_kg(load(0.15)) == pytest.approx(0.15)
    assert is_free_load(load(0.15), 0.16)
    assert is_free_load(load(0.15, sideways_n=0.1), 0.16)  # 7 % sideways: still free
    assert not is_free_load(load(0.15, sideways_n=0.6), 0.16)  # the hand leans on something
    assert not is_free_load(-load(0.15), 0.16)  # pushed up
    assert not is_free_load(load(0.01), 0.16)  # far lighter than the fruit looks
    assert not is_free_load(load(float("nan")), 0.16)


def test_vision_and_weight_that_agree_are_fused_near_vision():
    mass = sphere_kg(0.075, 850.0)
    diameter, source = fused_diameter_m(0.0753, mass, APPLE)
    assert source == "fused"
    assert 0.0750 < diameter < 0.0753
    assert diameter - 0.0750 > 0.0753 - diameter  # vision (0.5 mm) is the sharper of the two


def test_vision_far_off_the_weight_is_overruled():
    mass = sphere_kg(0.075, 850.0)
    diameter, source = fused_diameter_m(0.090, mass, APPLE)  # measured across a leaf
    assert source == "weight"
    assert diameter == pytest.approx(0.075, abs=1e-6)  # from the weight and the species alone


def test_an_elongated_fruit_sizes_by_its_species_shape():
    mass = 980.0 * math.pi / 6.0 * 0.060 ** 3 * 1.3 * 0.975  # a 60 mm lemon of nominal shape
    diameter, source = fused_diameter_m(0.075, mass, LEMON)  # vision measured it across a neighbour
    assert source == "weight" and diameter == pytest.approx(0.060, abs=1e-6)


def test_no_free_weight_leaves_vision_alone():
    assert fused_diameter_m(0.0753, float("nan"), APPLE) == (0.0753, "vision")


def test_a_species_with_a_mass_line_sizes_by_the_line():
    mass = ORANGE_LINE[0] + ORANGE_LINE[1] * 0.070
    near, source = fused_diameter_m(0.0702, mass, ORANGE)
    assert source == "fused" and 0.0700 < near < 0.0702
    far, source = fused_diameter_m(0.080, mass, ORANGE)
    assert source == "weight" and far == pytest.approx(0.070, abs=1e-9)


def test_the_shipped_scenarios_priors_carry_spread_and_line():
    apple = {p.name: p for p in species_priors(load_scenario("apple"))}["apple"]
    citrus = {p.name: p for p in species_priors(load_scenario("citrus"))}
    assert 0.01 < apple.density_relative_std < 0.1 and apple.mass_line_kg is None
    assert citrus["orange"].mass_line_kg is not None and citrus["lemon"].mass_line_kg is None
