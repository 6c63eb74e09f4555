"""Per-seed table of a corridor sweep (OUT/<arm>/seed<N>): final evaluation length and success, the training
episode length over the last 20 episodes, wall-clock, and for SSOC how many options were finished and why.

    .venv/bin/python benchmarks/corridor_sweep_table.py runs/corridor-sweep
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import torch


def main(root: Path) -> None:
    print("| arm | seed | eval length (per start) | eval success | train length, last 20 | options | wall-clock (s) |")
    print("|---|---:|---|---:|---:|---|---:|")
    for arm_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        for run in sorted(arm_dir.glob("seed*")):
            s = json.loads((run / "summary.json").read_text())
            ev = s["final_eval"]
            lengths = sorted({r["length"] for r in ev["per_episode"]})
            rows = list(csv.DictReader((run / "episodes.csv").open()))
            train = np.mean([float(r["length"]) for r in rows[-20:]])
            opts = "-"
            if arm_dir.name.startswith("ssoc"):
                ck = torch.load(run / "checkpoint.pt", weights_only=True)
                hist = json.loads(ck["agent"]["history"])
                done = ", ".join(f"{h['stop_reason']}@{h['env_steps']}" for h in hist) or "option 1 in training"
                opts = f"{len(ck['agent']['options'])} ({done})"
            print(
                f"| {arm_dir.name} | {run.name[4:]} | {ev['length_mean']:.1f} ({', '.join(map(str, lengths))}) | "
                f"{ev.get('success_rate', float('nan')):.2f} | {train:.1f} | {opts} | {s['wall_time']:.0f} |"
            )


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/corridor-sweep"))
