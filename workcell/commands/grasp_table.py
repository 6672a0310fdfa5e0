"""``workcell grasp-table SCENARIO``: the six configurations on every species and grade, beside the chooser."""

from __future__ import annotations

import sys

from workcell.core.output import write_json
from workcell.core.progress import progress_enabled
from workcell.core.scenario import load_scenario
from workcell.lab.grasp_table import check_grasp_table, nominal_fruit, table_text


def run(args) -> int:
    from strategy.chooser import GraspChooser

    scenario = load_scenario(args.scenario)
    chooser = GraspChooser.load(scenario.strategy_model_path())
    bar = None
    if progress_enabled():
        from tqdm import tqdm

        bar = tqdm(total=6 * len(nominal_fruit(scenario)), desc="grasp trials", file=sys.stderr, leave=False)
    try:
        document = check_grasp_table(scenario, chooser, progress=bar.update if bar else None)
    finally:
        if bar is not None:
            bar.close()
    write_json(args.json, document)
    sys.stderr.write(table_text(document))
    return 0
