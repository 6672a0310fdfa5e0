"""Perception benchmark: size, position, recall/precision, grades, free space and time per frame.

``python -m benchmarks.perception_accuracy [--seeds 20] [--json PATH]``

For each shipped scenario (its species colours, density priors, size distributions, grading rule,
camera intrinsics and leaf colour) and each seed, a synthetic canopy patch is built in front of the
camera: fruit of drawn size and shape (triaxial ellipsoids, finely tessellated) 0.4-1.2 m away, leaves
that occlude them, brown branches. Both renderers are timed on one core (llvmpipe limited to one
thread). Truth comes from the bodies and pybullet's segmentation mask and ray tests, for scoring only.

``--source scene`` (the default) scores the real shipped orchard scenes instead (``workcell.world.scene.build``
with the seed): every camera of the platform stack, each frame scored on its own over the fruit
0.4-1.2 m from that camera, plus how many distinct fruit the merged survey holds. Timings are per frame,
capture (without the segmentation buffer) and estimation, wall and CPU time, one thread for llvmpipe
and BLAS; the machine's load average is printed beside them.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe (EGL) on one core, as the goal states
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # NumPy's BLAS on one core too

import numpy as np  # noqa: E402
import pybullet as p  # noqa: E402

from perception.camera import CameraModel, look_at  # noqa: E402
from perception.capture import capture, capture_with_truth, select_renderer, tiny_renderer  # noqa: E402
from perception.pipeline import perceive_frame  # noqa: E402
from workcell.bench.perception import match_body, true_free_space, truth_views, wood_capsules  # noqa: E402
from workcell.bench.synthetic_scenes import add_branch, add_fruit, add_leaf  # noqa: E402
from workcell.core.output import write_json  # noqa: E402
from workcell.core.scenario import load_scenario  # noqa: E402
from workcell.skills.sensing import (  # noqa: E402
    merge_views,
    perception_settings,
    platform_camera,
    platform_poses,
    species_priors,
)
from workcell.world.scene import build  # noqa: E402

BANDS = ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.01))


class SyntheticFruit:
    def __init__(self, fid, body_id, species, centre, true_diameter_m, dims):
        self.id, self.body_id, self.species = fid, body_id, species
        self._centre, self.true_diameter_m, self.true_dims_m = np.asarray(centre), true_diameter_m, dims

    def position_m(self):
        return self._centre


def _draw(dist, rng):
    return float(dist.sample(rng, 1)[0])


def build_patch(client, scenario, rng, camera_pos):
    """Fruit, leaves and branches in a 0.8 m x 0.6 m patch, 0.4-1.2 m in front of the camera (+x)."""
    fruits, centres = [], []
    n_fruit = 14
    tries = 0
    while len(fruits) < n_fruit and tries < 400:
        tries += 1
        sp = scenario.species[int(rng.choice(len(scenario.species), p=[s.fraction for s in scenario.species]))]
        d = _draw(sp.diameter_m, rng)
        aspect, eq = _draw(sp.aspect_ratio, rng), _draw(sp.equatorial_ratio, rng)
        dist = rng.uniform(0.45, 1.15)
        lateral = 0.35 * dist
        c = camera_pos + np.array([dist, rng.uniform(-lateral, lateral), rng.uniform(-0.7, 0.7) * lateral])
        r_out = 0.5 * d * max(1.0, aspect)
        if any(np.linalg.norm(c - o) < r_out + ro + 0.004 for o, ro in centres):
            continue
        jitter = rng.uniform(-sp.colour_jitter, sp.colour_jitter, 3)
        rgba = (*np.clip(np.asarray(sp.colour_rgb) + jitter, 0, 1), 1.0)
        yaw, tilt = rng.uniform(-np.pi, np.pi), rng.uniform(-0.25, 0.25, 2)
        q = p.getQuaternionFromEuler([tilt[0], tilt[1], yaw])
        # Body axes: x = largest equatorial, y = smaller equatorial, z = stem axis.
        fr = add_fruit(client, c, d, rgba, sp.name, aspect=aspect, orientation_xyzw=q)
        if eq < 1.0:  # re-make with the second equatorial axis shortened
            p.removeBody(fr.body_id, physicsClientId=client)
            from workcell.bench.synthetic_scenes import ellipsoid_visual

            vis = ellipsoid_visual(client, [d / 2, d / 2 * eq, d / 2 * aspect], rgba)
            col = p.createCollisionShape(p.GEOM_SPHERE, radius=d / 2 * (1 + eq + aspect) / 3, physicsClientId=client)
            body = p.createMultiBody(0.0, col, vis, basePosition=list(c), baseOrientation=list(q), physicsClientId=client)
        else:
            body = fr.body_id
        fruits.append(SyntheticFruit(f"f{len(fruits):02d}", body, sp.name, c, d, (d, d * eq, d * aspect)))
        centres.append((c, r_out))
    leaves = scenario.orchard.leaves
    for _ in range(30):
        dist = rng.uniform(0.35, 1.2)
        c = camera_pos + np.array([dist, rng.uniform(-0.4, 0.4) * dist, rng.uniform(-0.3, 0.3) * dist])
        if any(np.linalg.norm(c - o) < ro + 0.03 for o, ro in centres):
            continue
        size = (0.002, rng.uniform(0.04, 0.08), rng.uniform(0.025, 0.045))
        add_leaf(client, c, size_m=size, rgba=(*leaves.colour_rgb, 1.0),
                 orientation_xyzw=p.getQuaternionFromEuler(rng.uniform(-0.8, 0.8, 3)))
    wood = scenario.orchard.wood_colour_rgb
    for _ in range(4):
        dist = rng.uniform(0.6, 1.3)
        c = camera_pos + np.array([dist, rng.uniform(-0.3, 0.3) * dist, rng.uniform(-0.3, 0.3) * dist])
        add_branch(client, c, rng.uniform(0.3, 0.8), radius_m=rng.uniform(0.008, 0.02), rgba=(*wood, 1.0),
                   orientation_xyzw=p.getQuaternionFromEuler([rng.uniform(0.3, 2.8), 0, rng.uniform(-1, 1)]))
    return fruits


def run_one(scenario, seed, renderer_name, camera):
    client = p.connect(p.DIRECT)
    try:
        renderer = select_renderer(client, prefer="egl") if renderer_name == "egl" else tiny_renderer(client)
        rng = np.random.default_rng(seed)
        cam_pos = np.array([0.0, 0.0, 1.5])
        pose = look_at(cam_pos, cam_pos + [1.0, 0.0, 0.0])
        fruits = build_patch(client, scenario, rng, cam_pos)
        priors, settings = species_priors(scenario), perception_settings(scenario)
        frame, seg = capture_with_truth(client, camera, pose, renderer)
        t1 = time.perf_counter()
        percepts = perceive_frame(frame, priors, settings)
        t2 = time.perf_counter()
        views = truth_views(frame, seg, fruits)
        by_body = {f.body_id: f for f in fruits}
        records, fps, matched = [], 0, set()
        for q in percepts:
            body = match_body(q, seg, set(by_body))
            if body is None or body in matched:
                fps += 1
                continue
            matched.add(body)
            f, m = by_body[body], q.measurement
            truth_free = true_free_space(client, f.position_m(), cam_pos, body, settings.measure.free_space,
                                             half_height_m=0.5 * f.true_dims_m[2])
            records.append(dict(
                visible=views[body].visible_fraction, d_err=m.diameter_m - f.true_diameter_m,
                pos_err=float(np.linalg.norm(np.asarray(m.centre_world_m) - f.position_m())),
                grade_true=scenario.grade_of(f.true_diameter_m), grade_est=scenario.grade_of(m.diameter_m),
                free_est=m.free_space, free_true=any(truth_free.values()), species_ok=m.species == f.species))
        truth = [dict(visible=v.visible_fraction, found=b in matched) for b, v in views.items()]
        # Capture is timed without the truth mask's cost by a second, estimation-only capture.
        t3 = time.perf_counter()
        capture(client, camera, pose, renderer)
        t4 = time.perf_counter()
        return records, truth, fps, (t4 - t3) + (t2 - t1), t4 - t3
    finally:
        p.disconnect(physicsClientId=client)


def run_scene(scenario, seed, renderer_name, hidden_spur=False):
    """The real shipped scene: every platform camera's frame scored on its own, and the merged survey.

    Returns per-frame records (fruit 0.4-1.2 m from that camera), truth rows, false positives, and the
    timings of each frame: capture (no segmentation buffer) and estimation, wall and CPU seconds.
    """
    client = p.connect(p.DIRECT)
    try:
        renderer = select_renderer(client, prefer="egl") if renderer_name == "egl" else tiny_renderer(client)
        scene = build(client, scenario, np.random.default_rng(seed), seed=seed)
        camera = platform_camera(scenario)
        priors, settings = species_priors(scenario), _with_hidden_spur(perception_settings(scenario), hidden_spur)
        by_body = {f.body_id: f for f in scene.fruits}
        wood = wood_capsules(scene)
        records, truth, fps, timing = [], [], 0, []
        per_camera = []
        for pose in platform_poses(scenario):
            w0, c0 = time.perf_counter(), time.process_time()
            frame = capture(client, camera, pose, renderer)
            w1, c1 = time.perf_counter(), time.process_time()
            percepts = perceive_frame(frame, priors, settings)
            w2, c2 = time.perf_counter(), time.process_time()
            timing.append(dict(capture_wall=w1 - w0, capture_cpu=c1 - c0, estimate_wall=w2 - w1, estimate_cpu=c2 - c1))
            per_camera.append(percepts)
            _, seg = capture_with_truth(client, camera, pose, renderer)  # scoring only
            views = truth_views(frame, seg, scene.fruits)
            cam_pos = pose[:3, 3]
            matched = set()
            for q in percepts:
                body = match_body(q, seg, set(by_body))
                m = q.measurement
                if body is None or body in matched:
                    if 0.4 <= np.linalg.norm(np.asarray(m.centre_world_m) - cam_pos) <= 1.2:
                        fps += 1
                    continue
                matched.add(body)
                f = by_body[body]
                if not 0.4 <= views[body].distance_m <= 1.2:
                    continue
                truth_free = true_free_space(client, f.position_m(), cam_pos, body, settings.measure.free_space,
                                             half_height_m=0.5 * f.true_dims_m[2], wood=wood)
                records.append(dict(
                    visible=views[body].visible_fraction, d_err=m.diameter_m - f.true_diameter_m,
                    d_true=f.true_diameter_m, species=f.species, seed=seed,
                    pos_err=float(np.linalg.norm(np.asarray(m.centre_world_m) - f.position_m())),
                    grade_true=scenario.grade_of(f.true_diameter_m), grade_est=scenario.grade_of(m.diameter_m),
                    free_est=m.free_space, free_true=any(truth_free.values()), species_ok=m.species == f.species,
                    free_directions_agree=[c.free == truth_free[c.name] for c in m.free_directions],
                    free_directions_false_free=[c.free and not truth_free[c.name] for c in m.free_directions],
                    free_directions_false_blocked=[truth_free[c.name] and not c.free for c in m.free_directions]))
            truth += [dict(visible=v.visible_fraction, found=b in matched) for b, v in views.items()
                      if 0.4 <= v.distance_m <= 1.2]
        merged = merge_views(per_camera)
        survey = dict(fruits=len(scene.fruits), merged=len(merged),
                      distinct=len({_nearest_fruit(q, scene.fruits) for _, q in merged}))
        return records, truth, fps, timing, survey
    finally:
        p.disconnect(physicsClientId=client)


def _with_hidden_spur(settings, hidden_spur: bool):
    """The scenario's perception settings with the hidden-spur free-space test on or off."""
    fs = dataclasses.replace(settings.measure.free_space, hidden_spur=hidden_spur)
    return dataclasses.replace(settings, measure=dataclasses.replace(settings.measure, free_space=fs))


