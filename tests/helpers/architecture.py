"""The project's import boundaries and its truth rule, checked on the source text (``ast``; nothing imported).

One table, :data:`PACKAGES`, says what each top-level package may import (it mirrors the package table
in README.md and docs/architecture.md); :data:`ROOMS` gives the rank of each room of ``workcell/``: a
room imports only rooms of a lower rank (and itself). :data:`TRUTH_READERS` lists the only places in
``workcell/`` that may read the scene's truth. :func:`check` walks a source tree and returns every
import or truth read that breaks a rule, as :class:`Violation` records naming the file, the line, what
was imported or read, and the rule.

Every import counts: module level, inside functions (lazy), under ``TYPE_CHECKING``, relative, and
``importlib.import_module("name")`` with a literal name.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

STDLIB = frozenset(sys.stdlib_module_names) | {"__future__"}


@dataclass(frozen=True)
class Package:
    """One top-level package of the repository and what it may import."""

    name: str
    project: frozenset[str]
    """The project's other top-level packages it may import (itself always)."""
    third_party: frozenset[str] | None
    """Third-party top-level modules it may import besides the standard library; None: any."""
    pybullet_in: frozenset[str] | None = None
    """The files (repository-relative) that may import pybullet; None: any file the package lets import it."""


LIBRARIES = frozenset({"perception", "planning", "strategy", "urdf", "scenarios"})

PACKAGES: dict[str, Package] = {p.name: p for p in (
    # Simulator-free maths: never pybullet, never the workcell.
    Package("strategy", frozenset(), frozenset({"numpy", "scipy", "torch", "skfuzzy"}), frozenset()),
    # OMPL around an injected validity function; pybullet only in the twin checker.
    Package("planning", frozenset(), frozenset({"numpy", "scipy", "ompl", "pybullet"}),
            frozenset({"planning/pybullet_checker.py"})),
    # Pixels in, estimates out; pybullet only where the camera renders.
    Package("perception", frozenset(), frozenset({"numpy", "scipy", "cv2", "open3d", "pybullet"}),
            frozenset({"perception/capture.py"})),
    # The robot description as data and its generator (yourdfpy, and the numpy and lxml it is built on).
    Package("urdf", frozenset(), frozenset({"yourdfpy", "numpy", "lxml", "trimesh"}), frozenset()),
    # Shipped scenario files and their lookup.
    Package("scenarios", frozenset(), frozenset(), frozenset()),
    # The workcell: everything above; its rooms are layered (ROOMS).
    Package("workcell", LIBRARIES, None),
    # Benchmarks and examples use the library, never the tests.
    Package("benchmarks", LIBRARIES | {"workcell"}, None),
    Package("examples", LIBRARIES | {"workcell"}, None),
    # The tests may import anything.
    Package("tests", LIBRARIES | {"workcell", "benchmarks", "examples"}, None),
)}

ROOMS: dict[str, int] = {
    # workcell's rooms, lowest first. A room imports rooms of a lower rank only; rooms of one rank are
    # siblings and do not import each other.
    "core": 0,       # errors, scenario, output, progress, sim; outcomes and the records both sides exchange
    "robot": 1,      # arm, hand: the robot's own body and encoders
    "world": 2,      # scene, orchard, fruit, bins: the simulator's truth
    "skills": 3,     # the robot side: mover, motion, grasp poses, weighing, sensing
    "referee": 3,    # the referee side: metrics, contact monitor. A sibling of skills: neither imports
                     # the other, so no robot decision can read a verdict and no score depends on the
                     # robot's code; only the episode, above both, holds the two and keeps them apart.
    "episode": 4,    # lifecycle, video: owns the robot side and the referee
    "bench": 5,      # runner, results db, report, reach and perception benchmarks (score against truth)
    "lab": 5,        # grasp lab, grasp table, URDF check
    "top": 6,        # cli.py, commands/, gym_env.py
}
TOP_MODULES = frozenset({"cli", "commands", "gym_env"})
ROOT = "root"
"""``workcell/__init__.py``: imported by every room, so it imports the standard library only, and at
module level nothing at all of the project (its gym-registration hook imports ``workcell.gym_env``
inside a function, only when Gymnasium is already loaded)."""

TRUTH_READERS = (
    "workcell/world/",              # the truth itself
    "workcell/referee/",            # the referee: scores against it
    "workcell/bench/",              # scoring benchmarks
    "workcell/lab/",                # labs on known objects
    "workcell/commands/scene.py",   # `workcell scene` prints the truth
    "workcell/skills/privileged.py",       # the labelled privileged seam (the robot given the truth world)
)
"""The only places in ``workcell/`` that may read the scene's truth (prefixes of repository paths)."""

