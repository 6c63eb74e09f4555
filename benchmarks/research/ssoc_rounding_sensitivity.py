"""How much an SSOC run's evaluation depends on float rounding: the encoders' two paths, measured.

The paper encoder has a plain path (a stack's K frames encoded as one batch) and, for frozen encoders, an acting
cache that encodes each frame alone (``ssoc.nets``): the same function, rounded differently (~1e-7). An option
still in training (a checkpoint taken mid-option, e.g. ``option{k}-end.pt``) acts by the plain path, a frozen one
by the cache. This script reports, for a run's checkpoint:

* along one evaluation episode (policy mean), the largest difference between the two paths in every option's
  actor features, actions and beta_{1..i}, and how often beta~ flips at the threshold;
* the evaluation lengths (the run's fixed starts, policy mean) with the acting cache and with the plain path,
  each with the options as saved and with every option frozen.

On an environment whose episodes are a deterministic function of the actions (the paper's corridor: two fixed
starts), differences of 1e-7 can change whole episodes; ``ssoc_option_prefixes.py --start-jitter`` measures on
distinct starts instead.

    .venv/bin/python benchmarks/research/ssoc_rounding_sensitivity.py RUN [--episodes 8] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ssoc.errors import UserError, run_script
from ssoc.nets import clear_frame_caches, plain_paths
from ssoc.trainer import evaluate, load_agent


def path_differences(agent: Any, env: Any, seed: int, max_steps: int = 1000) -> dict[str, Any]:
    """Largest |cache - plain| per option along one episode driven by the cached path (policy mean)."""
    obs, _ = env.reset(seed=seed)
    for o in agent.options:
        clear_frame_caches(o.learner)
        clear_frame_caches(o.beta)
    thr = agent.cfg.beta_threshold
    worst = {"features": 0.0, "action": 0.0, "beta": 0.0}
    flips, steps = 0, 0
    for _ in range(max_steps):
        obs_t = agent._obs(obs)
        for o in agent.options:
            out = []
            for plain in (False, True):
                with plain_paths(plain), torch.no_grad():
                    f = o.learner._actor_features(obs_t)
                    a = o.learner.act_tensor(obs_t, True)
                    b = torch.sigmoid(o.beta(obs_t, o.learner.to_unit_action(a.float().view(len(a), -1))))
                out.append((f, a, b))
            (f0, a0, b0), (f1, a1, b1) = out
            worst["features"] = max(worst["features"], float((f0 - f1).abs().max()))
            worst["action"] = max(worst["action"], float((a0 - a1).abs().max()))
            worst["beta"] = max(worst["beta"], float((b0 - b1).abs().max()))
            flips += int(bool((b0 > thr) != (b1 > thr)))
        a, _, _ = agent.execute(obs, deterministic=True, need_flag=False)
        obs, _, terminated, truncated, _ = env.step(a)
        steps += 1
        if terminated or truncated:
            break
    return {"steps": steps, "max_abs_diff": worst, "beta_threshold_flips": flips}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="an SSOC run directory (its checkpoint.pt)")
    ap.add_argument("--episodes", type=int, default=8, help="evaluation episodes per setting")
    ap.add_argument("--json", type=Path, help="also write every number to this JSON file")
    args = ap.parse_args()
    cfg, agent, env = load_agent(args.run)
    if cfg.algo != "ssoc":
        raise UserError(f"{args.run} is not an SSOC run ({cfg.algo})")
    out: dict[str, Any] = {"run": str(args.run), "frozen_as_saved": [o.frozen for o in agent.options]}
    out["paths"] = path_differences(agent, env, seed=0)
    env.close()
    print(f"{args.run}: options frozen as saved {out['frozen_as_saved']}; one episode ({out['paths']['steps']} "
          f"steps): max |cache - plain| {out['paths']['max_abs_diff']}, "
          f"beta~ flips {out['paths']['beta_threshold_flips']}")  # fmt: skip
    rows = []
    for plain in (False, True):
        for freeze in (False, True):
            cfg, agent, env = load_agent(args.run)
            env.close()
            if freeze:
                for o in agent.options:
                    o.freeze()
            with plain_paths(plain):
                res = evaluate(agent, cfg, args.episodes)
            lens = [int(r["length"]) for r in res["per_episode"]]
            rows.append({"plain_paths": plain, "all_frozen": freeze, "length_mean": float(np.mean(lens)),
                         "lengths": lens})  # fmt: skip
            print(f"| {'plain' if plain else 'cache'} | {'all frozen' if freeze else 'as saved'} | "
                  f"{np.mean(lens):.1f} | {lens} |")  # fmt: skip
            agent.close()
    out["evaluations"] = rows
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    run_script(main)
