"""The campaign's one table (docs/results.md opens with it): one row per figure label of the paper, from the
verdicts that `ssoc reproduce LABEL` wrote.

    python benchmarks/campaign_table.py [CAMPAIGN_OUT] [--evidence docs/evidence/campaign]

CAMPAIGN_OUT (default runs/campaign) holds figures/LABEL/verdict.json; a label without one is "pending (not run)".
With --evidence DIR, each figure's verdict.json, verdict.md, curve PNG and CSV are copied to DIR/LABEL/ and the PNG
to docs/img/figures/LABEL.png, and the rows link there.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from ssoc.experiments.reproduce import EXPERIMENTS

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", type=Path, default=Path("runs/campaign"))
    ap.add_argument("--evidence", type=Path, help="copy each figure's verdict and curves here (and the PNG to docs)")
    args = ap.parse_args()
    rows = ["| figure | observation | arms | seeds | budget | verdict | link |", "|---|---|---|---:|---:|---|---|"]
    for exp in (e for e in EXPERIMENTS.values() if e.label):
        fig = args.out / "figures" / exp.label
        arms = ", ".join(a.label for a in exp.arms)
        path = fig / "verdict.json"
        if not path.is_file():
            rows.append(f"| {exp.label} | {exp.observation} | {arms} | 0 of {exp.seeds} | {exp.steps:,} | "
                        f"pending (not run) | [plan](campaign.md#the-figures) |")  # fmt: skip
            continue
        v = json.loads(path.read_text())
        seeds = min(len(r) for r in v["arms"].values())
        link = "[plan](campaign.md#the-figures)"
        if args.evidence is not None:
            dest = args.evidence / exp.label
            dest.mkdir(parents=True, exist_ok=True)
            for name in ("verdict.json", "verdict.md", f"{exp.label}.png", f"{exp.label}.csv"):
                if (fig / name).is_file():
                    shutil.copy2(fig / name, dest / name)
            img = ROOT / "docs" / "img" / "figures"
            img.mkdir(parents=True, exist_ok=True)
            if (fig / f"{exp.label}.png").is_file():
                shutil.copy2(fig / f"{exp.label}.png", img / f"{exp.label}.png")
            rel = dest.resolve().relative_to((ROOT / "docs").resolve())
            link = f"[verdict]({rel}/verdict.md), [curves](img/figures/{exp.label}.png)"
        rows.append(f"| {exp.label} | {exp.observation} | {arms} | {seeds} of {exp.seeds} | {exp.steps:,} | "
                    f"**{v['verdict']}** | {link} |")  # fmt: skip
    print("\n".join(rows))


if __name__ == "__main__":
    main()
