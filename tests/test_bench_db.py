"""The results database: one row per seed, resumable, and it refuses files that are not its own."""

from __future__ import annotations

import sqlite3

import pytest

from workcell.bench.results_db import DbIdentity, open_results_db
from workcell.core.errors import InputError

IDENTITY = DbIdentity(scenario="apple", scenario_digest="a" * 64, workcell_version="0.1.0")


def _episode(seed: int) -> dict:
    return {"seed": seed, "sim_time_s": 1.5, "wall_time_s": 0.1, "fruits": [], "stage_wall_time_s": {}}


def test_episodes_survive_reopen_and_missing_seeds_are_the_rest(tmp_path):
    path = tmp_path / "r.sqlite"
    with open_results_db(path, IDENTITY) as db:
        db.start_run("process", 2)
        for seed in (3, 1):
            db.add_episode(_episode(seed))
    with open_results_db(path, IDENTITY) as db:
        assert db.done_seeds() == {1, 3}
        assert db.missing_seeds(range(5)) == [0, 2, 4]
        assert [e["seed"] for e in db.episodes()] == [1, 3]
        assert [e["seed"] for e in db.episodes([3, 4])] == [3]
        (run,) = db.runs()
        assert (run.backend, run.workers, run.episodes) == ("process", 2, 2)
        assert run.elapsed_s >= 0.0


def test_episodes_stored_before_the_wall_time_rename_read_in_todays_names(tmp_path):
    path = tmp_path / "r.sqlite"
    old = {"seed": 1, "sim_time_s": 1.5, "wall_time_s": 0.1, "fruits": [], "stage_time_s": {"planning": 0.05}}
    with open_results_db(path, IDENTITY) as db:
        db.start_run("process", 1)
        db.add_episode(old)  # as a database written before the rename holds it
    with open_results_db(path, IDENTITY) as db:
        (episode,) = db.episodes()
    assert episode["stage_wall_time_s"] == {"planning": 0.05} and "stage_time_s" not in episode


def test_a_seed_is_never_stored_twice(tmp_path):
    with open_results_db(tmp_path / "r.sqlite", IDENTITY) as db:
        db.start_run("process", 1)
        db.add_episode(_episode(7))
        with pytest.raises(sqlite3.IntegrityError):
            db.add_episode(_episode(7))
        # the failed transaction rolled back whole: the run's counter did not move either
        assert db.runs()[0].episodes == 1
        assert len(db.episodes()) == 1


def test_in_memory_database_without_a_path():
    with open_results_db(":memory:", IDENTITY) as db:
        db.start_run("process", 1)
        db.add_episode(_episode(0))
        assert db.done_seeds() == {0}


@pytest.mark.parametrize(
    ("field", "other"),
    [
        ("scenario", DbIdentity("citrus", IDENTITY.scenario_digest, IDENTITY.workcell_version)),
        ("scenario_digest", DbIdentity("apple", "b" * 64, IDENTITY.workcell_version)),
        ("workcell_version", DbIdentity("apple", IDENTITY.scenario_digest, "9.9.9")),
    ],
)
def test_database_of_another_scenario_or_version_is_refused_untouched(tmp_path, field, other):
    path = tmp_path / "r.sqlite"
    with open_results_db(path, IDENTITY) as db:
        db.start_run("process", 1)
        db.add_episode(_episode(0))
    before = path.read_bytes()
    with pytest.raises(InputError) as info:
        open_results_db(path, other)
    assert info.value.field == field
    assert str(path) in str(info.value)
    assert path.read_bytes() == before


def _refused_untouched(path, content: bytes) -> InputError:
    path.write_bytes(content)
    with pytest.raises(InputError) as info:
        open_results_db(path, IDENTITY)
    assert path.read_bytes() == content
    return info.value


def test_a_file_that_is_not_sqlite_is_refused_untouched(tmp_path):
    error = _refused_untouched(tmp_path / "notes.txt", b"my precious notes\n" * 100)
    assert "not a SQLite" in str(error)


def test_a_corrupt_database_is_refused_untouched(tmp_path):
    good = tmp_path / "good.sqlite"
    with open_results_db(good, IDENTITY) as db:
        db.start_run("process", 1)
        for seed in range(50):
            db.add_episode(_episode(seed))
    data = bytearray(good.read_bytes())
    data[200:4096] = b"\xff" * (4096 - 200)  # wreck the rest of page 1 (the schema's b-tree)
    error = _refused_untouched(tmp_path / "bad.sqlite", bytes(data))
    assert "corrupt" in str(error)


def test_another_programs_sqlite_file_is_refused_untouched(tmp_path):
    path = tmp_path / "other.sqlite"
    other = sqlite3.connect(path)
    other.execute("CREATE TABLE birds (name TEXT)")
    other.execute("INSERT INTO birds VALUES ('robin')")
    other.commit()
    other.close()
    error = _refused_untouched(path, path.read_bytes())
    assert "not a workcell results database" in str(error)


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(InputError):
        open_results_db(tmp_path, IDENTITY)
