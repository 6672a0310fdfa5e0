"""Pick apples from a tall-spindle fruiting wall with the Python API, fruit by fruit.

    python examples/pick_apples.py [SEED]

Shows the step-wise episode: survey and reach a fruit, see what the strategy ranks, try the grasp
configurations in turn (the paper's retry loop), and read the per-fruit records at the end.
"""

import sys

from workcell.core.outcomes import Outcome
from workcell.core.scenario import load_scenario
from workcell.episode import Episode
from workcell.referee.metrics import summarize


def main(seed: int = 0) -> None:
    scenario = load_scenario("apple")  # or a path to your own TOML file
    with Episode(scenario, seed) as episode:  # builds the orchard on its own pybullet client
        while (target := episode.next_target()) is not None:  # survey, reach, wrist-camera look
            m = target.measurement
            print(f"{target.fruit_id}: {1000 * m.diameter_m:.1f} mm, {1000 * m.weight_kg:.0f} g, "
                  f"ranking {target.ranking.configurations[:3]} ({target.ranking.reason})")
            for configuration in target.ranking.configurations[: scenario.episode.max_attempts]:
                result = episode.attempt(configuration)
                print(f"    configuration {configuration}: {result.outcome or result.stage} {result.reason}")
                if result.ok or result.gone or result.outcome in (Outcome.DROPPED, Outcome.DAMAGED):
                    break
        result = episode.result()

    for fruit in result.fruits:
        print(f"{fruit.id:5} {fruit.outcome:12} true {fruit.grade_true:8} assigned {fruit.grade_assigned}")
    summary = summarize([result.to_json()])
    print(f"picked {summary['picked']} of {summary['fruits']}, "
          f"median cycle {summary['cycle_time_s_median']} s, realtime factor {summary['realtime_factor']:.1f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 0)
