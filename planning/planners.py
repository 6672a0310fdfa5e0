"""The planners by name: OMPL's class behind each, its aliases, and the seed OMPL is given.

A planner is chosen by the name users type (``RRTConnect``, ``RRT*``, ...) or by OMPL's spelling
(``RRTstar``, ``BITstar``); :func:`canonical_planner_name` maps either to the key of :data:`PLANNERS`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PlannerInfo:
    """A planner chosen by name: OMPL's class name, and whether it improves a solution until the limit."""

    ompl_class: str
    anytime: bool
    threaded: bool = False


PLANNERS: dict[str, PlannerInfo] = {
    "RRTConnect": PlannerInfo("RRTConnect", anytime=False),
    "RRT": PlannerInfo("RRT", anytime=False),
    "RRT*": PlannerInfo("RRTstar", anytime=True),
    "PRM": PlannerInfo("PRM", anytime=False, threaded=True),
    "BIT*": PlannerInfo("BITstar", anytime=True),
    "KPIECE1": PlannerInfo("KPIECE1", anytime=False),
}
"""Planners by the name users type. Aliases below accept OMPL's spelling (``RRTstar``, ``BITstar``)."""

SIMPLIFY_MODES = (True, False, "fast", "rope", "full")

_ALIASES = {name.lower(): name for name in PLANNERS} | {
    info.ompl_class.lower(): name for name, info in PLANNERS.items()
}


def planner_names() -> list[str]:
    return list(PLANNERS)


def canonical_planner_name(name: str) -> str | None:
    """``'rrtstar'`` -> ``'RRT*'``; None for a name no planner has."""
    return _ALIASES.get(str(name).strip().lower())



def ompl_seed(seed: int) -> int:
    """Map any caller seed (0 included, which OMPL ignores) to a nonzero 31-bit OMPL seed."""
    state = np.random.SeedSequence(int(seed)).generate_state(1, dtype=np.uint32)[0]
    return int(state % (2**31 - 1)) + 1
