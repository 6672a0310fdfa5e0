"""The bench report: Markdown plus four plots, from a bench document."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tests.helpers.bench import toy_episode
from workcell.bench.report import PLOTS, success_by_species_grade, write_report
from workcell.bench.results_db import DbIdentity, open_results_db
from workcell.bench.runner import RunnerConfig, seed_schedule
from workcell.commands.bench import bench
from workcell.core.errors import InputError


@pytest.fixture(scope="module")
def document():
    identity = DbIdentity(scenario="toy", scenario_digest="0" * 64, workcell_version="test")
    with open_results_db(":memory:", identity) as db:
        return bench("toy", seed_schedule(0, 6), RunnerConfig("process", 1), db, episode_fn=toy_episode)


def test_success_by_species_and_grade_counts_every_fruit(document):
    rates = success_by_species_grade(document["episodes"])
    assert sum(r.fruits for r in rates) == document["summary"]["fruits"]
    assert sum(r.picked for r in rates) == document["summary"]["picked"]
    assert {r.species for r in rates} == {"apple", "orange"}


def test_report_writes_markdown_and_readable_plots(tmp_path, document):
    markdown = write_report(tmp_path / "rep", document)
    text = markdown.read_text()
    for heading in ("## Summary", "## Success by species and grade", "## Cycle time", "## Time per stage",
                    "## Throughput"):
        assert heading in text
    assert "episodes per hour" in text and "realtime factor" in text
    for name in PLOTS.values():
        assert f"]({name})" in text
        image = cv2.imread(str(tmp_path / "rep" / name))
        assert image is not None and image.shape[0] > 200 and image.shape[1] > 300
        assert np.std(image) > 5  # something was drawn, not a blank canvas


def test_report_into_a_file_is_refused(tmp_path, document):
    target = tmp_path / "file.md"
    target.write_text("keep me")
    with pytest.raises(InputError):
        write_report(target, document)
    assert target.read_text() == "keep me"
