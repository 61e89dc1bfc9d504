"""Attempts per second of stackplay's world from Python, beside `stackplay bench sim`.

    python examples/vec_env_bench.py [OBJECTS] [EPISODES]   (default: cube,capsule 200)

For each object: the centred policy (the optimum plus Gaussian noise of 5 action units, as
`bench sim`) plays EPISODES episodes on one `StackEnv`, then EPISODES per world on a
`VecStackEnv` of 1 and of 2 worlds. Prints one JSON object per object. Run it in the same
sitting as `stackplay bench sim --episodes EPISODES --objects OBJECTS`.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

import stackplay

SCENE = "scenes/paper.ron"
SIGMA = 5.0  # action units, as bench sim's centred policy


def centred(rng: np.random.Generator, n: float, shape) -> np.ndarray:
    """Actions in [-1, 1] around the centre with bench sim's spread."""
    return np.clip(rng.normal(0.0, 2.0 * SIGMA / n, size=shape), -1.0, 1.0)


def single(obj: str, episodes: int) -> float:
    env = stackplay.StackEnv(scene=SCENE, object=obj)
    rng = np.random.default_rng(0)
    attempts = 0
    start = time.perf_counter()
    for ep in range(episodes):
        env.reset(seed=0 if ep == 0 else None)
        while True:
            attempts += 1
            _, _, terminated, truncated, _ = env.step(centred(rng, env.action_bound, 2))
            if terminated or truncated:
                break
    return attempts / (time.perf_counter() - start)


def vector(obj: str, episodes: int, worlds: int) -> float:
    venv = stackplay.VecStackEnv(scene=SCENE, object=obj, num_envs=worlds)
    n = stackplay.StackEnv(scene=SCENE, object=obj).action_bound
    rng = np.random.default_rng(0)
    venv.reset(seed=0)
    ended, attempts = 0, 0
    start = time.perf_counter()
    while ended < episodes * worlds:
        _, _, terminated, truncated, _ = venv.step(centred(rng, n, (worlds, 2)))
        attempts += worlds
        ended += int(np.sum(terminated | truncated))
    return attempts / (time.perf_counter() - start)


def main() -> None:
    objects = (sys.argv[1] if len(sys.argv) > 1 else "cube,capsule").split(",")
    episodes = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    for obj in objects:
        row = {
            "object": obj,
            "stack_env_per_s": round(single(obj, episodes)),
            "vec_env_1_per_s": round(vector(obj, episodes, 1)),
            "vec_env_2_per_s": round(vector(obj, episodes, 2)),
        }
        print(json.dumps(row))


if __name__ == "__main__":
    main()
