"""Per-fruit records, the episode summary and the contact-pressure model used to judge bruising."""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from workcell.core.outcomes import Outcome

OUTCOMES = Outcome.final()
"""The outcomes a fruit can end with (the summary counts each); ``Outcome.RELEASED`` is only transient."""

# Contact model for bruising (docs/episodes.md): a soft silicone finger pad on fruit flesh, Hertzian
# sphere-on-flat contact. Mean pressure = F / (pi a^2), a = (3 F R / (4 E*))^(1/3).
PAD_YOUNG_MODULUS_PA = 0.3e6      # soft silicone gel pad (Shore ~00-50), as harvesting grippers use
PAD_POISSON = 0.49
FLESH_YOUNG_MODULUS_PA = 4.0e6    # apple flesh, 2-6 MPa in compression tests
FLESH_POISSON = 0.35


def effective_modulus_pa(e1: float = PAD_YOUNG_MODULUS_PA, nu1: float = PAD_POISSON,
                         e2: float = FLESH_YOUNG_MODULUS_PA, nu2: float = FLESH_POISSON) -> float:
    return 1.0 / ((1.0 - nu1**2) / e1 + (1.0 - nu2**2) / e2)


def hertz_mean_pressure_pa(force_n: float, fruit_radius_m: float, e_star_pa: float | None = None) -> float:
    """Mean contact pressure of a pad pressed on a fruit of ``fruit_radius_m`` with ``force_n``."""
    if force_n <= 0.0 or fruit_radius_m <= 0.0:
        return 0.0
    e_star = effective_modulus_pa() if e_star_pa is None else e_star_pa
    a_m = (3.0 * force_n * fruit_radius_m / (4.0 * e_star)) ** (1.0 / 3.0)
    return force_n / (math.pi * a_m * a_m)


HARD_COLLISION_N = 20.0
"""A collision with wood harder than this counts in ``wood_collisions_over_20n_per_100_picks``."""


def _median(values: Sequence[float]) -> float | None:
    return statistics.median(values) if values else None


def summarize(episodes: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """The summary block of the ``run`` and ``bench`` JSON from a list of episode dicts."""
    episodes = list(episodes)
    fruits = [f for e in episodes for f in e["fruits"]]
    counts = {o: sum(1 for f in fruits if f["outcome"] == o) for o in OUTCOMES}
    picked = counts[Outcome.PICKED]
    right_bin = sum(1 for f in fruits if f["outcome"] == Outcome.PICKED and f["grade_assigned"] == f["grade_true"])
    reachable = len(fruits) - counts[Outcome.UNREACHABLE]
    referee_reachable = sum(1 for f in fruits if f.get("referee_reachable", True) is not False)
    cycle = [f["cycle_time_s"] for f in fruits if f["outcome"] == Outcome.PICKED and f["cycle_time_s"] is not None]
    wall_pick = [f["wall_time_s"] for f in fruits
                 if f["outcome"] == Outcome.PICKED and f.get("wall_time_s") is not None]
    collisions = [c for e in episodes for c in e.get("collisions", ())]
    hard_wood = sum(1 for c in collisions if c["kind"] == "wood" and c["peak_force_n"] > HARD_COLLISION_N)
    sim_s = sum(e["sim_time_s"] for e in episodes)
    wall_s = sum(e["wall_time_s"] for e in episodes)
    return {
        "episodes": len(episodes),
        "fruits": len(fruits),
        "picked": picked,
        "picked_right_bin": right_bin,
        "success_rate": picked / len(fruits) if fruits else 0.0,
        "success_rate_reachable": picked / reachable if reachable else 0.0,
        "right_bin_rate_reachable": right_bin / reachable if reachable else 0.0,
        "damage_rate": counts[Outcome.DAMAGED] / len(fruits) if fruits else 0.0,
        "unreachable_rate": counts[Outcome.UNREACHABLE] / len(fruits) if fruits else 0.0,
        "referee_reachable": referee_reachable,
        "right_bin_rate_referee_reachable": right_bin / referee_reachable if referee_reachable else None,
        "right_bin_rate_all": right_bin / len(fruits) if fruits else None,
        "referee_unreachable_rate": 1.0 - referee_reachable / len(fruits) if fruits else None,
        "outcomes": counts,
        "collisions": {kind: sum(1 for c in collisions if c["kind"] == kind)
                       for kind in ("wood", "fruit", "ground", "bin", "leaves")},
        "collisions_per_100_picks": 100.0 * len(collisions) / picked if picked else None,
        "wood_collisions_over_20n_per_100_picks": 100.0 * hard_wood / picked if picked else None,
        "cycle_time_s_median": _median(cycle),
        "wall_time_s_per_pick_median": _median(wall_pick),
        "sim_time_s": sim_s,
        "wall_time_s": wall_s,
        "realtime_factor": sim_s / wall_s if wall_s > 0 else None,
    }


WALL_CLOCK_FIELDS = frozenset({"wall_time_s", "stage_wall_time_s", "wall_time_s_per_pick_median", "realtime_factor",
                               "episodes_per_hour"})
"""Result fields that depend on the machine's speed and load; everything else is fixed by the seed."""


def without_wall_clock(value: Any) -> Any:
    """A copy of an episode or bench document without :data:`WALL_CLOCK_FIELDS` (at any depth): what the
    same seed must reproduce bit for bit."""
    if isinstance(value, Mapping):
        return {k: without_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK_FIELDS}
    if isinstance(value, list | tuple):
        return [without_wall_clock(v) for v in value]
    return value
