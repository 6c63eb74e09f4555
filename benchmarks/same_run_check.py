"""Do two runs of one config and seed agree? Compares their training logs over the steps both reached.

A run of ssoc is determined by its config and seed (on one device kind and thread count): a rerun on another
machine, or a run resumed from its checkpoints, must log the same episodes and the same training scalars. This
script checks it for two run directories, or a run directory and a folder of its copied CSVs (``episodes.csv``,
``scalars.csv``, as kept under ``docs/evidence/``): every column of ``episodes.csv`` except the wall-clock time,
and every row of ``scalars.csv`` before the last step both logs hold (a finished run logs its final evaluation
at its last step). It prints how many rows agree and the first row that does not; the exit code is 0 when all
agree, 1 when they differ, 2 on bad input.

    python benchmarks/same_run_check.py runs/pixels/sac/seed0 docs/evidence/pixel-composition/sac-seed0-in-progress
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from ssoc.errors import UserError, run_script

TIME_COLUMNS = {"wall_time"}  # the only columns that depend on the machine rather than the run


def read_rows(folder: Path, name: str) -> list[dict[str, str]]:
    path = folder / name
    if not path.is_file():
        raise UserError(f"{folder}: no {name}")
    with path.open(newline="") as f:  # a line still being written by a live run has missing fields: dropped
        return [r for r in csv.DictReader(f) if None not in r.values() and None not in r]


def common_prefix(a: list[dict[str, str]], b: list[dict[str, str]], last_step: int) -> tuple[int, int | None]:
    """(rows compared, index of the first differing row or None), over the rows with step <= last_step."""
    a, b = upto(a, last_step), upto(b, last_step)
    for i, (ra, rb) in enumerate(zip(a, b, strict=False)):
        if {k: v for k, v in ra.items() if k not in TIME_COLUMNS} != {
            k: v for k, v in rb.items() if k not in TIME_COLUMNS
        }:
            return i, i
    if len(a) != len(b):  # one log has rows the other lacks at the same steps
        return min(len(a), len(b)), min(len(a), len(b))
    return len(a), None


def upto(rows: list[dict[str, str]], last_step: int) -> list[dict[str, str]]:
    return [r for r in rows if int(r["step"]) <= last_step]


def compare(run_a: Path, run_b: Path) -> dict:
    """Both logs, cut to the last step both reached (by their episodes.csv), compared row by row."""
    episodes = {p: read_rows(p, "episodes.csv") for p in (run_a, run_b)}
    scalars = {p: read_rows(p, "scalars.csv") for p in (run_a, run_b)}
    if not episodes[run_a] or not episodes[run_b]:
        raise UserError("a run has no finished episode yet: nothing to compare")
    last = min(int(episodes[p][-1]["step"]) for p in (run_a, run_b))
    out: dict = {"a": str(run_a), "b": str(run_b), "up_to_step": last}
    # scalars strictly before the last step: a run that ends there logs its final evaluation at it
    for name, logs, upto_step in (("episodes", episodes, last), ("scalars", scalars, last - 1)):
        n, first = common_prefix(logs[run_a], logs[run_b], upto_step)
        row = None
        if first is not None:
            cut = [upto(logs[p], upto_step) for p in (run_a, run_b)]
            row = {"a": cut[0][first] if first < len(cut[0]) else None,
                   "b": cut[1][first] if first < len(cut[1]) else None}  # fmt: skip
        out[name] = {"rows_agreeing": n, "first_difference": row}
    out["same"] = all(out[k]["first_difference"] is None for k in ("episodes", "scalars"))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", type=Path, help="a run directory, or a folder with its episodes.csv and scalars.csv")
    ap.add_argument("b", type=Path, help="the other one")
    ap.add_argument("--json", type=Path, help="also write the result to this JSON file")
    args = ap.parse_args()
    out = compare(args.a, args.b)
    for name in ("episodes", "scalars"):
        r = out[name]
        verdict = "agree" if r["first_difference"] is None else f"differ first at {r['first_difference']}"
        print(f"{name}.csv up to step {out['up_to_step']}: {r['rows_agreeing']} rows agree; {verdict}")
    print("same run" if out["same"] else "NOT the same run")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0 if out["same"] else 1


if __name__ == "__main__":
    run_script(main)
