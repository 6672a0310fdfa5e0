"""Inputs a user edits by hand: the files a scenario names and the ranges that keep a run finite."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from scenarios import shipped_path
from strategy import model_io
from workcell.core.errors import InputError
from workcell.core.scenario import load_scenario


def _scenario_with(tmp_path: Path, section: str, line: str) -> Path:
    """The shipped apple scenario in ``tmp_path/orchard/`` with ``line`` (``key = value``) in ``[section]``:
    in place of the key's own line where the section sets it (TOML refuses a key twice), else at its top."""
    lines = shipped_path("apple").read_text(encoding="utf-8").splitlines()
    start = lines.index(f"[{section}]")
    key = line.split(" = ")[0]
    for i in range(start + 1, len(lines)):
        if lines[i].startswith("["):
            lines.insert(start + 1, line)
            break
        if lines[i].split("=")[0].strip() == key:
            lines[i] = line
            break
    path = tmp_path / "orchard" / "my_apple.toml"
    path.parent.mkdir()
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _one_line(proc) -> str:
    lines = [ln for ln in proc.stderr.strip().splitlines() if not ln.startswith("pybullet build time")]
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def test_a_missing_model_is_one_line_naming_the_scenario_and_field(cli, tmp_path):
    scenario = _scenario_with(tmp_path, "strategy", 'model = "no_such_model.json"')
    out = tmp_path / "run.json"
    line = _one_line(cli("run", str(scenario), "--json", str(out), timeout=120))
    assert str(scenario) in line and "strategy.model" in line and "no such file" in line
    assert not out.exists()


def test_the_model_path_is_relative_to_the_scenario_file(tmp_path, monkeypatch):
    scenario = _scenario_with(tmp_path, "strategy", 'model = "my_model.json"')
    shutil.copy(model_io.DEFAULT_MODEL, scenario.parent / "my_model.json")
    monkeypatch.chdir(tmp_path)  # not the scenario's folder
    loaded = load_scenario(scenario)
    assert loaded.strategy_model_path() == scenario.parent / "my_model.json"
    from workcell.episode import Episode

    assert Episode(loaded, 0).chooser is not None  # the episode loads that file, not ./my_model.json


@pytest.mark.parametrize(("content", "problem"), [
    ("{ not json", "corrupt JSON"),
    (json.dumps({"format": "fruit-workcell/grasp-strategy-model", "format_version": 99}), "format_version"),
    (json.dumps({"format": "someone-else"}), "format"),
])
def test_a_corrupt_or_wrong_version_model_beside_the_scenario_is_refused(cli, tmp_path, content, problem):
    scenario = _scenario_with(tmp_path, "strategy", 'model = "my_model.json"')
    (scenario.parent / "my_model.json").write_text(content, encoding="utf-8")
    with pytest.raises(InputError, match="strategy.model") as info:
        load_scenario(scenario)
    assert str(scenario) in str(info.value) and problem in str(info.value)
    out = tmp_path / "run.json"
    line = _one_line(cli("run", str(scenario), "--json", str(out), timeout=120))
    assert "strategy.model" in line and not out.exists()


@pytest.mark.parametrize(("section", "line", "field", "allowed"), [
    ("physics", "time_step_s = 1e-9", "physics.time_step_s", ">= 0.00025"),
    ("planner", "validity_resolution_m = 1e-9", "planner.validity_resolution_m", ">= 0.001"),
    ("planner", "max_joint_velocity_scale = 1e-9", "planner.max_joint_velocity_scale", ">= 0.05"),
    ("episode", "max_duration_s = 1e9", "episode.max_duration_s", "<= 3600"),
])
def test_values_that_would_never_finish_are_refused_with_the_allowed_range(tmp_path, section, line, field, allowed):
    with pytest.raises(InputError) as info:
        load_scenario(_scenario_with(tmp_path, section, line))
    text = str(info.value)
    assert field in text and allowed in text.split("(allowed")[1].split(")")[0] and "): " in text, text


def test_a_truncated_normal_with_no_mass_inside_its_range_is_refused(tmp_path):
    """Draws are by rejection: a range in the far tail would draw for ever."""
    text = shipped_path("apple").read_text(encoding="utf-8")
    import re

    bad, n = re.subn(r"diameter_m = \{ kind = \"normal\", mean = ([0-9.]+), std = [0-9.]+",
                     r'diameter_m = { kind = "normal", mean = \1, std = 1000.0', text, count=1)
    assert n == 1
    path = tmp_path / "s.toml"
    path.write_text(bad, encoding="utf-8")
    with pytest.raises(InputError, match=r"diameter_m\.std: .*mass"):
        load_scenario(path)


def test_docs_list_every_bounded_field_with_its_range_and_reason():
    from workcell.core.scenario import bounded_fields

    docs = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text(encoding="utf-8")
    missing = [name for name, allowed, why in bounded_fields() if f"| `{name}` | {allowed} | {why} |" not in docs]
    assert missing == []