def _nearest_fruit(q, fruits):
    """Scoring only: the id of the true fruit nearest a merged percept (duplicates share one)."""
    c = np.asarray(q.measurement.centre_world_m)
    return min(fruits, key=lambda f: float(np.linalg.norm(f.position_m() - c))).id


def summarise(records, truth, fps, times):
    d = np.array([abs(r["d_err"]) for r in records if r["visible"] > 0.5])
    pos = np.array([r["pos_err"] for r in records if r["visible"] > 0.5])
    half = [t for t in truth if t["visible"] > 0.5]
    grades = sorted({r["grade_true"] for r in records} | {r["grade_est"] for r in records})
    confusion = {gt: {ge: sum(1 for r in records if r["grade_true"] == gt and r["grade_est"] == ge) for ge in grades}
                 for gt in grades}
    return {
        "fruit_more_than_half_visible": len(half),
        "diameter_abs_error_m_median": float(np.median(d)) if len(d) else None,
        "diameter_abs_error_m_p95": float(np.percentile(d, 95)) if len(d) else None,
        "position_error_m_median": float(np.median(pos)) if len(pos) else None,
        "recall_more_than_half_visible": sum(t["found"] for t in half) / max(len(half), 1),
        "precision": len(records) / max(len(records) + fps, 1),
        "recall_by_visibility": {f"{lo:.2f}-{min(hi, 1):.2f}": (
            sum(t["found"] for t in truth if lo < t["visible"] <= hi) / max(1, sum(lo < t["visible"] <= hi for t in truth)),
            sum(lo < t["visible"] <= hi for t in truth)) for lo, hi in BANDS},
        "grade_agreement": sum(r["grade_true"] == r["grade_est"] for r in records) / max(len(records), 1),
        "grade_confusion_true_by_estimated": confusion,
        "free_space_agreement": sum(r["free_est"] == r["free_true"] for r in records) / max(len(records), 1),
        "free_space_true_share": sum(r["free_true"] for r in records) / max(len(records), 1),
        "free_direction_agreement": (float(np.mean([a for r in records for a in r["free_directions_agree"]]))
                                     if records and "free_directions_agree" in records[0] else None),
        # Which way the verdicts are wrong matters to the robot: a false-free direction costs a planning
        # attempt (and perhaps a collision), a false-blocked one can cost a reachable fruit.
        "free_space_false_free_share": sum(r["free_est"] and not r["free_true"] for r in records) / max(len(records), 1),
        "free_space_false_blocked_share": (sum(r["free_true"] and not r["free_est"] for r in records)
                                           / max(len(records), 1)),
        "free_direction_false_free_share": (float(np.mean([a for r in records for a in r["free_directions_false_free"]]))
                                            if records and "free_directions_false_free" in records[0] else None),
        "free_direction_false_blocked_share": (
            float(np.mean([a for r in records for a in r["free_directions_false_blocked"]]))
            if records and "free_directions_false_blocked" in records[0] else None),
        "species_agreement": sum(r["species_ok"] for r in records) / max(len(records), 1),
        "false_positives": fps,
        "frame_time_s_median": {k: float(np.median(v)) for k, v in times.items()},
        "capture_time_s_median": {k: float(np.median(v)) for k, v in times.items()},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--source", choices=("scene", "synthetic"), default="scene",
                    help="the shipped orchard scenes (default) or the old synthetic canopy patch")
    ap.add_argument("--renderers", default="tiny,egl", help="comma-separated; accuracy is reported per renderer")
    ap.add_argument("--scenarios", default="apple,citrus", help="comma-separated shipped scenario names")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--hidden-spur", choices=("on", "off"), default="off",
                    help="free space: assume a fruit's unseen spur may run along any path the camera cannot "
                         "rule out (on) or trust unseen space as free (off, the shipped setting)")
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args(argv)
    if args.source == "synthetic":
        return main_synthetic(args)
    renderers = [r for r in args.renderers.split(",") if r]
    report = {}
    for name in [s for s in args.scenarios.split(",") if s]:
        scenario = load_scenario(name)
        report[name] = {}
        for ren in renderers:
            records, truth, fps, timing, surveys = [], [], 0, [], []
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                r, t, f, tm, sv = run_scene(scenario, seed, ren, hidden_spur=args.hidden_spur == "on")
                records += r
                truth += t
                fps += f
                timing += tm
                surveys.append(sv)
            s = summarise(records, truth, fps, {ren: [x["capture_cpu"] + x["estimate_cpu"] for x in timing]})
            s["frames"] = len(timing)
            s["fruit_scored"] = len(records)
            s["timing_ms_median"] = {k: 1000 * float(np.median([x[k] for x in timing])) for k in timing[0]}
            s["frame_cpu_ms_median"] = 1000 * float(np.median([x["capture_cpu"] + x["estimate_cpu"] for x in timing]))
            s["survey"] = {"fruits": sum(x["fruits"] for x in surveys), "merged": sum(x["merged"] for x in surveys),
                           "distinct_fruit_found": sum(x["distinct"] for x in surveys)}
            del s["frame_time_s_median"], s["capture_time_s_median"]
            report[name][ren] = s
            print(f"== {name} / {ren}: {args.seeds} seeds, {len(timing)} frames (load average "
                  f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)", file=sys.stderr)
            for k, v in s.items():
                print(f"  {k}: {v}", file=sys.stderr)
    write_json(args.json, {"source": "scene", "seeds": args.seeds, "hidden_spur": args.hidden_spur, "load_average": os.getloadavg()[0],
                           "scenarios": report})
    return 0


def main_synthetic(args) -> int:
    report = {}
    for name in ("apple", "citrus"):
        scenario = load_scenario(name)
        camera = CameraModel.from_config(scenario.camera.platform)
        records, truth, fps, times, capture_times = [], [], 0, {"egl": [], "tiny": []}, {"egl": [], "tiny": []}
        for seed in range(args.seeds):
            for ren in ("tiny", "egl"):
                r, t, f, total_s, cap_s = run_one(scenario, seed, ren, camera)
                times[ren].append(total_s)
                capture_times[ren].append(cap_s)
                if ren == "tiny":  # accuracy from one renderer (EGL agrees to 0.1 mm; see the camera test)
                    records += r
                    truth += t
                    fps += f
        s = summarise(records, truth, fps, times)
        s["capture_time_s_median"] = {k: float(np.median(v)) for k, v in capture_times.items()}
        report[name] = s
        print(f"== {name}: {args.seeds} seeds (timings on a shared, loaded machine)", file=sys.stderr)
        for k, v in s.items():
            print(f"  {k}: {v}", file=sys.stderr)
    write_json(args.json, {"seeds": args.seeds, "scenarios": report})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
