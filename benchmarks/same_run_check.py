"""Do two runs of one config and seed agree? Compares their training logs over the steps both reached.

A run of ssoc is determined by its config and seed (on one device kind and thread count): a rerun on another
machine, or a run resumed from its checkpoints, must log the same episodes and the same training scalars. This
script checks it for two run directories, or a run directory and a folder of its copied CSVs (``episodes.csv``,
``scalars.csv``, as kept under ``docs/evidence/``): every column of ``episodes.csv`` but the wall-clock time, and
every row of ``scalars.csv`` but wall-clock seconds, before the last step both logs hold (a finished run logs its
final evaluation at its last step). It prints how many rows agree and the first row that does not; the exit code
is 0 when all agree, 1 when they differ, 2 on bad input. Runs resumed from checkpoints older than 2026-12-21 log
fewer steps into the first train/ means after each resume: such rows differ though the run is the same.

    python benchmarks/same_run_check.py runs/pixels/sac/seed0 docs/evidence/pixel-composition/sac-seed0-in-progress
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from ssoc.errors import UserError, run_script

TIME_COLUMNS = {"wall_time"}  # episodes.csv: the only column that depends on the machine rather than the run


def timed(row: dict[str, str]) -> bool:
    """A scalars.csv row of wall-clock seconds (SSOC's ``train/option{k}_train_seconds``)."""
    return row.get("tag", "").endswith("_seconds")


def read_rows(folder: Path, name: str) -> list[dict[str, str]]:
    path = folder / name
    if not path.is_file():
        raise UserError(f"{folder}: no {name}")
    with path.open(newline="") as f:  # a line still being written by a live run has missing fields: dropped
        return [r for r in csv.DictReader(f) if None not in r.values() and None not in r and not timed(r)]


def upto(rows: list[dict[str, str]], last_step: int) -> list[dict[str, str]]:
    return [r for r in rows if int(r["step"]) <= last_step]


def untimed(row: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in row.items() if k not in TIME_COLUMNS}


def compare_rows(a: list[dict[str, str]], b: list[dict[str, str]]) -> dict:
    """Row by row. While both logs have rows at the same steps, every differing row is counted (a resume's short
    first window differs in its rows alone); where one log has a row the other lacks, the rest is not aligned and
    the comparison stops there."""
    agreeing, differing, first = 0, [], None
    for ra, rb in zip(a, b, strict=False):
        if ra["step"] != rb["step"] or ra.get("tag") != rb.get("tag"):  # out of step: nothing after lines up
            first = first or {"a": ra, "b": rb}
            differing.append(int(rb["step"]))
            break
        if untimed(ra) == untimed(rb):
            agreeing += 1
        else:
            first = first or {"a": ra, "b": rb}
            differing.append(int(ra["step"]))
    else:
        if len(a) != len(b):
            longer = a if len(a) > len(b) else b
            extra = longer[min(len(a), len(b))]
            first = first or {"a": extra if longer is a else None, "b": extra if longer is b else None}
            differing.append(int(extra["step"]))
    return {"rows_agreeing": agreeing, "rows_differing": len(differing), "steps_differing": sorted(set(differing)),
            "first_difference": first}  # fmt: skip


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
        out[name] = compare_rows(upto(logs[run_a], upto_step), upto(logs[run_b], upto_step))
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
        verdict = "none differs"
        if r["first_difference"] is not None:
            steps = ", ".join(map(str, r["steps_differing"][:10])) + (" ..." if len(r["steps_differing"]) > 10 else "")
            verdict = f"{r['rows_differing']} differ, at steps {steps}; the first: {r['first_difference']}"
        print(f"{name}.csv up to step {out['up_to_step']}: {r['rows_agreeing']} rows agree; {verdict}")
    print("same run" if out["same"] else "NOT the same run")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0 if out["same"] else 1


if __name__ == "__main__":
    run_script(main)
