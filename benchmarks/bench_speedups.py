"""Before/after of the encoder speed paths, in one process: each case builds all its variants (agent and
environment each) and plays them in turns (``--chunks`` turns of ``--steps / --chunks`` timed steps each), so load
on shared cores hits every variant alike; reports env steps/s and the ratio to the case's first variant.

    .venv/bin/python benchmarks/bench_speedups.py --case corridor-train      # SAC, SSOC option 1
    .venv/bin/python benchmarks/bench_speedups.py --case corridor-option2    # SSOC option 2, option 1 frozen
    .venv/bin/python benchmarks/bench_speedups.py --case corridor-eval       # SSOC acting with 3 frozen options
    .venv/bin/python benchmarks/bench_speedups.py --case riverraid-train     # needs ale-py
    .venv/bin/python benchmarks/bench_speedups.py --case agents              # every image agent (gpu_check.sh)
    ... --device cuda                                                        # on a GPU machine

"before" is ``ssoc.nets.plain_paths()``: no frame reuse between s and s' in updates, no acting cache, and acting
computes the log-probability it discards, i.e. what the code before the speed paths computed, in the same order.
"after" is the default. SSOC variants also differ in ``beta_encoder`` ("own", the default, or "critic").
``--malloc both`` plays every variant twice, with glibc's default malloc thresholds and with the ones every run
sets (``ssoc.allocator``), switched by ``mallopt`` before each turn; ``default`` or ``tuned`` (the default) plays
one of them.

Each variant builds a fresh agent and environment from the preset (seed 0), plays until the updates have started
(``--learning-starts`` random steps; SSOC's warm-up counts the new option's own transitions) and ``--untimed``
steps more, then times ``--steps`` environment steps with the trainer's loop (act, step, observe and its updates,
resets). Rates are steps per wall-clock second and per CPU second of the process (``time.process_time``; on shared
cores the CPU rate is the steadier one). Prints one JSON line per variant, then one with the machine.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import time
from typing import Any

import numpy as np
import torch

from ssoc.agents import make_agent
from ssoc.allocator import GLIBC_DEFAULT, TUNED, set_thresholds
from ssoc.envs.factory import make_env
from ssoc.errors import run_script
from ssoc.nets import plain_paths
from ssoc.presets import build_config
from ssoc.runinfo import versions
from ssoc.trainer import seed_everything, setup_torch

# Untrained frozen options would hand states on at random (all or none, by their initialisation); beta_threshold 0
# makes every nested classifier say "terminate": an evaluation step asks all three options (actors 1-3, betas 1-2),
# the most it can cost, and while option 2 trains it acts (and updates) at every step, after option 1 was asked.
_ALL_ASKED = {"beta_threshold": 0.0}
_CRITIC = {"beta_encoder": "critic"}
_ALL_CRITIC = {**_ALL_ASKED, **_CRITIC}

# case -> (what the steps do, [(variant name, preset, algo, before?, overrides)]); the first variant is the baseline
CASES: dict[str, tuple[str, list[tuple[str, str, str, bool, dict[str, Any]]]]] = {
    "corridor-train": ("train", [
        ("sac before", "corridor", "sac", True, {}),
        ("sac after", "corridor", "sac", False, {}),
        ("ssoc option 1 before (beta own)", "corridor", "ssoc", True, {}),
        ("ssoc option 1 after (beta own)", "corridor", "ssoc", False, {}),
        ("ssoc option 1 after (beta critic)", "corridor", "ssoc", False, _CRITIC),
    ]),
    "corridor-option2": ("option2", [
        ("ssoc option 2 before (beta own)", "corridor", "ssoc", True, _ALL_ASKED),
        ("ssoc option 2 after (beta own)", "corridor", "ssoc", False, _ALL_ASKED),
        ("ssoc option 2 after (beta critic)", "corridor", "ssoc", False, _ALL_CRITIC),
    ]),
    "corridor-eval": ("eval", [
        ("ssoc 3 frozen options, evaluation, before (beta own)", "corridor", "ssoc", True, _ALL_ASKED),
        ("ssoc 3 frozen options, evaluation, after (beta own)", "corridor", "ssoc", False, _ALL_ASKED),
        ("ssoc 3 frozen options, evaluation, after (beta critic)", "corridor", "ssoc", False, _ALL_CRITIC),
    ]),
    "riverraid-train": ("train", [
        ("sac-discrete before", "riverraid", "sac-discrete", True, {}),
        ("sac-discrete after", "riverraid", "sac-discrete", False, {}),
        ("ssoc option 1 before (beta own)", "riverraid", "ssoc", True, {}),
        ("ssoc option 1 after (beta own)", "riverraid", "ssoc", False, {}),
        ("ssoc option 1 after (beta critic)", "riverraid", "ssoc", False, _CRITIC),
    ]),
    # every image agent once, as it runs by default (benchmarks/gpu_check.sh)
    "agents": ("train", [
        ("sac, corridor", "corridor", "sac", False, {}),
        ("ssoc option 1, corridor", "corridor", "ssoc", False, {}),
        ("ssoc option 1, corridor, beta critic", "corridor", "ssoc", False, _CRITIC),
        ("soc, corridor", "corridor-soc", "soc", False, {}),
        ("sac-her, instruction corridor", "corridor-instruction-her", "sac-her", False, {}),
        ("sac-discrete, riverraid", "riverraid", "sac-discrete", False, {}),
        ("ssoc option 1, riverraid", "riverraid", "ssoc", False, {}),
    ]),
}  # fmt: skip


def _updates(agent: Any) -> int:
    if hasattr(agent, "options") and isinstance(agent.options, list):
        return int(sum(o.learner.updates for o in agent.options))
    return int(agent.learner.updates)


def _new_option_steps(agent: Any) -> int:
    return int(getattr(agent, "own_steps", 0))


class Variant:
    """One agent and its environment, played in chunks (the episode goes on across chunks) with the time of the
    timed chunks summed up."""

    def __init__(
        self,
        preset: str,
        algo: str,
        before: bool,
        overrides: dict,
        mode: str,
        args: argparse.Namespace,
        malloc: str = "tuned",
    ):
        self.malloc = malloc
        cfg = build_config(
            preset,
            {"algo": algo, "device": args.device, "threads": args.threads, "seed": args.seed,
             "learning_starts": args.learning_starts, "eval_every": 0, **overrides},
        )  # fmt: skip
        setup_torch(cfg)
        seed_everything(cfg.seed)
        self.before, self.mode, self.cuda = before, mode, args.device.startswith("cuda")
        self.env = make_env(cfg.env, cfg.frame_stack, cfg.env_kwargs)
        self.agent = agent = make_agent(cfg, self.env.observation_space, self.env.action_space)
        self.explore = mode != "eval"
        if mode in ("option2", "eval"):  # freeze option 1 (and 2 for eval) untrained: the timing does not care
            for _ in range(1 if mode == "option2" else 2):
                agent.current.freeze()
                agent._begin_option()
            if mode == "eval":
                agent.current.freeze()
        self.rng = np.random.default_rng(cfg.seed)
        self.obs, self.done = None, True
        self.wall = self.cpu = 0.0
        self.steps = 0
        if self.explore:  # until the (new) option's warm-up is over and the updates run
            warm = 0
            while _updates(agent) == 0 and warm < 50 * args.learning_starts:
                warm += self.play(1)
        self.play(args.untimed)  # first calls at each shape set up kernels: not timed
        self.u0, self.own0 = _updates(agent), _new_option_steps(agent)

    def play(self, n: int, timed: bool = False) -> int:
        set_thresholds(**(TUNED if self.malloc == "tuned" else GLIBC_DEFAULT))
        with plain_paths(self.before):
            if timed:
                w0, c0 = time.perf_counter(), time.process_time()
            for _ in range(n):
                if self.done:
                    self.obs, _ = self.env.reset(seed=int(self.rng.integers(2**31 - 1)))
                    self.agent.begin_episode(training=self.explore)
                action = self.agent.act(self.obs, explore=self.explore)
                next_obs, r, terminated, truncated, info = self.env.step(action)
                if self.explore:
                    self.agent.observe(self.obs, action, float(r), next_obs, terminated, truncated, info)
                self.obs, self.done = next_obs, terminated or truncated
            if timed:
                if self.cuda:
                    torch.cuda.synchronize()
                self.wall += time.perf_counter() - w0
                self.cpu += time.process_time() - c0
                self.steps += n
        return n

    def row(self) -> dict:
        updates = _updates(self.agent) - self.u0
        row = {"steps": self.steps, "updates": updates, "wall_s": round(self.wall, 2), "cpu_s": round(self.cpu, 2),
               "steps_per_s": round(self.steps / self.wall, 2), "steps_per_cpu_s": round(self.steps / self.cpu, 2),
               "updates_per_s": round(updates / self.wall, 2)}  # fmt: skip
        if self.mode == "option2":
            row["new_option_step_fraction"] = round((_new_option_steps(self.agent) - self.own0) / self.steps, 3)
        return row

    def close(self) -> None:
        self.env.close()
        if hasattr(self.agent, "close"):
            self.agent.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", choices=sorted(CASES), required=True)
    ap.add_argument("--steps", type=int, default=None, help="timed env steps per variant (default per case)")
    ap.add_argument("--chunks", type=int, default=10, help="the timed steps come in this many turns per variant")
    ap.add_argument("--learning-starts", type=int, default=100)
    ap.add_argument("--untimed", type=int, default=10, help="steps played before the timing starts")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--malloc", choices=["tuned", "default", "both"], default="tuned", help="glibc thresholds")
    ap.add_argument("--only", nargs="*", default=None, help="variant names to run (substring match)")
    args = ap.parse_args()
    mode, variants = CASES[args.case]
    if args.only:
        variants = [v for v in variants if any(s in v[0] for s in args.only)]
    if any(v[1].startswith("riverraid") for v in variants) and importlib.util.find_spec("ale_py") is None:
        print(json.dumps({"case": args.case, "skipped": "River Raid variants: ale-py is not installed"}))
        variants = [v for v in variants if not v[1].startswith("riverraid")]
    if not variants:
        return
    steps = args.steps or {"train": 60, "option2": 60, "eval": 300}[mode]
    mallocs = ["default", "tuned"] if args.malloc == "both" else [args.malloc]
    variants = [
        (f"{name} [malloc {m}]" if len(mallocs) > 1 else name, preset, algo, before, extra, m)
        for name, preset, algo, before, extra in variants
        for m in mallocs
    ]
    live = {v[0]: Variant(*v[1:5], mode, args, malloc=v[5]) for v in variants}
    chunk = max(1, steps // args.chunks)
    for _ in range(args.chunks):  # turns: load on shared cores hits every variant alike
        for v in live.values():
            v.play(chunk, timed=True)
    rows = {name: v.row() for name, v in live.items()}
    base = rows[variants[0][0]]
    for name, row in rows.items():
        print(json.dumps({
            "case": args.case, "variant": name, **row,
            "ratio_to_first": round(row["steps_per_s"] / base["steps_per_s"], 2),
            "cpu_ratio_to_first": round(row["steps_per_cpu_s"] / base["steps_per_cpu_s"], 2),
        }), flush=True)  # fmt: skip
    for v in live.values():
        v.close()
    print(json.dumps({"case": args.case, "first": variants[0][0], "device": args.device, "threads": args.threads,
                      "malloc": args.malloc,
                      "chunks": args.chunks, "machine": platform.processor() or platform.machine(),
                      "versions": versions()}))  # fmt: skip


if __name__ == "__main__":
    run_script(main)