TRUTH_NAMES = frozenset({
    # Scene
    "fruit_body_at", "fruit_of_body", "fruit_body_ids", "detach_events",
    # Fruit
    "true_diameter_m", "true_dims_m", "traits", "attached", "stowed", "detach_method", "detach_force_n",
    "detach_torque_nm", "detach_cause", "stem_length_m", "anchor_m", "stem_reaction",
    # Bin: which fruit lie in it
    "contents",
})
"""Attributes that exist only on ``Scene`` / ``Fruit`` / ``Bin``: any access is a truth read."""
SCENE_NAMES = frozenset({"fruits", "fruit", "clip", "monitor", "trees", "obstacle_body_ids"})
"""Truth on a receiver named like a scene (``scene.fruits``, ``self.scene.fruit(id)``, which bodies are
wood); the same names on other objects (an episode result's ``fruits``, ``np.clip``) are not."""
FRUIT_NAMES = frozenset({"mass_kg", "density_kg_m3", "position_m", "orientation_xyzw", "velocity_m_s"})
"""Truth on a receiver named like a fruit (``fruit.mass_kg``, ``f.position_m()``,
``scene.fruit(i).position_m()``); a prior's density, a TCP pose's ``position_m`` or a bin's are not."""


@dataclass(frozen=True)
class Violation:
    file: str
    """Repository-relative, with forward slashes."""
    line: int
    what: str
    """The imported module (``workcell.core.errors``) or the truth read (``.fruit_of_body``)."""
    rule: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.what}: {self.rule}"


@dataclass(frozen=True)
class Import:
    module: str
    line: int
    module_level: bool
    name: str | None = None
    """For ``from module import name``: the name, which may be a submodule."""


def check(root: Path) -> list[Violation]:
    """Every import-boundary and truth-rule violation in the source tree at ``root``, sorted."""
    root = Path(root)
    found: list[Violation] = []
    for path in python_files(root):
        rel = path.relative_to(root).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
        found.extend(check_imports(root, rel, tree))
        found.extend(check_truth_reads(rel, tree))
    return sorted(set(found), key=lambda v: (v.file, v.line, v.what))


def python_files(root: Path) -> Iterator[Path]:
    """The ``.py`` files of the packages in :data:`PACKAGES` (virtualenvs and build trees are not ours)."""
    for name in PACKAGES:
        top = root / name
        if top.is_dir():
            yield from sorted(p for p in top.rglob("*.py") if "__pycache__" not in p.parts)


def imports(rel: str, tree: ast.AST) -> Iterator[Import]:
    """Every module ``tree`` imports, absolute, with its line and whether it runs at import time."""
    package = _package_of(rel)
    function_nodes = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                      for n in ast.walk(f) if n is not f}
    for node in ast.walk(tree):
        module_level = id(node) not in function_nodes
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield Import(alias.name, node.lineno, module_level)
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(package, node.module, node.level)
            for alias in node.names:
                yield Import(base, node.lineno, module_level, None if alias.name == "*" else alias.name)
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str) and _last_name(node.func) in ("import_module", "__import__")):
            yield Import(node.args[0].value, node.lineno, module_level)


def check_imports(root: Path, rel: str, tree: ast.AST) -> Iterator[Violation]:
    top = rel.split("/")[0]
    package = PACKAGES[top]
    if top == "workcell" and _room_of_file(rel) is None:
        module = PurePosixPath(rel).with_suffix("").as_posix().replace("/", ".")
        yield Violation(rel, 1, module, f"{rel} is in no room of the table (tests/helpers/architecture.py ROOMS): "
                        "add it there")
    for imp in imports(rel, tree):
        module = _imported_module(root, imp)
        target = module.split(".")[0]
        rule = _import_rule(rel, package, module, target, imp.module_level)
        if rule:
            yield Violation(rel, imp.line, module, rule)


