"""Harvest a round citrus canopy (oranges and lemons, clipped at the stem) and make a video.

    python examples/pick_citrus.py [SEED] [VIDEO.mp4]

Shows the one-call API: ``run_episode`` runs a whole seeded episode headless and returns the records;
the same seed always gives the same results. Then it grades the grader: true against assigned bins.
"""

import sys
from collections import Counter

from workcell.core.outcomes import Outcome
from workcell.core.output import write_json
from workcell.core.scenario import load_scenario
from workcell.episode import run_episode
from workcell.referee.metrics import summarize


def main(seed: int = 0, video: str | None = None) -> None:
    scenario = load_scenario("citrus")
    print(f"{scenario.name}: {scenario.description}")
    print("grades:", ", ".join(f"{g.label} [{1000 * g.min_diameter_m:.0f}, {1000 * g.max_diameter_m:.0f}) mm"
                               for g in scenario.grading.grades))

    result = run_episode(scenario, seed, video_path=video)

    outcomes = Counter(f.outcome for f in result.fruits)
    print("outcomes:", dict(outcomes))
    confusion = Counter((f.grade_true, f.grade_assigned) for f in result.fruits if f.outcome == Outcome.PICKED)
    for (true, assigned), n in sorted(confusion.items()):
        print(f"  true {true:6} -> bin {assigned:6}: {n}")

    summary = summarize([result.to_json()])
    print(f"success {100 * summary['success_rate']:.0f} % of {summary['fruits']} fruit, "
          f"damage {100 * summary['damage_rate']:.1f} %, median cycle {summary['cycle_time_s_median']} s")
    write_json("citrus_episode.json", {"episodes": [result.to_json()], "summary": summary})


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 0, sys.argv[2] if len(sys.argv) > 2 else None)
