"""``stackplay/Stack-v0``: gymnasium's checker, the CLI's records for a seed, the vector
form, and bad arguments as Python errors with the CLI's message."""

from __future__ import annotations

import time
import warnings

import gymnasium
import numpy as np
import pandas as pd
import pytest
from gymnasium.utils.env_checker import check_env

import stackplay
from conftest import SCENE, cli


def test_the_environment_passes_gymnasiums_checker_without_warnings():
    env = gymnasium.make("stackplay/Stack-v0", scene=SCENE, object="cube")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert obs.shape == (3,) and obs.dtype == np.float32
    assert list(obs) == [1.0, 0.0, 0.0], "nothing stacked before the first attempt"


def same_value(ours: float, theirs: float) -> bool:
    """A record's value against the CLI's CSV text (f32-exact values are written as f32)."""
    if ours == theirs:
        return True
    return float(np.float32(ours)) == ours and np.float32(theirs) == np.float32(ours)


def test_a_seed_and_the_same_actions_give_the_records_stackplay_run_gives(tmp_path):
    out = tmp_path / "run.csv"
    cli("run", "--scene", SCENE, "--object", "cylinder", "--seed", "5", "--episodes", "3",
        "--threads", "1", "--quiet", "--out", str(out))
    theirs = pd.read_csv(out)
    env = stackplay.StackEnv(scene=SCENE, object="cylinder")
    n = float(env.action_bound)
    rows = []
    for e, episode in theirs.groupby("episode", sort=True):
        env.reset(seed=5 if e == 0 else None)
        for _, r in episode.iterrows():
            # the action back in [-1, 1], from the f32 the world acted on
            x, z = (float(np.float32(r[c])) for c in ("action_x", "action_z"))
            obs, reward, terminated, truncated, info = env.step(
                np.array([x / n * 2 - 1, z / n * 2 - 1], dtype=np.float64)
            )
            rows.append(info["record"])
            assert reward == info["record"]["reward"]
        assert terminated or truncated, f"episode {e} did not end where the CLI's did"
    assert len(rows) == len(theirs)
    for i, (ours, (_, row)) in enumerate(zip(rows, theirs.iterrows())):
        for col in stackplay.column_names():
            assert same_value(ours[col], float(row[col])), (i, col, ours[col], row[col])


def test_the_vector_env_steps_every_world_and_starts_the_next_episode_itself():
    venv = stackplay.VecStackEnv(scene=SCENE, object="cube", num_envs=2)
    obs = venv.reset(seed=0)
    assert obs.shape == (2, 3)
    ends = 0
    rng = np.random.default_rng(0)
    attempts = 0
    start = time.perf_counter()
    for _ in range(400):
        actions = np.clip(rng.normal(0.0, 0.05, size=(2, 2)), -1, 1)
        obs, rewards, terminated, truncated, infos = venv.step(actions)
        attempts += 2
        for i in range(2):
            if terminated[i] or truncated[i]:
                ends += 1
                assert "final_observation" in infos[i]
                assert list(obs[i]) == [1.0, 0.0, 0.0], "the next episode starts at once"
    seconds = time.perf_counter() - start
    assert ends > 50, f"near the centre most attempts stack: {ends} episodes ended"
    print(f"\nbenchmark: VecStackEnv(2) cube, {attempts / seconds:.0f} attempts/s")


def _act(obs: np.ndarray) -> np.ndarray:
    """An agent that acts on one world's observation alone: aim against the last drift."""
    return np.clip(np.array([0.02 - 0.5 * obs[1], -0.01 - 0.5 * obs[2]]), -1, 1)


def test_the_async_env_gives_each_world_the_records_the_vector_env_gives_it():
    worlds, attempts = 4, 40
    venv = stackplay.VecStackEnv(scene=SCENE, object="sphere", num_envs=worlds)
    obs = venv.reset(seed=9)
    want = [[] for _ in range(worlds)]
    for _ in range(attempts):
        obs, _, _, _, infos = venv.step(np.stack([_act(o) for o in obs]))
        for i, info in enumerate(infos):
            want[i].append(info["record"])
    aenv = stackplay.AsyncStackEnv(scene=SCENE, object="sphere", num_envs=worlds, batch_size=2)
    aenv.reset(seed=9)
    got = [[] for _ in range(worlds)]
    order = []
    while min(len(g) for g in got) < attempts:
        ids, obs, rewards, _, _, infos = aenv.recv()
        assert len(ids) == 2 and obs.shape == (2, 3)
        order.extend(ids.tolist())
        for i, info in zip(ids, infos):
            if "record" in info:
                got[i].append(info["record"])
            else:
                assert rewards[list(ids).index(i)] == 0.0, "a world's reset comes back with reward 0"
        aenv.send(np.stack([_act(o) for o in obs]), ids)
    for i in range(worlds):
        assert got[i][:attempts] == want[i], f"world {i}"
    assert sorted(set(order)) == list(range(worlds))


