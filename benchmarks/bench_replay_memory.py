"""Memory and speed of ssoc.replay.ReplayBuffer at the paper's size (10^4 transitions, K=10, 36x64 gray).

Fills the buffer through :class:`ssoc.envs.wrappers.FrameStack` with synthetic episodes (random frames,
random lengths) until it has wrapped, then reports the bytes held against naive stacked storage and the
time of ``add`` and ``sample``. Every sampled stack of the last check batch is verified bit-exactly.

    .venv/bin/python benchmarks/bench_replay_memory.py            # paper size
    .venv/bin/python benchmarks/bench_replay_memory.py --fill 2   # fill twice the capacity
"""

from __future__ import annotations

import argparse
import platform
import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ssoc.envs.wrappers import FrameStack
from ssoc.replay import PERConfig, ReplayBuffer


class NoiseEnv(gym.Env):
    """Random uint8 frames; episodes of random length in [min_len, max_len]; frame[0, 0:4] tags the step."""

    def __init__(self, h: int, w: int, min_len: int, max_len: int, seed: int) -> None:
        self.observation_space = spaces.Box(0, 255, (h, w, 1), np.uint8)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.min_len, self.max_len = min_len, max_len
        self.rng = np.random.default_rng(seed)
        self.step_id = 0

    def _frame(self) -> np.ndarray:
        frame = self.rng.integers(0, 256, size=self.observation_space.shape, dtype=np.uint8)
        frame[0, :4, 0] = np.frombuffer(np.uint32(self.step_id).tobytes(), np.uint8)
        self.step_id += 1
        return frame

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        self.t, self.length = 0, int(self.rng.integers(self.min_len, self.max_len + 1))
        return self._frame(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        done = self.t >= self.length
        return self._frame(), -float(done), done, False, {}


def fill(rb: ReplayBuffer, env: gym.Env, n: int) -> tuple[float, dict[int, tuple[np.ndarray, np.ndarray]]]:
    """Add ``n`` transitions; returns seconds per add and the last ``capacity`` transitions by uid."""
    ref: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    obs, _ = env.reset()
    action = np.zeros(1, np.float32)
    elapsed = 0.0
    for uid in range(n):
        nxt, reward, term, trunc, _ = env.step(action)
        t0 = time.perf_counter()
        rb.add(obs, action, reward, nxt, term, trunc, extras={"uid": float(uid)})
        elapsed += time.perf_counter() - t0
        ref[uid] = (obs, nxt)
        ref.pop(uid - rb.capacity, None)
        obs = env.reset()[0] if term or trunc else nxt
    return elapsed / n, ref


def time_sample(rb: ReplayBuffer, batch_size: int, repeats: int) -> float:
    rb.sample(batch_size)  # warm up
    best = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeats):
            rb.sample(batch_size)
        best.append((time.perf_counter() - t0) / repeats)
    return float(np.median(best))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--capacity", type=int, default=10_000)
    parser.add_argument("--k", type=int, default=10)
    parser.add_argument("--height", type=int, default=36)
    parser.add_argument("--width", type=int, default=64)
    parser.add_argument("--min-len", type=int, default=20, help="shortest synthetic episode")
    parser.add_argument("--max-len", type=int, default=200, help="longest synthetic episode")
    parser.add_argument("--fill", type=float, default=1.5, help="transitions added, in multiples of capacity")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=400, help="sample calls per timing round (5 rounds)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    frame_bytes = args.height * args.width
    n_add = int(args.fill * args.capacity)
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    print(
        f"capacity {args.capacity}, K={args.k}, frames {args.height}x{args.width}x1 uint8, "
        f"episodes {args.min_len}-{args.max_len} steps, {n_add} transitions added"
    )
    results = {}
    for name, per in (("uniform", None), ("prioritized", PERConfig())):
        env = FrameStack(NoiseEnv(args.height, args.width, args.min_len, args.max_len, args.seed), k=args.k)
        rb = ReplayBuffer(env.observation_space, env.action_space, args.capacity, prioritized=per, seed=0)
        add_s, ref = fill(rb, env, n_add)
        # bit-exact check of one large batch against the stacks FrameStack produced
        batch = rb.sample(min(len(rb), 1024))
        for i, uid in enumerate(batch.extras["uid"].astype(np.int64)):
            obs, nxt = ref[int(uid)]
            assert np.array_equal(batch.obs[i], obs) and np.array_equal(batch.next_obs[i], nxt)
        results[name] = (rb, add_s, time_sample(rb, args.batch_size, args.repeats))

    rb = results["uniform"][0]
    naive_obs_next = 2 * args.k * args.capacity * frame_bytes
    naive_obs = args.k * args.capacity * frame_bytes
    mb = 1e6
    print(f"\nsampleable transitions: {len(rb)} / {args.capacity}; frame ring: {rb.frame_capacity} frames")
    print(f"frame ring bytes:        {rb.frame_nbytes / mb:8.2f} MB ({rb.frame_nbytes / frame_bytes:.0f} frames)")
    per_nbytes = results["prioritized"][0].nbytes
    print(f"total buffer bytes:      {rb.nbytes / mb:8.2f} MB (uniform), {per_nbytes / mb:.2f} MB (PER)")
    print(f"naive obs+next_obs:      {naive_obs_next / mb:8.2f} MB ({naive_obs_next / rb.nbytes:.1f}x ours)")
    print(f"naive obs only (SB3 optimize_memory_usage): {naive_obs / mb:.2f} MB ({naive_obs / rb.nbytes:.1f}x ours)")
    for name, (_, add_s, sample_s) in results.items():
        print(
            f"{name:>11}: add {add_s * 1e6:6.1f} us/transition, "
            f"sample(batch={args.batch_size}) {sample_s * 1e6:6.1f} us/call"
        )


if __name__ == "__main__":
    main()
