"""Write OMPL's benchmark log format, the text ``ompl_benchmark_statistics.py`` turns into SQLite.

OMPL's own ``ompl.tools.Benchmark`` runs one fixed problem many times; a reach benchmark runs many
different problems (one per fruit query), so the runs are recorded here in the same format: one
experiment, one block per planner, one line per query. The layout follows OMPL's
``Benchmark::saveResultsToStream`` (version line, experiment header, setup and CPU blocks, seed, limits,
enums, then per planner its common properties, per-run property names with SQL types, and the runs
as ``value; `` lines ended by a ``.``).
"""

from __future__ import annotations

import datetime as _dt
import io
import os
import platform
import socket
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

STATUS_ENUM = ("Unknown status", "Invalid start", "Invalid goal", "Unrecognized goal type", "Timeout",
               "Approximate solution", "Exact solution", "Crash", "Abort", "Infeasible")
"""OMPL's ``PlannerStatus`` names in enum order (the ``status`` column holds the index)."""

RUN_PROPERTIES: tuple[tuple[str, str], ...] = (
    ("time", "REAL"),
    ("simplification time", "REAL"),
    ("solved", "BOOLEAN"),
    ("status", "ENUM"),
    ("solution length", "REAL"),
    ("simplified solution length", "REAL"),
    ("solution segments", "INTEGER"),
    ("valid segment fraction", "REAL"),
    ("collision checks", "INTEGER"),
    ("verified", "BOOLEAN"),
    ("verify checks", "INTEGER"),
    ("query", "INTEGER"),
)
"""Per-run columns. ``time`` is the solve time without simplification (OMPL's convention, so
``computeViews`` adds ``simplification time`` for the total)."""


@dataclass
class PlannerRuns:
    """One planner's runs: ``runs[i]`` maps every :data:`RUN_PROPERTIES` name to its value."""

    name: str
    settings: Mapping[str, str] = field(default_factory=dict)
    runs: list[Mapping[str, float | int | bool | None]] = field(default_factory=list)


def _value(v: float | int | bool | None) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float) and v != v:  # NaN: "not available"
        return ""
    return repr(v) if isinstance(v, float) else str(v)


def _cpu_info() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return f"{line.split(':', 1)[1].strip()} x {os.cpu_count()}"
    except OSError:
        pass
    return f"{platform.processor() or platform.machine()} x {os.cpu_count()}"


def format_log(
    experiment: str,
    planners: Sequence[PlannerRuns],
    *,
    seed: int,
    time_limit_s: float,
    total_time_s: float,
    setup: str,
    ompl_version: str,
    start_time: _dt.datetime | None = None,
) -> str:
    """The benchmark log as text (see :func:`write_log`)."""
    start_time = start_time or _dt.datetime.now()
    out = io.StringIO()
    w = out.write
    w(f"OMPL version {ompl_version}\n")
    w(f"Experiment {experiment.replace(chr(10), ' ')}\n")
    w("0 experiment properties\n")
    w(f"Running on {socket.gethostname() or 'localhost'}\n")
    w(f"Starting at {start_time:%Y-%m-%d %H:%M:%S}\n")
    w("<<<|\n" + setup.rstrip("\n") + "\n|>>>\n")
    w("<<<|\n" + _cpu_info() + "\n|>>>\n")
    w(f"{max(1, int(seed))} is the random seed\n")
    w(f"{time_limit_s!r} seconds per run\n")
    w("4096.0 MB per run\n")
    w(f"{max((len(p.runs) for p in planners), default=0)} runs per planner\n")
    w(f"{total_time_s!r} seconds spent to collect the data\n")
    w("1 enum type\n")
    w("status|" + "|".join(STATUS_ENUM) + "\n")
    w(f"{len(planners)} planners\n")
    for planner in planners:
        w(f"geometric_{planner.name}\n")
        w(f"{len(planner.settings)} common properties\n")
        for key, value in planner.settings.items():
            w(f"{key} = {value}\n")
        w(f"{len(RUN_PROPERTIES)} properties for each run\n")
        for name, sql_type in RUN_PROPERTIES:
            w(f"{name} {sql_type}\n")
        w(f"{len(planner.runs)} runs\n")
        for run in planner.runs:
            w("".join(f"{_value(run.get(name))}; " for name, _ in RUN_PROPERTIES) + "\n")
        w(".\n")
    return out.getvalue()


def write_log(path: str | os.PathLike, experiment: str, planners: Sequence[PlannerRuns], **kwargs) -> None:
    """Write the benchmark log atomically to ``path`` (keyword arguments as for :func:`format_log`)."""
    text = format_log(experiment, planners, **kwargs)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def status_index(status_text: str) -> int:
    """OMPL's enum index for a status string ('Exact solution' -> 6); our 'Direct motion valid' counts as exact."""
    if status_text == "Direct motion valid":
        return STATUS_ENUM.index("Exact solution")
    try:
        return STATUS_ENUM.index(status_text)
    except ValueError:
        return 0
