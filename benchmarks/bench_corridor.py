"""Speed of the corridor environments: env steps/s with random actions (resets included), reset time.

Run on one core, e.g.::

    taskset -c 1 .venv/bin/python benchmarks/bench_corridor.py --seconds 3

Prints a Markdown table (one row per variant) for docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import ssoc  # noqa: F401  (registers the ids)
from ssoc.envs import CORRIDOR_IDS


def bench_steps(
    env_id: str,
    seconds: float,
    seed: int = 0,
    bare: bool = False,
    check: Callable[[gym.Env], None] | None = None,
    **kwargs,
) -> dict[str, float]:
    """Random-action steps/s (uniform in [-1, 1]), resets included: through ``gymnasium.make`` (all default
    wrappers), or on ``env.unwrapped`` with ``bare``. ``check(env)`` runs on the env before it is closed."""
    env = gym.make(env_id, **kwargs)
    target = env.unwrapped if bare else env
    target.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (4096, 1)).astype(np.float32)
    steps = episodes = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for a in actions:
            _, _, term, trunc, _ = target.step(a)
            steps += 1
            if term or trunc:
                episodes += 1
                target.reset()
        if time.perf_counter() >= deadline:
            break
    dt = time.perf_counter() - t0
    if check is not None:
        check(env)
    env.close()
    return {"steps_per_s": steps / dt, "episode_len": steps / max(1, episodes)}


def bench_reset(env_id: str, n: int, seed: int = 0, **kwargs) -> dict[str, float]:
    """Time of ``env.reset()`` (including the first observation render), in milliseconds."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    times = []
    for _ in range(n):
        t = time.perf_counter()
        env.reset()
        times.append(time.perf_counter() - t)
    env.close()
    ms = np.array(times) * 1e3
    return {"reset_ms": float(ms.mean()), "reset_median_ms": float(np.median(ms))}


def bench_renderer(seconds: float) -> float:
    """Frames/s of the plain renderer alone (render + read into numpy), camera moving down a corridor."""
    env = gym.make("ssoc/Corridor-v0")
    env.reset(seed=0, options={"start": 0})
    r = env.unwrapped._renderer  # noqa: SLF001
    x, y, h = env.unwrapped.pose
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for i in range(500):
            r.set_pose(x, y + 1e-3 * i, h)
            r.render_gray()
        n += 500
    fps = n / (time.perf_counter() - t0)
    env.close()
    return fps


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print a Markdown table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="measuring time per variant")
    ap.add_argument("--resets", type=int, default=500, help="resets timed per variant")
    args = ap.parse_args(argv)
    print(f"python {platform.python_version()}, numpy {np.__version__}, gymnasium {gym.__version__}")
    print(f"renderer alone (64x36 gray): {bench_renderer(min(args.seconds, 2.0)):,.0f} frames/s\n")
    print("| env | steps/s (random actions, with resets) | mean episode length | reset median (ms) | reset mean (ms) |")
    print("|---|---:|---:|---:|---:|")
    rows = [(env_id, "", {}) for env_id in CORRIDOR_IDS]
    rows.append(("ssoc/Corridor-v0", " `layout='random'`, new layout every reset", {"layout": "random"}))
    rows.append(
        ("ssoc/Corridor-v0", " `layout='random'`, 8 cached seeds", {"layout": "random", "layout_seeds": range(8)})
    )
    for env_id, note, kw in rows:
        s = bench_steps(env_id, args.seconds, **kw)
        r = bench_reset(env_id, args.resets, **kw)
        cells = [
            f"{s['steps_per_s']:,.0f}",
            f"{s['episode_len']:.1f}",
            f"{r['reset_median_ms']:.3f}",
            f"{r['reset_ms']:.3f}",
        ]
        print(f"| {env_id}{note} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
