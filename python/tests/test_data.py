"""Datasets as pandas frames, CCA, novelty and trained policies from Python: the same
numbers as the CLI."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import stackplay
from conftest import SCENE, cli

VOXSIM = os.environ.get("STACKPLAY_VOXSIM")
needs_voxsim = pytest.mark.skipif(
    not VOXSIM, reason="needs the VoxSim logs: set STACKPLAY_VOXSIM (README)"
)


def test_load_dataset_gives_every_record_of_an_eval_dataset(eval_dataset: Path):
    frame = stackplay.load_dataset(eval_dataset)
    assert list(frame.columns) == ["object", *stackplay.column_names()]
    manifest = json.loads((eval_dataset / "manifest.json").read_text())
    names = [o["name"] for o in manifest["objects"]]
    assert sorted(frame["object"].unique()) == sorted(names)
    for name in names:
        csv = pd.read_csv(eval_dataset / f"{name}.csv")
        ours = frame[frame["object"] == name].drop(columns="object").reset_index(drop=True)
        assert len(ours) == len(csv) == 40, name
        # the CSV writes f32-exact values as f32: compare at f32 where they are
        np.testing.assert_array_equal(
            ours.to_numpy(dtype=np.float32), csv.to_numpy(dtype=np.float32), err_msg=name
        )


def test_cca_gives_the_numbers_of_stackplay_cca(eval_dataset: Path):
    theirs = json.loads(cli("cca", "--dataset", str(eval_dataset), "--json").stdout)
    assert stackplay.cca(eval_dataset) == theirs


def test_a_missing_dataset_is_the_clis_message(tmp_path):
    done = cli("cca", "--dataset", str(tmp_path / "none"), check=False)
    line = done.stderr.strip().splitlines()[-1]
    with pytest.raises(ValueError) as e:
        stackplay.load_dataset(tmp_path / "none")
    assert str(e.value) == line[len("error: "):]


def test_an_unknown_novelty_field_is_an_error(eval_dataset: Path):
    with pytest.raises(ValueError, match="unknown field"):
        stackplay.novelty(eval_dataset, known=["cube"], repetitions=2)


@needs_voxsim
def test_novelty_gives_the_numbers_of_stackplay_novelty(tmp_path):
    ds = tmp_path / "voxsim"
    cli("import-voxsim", VOXSIM, "--prefix", "122521", "--out", str(ds))
    args = ["--known", "cube,sphere", "--reps", "2", "--epochs", "30", "--seed", "3"]
    theirs = json.loads(cli("novelty", "--dataset", str(ds), *args, "--quiet", "--json").stdout)
    ours = stackplay.novelty(ds, known=["cube", "sphere"], reps=2, epochs=30, seed=3)
    assert ours == theirs
    frame = stackplay.load_voxsim(VOXSIM, "122521")
    assert frame.equals(stackplay.load_dataset(ds))


def test_a_trained_policy_acts_in_the_action_space_of_the_environment(policy_dir: Path):
    policy = stackplay.Policy.load(policy_dir, SCENE)
    env = stackplay.StackEnv(scene=SCENE, object="cube")
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        action = policy.act(obs)
        assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    with pytest.raises(ValueError, match="3 components"):
        policy.act([1.0, 0.0])
