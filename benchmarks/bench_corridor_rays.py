"""Speed of the range-finder corridor envs (``observation="rays"``): env steps/s with random actions.

Run on one core, e.g.::

    taskset -c 1 .venv/bin/python benchmarks/bench_corridor_rays.py --seconds 3

Each row is measured through ``gymnasium.make`` (time limit, order enforcing and passive checker
wrappers included) and on the bare env (``env.unwrapped``), resets included. Also times one ray cast
(16 rays against the current cell's candidate segments) on its own. Prints a Markdown table for
docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import platform
import time

import gymnasium as gym
import numpy as np

import ssoc  # noqa: F401  (registers the ids)

# the sibling script (benchmarks/ is on sys.path)
from bench_corridor import bench_steps
from ssoc.envs import CORRIDOR_RAYS_IDS


def never_rendered(env: gym.Env) -> None:
    assert env.unwrapped._renderer is None  # noqa: SLF001 - rays mode never renders


def bench_cast(seconds: float) -> float:
    """Microseconds per ray cast (16 rays, the plain env's start cell)."""
    env = gym.make("ssoc/CorridorRays-v0").unwrapped
    env.reset(seed=0)
    rays = env._rays_near.near(env._cell)  # noqa: SLF001
    x, y, h = env.pose
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(1000):
            rays.cast(x, y, h)
        n += 1000
    env.close()
    return (time.perf_counter() - t0) / n * 1e6


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print a Markdown table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=2.0, help="seconds per measurement")
    args = p.parse_args(argv)
    print(f"Python {platform.python_version()}, numpy {np.__version__}, gymnasium {gym.__version__}")
    print()
    print("| env | steps/s (gym.make) | steps/s (bare env) | mean episode length |")
    print("|---|---:|---:|---:|")
    for env_id in CORRIDOR_RAYS_IDS:
        wrapped = bench_steps(env_id, args.seconds, check=never_rendered)
        bare = bench_steps(env_id, args.seconds, bare=True, check=never_rendered)
        rates = f"{wrapped['steps_per_s']:,.0f} | {bare['steps_per_s']:,.0f}"
        print(f"| `{env_id}` | {rates} | {wrapped['episode_len']:.1f} |")
    print()
    print(f"one cast of 16 rays: {bench_cast(args.seconds):.1f} us")


if __name__ == "__main__":
    main()
