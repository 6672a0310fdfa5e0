"""A Gymnasium environment for learning the grasp choice: ``workcell/FruitPick-v0``.

One Gymnasium episode is one workcell episode of a scenario: the orchard section built from the
episode's seed, its fruit visited in the workcell's order. Each step is one pick attempt on the
current target fruit:

- observation: ``{"image": wrist-camera RGB (uint8, resized to ``image_size_px``), "attributes":
  the measured attributes as float32}`` (see :data:`ATTRIBUTE_NAMES`); measured by perception from
  rendered images, never the simulator's truth;
- action: ``Discrete(6)``, action ``a`` is hand configuration ``a + 1`` (the paper's table, docs/robot.md);
- reward: from the attempt's outcome (:data:`REWARD`). One attempt per fruit: the next step is the
  next fruit, so every reward belongs to one choice on one observation (``workcell run`` keeps the
  paper's retry loop with the chooser's ranking). Fruit the arm cannot reach are recorded by the
  episode and never offered.
- ``terminated`` when no target is left; ``truncated`` after ``max_steps`` attempts.

Gymnasium is an optional extra. This module imports without it (``register`` then does nothing),
and it imports no simulator code until an environment is made, so ``import workcell`` stays lean.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from workcell.core.outcomes import Outcome

try:
    import gymnasium as gym
    from gymnasium import spaces

    _EnvBase: type = gym.Env
except ImportError:  # the 'gym' extra is not installed
    gym = None
    spaces = None
    _EnvBase = object

log = logging.getLogger(__name__)

ENV_ID = "workcell/FruitPick-v0"
CONFIGURATIONS = 6

ATTRIBUTE_NAMES = (
    "dim_1_m", "dim_2_m", "dim_3_m",   # a1: the approximating box's edges, largest first
    "weight_kg",                        # a2: estimated from the volume and the species' density
    "volume_m3",                        # a3
    "rotative",                         # a4: 1.0 when the surface is a body of revolution
    "free_space",                       # a5: 1.0 when an approach direction leaves room for the hand
    "visible_fraction",                 # how much of the fruit's outline perception saw
    "confidence",                       # perception's own 0..1 confidence
)
_ATTRIBUTE_HIGH = np.array([0.3, 0.3, 0.3, 2.0, 0.01, 1.0, 1.0, 1.0, 1.0], dtype=np.float32)

REWARD = {
    Outcome.PICKED: 1.0,          # in the hand, detached, and placed
    Outcome.MISSED: -0.2,         # the grasp did not hold; the fruit is still on the tree
    Outcome.DROPPED: -0.5,        # lost on the way to the bin
    Outcome.DAMAGED: -1.0,        # bruised: worse than leaving it
    Outcome.UNREACHABLE: 0.0,     # not the grasp's fault
    Outcome.NOT_DETECTED: 0.0,
}


def register() -> None:
    """Register ``workcell/FruitPick-v0`` with Gymnasium when it is installed (idempotent)."""
    if gym is None:
        return
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="workcell.gym_env:FruitPickEnv", max_episode_steps=None)


class FruitPickEnv(_EnvBase):
    """Choose one of six grasp configurations for each fruit the workcell perceives."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        scenario: str = "apple",
        render_mode: str | None = None,
        image_size_px: tuple[int, int] = (96, 96),
        max_steps: int = 200,
    ) -> None:
        if gym is None:
            raise ImportError("FruitPickEnv needs the optional 'gym' extra: pip install 'fruit-workcell[gym]'")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not one of {self.metadata['render_modes']}")
        height, width = (int(v) for v in image_size_px)
        if height < 8 or width < 8:
            raise ValueError(f"image_size_px {image_size_px!r} must be at least 8 x 8")
        if int(max_steps) < 1:
            raise ValueError(f"max_steps {max_steps!r} must be >= 1")
        from workcell.core.scenario import load_scenario

        self.scenario = load_scenario(scenario)  # bad names and files fail here, not at reset
        self.render_mode = render_mode
        self.image_size_px = (height, width)
        self.max_steps = int(max_steps)
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, shape=(height, width, 3), dtype=np.uint8),
                "attributes": spaces.Box(np.zeros_like(_ATTRIBUTE_HIGH), _ATTRIBUTE_HIGH, dtype=np.float32),
            }
        )
        self.action_space = spaces.Discrete(CONFIGURATIONS)
        self._episode = None
        self._target = None
        self._steps = 0
        self._last_rgb = np.zeros((height, width, 3), dtype=np.uint8)

    # --- observation ----------------------------------------------------------------------------
    def _observation(self, target: Any) -> dict[str, np.ndarray]:
        import cv2

        if target is None:  # nothing left: an all-zero observation, as Gymnasium expects one
            image = np.zeros((*self.image_size_px, 3), dtype=np.uint8)
            attributes = np.zeros(len(ATTRIBUTE_NAMES), dtype=np.float32)
        else:
            rgb = np.asarray(target.wrist_rgb, dtype=np.uint8)
            height, width = self.image_size_px
            image = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
            m = target.measurement
            values = [*m.dims_m, m.weight_kg, m.volume_m3, float(m.rotative), float(m.free_space),
                      m.visible_fraction, m.confidence]
            attributes = np.clip(np.asarray(values, dtype=np.float32), 0.0, _ATTRIBUTE_HIGH)
        self._last_rgb = image
        return {"image": image, "attributes": attributes}

    def _info(self, outcome: Any = None) -> dict[str, Any]:
        info: dict[str, Any] = {"steps": self._steps}
        if self._target is not None:
            info["fruit_id"] = getattr(self._target, "fruit_id", None)
        if outcome is not None:
            info["outcome"] = outcome.outcome
            info["configuration"] = outcome.configuration
        return info

    # --- Gymnasium API --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        from workcell.episode import Episode

        self._close_episode()
        # The workcell episode's seed comes from the env's generator: reset(seed=s) fixes it, and a
        # reset without a seed continues the sequence, so every episode differs but all are replayable.
        episode_seed = int(self.np_random.integers(0, 2**31 - 1))
        self._episode = Episode(self.scenario, episode_seed)
        self._episode.reset()
        self._steps = 0
        self._target = self._episode.next_target()
        return self._observation(self._target), self._info()

    def step(self, action):
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space} (configurations 1-6 are 0-5)")
        if self._target is None:
            raise RuntimeError("the episode has ended: call reset()")
        outcome = self._episode.attempt(int(action) + 1, await_landing=True)  # the reward needs the landing
        self._steps += 1
        reward = REWARD.get(outcome.outcome, 0.0)
        self._target = self._episode.next_target()
        terminated = self._target is None
        truncated = not terminated and self._steps >= self.max_steps
        return self._observation(self._target), float(reward), terminated, truncated, self._info(outcome)

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the wrist camera's latest picture (what the agent saw last)."""
        if self.render_mode != "rgb_array":
            return None
        return self._last_rgb.copy()

    def _close_episode(self) -> None:
        if self._episode is not None:
            self._episode.close()
            self._episode = None

    def close(self) -> None:
        self._close_episode()
        super().close()


register()  # importing this module (as gymnasium.make("workcell.gym_env:...") does) registers the env
