"""SSOC beside SAC at an equal step budget, per seed: the stretch goal of issue 15 ("SSOC with 3 options reaches the
end of the maze in at least as many seeds as SAC at an equal step budget").

Each ``--row`` names one seed: SSOC's option-prefix JSON for fixed starts, the same for jittered starts (both from
``ssoc_option_prefixes.py --json``; the full option set's policy-mean row is used), and SAC's run directory, in which
``ssoc eval RUN --episodes 20 --actions mean`` and ``... --start-jitter 3`` wrote ``eval-mean.json`` and
``eval-mean-jitter3.json``. SSOC's step count is read from the ``summary.json`` beside its JSON when there is one;
a SAC run that has not reached its budget (``agent_finished`` aside, ``steps`` below the config's) is refused, so an
in-progress run is never compared as if it were final.

    .venv/bin/python benchmarks/research/equal_steps_table.py \
        --row docs/evidence/pixel-composition/anchored-seed0/prefixes-b.json \
              docs/evidence/pixel-composition/anchored-seed0/prefixes-b-jitter3.json runs/pixels/sac/seed0 \
        --row ... [--jitter 3] [--allow-unfinished]

A seed "reaches the end" by a rule if at least ``--min-success`` (default 0.5) of that rule's evaluation starts do;
the count of starts is printed beside it so that a reader can apply any other threshold. The trainer's own
evaluations of SAC along the run (5 starts each) are summarised too: in how many all 5 starts reached the end.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from ssoc.errors import UserError, run_script


def ssoc_full_set(path: Path) -> dict:
    """The policy-mean row of the largest option set in an ``ssoc_option_prefixes.py --json`` file."""
    entries = json.loads(path.read_text())
    if len(entries) != 1:
        raise UserError(f"{path} holds {len(entries)} runs; give one run per file")
    rows = [p for p in entries[0]["prefixes"] if p["actions"] == "mean"]
    if not rows:
        raise UserError(f"{path} has no policy-mean prefix")
    best = max(rows, key=lambda p: p["options"])
    summary = path.parent / "summary.json"
    steps = json.loads(summary.read_text())["steps"] if summary.exists() else None
    return {
        "options": best["options"],
        "length_mean": best["length_mean"],
        "to_end": round(best["success_rate"] * len(best["lengths"])),
        "starts": len(best["lengths"]),
        "steps": steps,
        "jitter": entries[0].get("start_heading_jitter_deg", 0.0),
    }


def sac_eval(run: Path, name: str) -> dict:
    f = run / name
    if not f.exists():
        raise UserError(f"{f} is missing; run `ssoc eval {run} --episodes 20 --actions mean ...`")
    d = json.loads(f.read_text())
    return {
        "length_mean": d["length_mean"],
        "to_end": sum(bool(e["success"]) for e in d["per_episode"]),
        "starts": d["episodes"],
        "jitter": d.get("start_heading_jitter_deg", 0.0),
    }


def sac_trainer_evals(run: Path) -> tuple[int, int]:
    """(evaluations in which every start reached the end, evaluations) from the run's scalars.csv."""
    with open(run / "scalars.csv", newline="") as fh:
        rates = [float(r["value"]) for r in csv.DictReader(fh) if r["tag"] == "eval/success_rate"]
    return sum(r >= 1.0 for r in rates), len(rates)


def sac_steps(run: Path, allow_unfinished: bool) -> int:
    target = json.loads((run / "config.json").read_text())["config"]["steps"]
    summary = run / "summary.json"
    steps = json.loads(summary.read_text())["steps"] if summary.exists() else None
    if steps is None or steps < target:
        if not allow_unfinished:
            raise UserError(f"{run} has not reached its {target} steps (pass --allow-unfinished)")
        return -1
    return steps


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--row", nargs=3, action="append", required=True, metavar=("SSOC_FIXED", "SSOC_JITTER", "SAC_RUN"))
    p.add_argument("--jitter", type=float, default=3.0, help="the start jitter of SAC's second evaluation file")
    p.add_argument("--min-success", type=float, default=0.5)
    p.add_argument("--allow-unfinished", action="store_true", help="tabulate SAC runs short of their budget")
    args = p.parse_args(argv)

    print(
        "| seed | steps SSOC / SAC | SSOC options | SSOC fixed starts | SSOC jittered | SAC fixed starts | "
        "SAC jittered | SAC trainer evals 5/5 |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    reach = {"ssoc_fixed": 0, "ssoc_jitter": 0, "sac_fixed": 0, "sac_jitter": 0}
    for fixed, jitter, sac_dir in args.row:
        run = Path(sac_dir)
        s_fix, s_jit = ssoc_full_set(Path(fixed)), ssoc_full_set(Path(jitter))
        if s_fix["jitter"] or not s_jit["jitter"]:
            raise UserError(f"expected fixed starts in {fixed} and jittered ones in {jitter}")
        a_fix = sac_eval(run, "eval-mean.json")
        a_jit = sac_eval(run, f"eval-mean-jitter{args.jitter:g}.json")
        steps = sac_steps(run, args.allow_unfinished)
        seed = json.loads((run / "config.json").read_text())["seed"]
        full, evals = sac_trainer_evals(run)
        cells = {"ssoc_fixed": s_fix, "ssoc_jitter": s_jit, "sac_fixed": a_fix, "sac_jitter": a_jit}
        for key, c in cells.items():
            reach[key] += c["to_end"] >= args.min_success * c["starts"]

        def cell(c: dict) -> str:
            return f"{c['length_mean']:.1f} ({c['to_end']}/{c['starts']})"

        print(
            f"| {seed} | {s_fix['steps'] or '?'} / {steps if steps >= 0 else 'unfinished'} | {s_fix['options']} | "
            f"{cell(s_fix)} | {cell(s_jit)} | {cell(a_fix)} | {cell(a_jit)} | {full} of {evals} |"
        )
    n = len(args.row)
    print()
    print(f"Seeds reaching the end (at least {args.min_success:.0%} of the starts), of {n}:")
    print(f"- fixed starts: SSOC {reach['ssoc_fixed']}, SAC {reach['sac_fixed']}")
    print(f"- jittered starts: SSOC {reach['ssoc_jitter']}, SAC {reach['sac_jitter']}")
    met = reach["ssoc_fixed"] >= reach["sac_fixed"] and reach["ssoc_jitter"] >= reach["sac_jitter"]
    print(f"Stretch goal (SSOC in at least as many seeds as SAC, both rules): {'met' if met else 'not met'}")
    return 0


if __name__ == "__main__":
    run_script(main)
