"""``workcell plan-bench``: the JSON contract, the OMPL log read by the wheel's statistics script, bad input."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import ompl

from workcell.cli import main


def test_plan_bench_json_and_log_load_into_ompl_statistics(tmp_path: Path):
    log, out = tmp_path / "reach.log", tmp_path / "reach.json"
    code = main(["plan-bench", "apple", "--queries", "2", "--planners", "RRTConnect,KPIECE1", "--time-limit", "2",
                 "--seed", "3", "--log", str(log), "--json", str(out)])
    assert code == 0
    doc = json.loads(out.read_text())
    for key in ("queries", "solved", "time_s_median", "time_s_p90", "path_length_median"):
        assert key in doc
    assert doc["queries"] == 2 and set(doc["planners"]) == {"RRTConnect", "KPIECE1"}
    for summary in doc["planners"].values():
        assert summary["verified"] == summary["solved"]  # every returned path passed the 5 mm re-check
    script = Path(ompl.__file__).with_name("ompl_benchmark_statistics.py")
    db = tmp_path / "reach.db"
    done = subprocess.run([sys.executable, str(script), str(log), "-d", str(db)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    with sqlite3.connect(db) as con:
        planners = {row[0] for row in con.execute("SELECT name FROM plannerConfigs")}
        runs = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    assert planners == {"geometric_RRTConnect", "geometric_KPIECE1"}
    assert runs == 4


def test_unknown_planner_is_exit_2_one_line(tmp_path: Path, capsys):
    out = tmp_path / "x.json"
    code = main(["plan-bench", "apple", "--queries", "1", "--planners", "Dijkstra", "--json", str(out)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--planners" in err[0] and "Dijkstra" in err[0]
    assert not out.exists()
