"""One table over many runs from the JSON files of ``ssoc_option_prefixes.py --json``: per run, the evaluation length
of options 1, 1..2, 1..3 (by one action rule), whether each added option kept or lengthened the mean episode, the
ratio of the full set (k options; a run whose last option was discarded has k = 2) to option 1 alone, and each
nested beta's AUC against the oracle. ``--switches``: instead, the oracle at the switches (files written with
``--switch-episodes``): the fraction of hand-backs to options 1 and 2, of their other steps and of hand-overs to
option 3 that fail in truth, and the option acting at the end of each failed episode.

    .venv/bin/python benchmarks/research/option_prefix_summary.py docs/evidence/rays-composition/*.json [--actions mean]
        [--switches]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def switch_table(files: list[Path]) -> None:
    print(
        "| run | hand-backs to option 1 / 2: fail in truth (steps) | other steps of option 1 / 2 | "
        "hand-overs to option 3 | failed episodes ending under option 1 / 2 / 3 |"
    )
    print("|---|---|---|---|---|")
    for f in files:
        for entry in json.loads(f.read_text()):
            sw = {(r["how"], r["to_option"]): r for r in entry.get("switches", [])}
            if not sw:
                continue

            def cell(how: str, j: int, sw: dict = sw) -> str:
                r = sw.get((how, j))
                return "-" if r is None else f"{r['oracle_fail_fraction']:.2f} ({r['steps']})"

            ends = {r["to_option"]: r["failures_ending_under_option"] for r in entry["switches"]}
            run = "/".join(Path(entry["run"]).parts[-3:])
            print(
                f"| {run} | {cell('hand-back', 1)} / {cell('hand-back', 2)} | {cell('stay', 1)} / {cell('stay', 2)} | "
                f"{cell('hand-over', 3)} | {' / '.join(str(ends.get(j, 0)) for j in (1, 2, 3))} |"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--actions", choices=["mean", "sampled"], default="mean")
    ap.add_argument("--switches", action="store_true", help="the oracle-at-switches table instead")
    args = ap.parse_args()
    if args.switches:
        switch_table(args.files)
        return
    print("| run | selection | 1 | 1..2 | 1..3 | never shorter | 1..k / 1 | beta AUC (1 / 1..2 / 1..3) |")
    print("|---|---|---:|---:|---:|:---:|---:|---|")
    for f in args.files:
        for entry in json.loads(f.read_text()):
            rows = sorted((r for r in entry["prefixes"] if r["actions"] == args.actions), key=lambda r: r["options"])
            lens = [r["length_mean"] for r in rows]
            cells = [f"{r['length_mean']:.1f} +- {r['length_std']:.1f}" for r in rows] + ["-"] * (3 - len(rows))
            monotone = all(b >= a for a, b in zip(lens, lens[1:], strict=False))
            ratio = lens[-1] / lens[0] if lens and lens[0] > 0 else float("nan")
            aucs = " / ".join("-" if r["auc"] != r["auc"] else f"{r['auc']:.2f}" for r in entry.get("beta", [])) or "-"
            run = "/".join(Path(entry["run"]).parts[-3:])
            print(
                f"| {run} | {entry['selection']} | {' | '.join(cells[:3])} | {'yes' if monotone else 'no'} | "
                f"{ratio:.2f} | {aucs} |"
            )


if __name__ == "__main__":
    main()
