"""Stable-Baselines3's TD3 with the paper's settings on `stackplay/Stack-v0`.

    pip install ./python stable-baselines3      # torch comes with it
    python examples/sb3_td3.py [STEPS] [SEED]   (default: 2000 0)

Trains on the cube of `scenes/paper.ron` (one attempt per step), then plays 100 episodes
with the deterministic actor and prints one JSON object: the training's wall time, the
share of episodes stacked and stacked at the first attempt, and the same for the
`stackplay train --preset accurate` policy in `recordings/accurate` when it exists
(`stackplay.Policy`, acting on the same worlds).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise

import stackplay

SCENE = "scenes/paper.ron"


def play(act, episodes: int = 100, seed: int = 1000) -> dict:
    """Stacked and first-attempt shares of `act` over `episodes` episodes of the cube."""
    env = stackplay.StackEnv(scene=SCENE, object="cube")
    stacked = first = 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed if ep == 0 else None)
        attempt = 0
        while True:
            attempt += 1
            obs, _, terminated, truncated, _ = env.step(act(obs))
            if terminated or truncated:
                stacked += int(terminated)
                first += int(terminated and attempt == 1)
                break
    return {"stacked": stacked / episodes, "first_attempt": first / episodes}


def main() -> None:
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    env = gymnasium.make("stackplay/Stack-v0", scene=SCENE, object="cube")
    # the paper's TD3 (BabyVW's ddpg.py, as stackplay's `accurate` preset): learning rate
    # 1e-3, Gaussian action noise 0.1, batches of 100 after 100 random steps, 400-300 layers
    model = TD3(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        batch_size=100,
        learning_starts=100,
        action_noise=NormalActionNoise(np.zeros(2), np.full(2, 0.1)),
        policy_kwargs=dict(net_arch=[400, 300]),
        seed=seed,
        device="cpu",
        verbose=0,
    )
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    seconds = time.perf_counter() - start
    result = {
        "steps": steps,
        "seed": seed,
        "train_s": round(seconds, 1),
        "sb3": play(lambda o: model.predict(o, deterministic=True)[0]),
    }
    ours = Path("recordings/accurate")
    if (ours / "policy.json").exists():
        policy = stackplay.Policy.load(ours, SCENE)
        result["stackplay_accurate"] = play(policy.act)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
