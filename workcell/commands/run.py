"""``workcell run SCENARIO``: pick-and-place episodes, a progress bar, a summary table, JSON and video."""

from __future__ import annotations

import logging
import os
import sys

from workcell.core.output import write_json
from workcell.core.progress import progress_enabled
from workcell.core.scenario import load_scenario
from workcell.episode import run_episode
from workcell.referee.metrics import OUTCOMES, summarize

log = logging.getLogger(__name__)


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def run(args) -> int:
    scenario = load_scenario(args.scenario)
    gui = bool(args.gui)
    if gui and not has_display():
        sys.stderr.write("workcell run: --gui: no display here (DISPLAY is not set); running headless\n")
        gui = False
    from strategy.chooser import GraspChooser

    chooser = GraspChooser.load(scenario.strategy_model_path())
    episodes = []
    for k in range(args.episodes):
        seed = args.seed + k
        bar = _FruitBar(f"{scenario.name} seed {seed}")
        try:
            result = run_episode(scenario, seed, video_path=args.video if k == 0 else None, gui=gui,
                                 chooser=chooser, progress=bar.update, world_model=args.world_model)
        finally:
            bar.close()
        episodes.append(result.to_json())
        s = summarize([episodes[-1]])
        sys.stderr.write(f"episode seed {seed}: {s['picked']}/{s['fruits']} picked, sim {result.sim_time_s:.1f} s, "
                         f"wall {result.wall_time_s:.1f} s\n")
    summary = summarize(episodes)
    document = {"scenario": scenario.name, "episodes": episodes, "summary": summary}
    write_json(args.json, document)
    sys.stderr.write(summary_table(scenario.name, summary))
    if args.video:
        written = os.path.exists(args.video)
        sys.stderr.write(f"video: {args.video}\n" if written else f"video: {args.video} not written (see above)\n")
    return 0


class _FruitBar:
    """One tqdm bar per episode, one tick per fruit handled; silent off a terminal."""

    def __init__(self, desc: str) -> None:
        self._bar = None
        if progress_enabled():
            from tqdm import tqdm

            self._bar = tqdm(desc=desc, unit="fruit", file=sys.stderr, leave=False, dynamic_ncols=True)

    def update(self, record) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(f"{record.id} {record.outcome}")
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def summary_table(name: str, s: dict) -> str:
    def fmt(v, unit=""):
        return "-" if v is None else (f"{v:.2f}{unit}" if isinstance(v, float) else f"{v}{unit}")

    rows = [
        ("episodes", fmt(s["episodes"])),
        ("fruits in the working section", fmt(s["fruits"])),
        ("picked (in a bin)", fmt(s["picked"])),
        ("picked into the right bin", fmt(s["picked_right_bin"])),
        ("success rate, all fruit", f"{100 * s['success_rate']:.1f} %"),
        ("success rate, reachable fruit", f"{100 * s['success_rate_reachable']:.1f} %"),
        ("damage rate", f"{100 * s['damage_rate']:.1f} %"),
        ("unreachable", f"{100 * s['unreachable_rate']:.1f} %"),
        ("cycle time per pick, median", fmt(s["cycle_time_s_median"], " s")),
        ("wall time per pick, median", fmt(s["wall_time_s_per_pick_median"], " s")),
        ("realtime factor", fmt(s["realtime_factor"], "x")),
    ]
    rows += [(f"  {o}", str(s["outcomes"][o])) for o in OUTCOMES]
    width = max(len(r[0]) for r in rows)
    lines = [f"\n{name}: summary", "-" * (width + 14)]
    lines += [f"{k.ljust(width)}  {v}" for k, v in rows]
    return "\n".join(lines) + "\n"
