"""The survival suite's table (issue 40): per task, the mean final evaluation length of SAC, SSOC with the paper's
stop rule and SSOC with the plateau rule, over the seeds each arm finished, and each SSOC's ratio to SAC.

Each argument is one task's experiment folder as ``ssoc reproduce suite-TASK --out runs/suite`` writes it
(``runs/suite/suite-TASK/<arm>/seed<N>/summary.json``); arms are read by their folder names ``sac``, ``ssoc`` and
``ssoc-plateau``::

    .venv/bin/python benchmarks/suite_table.py runs/suite/suite-*

Prints a Markdown table; ``--json OUT`` also writes the numbers. The bar of issue 40 is a ratio of at least 0.9
on 3 of the 4 tasks for the rule chosen as the default.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ssoc.checkpoint import write_json_atomic
from ssoc.errors import UserError, run_script

ARMS = ("sac", "ssoc", "ssoc-plateau")


def final_lengths(arm_dir: Path) -> list[float]:
    """The final evaluation's mean length of every finished seed of one arm (seed order)."""
    out = []
    for seed_dir in sorted(arm_dir.glob("seed*"), key=lambda p: int(p.name[4:]) if p.name[4:].isdigit() else -1):
        path = seed_dir / "summary.json"
        if path.is_file():
            ev = json.loads(path.read_text()).get("final_eval")
            if ev:
                out.append(float(ev["length_mean"]))
    return out


def table(roots: list[Path]) -> list[dict]:
    rows = []
    for root in roots:
        if not root.is_dir():
            raise UserError(f"{root}: no such experiment folder")
        arms = {a: final_lengths(root / a) for a in ARMS}
        if not any(arms.values()):
            raise UserError(f"{root}: no finished run in {', '.join(ARMS)}")
        row: dict = {"task": root.name.removeprefix("suite-")}
        for a, xs in arms.items():
            row[a] = {"seeds": len(xs), "mean": float(np.mean(xs)) if xs else None, "per_seed": xs}
        sac = row["sac"]["mean"]
        for a in ARMS[1:]:
            m = row[a]["mean"]
            row[a]["vs_sac"] = None if m is None or not sac else m / sac
        rows.append(row)
    return rows


def markdown(rows: list[dict]) -> str:
    def cell(arm: dict, ratio: bool) -> str:
        if arm["mean"] is None:
            return "-"
        s = f"{arm['mean']:.1f}"
        return s + (f" ({arm['vs_sac']:.2f}x)" if ratio and arm.get("vs_sac") is not None else "")

    lines = ["| task | SAC | SSOC, paper's rule (alpha_min) | SSOC, plateau rule | seeds (sac / ssoc / plateau) |",
             "|---|---:|---:|---:|---|"]  # fmt: skip
    for r in rows:
        seeds = " / ".join(str(r[a]["seeds"]) for a in ARMS)
        lines.append(f"| {r['task']} | {cell(r['sac'], False)} | {cell(r['ssoc'], True)} | "
                     f"{cell(r['ssoc-plateau'], True)} | {seeds} |")  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("roots", nargs="+", type=Path, help="experiment folders, e.g. runs/suite/suite-hopper")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    rows = table(args.roots)
    print(markdown(rows))
    if args.json:
        write_json_atomic(args.json, rows)


if __name__ == "__main__":
    run_script(main)