def _import_rule(rel: str, package: Package, module: str, target: str, module_level: bool) -> str | None:
    """The rule ``rel`` breaks by importing ``module`` (top-level ``target``), or None."""
    if _room_of_file(rel) == ROOT and target not in STDLIB and target != "workcell":
        return "workcell/__init__.py imports the standard library only (every `import workcell` pays for it)"
    if target in PACKAGES:
        if target != package.name and target not in package.project:
            allowed = ", ".join(sorted(package.project)) or "none"
            return f"{package.name}/ imports none of the project's other packages but these: {allowed}"
        if package.name == "workcell" and target == "workcell":
            return _room_rule(rel, module, module_level)
        return None
    if target in STDLIB:
        return None
    if target.startswith("pybullet") and package.pybullet_in is not None and rel not in package.pybullet_in:
        where = ", ".join(sorted(package.pybullet_in))
        return f"{package.name}/ imports pybullet " + (f"only in {where}" if where else "never")
    if package.third_party is not None and target not in package.third_party and not target.startswith("pybullet"):
        return f"{package.name}/ imports, besides the standard library, only {', '.join(sorted(package.third_party))}"
    return None


def _room_rule(rel: str, module: str, module_level: bool) -> str | None:
    source, target = _room_of_file(rel), _room_of_module(module)
    if source is None:
        return None  # reported once for the file (check_imports)
    if target is None:
        return f"{module} is in no room of the table (tests/helpers/architecture.py ROOMS)"
    if source == ROOT:
        if module_level:
            return "workcell/__init__.py imports nothing of the project at module level"
        return None
    if target == ROOT or target == source:
        return None
    if ROOMS[target] < ROOMS[source]:
        return None
    if ROOMS[target] == ROOMS[source]:
        return f"workcell rooms {source} and {target} are siblings (rank {ROOMS[source]}): neither imports the other"
    return (f"workcell room {source} (rank {ROOMS[source]}) imports only rooms below it, "
            f"not {target} (rank {ROOMS[target]})")


def _room_of_file(rel: str) -> str | None:
    parts = PurePosixPath(rel).with_suffix("").parts
    return _room_of_parts(parts)


def _room_of_module(module: str) -> str | None:
    return _room_of_parts(tuple(module.split(".")))


def _room_of_parts(parts: tuple[str, ...]) -> str | None:
    if parts[0] != "workcell":
        return None
    if len(parts) == 1 or parts[1] == "__init__":
        return ROOT
    if parts[1] in TOP_MODULES:
        return "top"
    return parts[1] if parts[1] in ROOMS and parts[1] != "top" else None


def check_truth_reads(rel: str, tree: ast.AST) -> Iterator[Violation]:
    """Reads of the scene's truth in ``workcell/`` outside :data:`TRUTH_READERS`."""
    if not rel.startswith("workcell/") or rel.startswith(TRUTH_READERS):
        return
    rule = ("the scene's truth is read only by the referee's side (TRUTH_READERS: world, referee, bench, lab, "
            "commands/scene.py, the privileged seam); the robot side works from its sensors")
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        name, receiver = node.attr, _last_name(node.value)
        truth = (name in TRUTH_NAMES
                 or (name in SCENE_NAMES and receiver is not None and _scene_like(receiver))
                 or (name in FRUIT_NAMES and receiver is not None and _fruit_like(receiver)))
        if truth:
            yield Violation(rel, node.lineno, f".{name}", rule)


def _scene_like(name: str) -> bool:
    return name == "scene" or name.endswith("_scene")


def _fruit_like(name: str) -> bool:
    return name in ("fruit", "fruits", "f") or name.endswith(("_fruit", "_fruits"))


def _last_name(node: ast.AST) -> str | None:
    """The name an expression ends in: ``self.scene`` -> scene, ``scene.fruit(i)`` -> fruit,
    ``fruits[0]`` -> fruits."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return node.attr
    if isinstance(node, (ast.Call, ast.Subscript)):
        return _last_name(node.func if isinstance(node, ast.Call) else node.value)
    return None


def _package_of(rel: str) -> list[str]:
    """The dotted package a file belongs to, as parts (``workcell/core/x.py`` -> workcell, core)."""
    parts = list(PurePosixPath(rel).with_suffix("").parts)
    return parts[:-1]


def _absolute(package: list[str], module: str | None, level: int) -> str:
    if level == 0:
        return module or ""
    base = package[: len(package) - (level - 1)] if level > 1 else package
    return ".".join([*base, *([module] if module else [])])


def _imported_module(root: Path, imp: Import) -> str:
    """The module an import loads: ``from workcell import episode`` loads workcell.episode when ``root``
    holds that module, and ``from workcell import __version__`` loads workcell."""
    if imp.name and imp.module.split(".")[0] in PACKAGES:
        path = root.joinpath(*imp.module.split("."), imp.name)
        if path.with_suffix(".py").is_file() or (path / "__init__.py").is_file():
            return f"{imp.module}.{imp.name}"
    return imp.module
