"""The import boundaries and the truth rule of docs/architecture.md, checked on the source (nothing imported).

The rules are in :mod:`tests.helpers.architecture` (one table); this file runs them on the repository,
and on small trees built to break each rule, so that a checker which found nothing would fail here too.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.helpers.architecture import check

REPO = Path(__file__).resolve().parents[1]

@pytest.fixture(scope="module")
def repository_violations():
    return check(REPO)


def test_the_repository_keeps_its_boundaries(repository_violations):
    assert not repository_violations, "import-boundary or truth-rule violations:\n" + "\n".join(
        map(str, repository_violations))


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        for parent in path.relative_to(root).parents:
            if parent != Path(".") and not (root / parent / "__init__.py").exists():
                (root / parent / "__init__.py").write_text("")
        path.write_text(text)
    return root


# Each file below breaks one rule (the rule's words expected in the message); BROKEN builds them all in
# one tree, with CLEAN files beside them that keep every rule.
BROKEN = {
    "perception/x.py": ("from workcell.core.errors import InputError\n", "perception/ imports none"),
    "workcell/core/y.py": ("import workcell.episode\n", "room core (rank 0) imports only rooms below it"),
    "strategy/lazy.py": ("def f():\n    import pybullet as p\n    return p\n", "strategy/ imports pybullet never"),
    "planning/other.py": ("import pybullet\n", "planning/ imports pybullet only in planning/pybullet_checker.py"),
    "perception/render.py": ("from pybullet import getCameraImage\n", "only in perception/capture.py"),
    "strategy/plan.py": ("from planning import plan\n", "strategy/ imports none"),
    "urdf/gen.py": ("def f():\n    from workcell.robot import arm\n", "urdf/ imports none"),
    "workcell/skills/judge.py": ("from ..referee.metrics import summarize\n", "siblings"),
    "workcell/referee/peek.py": ("from workcell.skills import mover\n", "siblings"),
    "workcell/robot/dyn.py": ("import importlib\nm = importlib.import_module('workcell.world.scene')\n",
                              "room robot (rank 1) imports only rooms below it"),
    "workcell/episode/up.py": ("from workcell.bench import runner\n", "room episode (rank 4)"),
    "workcell/__init__.py": ("import numpy\n", "workcell/__init__.py imports the standard library only"),
    "benchmarks/b.py": ("from tests.helpers.bench import toy_episode\n", "benchmarks/ imports none"),
    "strategy/cv.py": ("import cv2\n", "strategy/ imports, besides the standard library, only"),
    "workcell/skills/cheat.py": ("def target(scene, centre):\n    return scene.fruit_body_at(centre)\n",
                                 "the scene's truth"),
    "workcell/episode/peek.py": ("def done(self):\n    return [f.id for f in self.scene.fruits]\n", "truth"),
    "workcell/skills/where.py": ("def at(scene, i):\n    return scene.fruit(i).position_m()\n", "truth"),
    "workcell/top_cheat.py": ("x = 1\n", "is in no room of the table"),
}
CLEAN = {
    "planning/pybullet_checker.py": "import pybullet\nimport numpy\n",
    "perception/capture.py": "import pybullet\nfrom perception import camera\n",
    "perception/camera.py": "import cv2\n",
    "workcell/referee/metrics.py": "def summarize(fruits):\n    return [f.true_diameter_m for f in fruits]\n",
    "workcell/referee/score.py": "from workcell.world.scene import Scene\n\ndef s(scene):\n    return scene.fruits\n",
    "workcell/world/scene.py": "from workcell.robot.arm import Robot\nfrom workcell.core import errors\n",
    "workcell/robot/arm.py": "import pybullet\nimport urdf\n",
    "workcell/skills/mover.py": ("from planning import plan\nfrom workcell.world.bins import Bin\n\n"
                                 "def go(pose, result):\n    return pose.position_m, result.fruits, np.clip(1, 0, 2)\n"),
    "workcell/episode/run.py": "from workcell.skills import mover\nfrom workcell.referee import metrics\n",
    "workcell/bench/runner.py": "from workcell.episode import run\nfrom workcell import __version__\n",
    "workcell/cli.py": "from workcell.bench import runner\nfrom workcell.lab import grasp\n",
    "workcell/lab/grasp.py": "from workcell.robot import arm\n",
    "workcell/world/bins.py": "",
    "workcell/skills/privileged.py": "def truth(scene):\n    return scene.fruit_body_ids()\n",
    "workcell/skills/bins.py": "def aim(bin_, pose):\n    return bin_.position_m(), pose.position_m, bin_.drop_point_m()\n",
}


@pytest.fixture(scope="module")
def broken_tree(tmp_path_factory):
    files = {rel: text for rel, (text, _) in BROKEN.items()}
    files["workcell/__init__.py"] = BROKEN["workcell/__init__.py"][0] + "def hook():\n    from workcell import cli\n"
    return _tree(tmp_path_factory.mktemp("broken"), {**CLEAN, **files})


@pytest.mark.parametrize("rel", sorted(BROKEN))
def test_a_tree_built_to_break_a_rule_is_reported(broken_tree, rel):
    expected = BROKEN[rel][1]
    found = [v for v in check(broken_tree) if v.file == rel]
    assert found, f"{rel} breaks a rule ({expected!r}) but the checker reported nothing for it"
    assert any(expected in v.rule for v in found), f"{rel}: expected {expected!r}, got {[str(v) for v in found]}"
    for v in found:
        assert str(v).startswith(f"{rel}:{v.line}: {v.what}: "), str(v)


def test_the_clean_files_of_that_tree_are_not_reported(broken_tree):
    reported = {v.file for v in check(broken_tree)}
    assert not reported & set(CLEAN), sorted(reported & set(CLEAN))
    assert reported == set(BROKEN)


def test_the_message_names_file_line_import_and_rule(tmp_path):
    _tree(tmp_path, {"perception/x.py": "import numpy\n\n\ndef f():\n    from workcell.core.errors import InputError\n"})
    (violation,) = check(tmp_path)
    assert (violation.file, violation.line, violation.what) == ("perception/x.py", 5, "workcell.core.errors")
    assert str(violation) == f"perception/x.py:5: workcell.core.errors: {violation.rule}"
    assert "perception/" in violation.rule


def test_the_root_may_import_the_top_lazily_but_not_at_module_level(tmp_path):
    _tree(tmp_path, {"workcell/__init__.py": "import sys\n\ndef hook():\n    from workcell.gym_env import register\n",
                     "workcell/gym_env.py": ""})
    assert check(tmp_path) == []
    (tmp_path / "workcell/__init__.py").write_text("from workcell.gym_env import register\n")
    (violation,) = check(tmp_path)
    assert "at module level" in violation.rule
    (tmp_path / "workcell/__init__.py").write_text("def hook():\n    from perception import camera\n")
    (violation,) = check(tmp_path)
    assert "standard library only" in violation.rule
