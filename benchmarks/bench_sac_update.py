"""SAC gradient updates per second with the paper's image encoder (K=10 frames of 36x64 gray, batch 16):
ssoc's SACLearner against Stable-Baselines3's SAC given the same feature extractor, in the same process.

    .venv/bin/pip install -e ".[bench]" "torch==2.13.0"
    .venv/bin/python benchmarks/bench_sac_update.py --threads 2 --updates 200 [--device cuda]

Both sample from a replay buffer filled with random frames and run ``--updates`` full SAC updates (critic, actor,
temperature, polyak targets). SB3 uses its default SAC layout (actor and critic each with their own extractor);
ssoc is timed with its default (critics share one encoder, the actor reads it detached) and with
``shared_encoder=False`` (actor has its own encoder, as SB3).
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
from ssoc.nets import EncoderConfig, ObservationEncoder
from ssoc.replay import ReplayBuffer

K, H, W = 10, 36, 64
OBS = gym.spaces.Box(0, 255, (K, H, W, 1), np.uint8)
ACT = gym.spaces.Box(-1, 1, (1,), np.float32)


def fill_ours(n: int, rng: np.random.Generator) -> ReplayBuffer:
    buf = ReplayBuffer(OBS, ACT, n + 10, seed=0)
    frames = rng.integers(0, 256, (n + K, H, W, 1), dtype=np.uint8)
    for t in range(n):
        obs, nxt = frames[t : t + K], frames[t + 1 : t + K + 1]
        buf.add(obs, rng.uniform(-1, 1, 1).astype(np.float32), 0.0, nxt, t % 200 == 199, False)
    return buf


def time_ours(shared: bool, updates: int, device: str, batch: int) -> float:
    rng = np.random.default_rng(0)
    buf = fill_ours(2000, rng)
    learner = SACLearner(OBS, ACT, SACConfig(batch_size=batch, shared_encoder=shared), device)
    for _ in range(10):  # warm-up
        learner.update(batch_to_tensors(buf.sample(batch), OBS, learner.device))
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(updates):
        learner.update(batch_to_tensors(buf.sample(batch), OBS, learner.device))
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return updates / (time.perf_counter() - t0)


def time_sb3(updates: int, device: str, batch: int) -> float:
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class PaperEncoder(BaseFeaturesExtractor):
        def __init__(self, observation_space: gym.spaces.Box) -> None:
            enc = ObservationEncoder(observation_space, EncoderConfig())
            super().__init__(observation_space, enc.out_dim)
            self.enc = enc

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return self.enc({"image": obs})

    class RandomFrames(gym.Env):
        observation_space, action_space = OBS, ACT

        def reset(self, *, seed=None, options=None):  # noqa: ANN001
            super().reset(seed=seed)
            return self.observation_space.sample(), {}

        def step(self, action):  # noqa: ANN001
            return self.observation_space.sample(), 0.0, False, False, {}

    model = SAC(
        "MlpPolicy", RandomFrames(), batch_size=batch, buffer_size=2100, learning_starts=0, device=device,
        policy_kwargs={"features_extractor_class": PaperEncoder, "net_arch": [256]}, seed=0,
    )  # fmt: skip
    model.set_logger(configure(None, []))
    rng = np.random.default_rng(0)
    for _ in range(2000):
        o = rng.integers(0, 256, (1, K, H, W, 1), dtype=np.uint8)
        model.replay_buffer.add(o, o, rng.uniform(-1, 1, (1, 1)), np.zeros(1), np.zeros(1), [{}])
    model.train(gradient_steps=10, batch_size=batch)  # warm-up
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    model.train(gradient_steps=updates, batch_size=batch)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return updates / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--updates", type=int, default=200)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--repeats", type=int, default=3, help="alternate the timings this many times; report medians")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    res: dict[str, list[float]] = {"ssoc_shared": [], "ssoc_separate": [], "sb3": []}
    for _ in range(args.repeats):
        res["ssoc_shared"].append(time_ours(True, args.updates, args.device, args.batch))
        res["ssoc_separate"].append(time_ours(False, args.updates, args.device, args.batch))
        res["sb3"].append(time_sb3(args.updates, args.device, args.batch))
    med = {k: float(np.median(v)) for k, v in res.items()}
    out = {
        "updates_per_s_median": {k: round(v, 1) for k, v in med.items()},
        "all": {k: [round(x, 1) for x in v] for k, v in res.items()},
        "ratio_ssoc_shared_vs_sb3": round(med["ssoc_shared"] / med["sb3"], 2),
        "ratio_ssoc_separate_vs_sb3": round(med["ssoc_separate"] / med["sb3"], 2),
        "threads": args.threads,
        "batch": args.batch,
        "device": args.device,
        "torch": torch.__version__,
        "machine": platform.processor() or platform.machine(),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
