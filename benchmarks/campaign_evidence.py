"""Keep a campaign figure checkable after its machine is gone: copy every run's small artifacts and one seed's
weights per arm into the repository (issue 38).

    python benchmarks/campaign_evidence.py LABEL [LABEL ...] [--out runs/campaign] [--evidence docs/evidence/campaign]

For each run of the figure's arms (OUT/runs/<preset>/seed<N>): config.json, summary.json, scalars.csv and (SSOC)
options.json to EVIDENCE/runs/<preset>/seed<N>/; seed 0 of every arm exported weights-only (``ssoc export``,
format ssoc-weights-2: what acting reads) to EVIDENCE/LABEL/weights/<preset>-seed0.pt, unless one is there.
``benchmarks/campaign_table.py --evidence`` copies the verdict and the curves.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from ssoc.errors import UserError, run_script
from ssoc.experiments.reproduce import EXPERIMENTS
from ssoc.trainer import export_weights

SMALL = ("config.json", "summary.json", "scalars.csv", "options.json")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("labels", nargs="+", help="campaign figure labels (ssoc reproduce --list)")
    ap.add_argument("--out", type=Path, default=Path("runs/campaign"), help="the campaign's --out")
    ap.add_argument("--evidence", type=Path, default=Path("docs/evidence/campaign"))
    args = ap.parse_args()
    by_label = {e.label: e for e in EXPERIMENTS.values() if e.label}
    for label in args.labels:
        if label not in by_label:
            raise UserError(f"unknown figure label {label!r}; known: {', '.join(by_label)}")
        exp = by_label[label]
        for arm in exp.arms:
            for run in sorted((args.out / "runs" / arm.preset).glob("seed*")):
                if not (run / "summary.json").is_file():
                    continue  # unfinished: nothing to keep yet
                dest = args.evidence / "runs" / arm.preset / run.name
                dest.mkdir(parents=True, exist_ok=True)
                for name in SMALL:
                    if (run / name).is_file():
                        shutil.copy2(run / name, dest / name)
            seed0 = args.out / "runs" / arm.preset / "seed0"
            weights = args.evidence / label / "weights" / f"{arm.preset}-seed0.pt"
            if (seed0 / "summary.json").is_file() and not weights.is_file():
                path = export_weights(seed0, weights)
                print(f"{label}: {arm.label}: {path} ({path.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    run_script(main)
