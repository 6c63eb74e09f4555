"""Cost of the Soft Option Critic update against SAC's, with the paper's image encoder (K=10 frames of 36x64
gray, batch 16), for 2, 3 and 4 options, in the same process.

    .venv/bin/python benchmarks/bench_soc_update.py --threads 2 --updates 100 [--device cuda]

SOC adds one termination head and evaluates the actor and critic heads once per option at s' (Q_Omega(s', .)
for the target and V_Omega); the image encoder passes are the same as SAC's (online and target at s', online
at s), so the update should cost little more than SAC's whatever the number of options.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import gymnasium as gym
import numpy as np
import torch

from ssoc.agents.sac import SACConfig, SACLearner, batch_to_tensors
from ssoc.agents.soc import OPTION_KEY, SOCLearner
from ssoc.replay import ReplayBuffer

K, H, W = 10, 36, 64
OBS = gym.spaces.Box(0, 255, (K, H, W, 1), np.uint8)
ACT = gym.spaces.Box(-1, 1, (1,), np.float32)


def fill(n: int, n_options: int, rng: np.random.Generator) -> ReplayBuffer:
    buf = ReplayBuffer(OBS, ACT, n + 10, seed=0)
    frames = rng.integers(0, 256, (n + K, H, W, 1), dtype=np.uint8)
    for t in range(n):
        obs, nxt = frames[t : t + K], frames[t + 1 : t + K + 1]
        extras = {OPTION_KEY: float(rng.integers(n_options))}
        buf.add(obs, rng.uniform(-1, 1, 1).astype(np.float32), 0.0, nxt, t % 200 == 199, False, extras)
    return buf


def updates_per_second(learner: torch.nn.Module, buf: ReplayBuffer, updates: int, batch: int, device: str) -> float:
    for _ in range(5):  # warm-up
        learner.update(batch_to_tensors(buf.sample(batch), OBS, learner.device))
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(updates):
        learner.update(batch_to_tensors(buf.sample(batch), OBS, learner.device))
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return updates / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--updates", type=int, default=100)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    cfg = SACConfig(batch_size=args.batch)
    buf = fill(1000, 4, rng)
    sac = SACLearner(OBS, ACT, cfg, args.device)
    results = {"sac": updates_per_second(sac, buf, args.updates, args.batch, args.device)}
    for n in (2, 3, 4):
        learner = SOCLearner(OBS, ACT, n, cfg, device=args.device)
        buf_n = fill(1000, n, rng)
        results[f"soc-{n}"] = updates_per_second(learner, buf_n, args.updates, args.batch, args.device)
    info = {"device": args.device, "threads": args.threads, "batch": args.batch, "updates": args.updates,
            "cpu": platform.processor() or platform.machine(), "torch": torch.__version__}  # fmt: skip
    print(json.dumps({"setup": info, "updates_per_second": {k: round(v, 1) for k, v in results.items()}}, indent=2))


if __name__ == "__main__":
    main()
