"""The chooser the robot calls, the fuzzy discretizer on its object space, and the model file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from strategy import fcm, model, model_io, object_space
from strategy.chooser import GraspChooser, ObjectAttributes
from strategy.errors import ModelError, TableError
from strategy.tables import DecisionTable, load_table, shipped_table_path


@pytest.fixture(scope="module")
def chooser() -> GraspChooser:
    return GraspChooser.load()


def _fruit(d, polar, mass, free=True):
    return ObjectAttributes((d, d, polar), mass, math.pi / 6 * d * d * polar, True, free)


def test_fruit_of_every_species_discretizes_as_medium_shape_weight_volume(chooser):
    for d, polar, mass in [(0.0587, 0.055, 0.09), (0.085, 0.08, 0.25), (0.053, 0.05, 0.08),  # apples, orange
                           (0.045, 0.04, 0.045), (0.056, 0.075, 0.12)]:  # mandarin, lemon (1.34 elongated)
        assert chooser.discretize(_fruit(d, polar, mass)) == {"a1": 1, "a2": 1, "a3": 1, "a4": 1, "a5": 1}


def test_everyday_objects_discretize_as_the_paper_names_them(chooser):
    pencil = ObjectAttributes((0.19, 0.0072, 0.0072), 0.006, 7.7e-6, True, True)
    coin = ObjectAttributes((0.02426, 0.02426, 0.00175), 0.00567, 8.1e-7, True, True)
    bottle = ObjectAttributes((0.30, 0.076, 0.076), 1.25, 1.36e-3, True, False)
    assert chooser.discretize(pencil)["a1"] == 0 and chooser.discretize(pencil)["a2"] == 2
    assert chooser.discretize(coin)["a1"] == 2 and chooser.discretize(coin)["a3"] == 2
    assert chooser.discretize(bottle)["a2"] == 0 and chooser.discretize(bottle)["a3"] == 0


def test_fcm_fit_is_deterministic_and_leaves_the_global_generator_alone():
    space = object_space.load()
    state = np.random.get_state()[1].copy()  # noqa: NPY002 - checks the global generator is untouched
    a = fcm.fit(space.dims_m, space.mass_kg, space.volume_m3, np.random.default_rng(3))
    b = fcm.fit(space.dims_m, space.mass_kg, space.volume_m3, np.random.default_rng(3))
    assert np.array_equal(np.random.get_state()[1], state)  # noqa: NPY002
    assert np.array_equal(a.shape_centres, b.shape_centres)
    assert a.weight_centres[0, 0] > a.weight_centres[1, 0] > a.weight_centres[2, 0]
    u = a.memberships(space.dims_m, space.mass_kg, space.volume_m3)
    assert np.allclose(u["a2"].sum(axis=1), 1.0)
    assert np.array_equal(np.argmax(u["a1"], axis=1), a.classes(space.dims_m, space.mass_kg, space.volume_m3)["a1"])


def test_choose_ranks_all_six_with_posteriors_and_a_reason(chooser):
    r = chooser.choose(_fruit(0.075, 0.07, 0.18, free=False))
    assert sorted(r.configurations) == [1, 2, 3, 4, 5, 6]
    assert len(r.posteriors) == 6 and math.isclose(sum(r.posteriors), 1.0)
    assert list(r.posteriors) == sorted(r.posteriors, reverse=True)
    assert r.classes["a5"] == 0 and "rule" in r.reason
    # a training pattern gets its own decision first: sample 29 (1,1,1,0) -> 5
    assert r.configurations[0] == 5


def test_an_unseen_pattern_falls_back_to_the_nearest_patterns(chooser):
    classes = {"a1": 2, "a2": 2, "a3": 2, "a4": 0, "a5": 1}
    matching = [rule for rule in chooser.model.rules if rule.matches(classes)]
    reason = chooser.explain(classes)
    assert ("nearest patterns" in reason) == (not matching)


@pytest.mark.parametrize("kwargs", [
    {"dims_m": (0.07, 0.07)}, {"dims_m": (0.07, 0.07, -0.01)}, {"weight_kg": float("nan")},
    {"volume_m3": 0.0}, {"weight_kg": float("inf")},
])
def test_bad_attributes_are_refused(kwargs):
    base = {"dims_m": (0.07, 0.07, 0.07), "weight_kg": 0.2, "volume_m3": 1.8e-4, "rotative": True,
            "free_space": True}
    with pytest.raises(ValueError):
        ObjectAttributes(**(base | kwargs))


def test_training_is_deterministic_and_reproduces_the_shipped_model():
    table = load_table(shipped_table_path("table1_decision_scheme"))
    trained = model_io.dumps(model.train(table, seed=0))
    assert json.loads(trained) == json.loads(model_io.DEFAULT_MODEL.read_text())


def test_inconsistent_table_is_refused_with_its_boundary_region():
    t = DecisionTable(("1", "2", "3"), ("a1", "a5"), np.array([[0, 1], [0, 1], [2, 0]]), np.array([3, 4, 1]), "x.csv")
    with pytest.raises(TableError, match=r"boundary region: samples 1/2 share .* decisions \[3, 4\]"):
        model.train(t)


def test_model_file_version_and_corruption_are_clear_errors(tmp_path):
    doc = json.loads(model_io.DEFAULT_MODEL.read_text())
    cases = {
        "version.json": json.dumps(doc | {"format_version": 99}),
        "format.json": json.dumps(doc | {"format": "something else"}),
        "truncated.json": model_io.DEFAULT_MODEL.read_text()[:500],
        "missing.json": json.dumps({k: v for k, v in doc.items() if k != "networks"}),
        "shape.json": json.dumps(doc | {"networks": doc["networks"] | {"pnn": doc["networks"]["pnn"] | {"labels": [1]}}}),
        "list.json": "[1, 2]",
    }
    fields = {"version.json": "format_version", "format.json": "format", "truncated.json": "line",
              "missing.json": "networks", "shape.json": "networks.pnn", "list.json": None}
    for name, text in cases.items():
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(ModelError) as info:
            model_io.load(path)
        assert info.value.source == str(path)
        expected = fields[name]
        assert (info.value.field is None) if expected is None else info.value.field.startswith(expected), name
