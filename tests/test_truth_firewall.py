"""The truth firewall, at run time: the scene's truth accessors raise when the robot's side calls them.

A sensed episode runs to the end on such a scene (its robot side never asks the truth); the privileged
one trips at once (its labelled seam does ask), which shows the guard works."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from tests.helpers.cli import REPO
from workcell.episode.lifecycle import Episode
from workcell.world.scene import Scene

SMALL = REPO / "tests" / "data" / "apple_small.toml"
ROBOT_SIDE = ("workcell/skills/", "workcell/episode/", "perception/", "planning/", "strategy/")


class TruthRead(AssertionError):
    pass


def _guard(name: str) -> None:
    caller = sys._getframe(2)
    path = Path(caller.f_code.co_filename).resolve().as_posix()
    if any(f"/{side}" in path for side in ROBOT_SIDE):
        raise TruthRead(f"{path}:{caller.f_lineno} read the scene's {name}")


def _guarded_scene_class():
    def prop(name):
        def get(self):
            _guard(name)
            return self.__dict__[name]

        def put(self, value):
            self.__dict__[name] = value

        return property(get, put)

    def method(name):
        original = getattr(Scene, name)

        def call(self, *args, **kwargs):
            _guard(name)
            return original(self, *args, **kwargs)

        return call

    names = ("fruit", "fruit_of_body", "fruit_body_ids", "fruit_body_at", "fruit_near", "obstacle_body_ids",
             "detach_events")
    return type("GuardedScene", (Scene,), {"fruits": prop("fruits"), "trees": prop("trees"),
                                           **{n: method(n) for n in names}})


def _run_guarded(world_model: str, monkeypatch):
    """An episode whose scene is guarded from the moment it is built (the robot's first look included)."""
    import workcell.episode.lifecycle as lifecycle

    build, guarded = lifecycle.build, _guarded_scene_class()

    def guarded_build(*args, **kwargs):
        scene = build(*args, **kwargs)
        scene.__class__ = guarded
        return scene

    monkeypatch.setattr(lifecycle, "build", guarded_build)
    episode = Episode(str(SMALL), 1, world_model=world_model)
    try:
        episode.reset()
        return episode.run()
    finally:
        episode.close()


@pytest.mark.slow
def test_a_sensed_episode_never_asks_the_truth(monkeypatch):
    result = _run_guarded("sensed", monkeypatch)
    assert sum(1 for f in result.fruits if f.outcome == "picked") >= 1


@pytest.mark.slow
def test_the_guard_trips_on_the_privileged_robot(monkeypatch):
    with pytest.raises(TruthRead, match="skills/privileged.py"):
        _run_guarded("privileged", monkeypatch)
