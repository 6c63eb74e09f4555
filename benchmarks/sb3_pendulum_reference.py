"""Reference numbers for the SAC correctness check: Stable-Baselines3's SAC with the RL-Zoo Pendulum-v1
hyperparameters (learning rate 1e-3, otherwise SB3 defaults), trained for the same 20k steps and evaluated on
the same test episodes as ``ssoc eval`` (reset seeds 1_000_003 + i, policy mean).

    .venv/bin/pip install -e ".[bench]" "torch==2.13.0"
    .venv/bin/python benchmarks/sb3_pendulum_reference.py --seeds 0 1 2 --episodes 50
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch

from ssoc.config import EVAL_SEED_OFFSET  # the test episodes of `ssoc eval`


def evaluate(model, episodes: int) -> list[float]:  # noqa: ANN001
    env = gym.make("Pendulum-v1")
    returns = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED_OFFSET + ep)
        done, ret = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, terminated, truncated, _ = env.step(action)
            ret += float(r)
            done = terminated or truncated
        returns.append(ret)
    return returns


def main() -> None:
    from stable_baselines3 import SAC

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    out = {}
    for seed in args.seeds:
        t0 = time.perf_counter()
        model = SAC("MlpPolicy", gym.make("Pendulum-v1"), learning_rate=1e-3, seed=seed, verbose=0)
        model.learn(args.steps)
        rets = evaluate(model, args.episodes)
        out[seed] = {"return_mean": float(np.mean(rets)), "return_std": float(np.std(rets)),
                     "train_seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
        print(json.dumps({"seed": seed, **out[seed]}), flush=True)
    means = [v["return_mean"] for v in out.values()]
    print(json.dumps({"mean_over_seeds": float(np.mean(means)), "std_over_seeds": float(np.std(means))}))


if __name__ == "__main__":
    main()
