"""Helpers for the bench tests: a small real episode function, importable by worker processes.

``toy_episode`` is real physics at a small scale: it opens its own DIRECT pybullet client, drops a
fruit-sized sphere with a seeded sideways velocity onto a plane and reports where it came to rest.
It tests the runner, the database and the scheduling, not the workcell; its result depends only on
the seed, so any worker, in any order, must give the same document.
"""

from __future__ import annotations

import time

import numpy as np
import pybullet as p

from workcell.core.outcomes import Outcome

SPECIES = ("apple", "orange")


def toy_episode(scenario: str, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    client = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=client)
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
        p.createMultiBody(0, plane, physicsClientId=client)
        radius_m = float(rng.uniform(0.03, 0.045))
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=radius_m, physicsClientId=client)
        body = p.createMultiBody(0.2, shape, basePosition=[0, 0, 0.5], physicsClientId=client)
        vx, vy = rng.normal(0.0, 0.5, size=2)
        p.resetBaseVelocity(body, [vx, vy, 0], [0, 0, 0], physicsClientId=client)
        steps = 240 + int(rng.integers(0, 240))
        for _ in range(steps):
            p.stepSimulation(physicsClientId=client)
        position, _ = p.getBasePositionAndOrientation(body, physicsClientId=client)
    finally:
        p.disconnect(physicsClientId=client)
    distance_m = float(np.hypot(position[0], position[1]))
    fruit = {
        "id": f"{scenario}-{seed}-0",
        "species": SPECIES[seed % 2],
        "true_diameter_m": 2 * radius_m,
        "estimated_diameter_m": 2 * radius_m,
        "configuration": 4,
        "attempts": 1,
        "outcome": Outcome.PICKED if distance_m < 0.3 else Outcome.MISSED,
        "grade_true": "large" if radius_m > 0.0375 else "small",
        "grade_assigned": "large" if radius_m > 0.0375 else "small",
        "max_contact_force_n": 1.0,
        "max_contact_pressure_pa": 1.0e4,
        "cycle_time_s": steps / 240.0,
        "wall_time_s": time.perf_counter() - started,
        "rest_position_m": list(position),
    }
    return {
        "seed": seed,
        "sim_time_s": steps / 240.0,
        "wall_time_s": time.perf_counter() - started,
        "fruits": [fruit],
        "stage_wall_time_s": {"perception": 0.0, "strategy": 0.0, "planning": 0.0,
                         "execution": time.perf_counter() - started},
    }


def failing_episode(scenario: str, seed: int) -> dict:
    """Like ``toy_episode`` but seed 3 raises: a bug in an episode must not stop the others."""
    if seed == 3:
        raise ValueError("seed 3 is broken on purpose")
    return toy_episode(scenario, seed)


WALL_FIELDS = ("wall_time_s",)


def without_wall_clock(document):
    """A document with every wall-clock field removed, for same-seed comparisons."""
    if isinstance(document, dict):
        return {k: without_wall_clock(v) for k, v in document.items() if k not in WALL_FIELDS and k != "stage_wall_time_s"}
    if isinstance(document, list):
        return [without_wall_clock(v) for v in document]
    return document


def small_scenario(name: str, directory, fruit: int = 2):
    """A shipped scenario shrunk for tests: ``fruit`` fruit in a smaller section seen by one camera.

    Real episodes of the full scenarios take minutes each on a loaded 2-core machine; the bench and
    gym tests exercise the database, the runner and the env on real episodes, not the harvest
    figures, so they use fewer fruit, fewer leaves and one attempt per fruit. Every edit is checked
    to have applied once, so a change in the shipped file fails here loudly, not silently.
    """
    import re
    import tomllib
    from pathlib import Path

    from scenarios import shipped_path

    text = shipped_path(name).read_text(encoding="utf-8")
    data = tomllib.loads(text)
    heights = data["camera"]["platform"]["stack_heights_m"]
    height_m = heights[len(heights) // 2]
    lo, hi = data["episode"]["working_section"]["min_m"], data["episode"]["working_section"]["max_m"]
    edits = {
        r"^fruit_count = .*$": f"fruit_count = {fruit}",
        r"^clusters = .*$": "clusters = 120",
        r"^stack_heights_m = .*$": f"stack_heights_m = [{height_m}]",
        r"^max_attempts = .*$": "max_attempts = 1",
        r"^min_m = .*$": f"min_m = [{lo[0]}, -0.40, {max(lo[2], height_m - 0.35):.3f}]",
        r"^max_m = .*$": f"max_m = [{hi[0]}, 0.40, {min(hi[2], height_m + 0.35):.3f}]",
    }
    for pattern, replacement in edits.items():
        text, count = re.subn(pattern, replacement, text, flags=re.MULTILINE)
        assert count == 1, f"{name}.toml: expected one line matching {pattern!r}, found {count}"
    path = Path(directory) / f"small_{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def purpose_built_scenario(name: str, directory, *, fruit: int = 4, blind_platform: bool = False):
    """``small_scenario`` with no leaf clusters (nothing hides a fruit but wood and other fruit) and, with
    ``blind_platform``, the platform camera turned away from the canopy, so that the survey sees no fruit
    and every fruit the episode finds is the wrist camera's. A scene built for one behaviour, not a
    seed's emergent one."""
    import re
    from pathlib import Path

    path = small_scenario(name, directory, fruit=fruit)
    text, count = re.subn(r"^clusters = .*$", "clusters = 0", path.read_text(encoding="utf-8"), flags=re.MULTILINE)
    assert count == 1
    if blind_platform:
        text, count = re.subn(r"^look_at_m = \[([0-9.]+), ", r"look_at_m = [-\1, ", text, flags=re.MULTILINE)
        assert count == 1, "the platform camera's look_at_m line"
    out = Path(directory) / f"built_{name}{'_blind' if blind_platform else ''}.toml"
    out.write_text(text, encoding="utf-8")
    return out
