"""The physics check of the grasp table: every configuration on every species and size grade.

The paper's strategy was built from human judgement on everyday objects. This puts it to the test in
the simulator: for each species of a scenario and each size grade its fruit fall into, a nominal fruit
(the grade's middle diameter, the species' mean shape and density) is grasped by each of the six
configurations in the grasp lab, then loaded with a pull along the approach axis (the species' median
detachment force for pulled fruit; a 10 N handling load for clipped fruit). Beside the success matrix
stands the ranking the learned chooser gives the same object, so a user sees whether the strategy
picks what physically works.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from strategy.chooser import GraspChooser, ObjectAttributes
from workcell.core.scenario import Scenario, SpeciesConfig
from workcell.lab.grasp_lab import GraspRequest, grasp_trial
from workcell.robot.configurations import CONFIGURATIONS

log = logging.getLogger(__name__)

CLIPPED_HANDLING_LOAD_N = 10.0


@dataclass(frozen=True)
class NominalFruit:
    species: str
    grade: str
    diameter_m: float
    dims_m: tuple[float, float, float]
    """Ellipsoid extents: (polar along the approach, equatorial, equatorial)."""
    mass_kg: float
    pull_n: float


def nominal_fruit(scenario: Scenario) -> list[NominalFruit]:
    """One nominal fruit per species and grade that the species' diameter range overlaps."""
    out = []
    for species in scenario.species:
        lo, hi = species.diameter_m.min, species.diameter_m.max
        for grade in scenario.grading.grades:
            a, b = max(lo, grade.min_diameter_m), min(hi, grade.max_diameter_m)
            if a >= b:
                continue
            out.append(_fruit(species, grade.label, 0.5 * (a + b)))
    return out


def _fruit(species: SpeciesConfig, grade: str, diameter_m: float) -> NominalFruit:
    aspect, _ = species.aspect_ratio.expected_mean_std()
    density, _ = species.density_kg_m3.expected_mean_std()
    polar = diameter_m * aspect
    dims = (polar, diameter_m, diameter_m)
    mass = density * math.pi / 6.0 * dims[0] * dims[1] * dims[2]
    if species.detachment.method == "pull":
        pull, _ = species.detachment.pull_force_n.expected_mean_std()
    else:
        pull = CLIPPED_HANDLING_LOAD_N
    return NominalFruit(species.name, grade, diameter_m, dims, mass, float(pull))


def check_grasp_table(scenario: Scenario, chooser: GraspChooser, grip_force_n: float | None = None,
                      progress=None) -> dict:
    """Run the 6 x (species, grade) grasp trials; returns the JSON document."""
    force = grip_force_n if grip_force_n is not None else scenario.episode.grip_force_n
    rows = []
    for fruit in nominal_fruit(scenario):
        volume = math.pi / 6.0 * float(np.prod(fruit.dims_m))
        ranking = chooser.choose(ObjectAttributes(dims_m=fruit.dims_m, weight_kg=fruit.mass_kg, volume_m3=volume,
                                                  rotative=True, free_space=True))
        trials = {}
        for configuration in CONFIGURATIONS:
            request = GraspRequest(configuration=configuration, shape="ellipsoid", size_m=fruit.dims_m,
                                   mass_kg=fruit.mass_kg, pull_n=fruit.pull_n, force_n=force)
            result = grasp_trial(request)
            trials[configuration] = {"held": result.held, "slip_m": result.slip_m,
                                     "max_contact_force_n": result.max_contact_force_n,
                                     "stable": result.stable}
            if progress is not None:
                progress()
        working = [c for c in CONFIGURATIONS if trials[c]["held"]]
        rows.append({
            "species": fruit.species, "grade": fruit.grade, "diameter_m": fruit.diameter_m, "dims_m": fruit.dims_m,
            "mass_kg": fruit.mass_kg, "pull_n": fruit.pull_n, "classes": ranking.classes,
            "chosen_ranking": list(ranking.configurations), "chosen": ranking.configurations[0],
            "chosen_holds": trials[ranking.configurations[0]]["held"],
            "first_working_rank": next((k + 1 for k, c in enumerate(ranking.configurations) if trials[c]["held"]), None),
            "working_configurations": working, "trials": {str(c): t for c, t in trials.items()},
        })
    agree = sum(1 for r in rows if r["chosen_holds"])
    return {"scenario": scenario.name, "grip_force_n": force, "rows": rows,
            "summary": {"objects": len(rows), "chosen_configuration_holds": agree,
                        "agreement": agree / len(rows) if rows else None}}


def table_text(document: dict) -> str:
    """The success matrix as text: one row per species and grade, a column per configuration."""
    head = f"{'species':<9} {'grade':<8} {'d mm':>5} " + " ".join(f"{c:>3}" for c in CONFIGURATIONS) + "   chooser"
    lines = [head, "-" * len(head)]
    for r in document["rows"]:
        marks = " ".join(f"{('yes' if r['trials'][str(c)]['held'] else ' no'):>3}" for c in CONFIGURATIONS)
        lines.append(f"{r['species']:<9} {r['grade']:<8} {1000 * r['diameter_m']:5.1f} {marks}   "
                     f"{r['chosen_ranking'][:3]} ({'holds' if r['chosen_holds'] else 'FAILS'})")
    s = document["summary"]
    lines.append(f"the chooser's first choice holds for {s['chosen_configuration_holds']} of {s['objects']} fruit")
    return "\n".join(lines) + "\n"
