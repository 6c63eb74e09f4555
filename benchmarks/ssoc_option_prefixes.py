"""What each SSOC option adds: evaluate a trained SSOC run with only its first j options, j = 1..k.

Algorithm 2 over options 1..j: the earliest option whose nested termination functions all say "go on" acts, and
option j acts where all say terminate; with j = 1, option 1 acts everywhere (a plain SAC policy). j = k is the
run's own evaluation. The same fixed test episodes as every evaluation (``ssoc.trainer.evaluate``).

    .venv/bin/python benchmarks/ssoc_option_prefixes.py runs/corridor-budget/ssoc/seed0 [more run dirs or folders]
"""

from __future__ import annotations

from pathlib import Path

# the sibling script (benchmarks/ is on sys.path)
from corridor_sweep_table import length_cell, option_share, success_cell
from ssoc.trainer import evaluate, load_agent


def run_dirs(paths: list[Path]) -> list[Path]:
    out = []
    for p in paths:
        out += (
            [p]
            if (p / "checkpoint.pt").is_file()
            else sorted(d for d in p.glob("seed*") if (d / "checkpoint.pt").is_file())
        )
    return out


def main(paths: list[Path]) -> None:
    print("| run | options used | eval length (distinct lengths) | eval success | eval steps per option |")
    print("|---|---:|---|---:|---|")
    for run in run_dirs(paths):
        cfg, agent, env = load_agent(run)
        env.close()
        if cfg.algo != "ssoc":
            raise SystemExit(f"{run} is not an SSOC run ({cfg.algo})")
        options = list(agent.options)
        for j in range(1, len(options) + 1):
            agent.options = options[:j]
            res = evaluate(agent, cfg, max(cfg.eval_episodes, 1))
            print(
                f"| {run} | {j} of {len(options)} | {length_cell(res)} | "
                f"{success_cell(res)} | {option_share(res['per_episode'])} |",
                flush=True,
            )
        agent.options = options
        agent.close()


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="+", type=Path, help="SSOC run directories, or folders holding seed<N> runs")
    main(ap.parse_args().paths)
