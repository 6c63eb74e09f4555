"""Per-seed table of a corridor sweep (OUT/<arm>/seed<N>): final evaluation length and success, the training
episode length over the last 20 episodes, wall-clock, and for SSOC how many options were finished and why, the
share of evaluation steps each option acted, and beta_{1..k}'s balanced held-out accuracy when option k finished
(after its BCE refit where there was one), one per finished option. On goal tasks the success column also
gives the successes per goal.

    .venv/bin/python benchmarks/research/corridor_sweep_table.py runs/corridor-sweep [more roots] [--late-from STEP]

With ``--late-from STEP`` a last column gives the mean evaluation length over the evaluations at or after STEP
(the curves are not monotone, so one final evaluation can mislead).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

from ssoc.checkpoint import load_checkpoint
from ssoc.errors import UserError, run_script


def main(roots: list[Path], late_from: int | None = None) -> None:
    missing = [str(r) for r in roots if not r.is_dir()]
    if missing:
        raise UserError(f"no such sweep root: {', '.join(missing)}")
    late = f" eval length, mean from {late_from} |" if late_from is not None else ""
    print(
        "| arm | seed | eval length (distinct lengths) | eval success | train length, last 20 | options"
        " | eval steps per option | beta_1..k balanced acc. | wall-clock (s) |" + late
    )
    print("|---|---:|---|---:|---:|---|---|---:|---:|" + ("---:|" if late else ""))
    for root in roots:
        table(root, late_from)


def length_cell(ev: dict) -> str:
    """Mean evaluation length with the distinct episode lengths in brackets."""
    lengths = sorted({r["length"] for r in ev["per_episode"]})
    return f"{ev['length_mean']:.1f} ({', '.join(map(str, lengths))})"


def success_cell(ev: dict) -> str:
    """Evaluation success rate ("-" without one); on goal tasks also the successes per goal (``goal: k/n``)."""
    if ev.get("success_rate") is None:
        return "-"  # a task without success (River Raid, Duckietown lanes)
    rate = f"{ev['success_rate']:.2f}"
    per_goal: dict[int, list[bool]] = {}
    for r in ev["per_episode"]:
        if r.get("goal") is not None:
            per_goal.setdefault(int(r["goal"]), []).append(bool(r["success"]))
    if not per_goal:
        return rate
    return rate + " (" + ", ".join(f"{g}: {sum(v)}/{len(v)}" for g, v in sorted(per_goal.items())) + ")"


def option_share(per_episode: list[dict]) -> str:
    """Share of the evaluation steps each option acted, or "-" where the episodes carry no option counts."""
    fractions = [r.get("option_fraction") for r in per_episode]
    if not all(fractions):
        return "-"
    n = max(len(f) for f in fractions)  # an option that never acted may be missing at the end
    steps = np.sum([list(f) + [0] * (n - len(f)) for f in fractions], axis=0)
    return " / ".join(f"{x / steps.sum():.0%}" for x in steps)


def late_mean(run: Path, step: int) -> str:
    rows = [r for r in csv.DictReader((run / "scalars.csv").open()) if r["tag"] == "eval/length"]
    vals = [float(r["value"]) for r in rows if int(r["step"]) >= step]
    return f" {np.mean(vals):.1f} ({len(vals)}) |" if vals else " - |"


def ssoc_options(run: Path, summary: dict) -> tuple[list[dict], int]:
    """An SSOC run's option history (one dict per finished option) and its number of options.

    Read from ``options.json``, which the trainer rewrites with every checkpoint once an option has finished;
    runs without it (option 1 still training, or made before the trainer wrote it) fall back to the checkpoint,
    which also holds the replay buffers and so is slow to load."""
    path = run / "options.json"
    if path.is_file():
        hist = json.loads(path.read_text())
        return hist, len(hist) + (0 if summary.get("agent_finished") else 1)  # + the option still training
    ck = load_checkpoint(run / "checkpoint.pt")
    return json.loads(ck["agent"]["history"]), len(ck["agent"]["options"])


def table(root: Path, late_from: int | None = None) -> None:
    for arm_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        for run in sorted(p for p in arm_dir.glob("seed*") if p.is_dir()):
            if not (run / "summary.json").is_file():
                print(f"| {root.name}/{arm_dir.name} | {run.name[4:]} | not finished |", file=sys.stderr)
                continue
            s = json.loads((run / "summary.json").read_text())
            ev = s["final_eval"]
            rows = list(csv.DictReader((run / "episodes.csv").open()))
            train = np.mean([float(r["length"]) for r in rows[-20:]])
            opts = acc = "-"
            if arm_dir.name.startswith("ssoc"):
                hist, n_options = ssoc_options(run, s)
                done = ", ".join(f"{h['stop_reason']}@{h['env_steps']}" for h in hist) or "option 1 in training"
                opts = f"{n_options} ({done})"
                key = "heldout_beta_balanced_accuracy"
                acc = " / ".join(f"{h[key]:.2f}" for h in hist if key in h) or "-"
            print(
                f"| {root.name}/{arm_dir.name} | {run.name[4:]} | {length_cell(ev)} | "
                f"{success_cell(ev)} | {train:.1f} | {opts} | "
                f"{option_share(ev['per_episode'])} | {acc} | "
                f"{s['wall_time']:.0f} |" + (late_mean(run, late_from) if late_from is not None else "")
            )


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("roots", nargs="*", type=Path, default=[Path("runs/corridor-sweep")],
                    help="sweep roots laid out as ROOT/<arm>/seed<N> (default: runs/corridor-sweep)")  # fmt: skip
    ap.add_argument("--late-from", type=int, default=None, metavar="STEP",
                    help="add the mean evaluation length over the evaluations at or after STEP")  # fmt: skip
    args = ap.parse_args()
    run_script(lambda: main(args.roots, args.late_from))
