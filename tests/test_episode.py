"""Pick-and-place episodes end to end, through the CLI as users run them: real physics, rendering,
perception, strategy and OMPL planning, no mocks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers.cli import REPO, run_cli
from workcell.referee.metrics import without_wall_clock

SMALL = REPO / "tests" / "data" / "apple_small.toml"
CONTRACT_FRUIT_FIELDS = {
    "id", "species", "true_diameter_m", "estimated_diameter_m", "configuration", "attempts", "outcome",
    "grade_true", "grade_assigned", "max_contact_force_n", "max_contact_pressure_pa", "cycle_time_s",
}
OUTCOMES = {"picked", "dropped", "damaged", "missed", "unreachable", "not_detected"}


def _run(tmp_path: Path, scenario: Path | str, seed: int, name: str, *extra: str) -> dict:
    out = tmp_path / f"{name}.json"
    proc = run_cli("run", str(scenario), "--seed", str(seed), "--json", str(out), *extra, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("run"), SMALL, 1, "first")


@pytest.mark.slow
def test_episode_json_contract_and_picks(small_run):
    (episode,) = small_run["episodes"]
    assert {"seed", "sim_time_s", "wall_time_s", "fruits"} <= set(episode)
    summary = small_run["summary"]
    for key in ("fruits", "picked", "success_rate", "cycle_time_s_median", "wall_time_s_per_pick_median",
                "realtime_factor"):
        assert key in summary
    assert summary["fruits"] == len(episode["fruits"]) == 5
    for fruit in episode["fruits"]:
        assert CONTRACT_FRUIT_FIELDS <= set(fruit), fruit
        assert fruit["outcome"] in OUTCOMES
    # the robot works: most fruit end in a bin, sorted by size, without bruising
    assert summary["picked"] >= 4, [(f["id"], f["outcome"], f["failures"]) for f in episode["fruits"]]
    for fruit in episode["fruits"]:
        if fruit["outcome"] == "picked":
            assert fruit["bin_landed"] == fruit["grade_assigned"]
            assert fruit["max_contact_pressure_pa"] < 1.0e5
            assert abs(fruit["estimated_diameter_m"] - fruit["true_diameter_m"]) < 0.003
            assert fruit["cycle_time_s"] < 30.0  # generous: the median is measured in benchmarks


@pytest.mark.slow
def test_same_seed_gives_identical_json_apart_from_wall_clock(small_run, tmp_path):
    again = _run(tmp_path, SMALL, 1, "again")
    assert without_wall_clock(again) == without_wall_clock(small_run)


def _variant(tmp_path: Path, name: str, replacements: dict[str, str]) -> Path:
    text = SMALL.read_text()
    for old, new in replacements.items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_planner_timeouts_are_recorded_and_the_run_goes_on(tmp_path):
    # no straight joint-space shortcut, and a planner that only stops on the clock (PRM: RRTConnect runs on
    # an iteration budget and joins two trees across open space within a millisecond), given 0.1 ms
    scenario = _variant(tmp_path, "no_time", {'name = "RRTConnect"\ntime_limit_s = 1.0':
                                              'name = "PRM"\ntime_limit_s = 0.0001\ntry_direct = false'})
    doc = _run(tmp_path, scenario, 2, "timeouts")
    fruits = doc["episodes"][0]["fruits"]
    assert len(fruits) == 5
    assert all(f["outcome"] in OUTCOMES for f in fruits)
    assert doc["summary"]["picked"] < 5  # a planner that never has time cannot pick everything
    assert any("plan:" in failure for f in fruits for failure in f["failures"])


@pytest.mark.slow
def test_fruit_out_of_reach_is_unreachable_not_an_exception(tmp_path):
    # the platform parked 1.5 m back from its working section: nothing is within the arm's reach
    scenario = _variant(tmp_path, "far", {"[platform]\nposition_m = [0.0, 0.0, 0.0]":
                                          "[platform]\nposition_m = [-1.5, 0.0, 0.0]"})
    doc = _run(tmp_path, scenario, 2, "far")
    fruits = doc["episodes"][0]["fruits"]
    assert fruits and all(f["outcome"] in ("unreachable", "not_detected", "missed") for f in fruits)
    assert sum(f["outcome"] == "unreachable" for f in fruits) >= 3


def test_outcomes_and_stages_serialise_as_the_contract_strings():
    """``Outcome`` and ``Stage`` are ``StrEnum``: the JSON carries the plain strings the JSON contract names, as
    values and as keys; ``released`` is transient and never counted in a summary."""
    from workcell.core.outcomes import Outcome, Stage
    from workcell.core.output import dumps
    from workcell.core.records import FruitRecord
    from workcell.referee.metrics import OUTCOMES as SUMMARY_OUTCOMES
    from workcell.referee.metrics import summarize

    assert set(SUMMARY_OUTCOMES) == OUTCOMES and Outcome.RELEASED not in SUMMARY_OUTCOMES
    assert json.dumps([Outcome.PICKED, Stage.REACH]) == '["picked", "reach"]'
    record = FruitRecord(id="f1", species="apple", true_diameter_m=0.07, outcome=Outcome.PICKED,
                         stage_sim_time_s={Stage.REACH: 1.5})
    text = dumps(record.to_json())
    assert '"outcome": "picked"' in text and '"reach": 1.5' in text
    episode = {"sim_time_s": 1.0, "wall_time_s": 1.0, "fruits": [json.loads(text)]}
    assert set(summarize([episode])["outcomes"]) == OUTCOMES


def test_the_robot_side_reads_truth_only_through_the_privileged_seam():
    """skills/ and episode/ reach the simulated fruit, bodies and contacts only through the labelled seam
    (workcell/skills/privileged.py, to be replaced by issue 18's sensed world model) and the referee;
    planning_world.py is the copy of the scene that seam hands out."""
    import re

    truth = re.compile(r"scene\.(fruits|fruit_body_at|fruit_of_body|fruit_near|fruit_body_ids|clip|obstacle_body_ids)\b"
                       r"|getContactPoints|detach_method|from_scene\(")
    offenders = [f"{path.name}:{n}: {line.strip()}"
                 for room in ("skills", "episode") for path in sorted((REPO / "workcell" / room).glob("*.py"))
                 if path.name not in ("privileged.py", "planning_world.py")
                 for n, line in enumerate(path.read_text().splitlines(), 1) if truth.search(line)]
    assert not offenders, offenders


def test_missing_scenario_file_is_one_line_exit_2(tmp_path):
    out = tmp_path / "never.json"
    proc = run_cli("run", str(tmp_path / "nope.toml"), "--json", str(out))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "nope.toml" in proc.stderr
    assert not out.exists()


@pytest.mark.slow
def test_gui_without_display_says_so_and_runs_headless(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    scenario = _variant(tmp_path, "one", {"fruit_count = 5 ": "fruit_count = 1 "})
    out = tmp_path / "gui.json"
    proc = run_cli("run", str(scenario), "--gui", "--json", str(out), timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "no display" in proc.stderr
    assert json.loads(out.read_text())["summary"]["fruits"] == 1


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["apple", "citrus"])
def test_ci_episode_of_each_shipped_scenario(scenario, tmp_path):
    """A whole headless episode per shipped scenario (the issue asks for <= 3 min on 2 cores; the
    timeout here is generous, the measured time is in the closing notes and benchmarks)."""
    doc = _run(tmp_path, scenario, 0, scenario)
    summary = doc["summary"]
    assert summary["fruits"] >= 20
    assert summary["success_rate_reachable"] >= 0.75, summary
    assert summary["damage_rate"] <= 0.1, summary


def test_the_wrist_sweep_finds_fruit_the_platform_cameras_missed(tmp_path):
    """With the platform camera turned away from the canopy the survey sees nothing: the wrist camera's
    views from the aisle (looking across) find the fruit, each a real one and each once."""
    import numpy as np

    from tests.helpers.bench import purpose_built_scenario
    from workcell.core.records import MATCH_RADIUS_M
    from workcell.core.scenario import load_scenario
    from workcell.episode import Episode
    from workcell.episode.lifecycle import SWEEP_CONFIGURATION

    scenario = load_scenario(purpose_built_scenario("apple", tmp_path, fruit=4, blind_platform=True))
    with Episode(scenario, 0) as episode:
        episode.reset()
        assert episode.survey() == []
        start_q = episode.robot.arm_q().copy()
        added = episode.sweep()
        found = episode.worklist.percepts
        assert added == len(found) >= 2  # of 4 fruit, nothing hiding them but wood and each other
        assert np.max(np.abs(episode.robot.arm_q() - start_q)) > 0.1  # the arm went to the views
        assert episode.hand.configuration == SWEEP_CONFIGURATION  # the fingers splayed out of the views
        centres = [np.asarray(q.measurement.centre_world_m) for q in found]
        for c in centres:  # scoring only: each percept is a true fruit
            assert min(float(np.linalg.norm(f.position_m() - c)) for f in episode.scene.fruits) < 0.015
        assert all(np.linalg.norm(a - b) > MATCH_RADIUS_M for i, a in enumerate(centres) for b in centres[:i])


def test_the_close_look_at_the_pre_grasp_pose_sees_the_whole_target(tmp_path):
    """At the pre-grasp pose of each fruit of a leafless scene the wrist camera (tilted toward the grasp
    axis) sees the target whole, not cut by the image border, and sizes it within half a millimetre (the
    truth is for scoring only)."""
    from tests.helpers.bench import purpose_built_scenario
    from workcell.core.scenario import load_scenario
    from workcell.episode import Episode

    measured = reached = 0
    with Episode(load_scenario(purpose_built_scenario("apple", tmp_path, fruit=3)), 0) as episode:
        episode.reset()
        while (target := episode.next_target()) is not None and reached < 3:
            reached += 1
            closer = episode.look_closer(target.centre_m)  # a whole view of the target, or None
            fruit = episode.referee.fruit_of(target)  # the referee's truth, for the check only
            if fruit is not None and closer is not None:
                assert abs(closer.measurement.diameter_m - fruit.true_diameter_m) < 5e-4
                measured += 1
    assert reached >= 2 and measured >= reached - 1
