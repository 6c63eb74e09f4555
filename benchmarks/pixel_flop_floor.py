"""How far one SAC update on the pixel corridor is from the FLOP floor of this CPU (issue 41, the pixel path).

Counts the floating-point operations of one full SAC update of the ``corridor`` preset (the paper's encoder,
K = 10 gray 36x64 frames, batch 16; critics, actor, temperature, polyak) with ``torch.utils.flop_counter``, by
operator, then times three things on one thread, each the median of ``--repeats`` rounds of ``--updates`` calls:

- the update itself (as the trainer calls it, on a batch whose s' shares K-1 frames with s, as replay gives), and
  the same update with the encoders' 2D convolutions in ``channels_last`` (weights and activations);
- the encoder's 2D convolutions alone, forward and backward, on the K frames of s of one batch (the part that
  dominates the FLOPs), in both layouts;
- the same convolutions on 8x as many frames: what this CPU sustains on these kernels when the batch is large.

Every pair is timed in turns, so load on shared cores hits both alike.

The floor is the update's FLOPs at the sustained rate; the report gives the update's distance to it and whether
``channels_last`` would move it. Prints one JSON object.

    .venv/bin/python benchmarks/pixel_flop_floor.py --updates 20 --repeats 5 --cpu 0
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import statistics
import time
from typing import Any

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from ssoc.agents.sac import SACLearner, batch_to_tensors
from ssoc.envs.factory import make_env
from ssoc.errors import run_script
from ssoc.presets import build_config
from ssoc.replay import Batch
from ssoc.runinfo import versions


def replay_like_batch(space: Any, b: int, rng: np.random.Generator) -> Batch:
    """``b`` transitions of random frames whose s' is s moved on by one frame (as FrameStack and replay give)."""
    k, h, w, c = space.shape
    frames = rng.integers(0, 256, size=(b, k + 1, h, w, c), dtype=np.uint8)
    z = np.zeros(b, np.float32)
    return Batch(obs=frames[:, :k], action=rng.uniform(-1, 1, (b, 1)).astype(np.float32), reward=z,
                 next_obs=frames[:, 1:], terminated=z, truncated=z, extras={}, indices=np.arange(b),
                 weights=np.ones(b, np.float32))  # fmt: skip


def alternated(fns: list[Any], n: int, repeats: int) -> list[float]:
    """:func:`timed` for several functions in turns (``repeats`` rounds each, interleaved), so that load on shared
    cores hits them alike: the median seconds per call of each."""
    for fn in fns:
        for _ in range(n):
            fn()
    rounds: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for fn, acc in zip(fns, rounds, strict=True):
            t = time.perf_counter()
            for _ in range(n):
                fn()
            acc.append((time.perf_counter() - t) / n)
    return [statistics.median(r) for r in rounds]


def flops_of(fn: Any) -> tuple[int, dict[str, int]]:
    with FlopCounterMode(display=False) as counter:
        fn()
    by_op = {str(op): int(n) for op, n in counter.get_flop_counts()["Global"].items()}
    return int(counter.get_total_flops()), by_op


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--updates", type=int, default=20, help="calls per timed round")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cpu", type=int, default=None, help="pin to this core")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    cfg = build_config("corridor")
    env = make_env(cfg.env, cfg.frame_stack, cfg.env_kwargs)
    space = env.observation_space
    env.close()
    learner = SACLearner(space, env.action_space, cfg.sac_config())
    rng = np.random.default_rng(args.seed)
    batch = batch_to_tensors(replay_like_batch(space, cfg.batch_size, rng), space, "cpu")

    total, by_op = flops_of(lambda: learner.update(batch))
    # the same learner with its encoders' 2D convolutions in channels_last (weights and activations)
    learner_cl = copy.deepcopy(learner)
    for enc in (learner_cl.encoder, learner_cl.target_encoder, learner_cl.actor_encoder):
        if enc is not None:
            enc.main.cnn.to(memory_format=torch.channels_last)
    t_update, t_update_cl = alternated([lambda: learner.update(batch), lambda: learner_cl.update(batch)],
                                       args.updates, args.repeats)  # fmt: skip

    # the encoder's 2D convolutions on the K frames of s of one batch (x1) and of 8 batches (x8), forward and
    # backward, fed as the encoder feeds them (uint8 (N, H, W, C) frames, permuted and scaled)
    k, h, w, c = space.shape
    cnn = learner.encoder.main.cnn
    cnn_cl = copy.deepcopy(cnn).to(memory_format=torch.channels_last)

    def conv_pass(frames: torch.Tensor, module: torch.nn.Module) -> None:
        module(frames.permute(0, 3, 1, 2).float().div_(255.0)).sum().backward()

    rates: dict[str, float] = {}
    conv_flops: dict[str, int] = {}
    for scale in (1, 8):
        frames = torch.randint(0, 256, (cfg.batch_size * k * scale, h, w, c), dtype=torch.uint8)
        f, _ = flops_of(lambda frames=frames: conv_pass(frames, cnn))  # the same operations in either layout
        conv_flops[f"x{scale}"] = f
        pair = [lambda frames=frames: conv_pass(frames, cnn), lambda frames=frames: conv_pass(frames, cnn_cl)]
        secs = alternated(pair, max(args.updates // scale, 2), args.repeats)
        for layout, sec in zip(("contiguous", "channels_last"), secs, strict=True):
            rates[f"{layout} x{scale}"] = f / sec / 1e9
    sustained = max(rates.values())
    floor = total / (sustained * 1e9)
    print(json.dumps({
        "preset": "corridor", "batch": cfg.batch_size, "frames": [k, h, w, c],
        "update_gflop": round(total / 1e9, 3), "update_ms": round(t_update * 1e3, 2),
        "update_ms_channels_last": round(t_update_cl * 1e3, 2),
        "update_gflop_per_s": round(total / t_update / 1e9, 2),
        "flops_by_op_gflop": {op: round(n / 1e9, 3) for op, n in sorted(by_op.items(), key=lambda kv: -kv[1])},
        "conv2d_fwd_bwd_gflop": {k_: round(v / 1e9, 3) for k_, v in conv_flops.items()},
        "conv2d_gflop_per_s": {k_: round(v, 2) for k_, v in rates.items()},
        "floor_ms_at_sustained_rate": round(floor * 1e3, 2), "update_over_floor": round(t_update / floor, 2),
        "machine": platform.processor() or platform.machine(), "cpu": args.cpu, "versions": versions(),
    }))  # fmt: skip


if __name__ == "__main__":
    run_script(main)
