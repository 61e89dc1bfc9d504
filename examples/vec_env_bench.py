"""The vector env's attempts per second beside `stackplay bench sim`'s, side by side:

    python examples/vec_env_bench.py OBJECT WORLDS [ROUNDS] [ATTEMPTS] [BATCH]

Each round times WORLDS worlds of `VecStackEnv` (with BATCH, of `AsyncStackEnv` receiving
BATCH at a time) playing the centred policy (the optimum
plus Gaussian noise of 5 action units, as `bench sim` plays it) for about ATTEMPTS attempts
(default 20000) in this process, then runs `stackplay bench sim --objects OBJECT --json`
(STACKPLAY_BIN, else `stackplay` on PATH) for as many episodes as the worlds ended, and
takes its rate on all threads. Rounds
alternate (default 6), so that the machine's drift hits both alike; it prints each round's
rates, their ratio, and the median ratio. Both sides use every core; per core, divide each
by the cores.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

import stackplay

SCENE = "scenes/paper.ron"


def python_rate(obj: str, worlds: int, attempts: int, seed: int, batch: int) -> tuple[float, int]:
    """Attempts per second of `worlds` worlds (the set-up not timed), and the episodes
    they ended: stepped together, or with `batch`, asynchronously."""
    sigma = 2 * 5.0 / stackplay.StackEnv(scene=SCENE, object=obj).action_bound
    rng = np.random.default_rng(seed)
    act = lambda k: np.clip(rng.normal(0.0, sigma, (k, 2)), -1, 1)  # noqa: E731
    made = ended = 0
    if batch:
        aenv = stackplay.AsyncStackEnv(scene=SCENE, object=obj, num_envs=worlds, batch_size=batch)
        aenv.reset(seed=seed)
        start = time.perf_counter()
        while made < attempts:
            ids, _, _, done, cut, infos = aenv.recv()
            made += sum("record" in i for i in infos)
            ended += int(np.sum(done | cut))
            aenv.send(act(len(ids)), ids)
    else:
        venv = stackplay.VecStackEnv(scene=SCENE, object=obj, num_envs=worlds)
        venv.reset(seed=seed)
        start = time.perf_counter()
        while made < attempts:
            _, _, done, cut, _ = venv.step(act(worlds))
            made += worlds
            ended += int(np.sum(done | cut))
    return made / (time.perf_counter() - start), ended


def cli_rate(obj: str, episodes: int) -> tuple[float, int]:
    """`bench sim`'s attempts per second on all threads, and how many threads that is."""
    binary = os.environ.get("STACKPLAY_BIN", "stackplay")
    out = subprocess.run(
        [binary, "bench", "sim", "--scene", SCENE, "--objects", obj,
         "--episodes", str(episodes), "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    report = json.loads(out)
    return report["objects"][obj]["attempts_per_s_all"], report["threads_all"]


def main() -> None:
    obj, worlds = sys.argv[1], int(sys.argv[2])
    rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 6
    attempts = int(sys.argv[4]) if len(sys.argv) > 4 else 20000
    batch = int(sys.argv[5]) if len(sys.argv) > 5 else 0
    name = f"AsyncStackEnv({worlds}, batch {batch})" if batch else f"VecStackEnv({worlds})"
    ratios = []
    for r in range(rounds):
        py, ended = python_rate(obj, worlds, attempts, r, batch)
        # bench sim plays its episodes on each thread: about the same attempts in all
        cli, threads = cli_rate(obj, max(4, ended // (os.cpu_count() or 1)))
        ratios.append(py / cli)
        print(f"round {r}: {name} {py:.0f}/s, bench sim ({threads} threads) "
              f"{cli:.0f}/s, ratio {py / cli:.2f}", flush=True)
    print(f"{obj}, {name}: median ratio {statistics.median(ratios):.2f} "
          f"(rounds {min(ratios):.2f}-{max(ratios):.2f})")


if __name__ == "__main__":
    main()
