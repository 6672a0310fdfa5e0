"""The chooser the robot calls, the fuzzy discretizer on its object space, and the model file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from strategy import a1_order, fcm, fruit_rankings, model, model_io, object_space
from strategy.chooser import GraspChooser, ObjectAttributes
from strategy.errors import ModelError, TableError
from strategy.tables import DecisionTable, load_table, shipped_table_path


@pytest.fixture(scope="module")
def chooser() -> GraspChooser:
    return GraspChooser.load()


def _fruit(d, polar, mass, free=True):
    return ObjectAttributes((d, d, polar), mass, math.pi / 6 * d * d * polar, True, free)


# The shipped model numbers a1 as Table 1 implies (a1_order "table": 0 compact, 1 flat, 2 slender;
# strategy.a1_order); the first version used the paper text's (0 slender, 1 medium, 2 flat). The shape
# clusters are the same, only their numbers changed, so these tests changed their expected a1 numbers.
COMPACT, FLAT, SLENDER = 0, 1, 2


def test_fruit_of_every_species_discretizes_as_compact_medium_weight_medium_volume(chooser):
    assert chooser.model.a1_order == "table"
    for d, polar, mass in [(0.0587, 0.055, 0.09), (0.085, 0.08, 0.25), (0.053, 0.05, 0.08),  # apples, orange
                           (0.045, 0.04, 0.045), (0.056, 0.075, 0.12)]:  # mandarin, lemon (1.34 elongated)
        assert chooser.discretize(_fruit(d, polar, mass)) == {"a1": COMPACT, "a2": 1, "a3": 1, "a4": 1, "a5": 1}


def test_everyday_objects_discretize_as_the_paper_names_them(chooser):
    pencil = ObjectAttributes((0.19, 0.0072, 0.0072), 0.006, 7.7e-6, True, True)
    coin = ObjectAttributes((0.02426, 0.02426, 0.00175), 0.00567, 8.1e-7, True, True)
    bottle = ObjectAttributes((0.30, 0.076, 0.076), 1.25, 1.36e-3, True, False)
    assert chooser.discretize(pencil)["a1"] == SLENDER and chooser.discretize(pencil)["a2"] == 2
    assert chooser.discretize(coin)["a1"] == FLAT and chooser.discretize(coin)["a3"] == 2
    assert chooser.discretize(bottle)["a2"] == 0 and chooser.discretize(bottle)["a3"] == 0


def test_both_a1_orders_number_the_same_shape_clusters():
    space = object_space.load()
    fits = {order: fcm.fit(space.dims_m, space.mass_kg, space.volume_m3, np.random.default_rng(0), order)
            for order in a1_order.A1_ORDERS}
    classes = {order: f.classes(space.dims_m, space.mass_kg, space.volume_m3)["a1"] for order, f in fits.items()}
    names = {order: np.array(a1_order.class_names(order))[c] for order, c in classes.items()}
    assert np.array_equal(names["table"], names["paper-text"])  # same objects, same shape, other number
    index = {n: i for i, n in enumerate(space.names)}
    for obj, shape in (("pencil", "slender"), ("golf ball", "compact"), ("coin", "flat")):
        row = next(i for n, i in index.items() if obj in n.lower())
        assert names["table"][row] == shape, obj
    with pytest.raises(ValueError, match="unknown a1 order"):
        fcm.fit(space.dims_m, space.mass_kg, space.volume_m3, np.random.default_rng(0), "alphabetical")


def test_table1_agrees_with_the_named_examples_far_better_read_as_table_order():
    """The evidence for the default: per configuration the a1 values of Table 1, read both ways."""
    table = load_table(shipped_table_path("table1_decision_scheme"))
    per_decision = a1_order.a1_values_per_decision(table)
    assert per_decision[5] == {0: 0, 1: 5, 2: 0}  # coin/pill grasp: a1 = 1 in every row
    assert per_decision[3] == {0: 6, 1: 0, 2: 1}  # golf-ball grasp: a1 = 0 in 6 of 7
    assert per_decision[4][1] == 0  # apple grasp: never a1 = 1 (paper text: "medium")
    table_order = a1_order.A1_ORDERS["table"]
    paper_text = a1_order.A1_ORDERS["paper-text"]
    lead = a1_order.evidence(table, a1_order.LEAD_EXAMPLES)  # golf ball, apple, coin, door handle
    assert lead[0].order == table_order and (lead[0].consistent_rows, lead[0].rows) == (19, 25)
    assert lead[1].consistent_rows < 19  # the table reading is the unique best on these four
    assert a1_order.score(table, paper_text, a1_order.LEAD_EXAMPLES).consistent_rows == 1
    every = {s.order: s.consistent_rows for s in a1_order.evidence(table)}  # + pencil, beer bottle
    assert every[table_order] == 19 and every[paper_text] == 3 and max(every.values()) == 19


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
    # a training pattern gets its own decision first: samples 3;26 (0,1,1,0) -> 3 (golf-ball grasp)
    assert r.classes["a1"] == COMPACT and r.configurations[:2] == (3, 4)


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


def _leaves(tree, path=""):
    """Every leaf of a JSON tree with its path, so two trees compare leaf by leaf."""
    if isinstance(tree, dict):
        return [leaf for key in sorted(tree) for leaf in _leaves(tree[key], f"{path}/{key}")]
    if isinstance(tree, list):
        return [leaf for i, item in enumerate(tree) for leaf in _leaves(item, f"{path}[{i}]")]
    return [(path, tree)]


def test_training_is_deterministic_and_reproduces_the_shipped_model():
    table = load_table(shipped_table_path("table1_decision_scheme"))
    first = model.train(table, seed=0)
    assert model_io.dumps(model.train(table, seed=0)) == model_io.dumps(first)  # same machine: bit for bit
    # BP candidates trained for hundreds of epochs diverge with another numpy build's rounding (the
    # chosen one does not); what the robot uses, and the choice itself, must reproduce
    def used(leaves):
        return [(path, value) for path, value in leaves if not path.startswith("/selection/bp/candidates")]

    trained = used(_leaves(json.loads(model_io.dumps(first))))
    shipped = used(_leaves(json.loads(model_io.DEFAULT_MODEL.read_text())))
    assert [path for path, _ in trained] == [path for path, _ in shipped]
    for (path, got), (_, want) in zip(trained, shipped, strict=True):
        if isinstance(want, float) and not isinstance(got, str):
            # another numpy build rounds the training's sums differently, in the ninth digit
            assert got == pytest.approx(want, rel=1e-6, abs=1e-9), path
        else:
            assert got == want, path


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


def test_shipped_fruit_get_the_centripetal_grasps_first(chooser):
    """docs/strategy.md: fruit are compact; no free space -> rule 3;26 (3, then 4); free space -> 3, 4, 6 tie."""
    groups = fruit_rankings.rankings(chooser)
    assert {g.species for g in groups} == {"apple", "orange", "lemon", "mandarin"}
    for g in groups:
        if g.classes[:3] != (COMPACT, 1, 1):
            assert g.species == "apple" and g.count == 1  # the one apple heavier than the a2 boundary
            continue
        if g.free_space:
            assert g.configurations[:3] == (3, 4, 6) and g.posteriors[0] == pytest.approx(1 / 3, abs=1e-3)
        else:
            assert g.configurations[:2] == (3, 4) and g.posteriors[0] > 0.99
