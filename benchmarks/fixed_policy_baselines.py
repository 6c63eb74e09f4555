"""Episode lengths of two fixed policies on the trainer's evaluation starts: a constant zero action (straight
ahead on Duckietown, NOOP on discrete envs) and uniformly random actions.

The trainer's evaluation resets episode ``ep`` with seed ``EVAL_SEED_OFFSET + ep`` (``ssoc.trainer``), so
the first ``--eval-episodes`` lengths printed here are those of the very starts a run's evaluation uses, and
tell how much of an evaluation length the start pose alone explains. One JSON line per policy.

    PYGLET_DEBUG_GL=0 .venv-duckietown/bin/python benchmarks/fixed_policy_baselines.py --env ssoc/Duckietown-v0
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import ssoc  # noqa: F401  (registers the ids)
from ssoc.config import EVAL_SEED_OFFSET
from ssoc.errors import run_script


def constant_action(space: gym.Space) -> np.ndarray | int:
    if isinstance(space, gym.spaces.Discrete):
        return 0
    return np.zeros(space.shape, space.dtype)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="ssoc/Duckietown-v0")
    p.add_argument("--episodes", type=int, default=20, help="episodes per policy (default 20)")
    p.add_argument("--eval-episodes", type=int, default=5, help="how many of them a run's evaluation uses")
    p.add_argument("--seed", type=int, default=0, help="seed of the random policy")
    args = p.parse_args()
    env = gym.make(args.env)
    env.action_space.seed(args.seed)
    for name in ("zero", "random"):
        lengths = []
        for ep in range(args.episodes):
            env.reset(seed=EVAL_SEED_OFFSET + ep)
            t, done = 0, False
            while not done:
                a = constant_action(env.action_space) if name == "zero" else env.action_space.sample()
                _, _, terminated, truncated, _ = env.step(a)
                t, done = t + 1, terminated or truncated
            lengths.append(t)
        head = lengths[: args.eval_episodes]
        print(
            json.dumps(
                {
                    "env": args.env,
                    "policy": name,
                    "episodes": args.episodes,
                    "length_mean": round(float(np.mean(lengths)), 1),
                    "length_std": round(float(np.std(lengths)), 1),
                    "eval_starts_mean": round(float(np.mean(head)), 1),
                    "lengths": lengths,
                }
            )
        )
    env.close()


if __name__ == "__main__":
    run_script(main)
