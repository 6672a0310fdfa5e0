"""Where a perception frame's time goes: capture by what the scene holds, and estimation, CPU per frame.

``python -m benchmarks.perception_frame_time [--seed 0] [--repeats 3] [--renderers tiny,egl] [--json PATH]``

For each shipped scenario and renderer, the real scene (``workcell.world.scene.build``) is captured from
every platform camera (``repeats`` times, the median CPU time is kept), then again after removing, in
turn, the robot, the leaves, the wood, the fruit and the ground: the differences are what each part of
the scene costs to draw, the last row is the renderer's floor for an empty 640x480 frame. Estimation
(``perceive_frame``) is timed on the full scene's frames. One thread for llvmpipe and BLAS; CPU time
(``time.process_time``), so that a loaded machine slows the wall clock, not the figures (much).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe (EGL) on one core, as the goal states
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pybullet as p  # noqa: E402

from perception.capture import capture, select_renderer, tiny_renderer  # noqa: E402
from perception.pipeline import perceive_frame  # noqa: E402
from workcell.core.output import write_json  # noqa: E402
from workcell.core.scenario import load_scenario  # noqa: E402
from workcell.skills.sensing import perception_settings, platform_camera, platform_poses, species_priors  # noqa: E402
from workcell.world.bins import Bin  # noqa: E402
from workcell.world.scene import build  # noqa: E402


def _median_cpu_ms(fn, poses, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        for pose in poses:
            c0 = time.process_time()
            fn(pose)
            times.append(time.process_time() - c0)
    return 1000.0 * float(np.median(times))


def measure(name: str, renderer_name: str, seed: int, repeats: int) -> dict[str, float]:
    """Capture CPU ms with the scene whole and as its parts go, and estimation CPU ms, per frame."""
    scenario = load_scenario(name)
    client = p.connect(p.DIRECT)
    try:
        renderer = select_renderer(client, prefer="egl") if renderer_name == "egl" else tiny_renderer(client)
        scene = build(client, scenario, np.random.default_rng(seed), seed=seed)
        camera, poses = platform_camera(scenario), platform_poses(scenario)
        priors, settings = species_priors(scenario), perception_settings(scenario)

        def shoot(pose):
            return capture(client, camera, pose, renderer)

        shoot(poses[0])  # the first frame compiles shaders / fills caches
        frames = [shoot(pose) for pose in poses]
        out = {"capture_ms": _median_cpu_ms(shoot, poses, repeats)}
        est = []
        for _ in range(repeats):
            for frame in frames:
                c0 = time.process_time()
                perceive_frame(frame, priors, settings)
                est.append(time.process_time() - c0)
        out["estimate_ms"] = 1000.0 * float(np.median(est))

        def remove(bodies) -> None:
            for body in bodies:
                p.removeBody(body, physicsClientId=client)

        parts = [
            ("robot", [scene.robot.body_id] if scene.robot is not None else []),
            ("bins", [b.body_id for b in scene.bins if isinstance(b, Bin)]),
            ("leaves", [b for tree in scene.trees for b in tree.leaf_body_ids]),
            ("wood", [tree.wood_body_id for tree in scene.trees]),
            ("fruit", [f.body_id for f in scene.fruits if not getattr(f, "stowed", False)]),
            ("ground", [scene.ground_id]),
        ]
        previous = out["capture_ms"]
        for part, bodies in parts:
            remove(bodies)
            now = _median_cpu_ms(shoot, poses, repeats)
            out[f"draw_{part}_ms"] = previous - now
            previous = now
        out["empty_frame_ms"] = previous
        return out
    finally:
        p.disconnect(physicsClientId=client)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--renderers", default="tiny,egl")
    ap.add_argument("--scenarios", default="apple,citrus")
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args(argv)
    report: dict[str, dict[str, dict[str, float]]] = {}
    for name in [s for s in args.scenarios.split(",") if s]:
        report[name] = {}
        for ren in [r for r in args.renderers.split(",") if r]:
            figures = measure(name, ren, args.seed, args.repeats)
            report[name][ren] = figures
            print(f"== {name} / {ren} (seed {args.seed}, load average {os.getloadavg()[0]:.1f} on "
                  f"{os.cpu_count()} cores): CPU ms per 640x480 frame", file=sys.stderr)
            for k, v in figures.items():
                print(f"  {k}: {v:.1f}", file=sys.stderr)
    write_json(args.json, {"seed": args.seed, "load_average": os.getloadavg()[0], "scenarios": report})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
