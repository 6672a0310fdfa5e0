"""What colour, light and fruit colour cost perception today: one seed, each option on its own, then all.

``python -m benchmarks.colour_light [--scenarios apple,citrus] [--seed 0] [--json PATH] [--figures DIR]``

For each scenario the shipped file is loaded with one option switched on (``colour``: the platform and
wrist cameras' ``colour_sensor = "d435"``; ``sun``: ``[orchard.light] sun = "random"``; ``shadows``: that
sun casting shadows; ``fruit colour``: every species' ``[species.colour] variation = "orchard"``), then
with all of them (``all``; ``all + depth`` adds issue 19's first step, the D435 / D405 depth sensors),
beside the shipped file (``off``), on the same seed: the same fruit in the same
places. Each is ``workcell perceive`` (:func:`workcell.bench.perception.perceive_scene`): the platform
camera stack's survey, scored against the truth. Reported: fruit matched, missed (seen by a camera but not
found), false positives, and the absolute diameter error of the matched fruit more than half visible
(median, p95). Nothing of the robot is tuned to these options: this is the untuned data point.
``--figures DIR`` writes, per scenario, the middle camera's annotated picture off and with all on.
"""

from __future__ import annotations

import sys

import numpy as np

from workcell.bench.perception import perceive_scene
from workcell.cli import OneLineParser, seed_int
from workcell.core.errors import InputError
from workcell.core.output import write_image, write_json
from workcell.core.scenario import load_scenario, load_scenario_with
from workcell.core.sim import close_client, connect, open_renderer
from workcell.world.scene import build


def options(scenario_name: str) -> dict[str, dict]:
    """The dotted fields each option sets (``off``: none), in the order they are reported."""
    species = len(load_scenario(scenario_name).species)
    colour = {"camera.platform.colour_sensor": "d435", "camera.wrist.colour_sensor": "d435"}
    sun = {"orchard.light.sun": "random"}
    shadows = {**sun, "orchard.light.shadows": True}
    fruit = {f"species.{i}.colour.variation": "orchard" for i in range(species)}
    every = {**colour, **shadows, **fruit}
    depth = {"camera.platform.sensor": "d435", "camera.wrist.sensor": "d405"}
    return {"off": {}, "colour": colour, "sun": sun, "shadows": shadows, "fruit colour": fruit, "all": every,
            "all + depth": {**every, **depth}}


def perceive(scenario, seed: int) -> tuple[dict, np.ndarray, tuple]:
    """``workcell perceive``'s document and picture, and the scene's light."""
    client = connect()
    try:
        renderer = open_renderer(client)  # before any body: the EGL plugin draws only later ones
        rng = np.random.default_rng(seed)
        scene = build(client, scenario, rng)
        document, image = perceive_scene(client, scene, scenario, renderer.lit(scene.light), rng.spawn(1)[0])
        return document, image, scene.light
    finally:
        close_client(client)


def scores(document: dict) -> dict:
    """Matched, missed, false positives, and the diameter errors of matched fruit more than half visible."""
    matched = [d for d in document["detections"] if d["fruit_id"] is not None]
    visible = [d for d in matched if (d["true_visible_fraction"] or 0.0) > 0.5]
    errors = np.abs([d["estimated_diameter_m"] - d["true_diameter_m"] for d in visible])
    return {
        "fruits": document["summary"]["fruits"],
        "matched": len(matched),
        "missed": len(document["missed"]),
        "false_positives": len(document["false_positives"]),
        "scored_more_than_half_visible": len(visible),
        "diameter_error_m_median": float(np.median(errors)) if len(errors) else None,
        "diameter_error_m_p95": float(np.percentile(errors, 95)) if len(errors) else None,
    }


def middle_camera(image: np.ndarray, cameras: int) -> np.ndarray:
    """The middle camera's tile of perceive's picture (the cameras stacked, the highest on top)."""
    tile = image.shape[0] // cameras
    k = cameras // 2
    return image[k * tile:(k + 1) * tile]


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="apple,citrus")
    parser.add_argument("--seed", type=seed_int, default=0)
    parser.add_argument("--options", metavar="NAME,...", help="only these rows (default: every one)")
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--figures", metavar="DIR", help="write <scenario>_seed<S>_off_all.jpg there")
    args = parser.parse_args(argv)
    plan = {}
    try:  # bad input: one line and exit code 2, before any rendering
        for name in args.scenarios.split(","):
            chosen = options(name)
            wanted = args.options.split(",") if args.options else list(chosen)
            unknown = [w for w in wanted if w not in chosen]
            if unknown:
                raise InputError("--options", None, f"unknown option {unknown[0]!r} (one of {', '.join(chosen)})")
            plan[name] = (chosen, wanted)
    except InputError as exc:
        print(f"colour_light: {exc}", file=sys.stderr)
        return 2
    results: dict = {"seed": args.seed, "scenarios": {}}
    for name, (chosen, wanted) in plan.items():
        rows, pictures = {}, {}
        for option in wanted:
            changes = chosen[option]
            document, image, light = perceive(load_scenario_with(name, changes), args.seed)
            elevation = float(np.degrees(np.arcsin(light.direction[2] / np.linalg.norm(light.direction))))
            rows[option] = {**scores(document), "changes": changes, "light_direction": list(light.direction),
                            "sun_elevation_deg": elevation, "light_shadows": light.shadows}
            pictures[option] = middle_camera(image, document["summary"]["cameras"])
            r = rows[option]
            median, p95 = r["diameter_error_m_median"], r["diameter_error_m_p95"]
            sys.stderr.write(f"{name:>7} seed {args.seed} {option:>12}: matched {r['matched']:2d}/{r['fruits']}, "
                             f"missed {r['missed']:2d}, false positives {r['false_positives']:2d}, diameter error "
                             f"(> half visible, n = {r['scored_more_than_half_visible']}) median "
                             f"{'-' if median is None else f'{1000 * median:.2f}'} mm, p95 "
                             f"{'-' if p95 is None else f'{1000 * p95:.2f}'} mm\n")
        results["scenarios"][name] = rows
        if args.figures and {"off", "all"} <= set(pictures):
            from pathlib import Path

            write_image(Path(args.figures) / f"{name}_seed{args.seed}_off_all.jpg",
                        np.hstack([pictures["off"], pictures["all"]]))
    write_json(args.json, results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
