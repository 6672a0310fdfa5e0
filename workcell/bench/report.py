"""A bench report: Markdown with plots, for a person deciding whether the workcell is good enough.

``write_report(directory, bench)`` reads the bench document (the JSON ``workcell bench`` writes) and
leaves in ``directory``: ``report.md`` and four PNG plots (success by species and grade, cycle-time
histogram, time per stage, throughput). Plots use matplotlib's object API on an Agg canvas, not
pyplot, so no global figure state leaks between reports. Every file is written atomically, the
Markdown last, so a report that exists is complete.
"""

from __future__ import annotations

import io
import logging
import math
import statistics
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workcell.core.errors import InputError
from workcell.core.outcomes import Outcome
from workcell.core.output import atomic_write_bytes

log = logging.getLogger(__name__)

REALTIME_FACTOR_GOAL = 20.0  # issue 8: at least 20x real time per core
STAGES = ("perception", "strategy", "planning", "execution")
PLOTS = {
    "success": "success_by_species_grade.png",
    "cycle": "cycle_time_histogram.png",
    "stages": "time_per_stage.png",
    "throughput": "throughput.png",
}


@dataclass(frozen=True)
class GroupRate:
    """Success of one (species, true grade) group of fruit."""

    species: str
    grade: str
    fruits: int
    picked: int
    right_bin: int

    @property
    def picked_rate(self) -> float:
        return self.picked / self.fruits if self.fruits else 0.0

    @property
    def right_bin_rate(self) -> float:
        return self.right_bin / self.fruits if self.fruits else 0.0


def success_by_species_grade(episodes: Sequence[Mapping[str, Any]]) -> list[GroupRate]:
    """Per (species, true grade): fruits, picked, and picked into the bin of the right grade."""
    counts: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0, 0])
    diameters_m: dict[tuple[str, str], list[float]] = defaultdict(list)
    for episode in episodes:
        for fruit in episode["fruits"]:
            key = (str(fruit["species"]), str(fruit.get("grade_true")))
            diameters_m[key].append(float(fruit.get("true_diameter_m") or 0.0))
            row = counts[key]
            row[0] += 1
            if fruit["outcome"] == Outcome.PICKED:
                row[1] += 1
                if fruit.get("grade_assigned") == fruit.get("grade_true"):
                    row[2] += 1
    # grades in size order within each species (their labels need not sort: "216-163" < "100-48")
    order = sorted(counts, key=lambda k: (k[0], statistics.fmean(diameters_m[k])))
    return [GroupRate(s, g, *counts[(s, g)]) for s, g in order]


def stage_seconds(episodes: Sequence[Mapping[str, Any]]) -> dict[str, list[float]]:
    """Wall seconds per episode in each stage, plus ``other`` (scene building, bookkeeping): the rest
    of the episode's wall time. Episodes that do not report a stage count it as 0."""
    out: dict[str, list[float]] = {stage: [] for stage in (*STAGES, "other")}
    for e in episodes:
        times = e.get("stage_wall_time_s") or {}
        staged = [float(times.get(stage) or 0.0) for stage in STAGES]
        for stage, seconds in zip(STAGES, staged, strict=True):
            out[stage].append(seconds)
        out["other"].append(max(0.0, float(e.get("wall_time_s") or 0.0) - sum(staged)))
    return out


def _figure(width_in: float = 6.4, height_in: float = 3.6):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width_in, height_in), dpi=110, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _save(figure, path: Path) -> None:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    atomic_write_bytes(path, buffer.getvalue())


def _plot_success(rates: Sequence[GroupRate], path: Path) -> None:
    figure = _figure()
    ax = figure.add_subplot()
    labels = [f"{r.species}\n{r.grade}" for r in rates]
    x = range(len(rates))
    ax.bar([i - 0.2 for i in x], [100 * r.picked_rate for r in rates], width=0.4, label="picked")
    ax.bar([i + 0.2 for i in x], [100 * r.right_bin_rate for r in rates], width=0.4, label="picked, right bin")
    for i, r in enumerate(rates):
        ax.text(i, 102, f"n={r.fruits}", ha="center", fontsize=8)
    ax.set_xticks(list(x), labels, fontsize=8)
    ax.set_ylim(0, 112)
    ax.set_ylabel("fruit (%)")
    ax.set_title("Success by species and true size grade")
    ax.legend(loc="lower right", fontsize=8)
    _save(figure, path)


