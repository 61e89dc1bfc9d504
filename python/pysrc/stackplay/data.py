"""Datasets as pandas frames, and the study's CCA and novelty runs, computed by the same
Rust code as ``stackplay cca`` and ``stackplay novelty``."""

from __future__ import annotations

import json
import os
from typing import Any

import pandas as pd

from . import _core


def load_dataset(path: "str | os.PathLike") -> pd.DataFrame:
    """The records of a dataset directory (``stackplay eval --out``, ``import-voxsim``): one
    row per attempt, the column ``object`` and the 28 record columns of its CSV files."""
    return pd.DataFrame(_core.load_dataset(os.fspath(path)))


def load_voxsim(dir: "str | os.PathLike", prefix: str) -> pd.DataFrame:
    """The original VoxSim logs ``dir/PREFIX-*.csv`` (either BabyVW layout), as
    ``load_dataset`` gives an imported dataset."""
    return pd.DataFrame(_core.load_voxsim(os.fspath(dir), prefix))


def cca(path: "str | os.PathLike", rows: int = 1000, components: int = 1) -> dict:
    """``stackplay cca --dataset PATH --json``: the objects and their pairwise canonical
    correlations."""
    return json.loads(_core.cca(os.fspath(path), rows, components))


def novelty(dataset: "str | os.PathLike", **request: Any) -> dict:
    """``stackplay novelty --json`` for the dataset and the fields of a window script's
    ``Novelty(...)`` (``known``, ``suite``, ``reps``, ``seed``, ``epochs``, ``threshold``,
    ``rule``, ``encoder``, ``features``, ``protocol``, ``out`` ...): ``{"experiments": [...]}``.
    An unknown field is a ``ValueError``."""
    request["dataset"] = os.fspath(dataset)
    if "out" in request and request["out"] is not None:
        request["out"] = os.fspath(request["out"])
    return json.loads(_core.novelty(json.dumps(request)))
