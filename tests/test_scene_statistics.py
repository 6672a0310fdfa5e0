"""The statistics of 1,000 drawn fruit per species match the scenario's distributions.

Tolerance: each drawn quantity is compared with its distribution by a one-sample Kolmogorov-Smirnov
test (the truncated normal's or uniform's exact CDF). For n = 1000 the critical distance at a 0.1 %
false-alarm level is 1.949 / sqrt(n) = 0.0616, so a correct sampler fails a given check once in a
thousand seeds, while a sampler with its mean off by a fifth of a standard deviation (or its spread
off by 15 %, or its truncation ignored) fails nearly always. The seed is fixed, so the test is
deterministic; the margin is what makes the verdict meaningful. Means get a second check against
the truncated distribution's exact mean within 4 standard errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from scenarios import shipped_names
from workcell.core.scenario import Distribution, load_scenario
from workcell.world.fruit import draw_traits

N = 1000
KS_CRITICAL = 1.949 / math.sqrt(N)

SPECIES = [(name, s.name) for name in shipped_names() for s in load_scenario(name).species]


def _cdf(dist: Distribution):
    if dist.kind == "uniform":
        return stats.uniform(loc=dist.min, scale=dist.max - dist.min).cdf
    a, b = (dist.min - dist.mean) / dist.std, (dist.max - dist.mean) / dist.std
    return stats.truncnorm(a, b, loc=dist.mean, scale=dist.std).cdf


def _check(values: np.ndarray, dist: Distribution, what: str) -> None:
    assert values.min() >= dist.min and values.max() <= dist.max, f"{what} outside [min, max]"
    if dist.kind == "constant":
        assert np.all(values == dist.min)
        return
    d = stats.kstest(values, _cdf(dist)).statistic
    assert d < KS_CRITICAL, f"{what}: KS distance {d:.4f} >= {KS_CRITICAL:.4f}"
    mean, std = dist.expected_mean_std()
    assert abs(values.mean() - mean) < 4 * std / math.sqrt(N), f"{what}: mean {values.mean():.5g} vs {mean:.5g}"


@pytest.mark.parametrize(("scenario_name", "species_name"), SPECIES)
def test_thousand_fruit_match_the_distributions(scenario_name, species_name):
    species = load_scenario(scenario_name).species_named(species_name)
    fruit = draw_traits(species, N, np.random.default_rng(20240601))
    dims = np.array([f.dims_m for f in fruit])
    diameter = dims[:, 0]
    _check(diameter, species.diameter_m, "diameter_m")
    _check(dims[:, 2] / diameter, species.aspect_ratio, "aspect_ratio")
    _check(dims[:, 1] / diameter, species.equatorial_ratio, "equatorial_ratio")
    _check(np.array([f.detach_force_n for f in fruit]), species.detachment.pull_force_n, "pull_force_n")
    _check(np.array([f.detach_torque_nm for f in fruit]), species.detachment.twist_torque_nm, "twist_torque_nm")
    _check(np.array([f.stem_length_m for f in fruit]), species.stem_length_m, "stem_length_m")
    mass = np.array([f.mass_kg for f in fruit])
    density = np.array([f.density_kg_m3 for f in fruit])
    volume = np.pi / 6 * dims.prod(axis=1)
    np.testing.assert_allclose(mass, density * volume, rtol=1e-12)  # density is always mass / volume
    model = species.mass_model
    if model.kind == "density":
        _check(density, species.density_kg_m3, "density_kg_m3")
    else:  # the published regression: residuals centred on zero with the configured spread
        residual = mass - (model.intercept_kg + model.slope_kg_per_m * diameter)
        assert abs(residual.mean()) < 4 * model.noise_kg / math.sqrt(N)
        assert residual.std() == pytest.approx(model.noise_kg, rel=0.1)
    assert {f.detach_method for f in fruit} == {species.detachment.method}
    assert all(f.species == species.name for f in fruit)


def test_published_ranges_come_out():
    """The drawn truth lands in FRUIT_FACTS' figures (masses come from size and density, not drawn)."""
    apple = draw_traits(load_scenario("apple").species_named("apple"), N, np.random.default_rng(1))
    mass_g = 1000 * np.array([f.mass_kg for f in apple])
    # Published 88-397 g across the pack counts (count means, not single fruit): the lightest 1 % of
    # single fruit combine the smallest size, flattest shape and lowest density; allow 10 % below.
    assert 0.9 * 88 <= np.percentile(mass_g, 1) and mass_g.max() <= 397
    peak = np.array([f.mass_kg for f in apple if 0.072 <= f.diameter_m <= 0.074]) * 1000
    # Published 167-190 g at the 72-74 mm peak; ~157 g here because the published densities are kept
    # (an ellipsoid of those sizes needs ~0.9 g/cm3 to weigh 167-190 g; see apple.toml).
    assert 150 <= np.median(peak) <= 190
    orange = draw_traits(load_scenario("citrus").species_named("orange"), N, np.random.default_rng(2))
    at_67 = [f.mass_kg for f in orange if 0.066 <= f.diameter_m <= 0.068]
    assert 0.14 <= np.median(at_67) <= 0.17  # 153 g at about 67 mm
    lemon = draw_traits(load_scenario("citrus").species_named("lemon"), N, np.random.default_rng(3))
    lemon_g = 1000 * np.array([f.mass_kg for f in lemon])
    assert 0.9 * 91 <= np.percentile(lemon_g, 1) and np.percentile(lemon_g, 99) <= 1.1 * 158  # 91-158 g


def test_same_generator_state_same_fruit():
    species = load_scenario("apple").species[0]
    a = draw_traits(species, 50, np.random.default_rng(9))
    b = draw_traits(species, 50, np.random.default_rng(9))
    c = draw_traits(species, 50, np.random.default_rng(10))
    assert a == b and a != c
