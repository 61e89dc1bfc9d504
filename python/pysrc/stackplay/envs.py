"""The stacking world as gymnasium environments: one world (``StackEnv``, registered as
``stackplay/Stack-v0``), many stepped together in Rust (``VecStackEnv``), and many stepped
each as soon as its action comes (``AsyncStackEnv``)."""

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
    holds the attempt's record row and its outcome. Without ``object``, the object is the
    scene's destination kind (a cube on a cube in ``scenes/paper.ron``); so for the vector
    envs.
    """

    metadata = {"render_modes": []}

    def __init__(self, scene: str = "scenes/paper.ron", object: Optional[str] = None):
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
    """``num_envs`` worlds of one object stepped together in Rust with the GIL released. A
    world whose episode ends starts its next one at once, in the same
    call into Rust (its last observation in ``infos[i]["final_observation"]``), as SB3's
    vector environments do.
    World ``i``'s episode ``k`` is seeded ``episode_seed(seed, k * num_envs + i)``. World 0
    runs on the calling thread and each other on its own, so use the env from the thread
    that made it.

    Each step waits for the slowest world: for an object whose attempts differ in length
    (one that rolls), ``AsyncStackEnv`` keeps the cores busier.
    """

    def __init__(
        self, scene: str = "scenes/paper.ron", object: Optional[str] = None, num_envs: int = 2
    ):
        self._env = _core.VecEnv(str(scene), object, int(num_envs))
        self.num_envs = int(num_envs)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def reset(self, seed: Optional[int] = None) -> np.ndarray:
        """Episode 0 of every world, seeded from ``seed`` (without one, the last seed given)."""
        obs = np.array(self._env.reset(None if seed is None else int(seed)), dtype=np.float32)
        return obs.reshape(self.num_envs, -1)

    def step(self, actions: Sequence) -> tuple:
        """One attempt in every world: observations, rewards, terminated, truncated, infos."""
        acts = np.asarray(actions, dtype=np.float64)
        if acts.ndim != 2:
            raise ValueError(f"actions of shape {acts.shape}: expected ({self.num_envs}, 2)")
        return _columns(self.num_envs, *self._env.step(acts.tolist()))


def _columns(num_envs: int, obs, rewards, terminated, truncated, infos) -> tuple:
    """A vector step's columns from Rust as arrays (``final_observation`` too)."""
    terminated = np.array(terminated, dtype=bool)
    truncated = np.array(truncated, dtype=bool)
    for i in np.flatnonzero(terminated | truncated):
        infos[i]["final_observation"] = np.array(infos[i]["final_observation"], dtype=np.float32)
    return (
        np.array(obs, dtype=np.float32).reshape(num_envs, -1),
        np.array(rewards, dtype=np.float64),
        terminated,
        truncated,
        infos,
    )


class AsyncStackEnv:
    """``num_envs`` worlds of one object, each on its own Rust thread, each stepped as soon
    as its action is sent; ``recv`` hands back the next ``batch_size`` worlds to finish, in
    the order they finished (envpool's asynchronous mode). With ``batch_size`` below
    ``num_envs`` the agent acts on the ready worlds while the others work, and no world
    waits for a slower one::

        venv = AsyncStackEnv(object="capsule", num_envs=4, batch_size=2)
        venv.reset(seed=0)
        while True:
            env_ids, obs, rewards, terminated, truncated, infos = venv.recv()
            venv.send(policy(obs), env_ids)

    After ``reset`` each world comes back once with its first observation and reward 0;
    ``reset`` first waits for the worlds still working (their attempts are dropped). A world
    that fails (its physics never settles, its thread panics) raises its error at ``recv``,
    naming it; the rest of its batch comes back at the next ``recv``.
    Autoreset and seeds are those of ``VecStackEnv``; a world's episodes depend only on its
    own actions, so an agent that acts on each world's observations alone gets the same
    records whatever order the worlds finish in.
    """

    def __init__(
        self,
        scene: str = "scenes/paper.ron",
        object: Optional[str] = None,
        num_envs: int = 4,
        batch_size: Optional[int] = None,
    ):
        batch = (int(num_envs) // 2 or 1) if batch_size is None else int(batch_size)
        self._env = _core.AsyncEnv(str(scene), object, int(num_envs), batch)
        self.num_envs = int(num_envs)
        self.batch_size = batch
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def reset(self, seed: Optional[int] = None) -> None:
        """Starts episode 0 of every world, seeded from ``seed``; ``recv`` hands them back."""
        self._env.reset(None if seed is None else int(seed))

    def send(self, actions: Sequence, env_ids: Sequence[int]) -> None:
        """Steps world ``env_ids[i]`` with ``actions[i]`` (every action checked first)."""
        acts = np.asarray(actions, dtype=np.float64)
        if acts.ndim != 2:
            raise ValueError(f"actions of shape {acts.shape}: expected (len(env_ids), 2)")
        self._env.send(acts.tolist(), [int(i) for i in env_ids])

    def recv(self) -> tuple:
        """The next ``batch_size`` worlds ready: ids, observations, rewards, terminated,
        truncated, infos."""
        ids, cols = self._env.recv()
        return (np.array(ids, dtype=np.int64), *_columns(self.batch_size, *cols))
