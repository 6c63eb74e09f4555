"""beta_{1..i} along episodes of options 1..i alone: does the termination function see the failures coming?

For each reset seed, options 1..i run by the run's action rule (execution with i options, as evaluation does),
and the probability beta_{1..i}(s, a_i) at option i's action is recorded at every step: beta~_{1..i} is read, and
no later option is asked. An episode that fails should end in a stretch where it exceeds the run's beta_threshold:
those are the states the next option is handed in training (Algorithm 1). Prints one line per episode: length,
how it ended, the largest probability and the last steps' probabilities.

    python benchmarks/research/ssoc_beta_trace.py RUN [--level 1] [--episodes 6] [--last 16] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from ssoc.errors import UserError, run_script
from ssoc.trainer import load_agent


def trace(run: str, level: int, episodes: int, seed0: int) -> list[dict]:
    cfg, agent, env = load_agent(run)
    if not 1 <= level <= agent.k:
        raise UserError(f"--level {level}: the run has options 1..{agent.k}")
    det = cfg.eval_deterministic
    opt = agent.options[level - 1]
    out = []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed0 + e)
        probs, done, terminated, info = [], False, False, {}
        while not done:
            a, _, _ = agent.execute(obs, n=level, deterministic=det, need_flag=False)
            with torch.no_grad():  # beta_{1..level} at option level's action (Algorithm 2 asks it there)
                o = agent._obs(obs)
                a_level = opt.learner.act_tensor(o, det)
                probs.append(float(torch.sigmoid(opt.beta(o, agent.beta_action(opt, a_level)))))
            obs, _, terminated, truncated, info = env.step(a)
            done = terminated or truncated
        out.append(
            {
                "seed": seed0 + e,
                "length": len(probs),
                "failed": bool(terminated and not info.get("success", False)),
                "max_prob": max(probs),
                "steps_above_threshold": int(sum(p > cfg.beta_threshold for p in probs)),
                "probs": probs,
            }
        )
    env.close()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", help="an SSOC run directory")
    p.add_argument("--level", type=int, default=1, help="i: trace beta_{1..i} on episodes of options 1..i")
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--seed", type=int, default=1000, help="reset seed of the first episode (then +1 each)")
    p.add_argument("--last", type=int, default=16, help="how many final probabilities to print")
    p.add_argument("--json", type=Path, help="also write every probability to this file")
    args = p.parse_args(argv)
    rows = trace(args.run, args.level, args.episodes, args.seed)
    print(f"{args.run}: beta_1..{args.level} on episodes of options 1..{args.level}")
    for r in rows:
        tail = " ".join(f"{x:.2f}" for x in r["probs"][-args.last :])
        print(
            f"seed {r['seed']}: length {r['length']}, {'failed' if r['failed'] else 'did not fail'}, "
            f"max {r['max_prob']:.3f}, {r['steps_above_threshold']} steps above threshold; last: {tail}"
        )
    if args.json:
        args.json.write_text(json.dumps({"run": args.run, "level": args.level, "episodes": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    run_script(main)
