"""A policy trained by ``stackplay train``, acting on a scene's observations."""

from __future__ import annotations

import os

import numpy as np

from . import _core


class Policy:
    """A trained policy for one scene: ``act(obs)`` gives its action in ``[-1, 1]^2`` (the
    action space of ``stackplay/Stack-v0``), without its preset's tremor, so a stackplay
    policy and one trained in Python can be compared on the same worlds."""

    def __init__(self, inner: "_core.Policy"):
        self._policy = inner

    @classmethod
    def load(cls, dir: "str | os.PathLike", scene: "str | os.PathLike" = "scenes/paper.ron") -> "Policy":
        """Loads the policy directory ``dir`` for ``scene`` (refused where the policy observes
        other components or was trained on another action space)."""
        return cls(_core.Policy(os.fspath(dir), os.fspath(scene)))

    def act(self, obs) -> np.ndarray:
        """The action for one observation."""
        flat = [float(v) for v in np.asarray(obs, dtype=np.float64).reshape(-1)]
        return np.asarray(self._policy.act(flat), dtype=np.float32)