def test_the_async_env_refuses_a_world_that_is_still_working():
    aenv = stackplay.AsyncStackEnv(scene=SCENE, object="cube", num_envs=2, batch_size=1)
    aenv.reset(seed=0)
    ids, *_ = aenv.recv()
    other = 1 - int(ids[0])
    with pytest.raises(ValueError, match=f"world {other} has not handed back"):
        aenv.send(np.zeros((1, 2)), [other])
    with pytest.raises(ValueError, match="world 7 does not exist"):
        aenv.send(np.zeros((1, 2)), [7])
    with pytest.raises(ValueError, match="two actions at once"):
        aenv.send(np.zeros((2, 2)), [int(ids[0]), int(ids[0])])
    aenv.send(np.zeros((1, 2)), ids)  # nothing was sent before: the ready world steps
    assert len(aenv.recv()[0]) == 1
    with pytest.raises(ValueError, match="batch_size"):
        stackplay.AsyncStackEnv(scene=SCENE, object="cube", num_envs=2, batch_size=3)


def test_an_async_reset_waits_for_the_working_worlds_and_starts_every_world_anew():
    aenv = stackplay.AsyncStackEnv(scene=SCENE, object="capsule", num_envs=4, batch_size=2)
    aenv.reset(seed=1)
    ids, obs, *_ = aenv.recv()
    aenv.send(np.zeros((2, 2)), ids)  # these two now work, beside the two never received
    aenv.reset(seed=2)
    seen = []
    for _ in range(2):
        ids, obs, rewards, terminated, truncated, infos = aenv.recv()
        assert np.all(rewards == 0.0) and infos == [{}, {}], "resets, not attempts"
        assert np.all(obs == np.array([1.0, 0.0, 0.0], dtype=np.float32))
        seen.extend(ids.tolist())
    assert sorted(seen) == [0, 1, 2, 3]


def test_without_an_object_the_world_stacks_the_destinations_kind():
    mine = stackplay.StackEnv(scene=SCENE)
    named = stackplay.StackEnv(scene=SCENE, object="cube")  # scenes/paper.ron: a cube
    mine.reset(seed=4)
    named.reset(seed=4)
    a = np.array([0.01, 0.02])
    assert mine.step(a)[4]["record"] == named.step(a)[4]["record"]


def test_a_bad_action_in_a_vector_step_moves_no_world():
    good = np.array([[0.01, -0.02], [0.03, 0.0]])
    fresh = stackplay.VecStackEnv(scene=SCENE, object="cylinder", num_envs=2)
    fresh.reset(seed=3)
    want = fresh.step(good)[4]
    venv = stackplay.VecStackEnv(scene=SCENE, object="cylinder", num_envs=2)
    venv.reset(seed=3)
    for bad, says in [([[0.0, 0.0], [3.0, 0.0]], "outside"), ([[np.nan, 0.0], [0.0, 0.0]], "finite")]:
        with pytest.raises(ValueError, match=says):
            venv.step(np.array(bad))
    got = venv.step(good)[4]
    assert [i["record"] for i in got] == [i["record"] for i in want]


def test_bad_arguments_raise_the_clis_message():
    done = cli("run", "--scene", SCENE, "--object", "teapot", "--episodes", "1", check=False)
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("error: ")
    with pytest.raises(ValueError) as e:
        stackplay.StackEnv(scene=SCENE, object="teapot")
    assert str(e.value) == line[len("error: "):]


def test_a_scene_that_does_not_parse_is_the_clis_message(tmp_path):
    bad = tmp_path / "bad.ron"
    bad.write_text("(name: \"broken\", physics: (")
    done = cli("run", "--scene", str(bad), "--object", "cube", "--episodes", "1", check=False)
    line = done.stderr.strip().splitlines()[-1]
    with pytest.raises(ValueError) as e:
        stackplay.StackEnv(scene=str(bad), object="cube")
    assert str(e.value) == line[len("error: "):]


@pytest.mark.parametrize(
    "action, says",
    [([0.0], "2 components"), ([0.0, 0.0, 0.0], "2 components"), ([np.nan, 0.0], "finite"),
     ([0.0, np.inf], "finite"), ([3.0, 0.0], "outside")],
)
def test_a_bad_action_is_a_python_error_and_the_episode_goes_on(action, says):
    env = stackplay.StackEnv(scene=SCENE, object="cube")
    env.reset(seed=1)
    with pytest.raises(ValueError, match=says):
        env.step(np.array(action))
    obs, *_ = env.step(np.array([0.0, 0.0]))
    assert obs.shape == (3,)
