"""``workcell bench`` as a user runs it: real episodes, a SIGKILL midway, bad input.

The kill test is the promise of the results database: a bench killed at any moment and started
again with the same arguments finishes the missing seeds, losing none and repeating none.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from tests.helpers.bench import small_scenario
from tests.helpers.cli import REPO, run_cli
from workcell.core.errors import InputError

EPISODES = 3


def _bench_cmd(scenario, db, json_path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "workcell.cli", "bench", str(scenario), "--episodes", str(EPISODES),
            "--workers", "2", "--db", str(db), "--json", str(json_path), *extra]


def _rows(db) -> list[tuple[int, int]]:
    if not db.exists():
        return []
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as conn:
            return conn.execute("SELECT seed, run_id FROM episodes ORDER BY seed").fetchall()
    except sqlite3.OperationalError:  # tables not created yet
        return []


@pytest.mark.slow
def test_sigkill_midway_then_restart_finishes_every_seed_exactly_once(tmp_path):
    scenario = small_scenario("apple", tmp_path)
    db, out = tmp_path / "apple.sqlite", tmp_path / "bench.json"
    env = dict(os.environ, CI="1")
    proc = subprocess.Popen(_bench_cmd(scenario, db, out), cwd=REPO, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 600
    try:
        while not _rows(db):
            assert proc.poll() is None, f"bench ended before any episode was stored: {proc.stderr.read()}"
            assert time.monotonic() < deadline, "no episode stored within 10 minutes"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the bench and its workers, mid-episode
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    before = _rows(db)
    assert 1 <= len(before) < EPISODES, "the kill must come midway"
    assert not out.exists(), "a killed bench must not leave a JSON behind"

    done = subprocess.run(_bench_cmd(scenario, db, out), cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=900, check=False)
    assert done.returncode == 0, done.stderr
    after = _rows(db)
    assert [seed for seed, _ in after] == list(range(EPISODES))  # every seed, each once
    assert dict(after)[before[0][0]] == before[0][1]
    assert {seed: run for seed, run in after if seed in dict(before)} == dict(before)  # nothing rerun
    with sqlite3.connect(db) as conn:
        runs = conn.execute("SELECT run_id, episodes FROM runs ORDER BY run_id").fetchall()
    assert runs == [(1, len(before)), (2, EPISODES - len(before))]  # the restart ran only what was missing
    document = json.loads(out.read_text())
    assert [e["seed"] for e in document["episodes"]] == list(range(EPISODES))
    assert document["episodes_resumed"] == len(before)
    # the restart starts no more workers than it has seeds to run: 2, or 1 when the kill came after 2 of 3
    assert document["workers"] == min(2, EPISODES - len(before)) and document["backend"] == "process"
    assert document["episodes_per_hour"] > 0
    for key in ("fruits", "picked", "success_rate", "cycle_time_s_median", "wall_time_s_per_pick_median",
                "realtime_factor"):
        assert key in document["summary"]


def _one_line_exit_2(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def test_bench_refuses_a_corrupt_or_foreign_database_untouched(tmp_path):
    notes = tmp_path / "notes.sqlite"
    notes.write_bytes(b"not a database at all\n" * 10)
    line = _one_line_exit_2(run_cli("bench", "apple", "--db", str(notes)))
    assert str(notes) in line
    assert notes.read_bytes() == b"not a database at all\n" * 10


def test_bench_refuses_a_database_of_another_scenario(tmp_path):
    from workcell.bench.results_db import open_results_db
    from workcell.commands.bench import scenario_identity

    db = tmp_path / "citrus.sqlite"
    open_results_db(db, scenario_identity("citrus")).close()
    before = db.read_bytes()
    line = _one_line_exit_2(run_cli("bench", "apple", "--db", str(db), "--json", str(tmp_path / "x.json")))
    assert "scenario" in line and str(db) in line
    assert db.read_bytes() == before
    assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize(
    "args",
    [
        ("bench", "no-such-scenario"),
        ("bench", "apple", "--workers", "0"),
        ("bench", "apple", "--backend", "threads"),
        ("bench", "apple", "--scheduler", "tcp://127.0.0.1:1"),
    ],
    ids=["unknown scenario", "zero workers", "unknown backend", "scheduler without dask"],
)
def test_bench_bad_arguments_are_one_line_exit_2(args):
    _one_line_exit_2(run_cli(*args))


def test_a_second_open_of_a_database_in_use_is_refused_and_freed_on_close(tmp_path):
    from workcell.bench.results_db import open_results_db
    from workcell.commands.bench import scenario_identity

    path = tmp_path / "apple.sqlite"
    identity = scenario_identity("apple")
    first = open_results_db(path, identity)
    with pytest.raises(InputError, match=r"in use by another bench \(pid \d+\)"):
        open_results_db(path, identity)
    first.close()
    open_results_db(path, identity).close()  # the lock went with the first bench


@pytest.mark.slow
def test_two_benches_started_together_on_one_database_run_no_seed_twice(tmp_path):
    """Real processes: one bench runs, the other exits 2 at once saying the file is in use; a bench after
    them finds every seed stored once and runs nothing."""
    scenario = small_scenario("apple", tmp_path)
    db = tmp_path / "shared.sqlite"
    env = dict(os.environ, CI="1")
    cmd = [sys.executable, "-m", "workcell.cli", "bench", str(scenario), "--episodes", "2", "--workers", "1",
           "--db", str(db)]
    procs = [subprocess.Popen([*cmd, "--json", str(tmp_path / f"b{k}.json")], cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for k in range(2)]
    results = [(proc.wait(timeout=900), proc.stderr.read()) for proc in procs]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    loser = next(err for code, err in results if code == 2)
    lines = loser.strip().splitlines()
    assert len(lines) == 1 and "in use by another bench" in lines[0] and str(db) in lines[0], loser
    winner = next(err for code, err in results if code == 0)  # its workers' native banners stay quiet too
    assert not [ln for ln in winner.splitlines() if ln.startswith(("pybullet build time", "EGL", "ven = "))], winner
    assert [seed for seed, _ in _rows(db)] == [0, 1]
    again = run_cli("bench", str(scenario), "--episodes", "2", "--workers", "1", "--db", str(db),
                    "--json", str(tmp_path / "again.json"))
    assert again.returncode == 0, again.stderr
    doc = json.loads((tmp_path / "again.json").read_text())
    assert doc["episodes_run"] == 0 and doc["episodes_resumed"] == 2
