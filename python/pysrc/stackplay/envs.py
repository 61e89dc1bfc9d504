"""The stacking world as gymnasium environments: one world (``StackEnv``, registered as
``stackplay/Stack-v0``) and many stepped together in Rust (``VecStackEnv``)."""

from __future__ import annotations

from typing import Any, Optional, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces

from . import _core


def _action(action: Any) -> list:
    """An action as a flat list of floats (its shape is checked in Rust)."""
    return np.asarray(action, dtype=np.float64).ravel().tolist()


class StackEnv(gymnasium.Env):
    """One object stacked on the scene's destination: one attempt per ``step``.

    The action is a point of ``Box(-1, 1, (2,))``, mapped to the scene's action range
    ``[0, n]^2`` (as ``stacker_env.py`` maps BabyVW's). The observation is the components the
    scene's agent observes (stack height, the centre of gravity's x and z relative to the
    destination; beyond the action area's width it reads as the bound), the reward and the
    episode's end the scene's rules. ``reset(seed=S)``
    starts a fresh world whose episodes are those of ``stackplay run --seed S``; ``info``
    holds the attempt's record row and its outcome.
    """

    metadata = {"render_modes": []}

    def __init__(self, scene: str = "scenes/paper.ron", object: str = "cube"):
        super().__init__()
        self._env = _core.Env(str(scene), object)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        low, high = self._env.obs_bounds
        self._low, self._high = low, high
        self.observation_space = spaces.Box(
            np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32), dtype=np.float32
        )
        self.scene = str(scene)
        self.object = object

    @property
    def action_bound(self) -> float:
        """The scene's action range n: an action's [-1, 1] maps to [0, n]."""
        return self._env.action_bound

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if seed is None and not getattr(self, "_started", False):
            seed = 0
        self._started = True
        return self._observe(self._env.reset(seed)), {}

    def step(self, action):
        obs, reward, terminated, truncated, info = self._env.step(_action(action))
        return self._observe(obs), float(reward), terminated, truncated, info

    def _observe(self, obs: list) -> np.ndarray:
        """The observation within the space's bounds (the record keeps the true values)."""
        return np.array(
            [min(max(v, lo), hi) for v, lo, hi in zip(obs, self._low, self._high)],
            dtype=np.float32,
        )


class VecStackEnv:
    """``num_envs`` worlds of one object, each on its own Rust thread, stepped together with
    the GIL released. A world whose episode ends starts its next one at once, in the same
    call into Rust (its last observation in ``infos[i]["final_observation"]``), as SB3's
    vector environments do.
    World ``i``'s episode ``k`` is seeded ``episode_seed(seed, k * num_envs + i)``.
    """

    def __init__(self, scene: str = "scenes/paper.ron", object: str = "cube", num_envs: int = 2):
        self._env = _core.VecEnv(str(scene), object, int(num_envs))
        self.num_envs = int(num_envs)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._seed = 0
        self._episodes = [0] * self.num_envs

    def _seed_of(self, i: int, episode: int) -> int:
        return _core.episode_seed(self._seed, episode * self.num_envs + i)

    def reset(self, seed: Optional[int] = None) -> np.ndarray:
        if seed is not None:
            self._seed = int(seed)
        self._episodes = [0] * self.num_envs
        seeds = [self._seed_of(i, 0) for i in range(self.num_envs)]
        return np.asarray(self._env.reset(seeds), dtype=np.float32)

    def step(self, actions: Sequence) -> tuple:
        acts = np.asarray(actions, dtype=np.float64)
        if acts.ndim != 2:
            raise ValueError(f"actions of shape {acts.shape}: expected ({self.num_envs}, 2)")
        next_seeds = [self._seed_of(i, self._episodes[i] + 1) for i in range(self.num_envs)]
        steps = self._env.step(acts.tolist(), next_seeds)
        obs = np.asarray([s[0] for s in steps], dtype=np.float32)
        rewards = np.asarray([s[1] for s in steps], dtype=np.float64)
        terminated = np.asarray([s[2] for s in steps], dtype=bool)
        truncated = np.asarray([s[3] for s in steps], dtype=bool)
        infos = [s[4] for s in steps]
        for i, s in enumerate(steps):
            if s[5] is not None:
                infos[i]["final_observation"] = obs[i].copy()
                obs[i] = s[5]
                self._episodes[i] += 1
        return obs, rewards, terminated, truncated, infos
