"""``workcell/FruitPick-v0``: Gymnasium's own checker, same-seed replay, bad actions, lean import."""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from scenarios import shipped_names
from tests.helpers.bench import small_scenario
from tests.helpers.cli import REPO
from workcell.gym_env import ENV_ID, FruitPickEnv, register

ROLLOUT_STEPS = 3


@pytest.fixture(scope="module", params=shipped_names())
def scenario(request, tmp_path_factory) -> str:
    """Each shipped scenario, shrunk to two fruit (tests.helpers.bench.small_scenario) to keep resets cheap."""
    return str(small_scenario(request.param, tmp_path_factory.mktemp(request.param)))


def _make(scenario: str, **kwargs) -> gymnasium.Env:
    register()
    return gymnasium.make(ENV_ID, scenario=scenario, render_mode="rgb_array", **kwargs)


def _rollout(scenario: str, seed: int) -> list[tuple]:
    env = _make(scenario)
    try:
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        trace = [(obs["image"].copy(), obs["attributes"].copy(), 0.0, False, False, info.get("fruit_id"))]
        for _ in range(ROLLOUT_STEPS):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            trace.append((obs["image"].copy(), obs["attributes"].copy(), reward, terminated, truncated,
                          info.get("outcome")))
            if terminated or truncated:
                break
        return trace
    finally:
        env.close()


@pytest.mark.slow
def test_check_env_passes(scenario):
    env = _make(scenario)
    try:
        check_env(env.unwrapped, skip_render_check=False)
    finally:
        env.close()


@pytest.mark.slow
def test_two_same_seed_rollouts_are_identical(scenario):
    first, second = _rollout(scenario, seed=5), _rollout(scenario, seed=5)
    assert len(first) == len(second)
    for step, (a, b) in enumerate(zip(first, second, strict=True)):
        assert np.array_equal(a[0], b[0]), f"image differs at step {step}"
        assert np.array_equal(a[1], b[1]), f"attributes differ at step {step}"
        assert a[2:] == b[2:], f"reward/termination/outcome differ at step {step}: {a[2:]} vs {b[2:]}"


@pytest.mark.slow
def test_observation_is_measured_and_render_is_the_wrist_image(scenario):
    env = _make(scenario)
    try:
        obs, _ = env.reset(seed=1)
        assert env.observation_space.contains(obs)
        assert obs["image"].std() > 1.0, "the wrist camera should see something"
        assert obs["attributes"][0] > 0.02, "a fruit's largest dimension is measured in metres"
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.shape == obs["image"].shape
        for bad in (6, -1, np.nan, 2.5):
            with pytest.raises(ValueError):
                env.step(bad)
    finally:
        env.close()


def test_bad_constructor_arguments_raise():
    with pytest.raises(ValueError):
        FruitPickEnv("apple", render_mode="human")
    with pytest.raises(ValueError):
        FruitPickEnv("apple", image_size_px=(4, 4))
    with pytest.raises(ValueError):
        FruitPickEnv("apple", max_steps=0)


def test_register_is_idempotent_and_makes_the_shipped_scenarios():
    register()
    register()
    assert gymnasium.spec(ENV_ID).entry_point == "workcell.gym_env:FruitPickEnv"
    env = gymnasium.make(ENV_ID, scenario="apple")  # the call; no reset, so no simulator yet
    assert env.action_space == gymnasium.spaces.Discrete(6)
    assert env.observation_space["image"].shape == (96, 96, 3)
    env.close()


def test_module_imports_and_registers_nothing_without_gymnasium():
    code = (
        "import sys; sys.modules['gymnasium'] = None\n"
        "import workcell, workcell.gym_env as g\n"
        "g.register()\n"
        "assert 'pybullet' not in sys.modules, 'importing the env module must not load the simulator'\n"
        "try:\n    g.FruitPickEnv()\nexcept ImportError as e:\n    print('needs extra:', e)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "needs extra" in proc.stdout