def _plot_cycle(cycle_s: Sequence[float], path: Path) -> None:
    figure = _figure()
    ax = figure.add_subplot()
    if cycle_s:
        ax.hist(cycle_s, bins=min(30, max(5, len(cycle_s) // 3)), color="tab:green", edgecolor="white")
        median = statistics.median(cycle_s)
        ax.axvline(median, color="black", linestyle="--", label=f"median {median:.2f} s")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no fruit picked", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("simulated cycle time per picked fruit (s)")
    ax.set_ylabel("fruit")
    ax.set_title("Cycle time")
    _save(figure, path)


def _plot_stages(stages: Mapping[str, Sequence[float]], path: Path) -> None:
    figure = _figure()
    ax = figure.add_subplot()
    names = list(stages)
    means = [statistics.fmean(stages[s]) if stages[s] else 0.0 for s in names]
    ax.barh(names, means, color=["tab:blue", "tab:orange", "tab:purple", "tab:gray", "tab:olive"][: len(names)])
    for i, m in enumerate(means):
        ax.text(m, i, f" {m:.2f} s", va="center", fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("wall time per episode, mean (s)")
    ax.set_title("Time per stage")
    _save(figure, path)


def _plot_throughput(runs: Sequence[Mapping[str, Any]], rtf: Sequence[float], path: Path) -> None:
    figure = _figure(7.5, 3.2)
    left, right = figure.subplots(1, 2)
    labels = [f"run {r['run_id']}\n{r['backend']}×{r['workers']}" for r in runs]
    left.bar(range(len(runs)), [float(r["episodes_per_hour"] or 0.0) for r in runs], color="tab:blue")
    left.set_xticks(range(len(runs)), labels, fontsize=8)
    left.set_ylabel("episodes per hour")
    left.set_title("Throughput per bench run")
    if rtf:
        right.hist(rtf, bins=min(20, max(5, len(rtf) // 2)), color="tab:orange", edgecolor="white")
        right.axvline(REALTIME_FACTOR_GOAL, color="black", linestyle="--", label=f"goal {REALTIME_FACTOR_GOAL:g}×")
        right.legend(fontsize=8)
    right.set_xlabel("realtime factor per episode (sim s / wall s)")
    right.set_ylabel("episodes")
    right.set_title("Realtime factor (one core)")
    _save(figure, path)


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.1f} %"


def _num(value: float | None, digits: int = 2, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{digits}f}{unit}"


def render_markdown(bench: Mapping[str, Any]) -> str:
    """The report's Markdown text for a bench document (plots referenced by their file names)."""
    episodes = bench["episodes"]
    summary = bench["summary"]
    rates = success_by_species_grade(episodes)
    stages = stage_seconds(episodes)
    outcomes = summary.get("outcomes", {})
    lines = [
        f"# Bench report: {bench.get('scenario', '?')}",
        "",
        f"{len(episodes)} episodes (seeds {bench.get('seeds', '?')}), backend `{bench.get('backend')}` with "
        f"{bench.get('workers')} workers, workcell {bench.get('workcell_version', '?')}.",
        "",
        "## Summary",
        "",
        "| measure | value |",
        "|---|---|",
        f"| fruits | {summary['fruits']} |",
        f"| picked | {summary['picked']} ({_pct(summary.get('success_rate'))} of all fruit) |",
        f"| picked, of reachable fruit | {_pct(summary.get('success_rate_reachable'))} |",
        f"| picked into the right grade's bin, of reachable | {_pct(summary.get('right_bin_rate_reachable'))} |",
        f"| damaged | {_pct(summary.get('damage_rate'))} |",
        f"| unreachable | {_pct(summary.get('unreachable_rate'))} |",
        f"| median simulated cycle time per picked fruit | {_num(summary.get('cycle_time_s_median'), 2, ' s')} |",
        f"| median wall time per pick | {_num(summary.get('wall_time_s_per_pick_median'), 2, ' s')} |",
        f"| episodes per hour (this bench) | {_num(bench.get('episodes_per_hour'), 1)} |",
        f"| realtime factor (simulated / wall time, per core) | {_num(summary.get('realtime_factor'), 1, '×')} |",
        "",
        "Outcomes: " + ", ".join(f"{name} {count}" for name, count in outcomes.items()) + ".",
        "",
        "## Success by species and grade",
        "",
        f"![success]({PLOTS['success']})",
        "",
        "| species | true grade | fruits | picked | right bin |",
        "|---|---|---|---|---|",
        *(
            f"| {r.species} | {r.grade} | {r.fruits} | {_pct(r.picked_rate)} | {_pct(r.right_bin_rate)} |"
            for r in rates
        ),
        "",
        "## Cycle time",
        "",
        f"![cycle time]({PLOTS['cycle']})",
        "",
        "## Time per stage",
        "",
        "Wall time each stage took, per episode. Execution includes the physics steps of the motions; "
        "`other` is the rest of the episode's wall time (building the scene, bookkeeping).",
        "",
        f"![stages]({PLOTS['stages']})",
        "",
        "| stage | mean per episode | share |",
        "|---|---|---|",
    ]
    total = sum(statistics.fmean(v) for v in stages.values() if v) or 1.0
    for stage in stages:
        mean = statistics.fmean(stages[stage]) if stages[stage] else 0.0
        lines.append(f"| {stage} | {mean:.3f} s | {100 * mean / total:.0f} % |")
    lines += [
        "",
        "## Throughput",
        "",
        "Episodes per hour count each bench invocation's committed episodes over its wall time from start "
        "to its last commit (a resumed run counts only what it ran). The realtime factor is simulated "
        "time over the episode's own wall time in one worker, i.e. per core.",
        "",
        f"![throughput]({PLOTS['throughput']})",
        "",
        "| run | backend | workers | episodes | wall time | episodes per hour |",
        "|---|---|---|---|---|---|",
        *(
            f"| {r['run_id']} | {r['backend']} | {r['workers']} | {r['episodes']} | {r['elapsed_s']:.1f} s "
            f"| {_num(r['episodes_per_hour'], 1)} |"
            for r in bench.get("runs", [])
        ),
        "",
    ]
    if bench.get("failures"):
        lines += ["## Failures", "", *(f"- seed {f['seed']}: {f['error'].splitlines()[-1]}" for f in bench["failures"]), ""]
    return "\n".join(lines)


def write_report(directory: str | Path, bench: Mapping[str, Any]) -> Path:
    """Write ``report.md`` and its plots into ``directory``; returns the Markdown's path."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise InputError("--report", None, f"{directory} exists and is not a directory")
    directory.mkdir(parents=True, exist_ok=True)
    episodes = bench["episodes"]
    cycle_s = [
        float(f["cycle_time_s"])
        for e in episodes
        for f in e["fruits"]
        if f["outcome"] == Outcome.PICKED and f.get("cycle_time_s") is not None
    ]
    rtf = [e["sim_time_s"] / e["wall_time_s"] for e in episodes if e.get("wall_time_s")]
    _plot_success(success_by_species_grade(episodes), directory / PLOTS["success"])
    _plot_cycle(cycle_s, directory / PLOTS["cycle"])
    _plot_stages(stage_seconds(episodes), directory / PLOTS["stages"])
    _plot_throughput(bench.get("runs", []), rtf, directory / PLOTS["throughput"])
    markdown = directory / "report.md"
    atomic_write_bytes(markdown, render_markdown(bench).encode())
    log.info("wrote report %s", markdown)
    return markdown
