"""SAC on the range-finder corridor (``ssoc/CorridorRays-v0``): ours against Stable-Baselines3 and SBX (SB3's JAX
version), environment steps per second once the updates start, each run pinned to one core, one thread.

Every implementation runs the same task with batch 16, one gradient step per env step, 1000 random steps first,
a 10 000-transition replay, lr 3e-4, gamma 0.99, tau 0.005: ours with the ``corridor-rays-sac`` preset (an MLP
encoder 256-256 that the twin critics share, critic heads of 256 on the encoding and a 64-unit action embedding,
the actor on the detached encoding with a 256 trunk), the peers with ``net_arch=[256, 256, 256]`` (each critic and
the actor an MLP of three 256 layers on the raw observation). The rate is taken between the first episode end
after the updates started and the last one, so acting, resets and updates are all in it; no evaluation.

One implementation, in the venv that has it::

    .venv/bin/python benchmarks/bench_vector_peers.py --impl ours --updates 3000 --cpu 0
    .venv-sbx/bin/python benchmarks/bench_vector_peers.py --impl sbx --updates 3000 --cpu 0   # sb3 likewise

All three in turns (``--repeats`` rounds; on shared cores the rounds spread the load over every implementation),
then a table with the medians and each one's ratio to SBX::

    .venv/bin/python benchmarks/bench_vector_peers.py --driver --peers-python .venv-sbx/bin/python --repeats 3

The peers' venv: ``python3.11 -m venv .venv-sbx && .venv-sbx/bin/pip install sbx-rl torch==2.13.0 -e .`` (SBX
brings SB3 and JAX; neither is a dependency of ssoc). Prints one JSON line per run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ENV_ID = "ssoc/CorridorRays-v0"
COMMON = {"batch_size": 16, "learning_starts": 1000, "buffer_size": 10_000, "lr": 3e-4, "gamma": 0.99, "tau": 0.005}
IMPLS = ("ours", "sb3", "sbx")


def _pin(cpu: int | None) -> None:
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})


def _rate(ends: list[tuple[int, float]], learning_starts: int) -> tuple[int, float]:
    """(timed steps, seconds) between the first episode end after the updates started and the last one."""
    timed = [e for e in ends if e[0] > learning_starts]
    if len(timed) < 2:
        raise SystemExit("too few episodes ended after the updates started: raise --updates")
    (s0, t0), (s1, t1) = timed[0], timed[-1]
    return s1 - s0, t1 - t0


def run_ours(updates: int, seed: int) -> tuple[list[tuple[int, float]], dict]:
    import csv

    from ssoc.presets import build_config
    from ssoc.runinfo import versions
    from ssoc.trainer import Trainer

    overrides = {"seed": seed, "threads": 1, "eval_every": 0, "eval_episodes": 1, "checkpoint_every": 10**9,
                 "log_every": 10**9, "steps": COMMON["learning_starts"] + updates}  # fmt: skip
    cfg = build_config("corridor-rays-sac", overrides)
    assert (cfg.batch_size, cfg.learning_starts, cfg.buffer_size) == (16, 1000, 10_000), "the preset changed"
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, Path(tmp) / "run", progress=False)
        trainer.train()
        trainer.close()
        with (Path(tmp) / "run" / "episodes.csv").open(newline="") as f:
            ends = [(int(r["step"]), float(r["wall_time"])) for r in csv.DictReader(f)]
    return ends, {"torch": versions().get("torch")}


def run_peer(impl: str, updates: int, seed: int) -> tuple[list[tuple[int, float]], dict]:
    if impl == "sbx":  # one XLA thread, before jax is imported
        os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    import gymnasium as gym
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    import ssoc.envs  # noqa: F401 - registers the ssoc/ ids

    torch.set_num_threads(1)
    if impl == "sbx":
        import jax
        import sbx
        from sbx import SAC

        vers = {"sbx": sbx.__version__, "jax": jax.__version__}
    else:
        import stable_baselines3
        from stable_baselines3 import SAC

        vers = {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__}

    class EpisodeEnds(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.ends: list[tuple[int, float]] = []

        def _on_step(self) -> bool:
            if any(self.locals.get("dones", [])):
                self.ends.append((self.num_timesteps, time.perf_counter()))
            return True

    env = gym.make(ENV_ID)
    model = SAC("MlpPolicy", env, learning_rate=COMMON["lr"], buffer_size=COMMON["buffer_size"],
                learning_starts=COMMON["learning_starts"], batch_size=COMMON["batch_size"], tau=COMMON["tau"],
                gamma=COMMON["gamma"], train_freq=1, gradient_steps=1, policy_kwargs={"net_arch": [256, 256, 256]},
                seed=seed, verbose=0, device="cpu")  # fmt: skip
    cb = EpisodeEnds()
    model.learn(total_timesteps=COMMON["learning_starts"] + updates, callback=cb)
    return cb.ends, vers


def one(args: argparse.Namespace) -> dict:
    _pin(args.cpu)
    if args.impl == "ours":
        ends, vers = run_ours(args.updates, args.seed)
    else:
        ends, vers = run_peer(args.impl, args.updates, args.seed)
    steps, seconds = _rate(ends, COMMON["learning_starts"])
    return {"impl": args.impl, "env": ENV_ID, "cpu": args.cpu, "timed_steps": steps, "seconds": round(seconds, 2),
            "env_steps_per_s": round(steps / seconds, 1), "versions": vers,
            "machine": platform.processor() or platform.machine()}  # fmt: skip


def driver(args: argparse.Namespace) -> None:
    pythons = {"ours": sys.executable, "sb3": args.peers_python, "sbx": args.peers_python}
    rates: dict[str, list[float]] = {k: [] for k in IMPLS}
    for r in range(args.repeats):
        order = IMPLS[r % 3 :] + IMPLS[: r % 3]  # each round starts with another implementation
        for impl in order:
            cmd = [pythons[impl], __file__, "--impl", impl, "--updates", str(args.updates), "--seed", str(args.seed)]
            if args.cpu is not None:
                cmd += ["--cpu", str(args.cpu)]
            out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1]
            print(out, flush=True)
            rates[impl].append(json.loads(out)["env_steps_per_s"])
    med = {k: statistics.median(v) for k, v in rates.items()}
    print("\n| implementation | env steps/s (median of runs) | runs | vs SBX |\n|---|---:|---|---:|")
    for impl in IMPLS:
        runs = ", ".join(f"{x:g}" for x in rates[impl])
        print(f"| {impl} | {med[impl]:g} | {runs} | {med[impl] / med['sbx']:.2f}x |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--impl", choices=IMPLS, help="run one implementation (in a venv that has it)")
    ap.add_argument("--driver", action="store_true", help="run all three in turns and print the table")
    ap.add_argument("--peers-python", default=".venv-sbx/bin/python", help="the python of the SB3/SBX venv")
    ap.add_argument("--updates", type=int, default=3000, help="env steps (one update each) after the random ones")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cpu", type=int, default=None, help="pin every run to this core")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.driver:
        driver(args)
    elif args.impl:
        print(json.dumps(one(args)))
    else:
        ap.error("give --impl or --driver")


if __name__ == "__main__":
    main()
