"""The ``workcell`` console script: one argument parser for the whole command-line contract.

Each sub-command lives in ``workcell/commands/<name>.py`` as ``run(args) -> int`` and is imported only
when it is used, so ``workcell strategy ...`` never loads pybullet. Exit codes: 0 done, 2 bad input
(one line on standard error naming the file, the field and the problem), 1 internal failure.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import math
import os
import sys
from collections.abc import Sequence

from perception.depth_sensor import SENSORS
from perception.errors import PerceptionInputError
from workcell.core.errors import InputError
from workcell.core.native import native_stderr_discarded, native_stdout_discarded_python_stdout_kept

log = logging.getLogger("workcell")


class OneLineParser(argparse.ArgumentParser):
    """argparse prints usage plus an error; the contract wants one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


# --- argument types: every number a user types is checked here, with the option's name -------------


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def positive_float(text: str) -> float:
    value = _finite(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def nonnegative_float(text: str) -> float:
    value = _finite(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return value


def seed_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def _writable_place(text: str, *, directory: bool) -> str:
    """An output path the command will be able to write: checked before any work starts, so a typo
    costs one line and exit code 2, not a traceback after a long run. The path may not exist yet
    (missing folders are created); the nearest folder that exists must be writable."""
    if not text:
        raise argparse.ArgumentTypeError("an empty path")
    path = os.path.abspath(text)
    if os.path.isdir(path) and not directory:
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, not a file")
    if os.path.exists(path) and not os.path.isdir(path) and directory:
        raise argparse.ArgumentTypeError(f"{text!r} is a file, not a folder")
    parent = path if directory else os.path.dirname(path)
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise argparse.ArgumentTypeError(f"{text!r}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text!r}: {parent} is not writable")
    return text


def output_file(text: str) -> str:
    return _writable_place(text, directory=False)


def output_json(text: str) -> str:
    """``--json``: an output file, or ``-`` for standard output."""
    return text if text == "-" else output_file(text)


def output_dir(text: str) -> str:
    return _writable_place(text, directory=True)


def sizes_m(text: str) -> tuple[float, ...]:
    """``M[,M,M]``: one to three positive finite sizes in metres."""
    parts = [p for p in text.split(",")]
    if not 1 <= len(parts) <= 3 or any(not p.strip() for p in parts):
        raise argparse.ArgumentTypeError(f"{text!r} must be one to three sizes in metres, comma-separated")
    return tuple(positive_float(p.strip()) for p in parts)


CHECK_DISTANCES_MAX = 16
"""``camera-check --distance``: at most this many distances (each is one render)."""
CHECK_DISTANCE_MAX_M = 20.0
"""``camera-check --distance``: the farthest distance; the RealSense D400 range ends near 10 m (datasheet:
0.11-10 m+), and the renderer's plate and far plane grow with the distance."""


def distances_m(text: str) -> tuple[float, ...]:
    """``M,M,...``: one to ``CHECK_DISTANCES_MAX`` distances in metres, each > 0 and <= 20 m."""
    parts = [p.strip() for p in text.split(",")]
    if not 1 <= len(parts) <= CHECK_DISTANCES_MAX or any(not p for p in parts):
        raise argparse.ArgumentTypeError(
            f"{text!r} must be 1 to {CHECK_DISTANCES_MAX} distances in metres, comma-separated")
    out = tuple(positive_float(p) for p in parts)
    for value in out:
        if value > CHECK_DISTANCE_MAX_M:
            raise argparse.ArgumentTypeError(f"{value:g} m is beyond {CHECK_DISTANCE_MAX_M:g} m")
    return out


def configuration(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a configuration number 1-6") from None
    if not 1 <= value <= 6:
        raise argparse.ArgumentTypeError(f"{value} is not a configuration; choose 1-6")
    return value


def _planner_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError("give at least one planner name")
    return names


# --- the parser ------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="workcell", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages to stderr")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

    def json_opt(p: argparse.ArgumentParser) -> None:
        p.add_argument("--json", type=output_json, metavar="PATH", help="write one JSON document here ('-' for stdout)")

    def scenario_opt(p: argparse.ArgumentParser) -> None:
        p.add_argument("scenario", metavar="SCENARIO", help="'apple', 'citrus' or a scenario TOML file")

    def world_model_opt(p: argparse.ArgumentParser) -> None:
        p.add_argument("--world-model", choices=("sensed", "privileged"), default=None,
                       help="what the robot plans against: its own depth map ('sensed') or the simulator's "
                            "truth ('privileged', an upper bound); default: the scenario's episode.world_model")

    def seed_opt(p: argparse.ArgumentParser, text: str = "seeds the scene and every random choice (default 0)") -> None:
        p.add_argument("--seed", type=seed_int, default=0, help=text)

    p = sub.add_parser("run", help="run pick-and-place episodes on a scenario")
    scenario_opt(p)
    p.add_argument("--episodes", type=positive_int, default=1, help="how many episodes, one seed each (default 1)")
    seed_opt(p, "first seed; episode k uses seed + k (default 0)")
    json_opt(p)
    p.add_argument("--video", type=output_file, metavar="PATH", help="write an MP4 of the arm at work")
    p.add_argument("--gui", action="store_true", help="open pybullet's GUI (needs a display)")
    world_model_opt(p)

    p = sub.add_parser("bench", help="throughput benchmark over many seeded episodes")
    scenario_opt(p)
    p.add_argument("--episodes", type=positive_int, default=4, help="how many episodes, one seed each (default 4)")
    seed_opt(p, "first seed; episodes use seed, seed+1, ... (default 0)")
    p.add_argument("--workers", type=positive_int, default=1,
                   help="episodes run at once, one process (or Dask worker) each (default 1)")
    p.add_argument("--backend", choices=("process", "dask"), default="process",
                   help="a local process pool (default) or a Dask cluster")
    p.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler address (default: a LocalCluster)")
    p.add_argument("--db", type=output_file, metavar="PATH", help="SQLite results database (resumable)")
    p.add_argument("--report", type=output_dir, metavar="DIR", help="write a Markdown report with plots here")
    world_model_opt(p)
    json_opt(p)

    p = sub.add_parser("scene", help="build a scenario's scene and report its ground truth")
    scenario_opt(p)
    seed_opt(p)
    json_opt(p)
    p.add_argument("--image", type=output_file, metavar="PATH", help="write an overview picture (PNG)")

    p = sub.add_parser("perceive", help="detect and measure fruit from the platform camera")
    scenario_opt(p)
    seed_opt(p)
    json_opt(p)
    p.add_argument("--image", type=output_file, metavar="PATH", help="write the annotated camera picture (PNG)")

    p = sub.add_parser("camera-check", help="a depth sensor model on a flat target, beside its published figures")
    p.add_argument("--sensor", required=True, choices=tuple(SENSORS), metavar="NAME",
                   help=f"the depth sensor model: {', '.join(SENSORS)}")
    p.add_argument("--distance", type=distances_m, default=(0.5, 1.0, 2.0), metavar="M,M,...",
                   help="target distances in metres (default 0.5,1,2)")
    seed_opt(p, "seeds the sensor's noise (default 0)")
    json_opt(p)

    p = sub.add_parser("grasp", help="the grasp lab: one configuration on one object")
    p.add_argument("--configuration", type=configuration, required=True, metavar="1-6",
                   help="the grasp configuration (docs/robot.md: 1 parallel pinch ... 6 parallel pull)")
    p.add_argument("--object", choices=("sphere", "ellipsoid", "cylinder", "box"), required=True,
                   help="the object's shape")
    p.add_argument("--size", type=sizes_m, required=True, metavar="M[,M,M]",
                   help="sphere: diameter; ellipsoid/box: three extents; cylinder: diameter,length")
    p.add_argument("--mass", type=positive_float, default=0.2, metavar="KG", help="the object's mass (default 0.2)")
    p.add_argument("--pull", type=nonnegative_float, default=0.0, metavar="N",
                   help="pull along the approach axis for 1 s after gravity")
    p.add_argument("--force", type=positive_float, default=None, metavar="N",
                   help="grip force per finger (default: the hand's nominal force)")
    p.add_argument("--image", type=output_file, metavar="PATH", help="write a picture of the grasp (PNG)")
    json_opt(p)

    p = sub.add_parser("grasp-table", help="try all six configurations on every species and grade")
    scenario_opt(p)
    seed_opt(p)
    json_opt(p)

    p = sub.add_parser("plan-bench", help="benchmark OMPL planners on reach queries to fruit")
    scenario_opt(p)
    p.add_argument("--queries", type=positive_int, default=20, help="reach queries per planner (default 20)")
    p.add_argument("--planners", type=_planner_list, default=["RRTConnect"], metavar="NAME,...",
                   help="OMPL planners to compare (default RRTConnect)")
    p.add_argument("--time-limit", type=positive_float, default=1.0, metavar="S",
                   help="planning time per query (default 1 s)")
    world_model_opt(p)
    seed_opt(p)
    p.add_argument("--log", type=output_file, metavar="PATH", help="write OMPL's benchmark log format")
    json_opt(p)

    p = sub.add_parser("strategy", help="the grasp-strategy model (rough sets and neural networks)")
    ssub = p.add_subparsers(dest="strategy_command", required=True, parser_class=OneLineParser)
    q = ssub.add_parser("reduct", help="rough-set reducts, core and minimal rules of a decision table")
    q.add_argument("--table", required=True, metavar="CSV", help="the decision table (the paper's columns)")
    json_opt(q)
    q = ssub.add_parser("train", help="train BP, RBF and PNN on a decision table")
    q.add_argument("--table", metavar="CSV", help="default: the paper's Table 1")
    q.add_argument("--model", type=output_file, metavar="PATH", help="where to save the model (JSON)")
    q.add_argument("--seed", type=seed_int, default=0, help="seeds c-means and BP initialisation (default 0)")
    q.add_argument("--a1-order", choices=("table", "paper-text"), default="table",  # strategy.a1_order.A1_ORDERS
                   help="a1 numbering: table = 0 compact/1 flat/2 slender (default), paper-text = 0 slender/1 medium/2 flat")
    q = ssub.add_parser("evaluate", help="score the networks on an examination table")
    q.add_argument("--table", required=True, metavar="CSV", help="the examination table to score on")
    q.add_argument("--model", metavar="PATH", help="a trained model (default: the shipped model)")
    q.add_argument("--plot", type=output_file, metavar="PNG", help="write a picture of the predictions")
    json_opt(q)

    p = sub.add_parser("urdf", help="the robot description")
    usub = p.add_subparsers(dest="urdf_command", required=True, parser_class=OneLineParser)
    usub.add_parser("build", help="regenerate urdf/*.urdf and *.srdf")
    usub.add_parser("check", help="validate the URDF (check_urdf, yourdfpy, pybullet, kinematics)")

    return parser


_MODULES = {
    "run": "run",
    "bench": "bench",
    "scene": "scene",
    "perceive": "perceive",
    "camera-check": "camera_check",
    "grasp": "grasp",
    "grasp-table": "grasp_table",
    "plan-bench": "plan_bench",
    "strategy": "strategy",
    "urdf": "urdf",
}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    with native_stdout_discarded_python_stdout_kept():
        if args.command != "strategy" and "pybullet" not in sys.modules:
            with native_stderr_discarded():  # pybullet's build-time banner: bad input stays one line
                importlib.import_module("pybullet")
        try:
            module = importlib.import_module(f"workcell.commands.{_MODULES[args.command]}")
            return int(module.run(args) or 0)
        except (InputError, PerceptionInputError) as exc:  # perception's own: it may not import workcell
            sys.stderr.write(f"workcell {args.command}: {exc}\n")
            return 2
        except KeyboardInterrupt:
            sys.stderr.write("interrupted\n")
            return 130


if __name__ == "__main__":
    raise SystemExit(main())
