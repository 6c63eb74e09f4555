"""Speed of the external testbeds: ssoc/RiverRaid-v0, ssoc/Duckietown-v0, ssoc/DuckietownArrows-v0.

Random actions, one process, one core; times creation, reset and step (including resets at episode ends),
raw and through ``make_env(frame_stack=K)`` as the agents see them. An id whose extra is missing in this
interpreter is reported and skipped, so run it once per venv:

    .venv/bin/python benchmarks/bench_external_envs.py                      # River Raid
    .venv-duckietown/bin/python benchmarks/bench_external_envs.py           # Duckietown (both ids)
"""

from __future__ import annotations

import argparse
import json
import platform
import time
import warnings

import numpy as np

from ssoc.envs.external import MissingExtraError
from ssoc.envs.factory import make_env

CASES = {
    "ssoc/RiverRaid-v0": 4,
    "ssoc/Duckietown-v0": 4,
    "ssoc/DuckietownArrows-v0": 6,
}


def bench(env_id: str, frame_stack: int, steps: int, seed: int = 0) -> dict:
    t0 = time.perf_counter()
    env = make_env(env_id, frame_stack=frame_stack)
    t_make = time.perf_counter() - t0
    env.action_space.seed(seed)
    t0 = time.perf_counter()
    env.reset(seed=seed)
    t_first_reset = time.perf_counter() - t0
    resets, t_reset, lengths, length = 0, 0.0, [], 0
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        length += 1
        if terminated or truncated:
            r0 = time.perf_counter()
            env.reset()
            t_reset += time.perf_counter() - r0
            resets += 1
            lengths.append(length)
            length = 0
    wall = time.perf_counter() - t0
    env.close()
    return {
        "env": env_id,
        "frame_stack": frame_stack,
        "steps": steps,
        "steps_per_s": steps / wall,
        "steps_per_s_excluding_resets": steps / (wall - t_reset),
        "make_s": t_make,
        "first_reset_s": t_first_reset,
        "mean_reset_ms": 1e3 * t_reset / resets if resets else None,
        "episodes_ended": resets,
        "mean_random_episode_length": float(np.mean(lengths)) if lengths else None,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=0, help="steps per env (default: 5000 River Raid, 1500 Duckietown)")
    p.add_argument("--envs", nargs="*", default=list(CASES), choices=list(CASES))
    args = p.parse_args()
    warnings.filterwarnings("ignore", category=DeprecationWarning)  # numpy 1.23 warnings inside the simulator
    print(f"# python {platform.python_version()}, numpy {np.__version__}, {platform.processor() or platform.machine()}")
    for env_id in args.envs:
        steps = args.steps or (5000 if "RiverRaid" in env_id else 1500)
        try:
            for k in sorted({0, CASES[env_id]}):
                print(json.dumps(bench(env_id, k, steps)))
        except MissingExtraError as e:
            print(json.dumps({"env": env_id, "skipped": str(e)}))


if __name__ == "__main__":
    main()
