"""stackplay from Python.

The stacking world of stackplay (Krishnaswamy & Ghaffari, CogSci 2021) as a gymnasium
environment, its datasets as pandas frames, and its CCA and novelty runs, computed by the
same Rust code as the ``stackplay`` command line:

>>> import gymnasium, stackplay
>>> env = gymnasium.make("stackplay/Stack-v0", scene="scenes/paper.ron", object="cube")
>>> obs, info = env.reset(seed=5)

Every error of the library is a ``ValueError`` whose message is the one line the command
line prints.
"""

from __future__ import annotations

import gymnasium

from ._core import column_names, episode_seed
from .data import cca, load_dataset, load_voxsim, novelty
from .envs import AsyncStackEnv, StackEnv, VecStackEnv
from .policy import Policy

__all__ = [
    "StackEnv",
    "VecStackEnv",
    "AsyncStackEnv",
    "Policy",
    "load_dataset",
    "load_voxsim",
    "cca",
    "novelty",
    "episode_seed",
    "column_names",
]

if "stackplay/Stack-v0" not in gymnasium.registry:
    gymnasium.register(id="stackplay/Stack-v0", entry_point="stackplay.envs:StackEnv")
