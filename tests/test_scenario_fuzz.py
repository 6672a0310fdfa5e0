"""Fuzzing the scenario loader: every mutation of a shipped scenario is a valid scenario or one
:class:`InputError` line, never another exception (and never a hang: the draws are bounded)."""

from __future__ import annotations

import copy
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scenarios import shipped_path
from workcell.core.errors import InputError
from workcell.core.scenario import Scenario, scenario_from_dict

SHIPPED = {name: tomllib.loads(shipped_path(name).read_text(encoding="utf-8")) for name in ("apple", "citrus")}


def _paths(node, prefix=()):
    """Every key path of a parsed TOML document (tables and lists of tables descended)."""
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _paths(value, (*prefix, i))


_numbers = st.one_of(
    st.integers(min_value=-(10**12), max_value=10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-12, 1e12, -0.0, 1e308, 5e-324]),
)
_values = st.recursive(
    st.one_of(_numbers, st.booleans(), st.text(max_size=8), st.none()),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6,
)


def _at(doc, path):
    for key in path:
        doc = doc[key]
    return doc


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


@st.composite
def mutated(draw):
    """A shipped scenario with one to three mutations: a value replaced (by another type, an extreme
    number, a nested table or list), a key removed, an unknown key added, or a value scaled."""
    doc = copy.deepcopy(SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))])
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        numeric = [p for p in paths if _is_number(_at(doc, p))]
        path = draw(st.sampled_from(numeric if numeric and draw(st.booleans()) else paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        key = path[-1]
        action = draw(st.sampled_from(["replace", "delete", "add", "scale", "wrap"]))
        if action == "delete" and isinstance(parent, dict):
            del parent[key]
        elif action == "add" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=6))] = draw(_values)
        elif action == "scale" and _is_number(parent[key]):
            parent[key] = parent[key] * draw(st.sampled_from([-1, 0, 1e-9, 1e-3, 1e3, 1e9]))
        elif action == "wrap":
            parent[key] = draw(st.sampled_from([[parent[key]], {"x": parent[key]}]))
        else:
            parent[key] = draw(_values)
    return doc


def _load(doc):
    try:
        return scenario_from_dict(doc, "fuzz.toml")
    except InputError as exc:
        return exc


@settings(max_examples=400, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_every_mutation_is_a_scenario_or_one_input_error_line(doc):
    out = _load(doc)
    if isinstance(out, InputError):
        text = str(out)
        assert "\n" not in text and text.startswith("fuzz.toml"), text
    else:
        assert isinstance(out, Scenario)
        rng = np.random.default_rng(0)
        for s in out.species:  # a valid scenario's draws finish: the rejection sampler keeps enough mass
            for dist in (s.diameter_m, s.aspect_ratio, s.equatorial_ratio, s.density_kg_m3, s.stem_length_m,
                         s.detachment.pull_force_n, s.detachment.twist_torque_nm):
                draws = dist.sample(rng, 50)
                assert draws.shape == (50,) and np.all((draws >= dist.min) & (draws <= dist.max))


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_the_shipped_scenarios_survive_the_fuzzer_unchanged(name):
    assert isinstance(_load(copy.deepcopy(SHIPPED[name])), Scenario)
