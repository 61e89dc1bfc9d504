"""The centred policy (the optimum plus Gaussian noise of 5 action units, as `stackplay
run` and `bench sim`) playing EPISODES episodes of OBJECT from Python, for timing beside
`stackplay run --object OBJECT --episodes EPISODES --threads WORLDS --quiet`:

    python examples/play_centred.py OBJECT EPISODES [WORLDS]

One world is a `StackEnv`; more are a `VecStackEnv` stepping them together. Prints the
attempts made (time the whole process, less `python -c 'import stackplay'`).
"""

from __future__ import annotations

import sys

import numpy as np

import stackplay

SCENE = "scenes/paper.ron"


def main() -> None:
    obj, episodes = sys.argv[1], int(sys.argv[2])
    worlds = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    env = stackplay.StackEnv(scene=SCENE, object=obj)
    sigma = 2 * 5.0 / env.action_bound  # 5 action units in [-1, 1]
    rng = np.random.default_rng(0)
    attempts = 0
    if worlds == 1:
        for ep in range(episodes):
            env.reset(seed=0 if ep == 0 else None)
            while True:
                attempts += 1
                _, _, done, cut, _ = env.step(np.clip(rng.normal(0.0, sigma, 2), -1, 1))
                if done or cut:
                    break
    else:
        venv = stackplay.VecStackEnv(scene=SCENE, object=obj, num_envs=worlds)
        venv.reset(seed=0)
        ended = 0
        while ended < episodes:
            actions = np.clip(rng.normal(0.0, sigma, (worlds, 2)), -1, 1)
            _, _, done, cut, _ = venv.step(actions)
            attempts += worlds
            ended += int(np.sum(done | cut))
    print("attempts", attempts)


if __name__ == "__main__":
    main()
