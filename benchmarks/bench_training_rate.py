"""Training rate of a preset: environment steps per second once the updates start (one gradient step per env
step), measured with the real trainer, networks and environment. This is what sets the cost of an experiment.

    .venv/bin/python benchmarks/bench_training_rate.py --preset corridor --algo ssoc --updates 300
    .venv/bin/python benchmarks/bench_training_rate.py --preset riverraid --algo sac-discrete --updates 300
    .venv-duckietown/bin/python benchmarks/bench_training_rate.py --preset duckietown --updates 100
    ... --device cuda   # on a GPU machine
    ... --plain         # without the speed paths (benchmarks/bench_speedups.py compares both in one run)

The run uses the preset's ``learning_starts`` random steps (not timed), then ``--updates`` training steps; the
rate is taken from ``episodes.csv`` between the first episode that ends after the updates started and the last
one, so environment resets, acting and updates are all included; no evaluation is run. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
import tempfile
from pathlib import Path

from ssoc.config import parse_set_args
from ssoc.errors import UserError, run_script
from ssoc.nets import plain_paths
from ssoc.presets import build_config
from ssoc.runinfo import versions
from ssoc.trainer import Trainer


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", required=True)
    ap.add_argument("--algo", default=None, help="override the preset's algorithm")
    ap.add_argument("--updates", type=int, default=300, help="training steps after learning_starts")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plain", action="store_true", help="without the speed paths (ssoc.nets.plain_paths)")
    ap.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="more config overrides")
    args = ap.parse_args()

    overrides = {"device": args.device, "threads": args.threads, "seed": args.seed, "eval_every": 0,
                 "eval_episodes": 1, "checkpoint_every": 10**9, "log_every": 10**9}  # fmt: skip
    if args.algo:
        overrides["algo"] = args.algo
    overrides.update(parse_set_args(args.set))
    cfg = build_config(args.preset, overrides)
    cfg.steps = cfg.learning_starts + args.updates
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        with plain_paths(args.plain):
            trainer = Trainer(cfg, run_dir, progress=False)
            trainer.train()
            trainer.close()
        with (run_dir / "episodes.csv").open(newline="") as f:
            rows = [(int(r["step"]), float(r["wall_time"])) for r in csv.DictReader(f)]
    timed = [r for r in rows if r[0] > cfg.learning_starts]
    if len(timed) < 2:
        raise UserError("too few episodes ended after the updates started: raise --updates")
    (s0, t0), (s1, t1) = timed[0], timed[-1]
    print(json.dumps({
        "preset": args.preset, "algo": cfg.algo, "env": cfg.env, "device": args.device, "threads": args.threads,
        "speed_paths": not args.plain, "overrides": parse_set_args(args.set),
        "timed_steps": s1 - s0, "seconds": round(t1 - t0, 2), "env_steps_per_s": round((s1 - s0) / (t1 - t0), 2),
        "machine": platform.processor() or platform.machine(), "versions": versions(),
    }))  # fmt: skip


if __name__ == "__main__":
    run_script(main)
