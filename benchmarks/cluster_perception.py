"""Perception on apple clusters: how many clustered fruit the platform cameras see as one fruit each.

``python -m benchmarks.cluster_perception [--scenario apple] [--seeds 20] [--first-seed 0] [--clusters on|off]
[--split on|off] [--renderer egl|tiny] [--json PATH]``

For each seed the scene is built (``[species.clusters] enabled`` as ``--clusters`` says), every
platform camera's frame is perceived from its pixels, and each fruit 0.4-1.2 m from the camera and more than
half visible (the segmentation mask, scoring only) is scored as one of ``one`` (a detection of its own),
``merged`` (inside another fruit's detection, or its detection swallowed a neighbour) or ``missed``
(:func:`workcell.bench.perception.cluster_outcomes`), apart for fruit in clusters and single fruit; with the
absolute diameter error of the fruit detected, and of those detected as one. ``--split off`` turns the
detector's cluster splitting off (``DetectorSettings.split_clusters``), for the before/after comparison.
Dev seeds are 0-19 (tune on these only); report seeds 1000-1019.
"""

from __future__ import annotations

import dataclasses
import os
import sys

os.environ.setdefault("LP_NUM_THREADS", "1")
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pybullet as p  # noqa: E402

from perception.capture import capture, capture_with_truth, select_renderer, tiny_renderer  # noqa: E402
from perception.pipeline import perceive_frame  # noqa: E402
from workcell.bench.perception import cluster_outcomes, truth_views  # noqa: E402
from workcell.cli import OneLineParser, positive_int, seed_int  # noqa: E402
from workcell.core.errors import InputError  # noqa: E402
from workcell.core.output import write_json  # noqa: E402
from workcell.core.scenario import load_scenario  # noqa: E402
from workcell.skills.sensing import perception_settings, platform_camera, platform_poses, species_priors  # noqa: E402
from workcell.world.clusters import with_clusters  # noqa: E402
from workcell.world.scene import build  # noqa: E402


def score_seed(scenario, seed: int, renderer_name: str, settings) -> list[dict]:
    """One row per fruit view (a fruit in one camera's frame, 0.4-1.2 m away)."""
    client = p.connect(p.DIRECT)
    try:
        renderer = select_renderer(client, prefer="egl") if renderer_name == "egl" else tiny_renderer(client)
        scene = build(client, scenario, np.random.default_rng(seed), seed=seed)
        camera, priors = platform_camera(scenario), species_priors(scenario)
        sizes: dict[str, int] = {}
        for f in scene.fruits:
            if f.cluster_id is not None:
                sizes[f.cluster_id] = sizes.get(f.cluster_id, 0) + 1
        by_body = {f.body_id: f for f in scene.fruits}
        rows = []
        for index, pose in enumerate(platform_poses(scenario)):
            frame = capture(client, camera, pose, renderer)
            percepts = perceive_frame(frame, priors, settings)
            _, seg = capture_with_truth(client, camera, pose, renderer)  # scoring only
            views = truth_views(frame, seg, scene.fruits)
            for body, (outcome, q) in cluster_outcomes(percepts, seg, scene.fruits).items():
                f, v = by_body[body], views[body]
                if not 0.4 <= v.distance_m <= 1.2:
                    continue
                rows.append(dict(seed=seed, camera=index, fruit=f.id, cluster_size=sizes.get(f.cluster_id, 1),
                                 visible=v.visible_fraction, outcome=outcome,
                                 d_err=None if q is None else q.measurement.diameter_m - f.true_diameter_m))
        return rows
    finally:
        p.disconnect(physicsClientId=client)


def summarise(rows: list[dict]) -> dict:
    def part(sel: list[dict]) -> dict:
        n = len(sel)
        one = [r for r in sel if r["outcome"] == "one"]
        errs = np.abs([r["d_err"] for r in sel if r["d_err"] is not None])
        one_errs = np.abs([r["d_err"] for r in one])
        return {
            "fruit_views": n,
            "one_share": len(one) / max(n, 1),
            "merged_share": sum(r["outcome"] == "merged" for r in sel) / max(n, 1),
            "missed_share": sum(r["outcome"] == "missed" for r in sel) / max(n, 1),
            "diameter_abs_error_m_median": float(np.median(errs)) if len(errs) else None,
            "diameter_abs_error_m_p95": float(np.percentile(errs, 95)) if len(errs) else None,
            "diameter_abs_error_m_median_one": float(np.median(one_errs)) if len(one_errs) else None,
            "diameter_abs_error_m_p95_one": float(np.percentile(one_errs, 95)) if len(one_errs) else None,
        }

    half = [r for r in rows if r["visible"] > 0.5]
    out = {"clustered": part([r for r in half if r["cluster_size"] > 1]),
           "single": part([r for r in half if r["cluster_size"] == 1]),
           "all": part(half)}
    for k in range(2, 6):
        sel = [r for r in half if r["cluster_size"] == k]
        if sel:
            out[f"cluster_of_{k}"] = part(sel)
    return out


def main(argv=None) -> int:
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=positive_int, default=20)
    ap.add_argument("--first-seed", type=seed_int, default=0)
    ap.add_argument("--scenario", default="apple", help="a shipped scenario (citrus: single fruit only)")
    ap.add_argument("--clusters", choices=("on", "off"), default="on")
    ap.add_argument("--split", choices=("on", "off"), default="on", help="the detector's cluster splitting")
    ap.add_argument("--renderer", choices=("egl", "tiny"), default="egl")
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args(argv)
    try:  # bad input: one line and exit code 2, before any rendering
        scenario = with_clusters(load_scenario(args.scenario), enabled=args.clusters == "on")
    except InputError as exc:
        print(f"cluster_perception: {exc}", file=sys.stderr)
        return 2
    settings = perception_settings(scenario)
    if args.split == "off":
        settings = dataclasses.replace(settings, detector=dataclasses.replace(settings.detector, split_clusters=False))
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        rows += score_seed(scenario, seed, args.renderer, settings)
    summary = summarise(rows)
    print(f"== {args.scenario}, clusters {args.clusters}, split {args.split}, seeds {args.first_seed}-"
          f"{args.first_seed + args.seeds - 1}, {args.renderer} (load average {os.getloadavg()[0]:.1f})",
          file=sys.stderr)
    for k, v in summary.items():
        print(f"  {k}: " + ", ".join(f"{a} {b:.4g}" if isinstance(b, float) else f"{a} {b}" for a, b in v.items()),
              file=sys.stderr)
    write_json(args.json, {"scenario": args.scenario, "seeds": [args.first_seed, args.first_seed + args.seeds - 1], "clusters": args.clusters,
                           "split": args.split, "renderer": args.renderer, "summary": summary, "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
