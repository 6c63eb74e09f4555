"""Do two runs of one config and seed agree? Compares their training logs over the steps both reached.

A run of ssoc is determined by its config and seed (on one device kind and thread count): a rerun on another
machine, or a run resumed from its checkpoints, must log the same episodes and the same training scalars. This
script checks it for two run directories, or a run directory and a folder of its copied CSVs (``episodes.csv``,
``scalars.csv``, as kept under ``docs/evidence/``): every column of ``episodes.csv`` but the wall-clock time, and
every row of ``scalars.csv`` but wall-clock seconds, before the last step both logs hold (a finished run logs its
final evaluation at its last step). It prints how many rows agree and the first row that does not; the exit code
is 0 when all agree, 1 when they differ, 2 on bad input. A run resumed from a checkpoint without a ``log_window``
(made before 2026-12-21) logs fewer steps into the first train/ means after that resume, unless it was made at a
multiple of ``log_every``: those rows differ though the run is the same.

    python benchmarks/same_run_check.py runs/pixels/sac/seed1 docs/evidence/pixel-composition/sac-seed1-in-progress
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from collections import Counter
from pathlib import Path

from ssoc.errors import UserError, run_script

TIME_COLUMNS = {"wall_time"}  # episodes.csv: the only column that depends on the machine rather than the run


def timed(row: dict[str, str]) -> bool:
    """A scalars.csv row of wall-clock seconds (SSOC's ``train/option{k}_train_seconds``)."""
    return row.get("tag", "").endswith("_seconds")


def read_rows(folder: Path, name: str) -> list[dict[str, str]]:
    """The file's complete rows: a live run's last line may still be half-written (no newline yet): dropped."""
    path = folder / name
    if not path.is_file():
        raise UserError(f"{folder}: no {name}")
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = [r for r in csv.DictReader(io.StringIO(text)) if not timed(r)]
    for r in rows:
        try:
            r["step"] = str(int(r["step"]))
        except (KeyError, TypeError, ValueError):
            raise UserError(f"{path}: not a run log (a row without an integer step: {r})") from None
    return rows


def upto(rows: list[dict[str, str]], last_step: int) -> list[dict[str, str]]:
    return [r for r in rows if int(r["step"]) <= last_step]


def untimed(row: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in row.items() if k not in TIME_COLUMNS}


def keyed(rows: list[dict[str, str]]) -> dict[tuple[int, str, int], dict[str, str]]:
    """Rows by (step, tag or episode, how many such rows came before): a row missing from one log leaves the
    others aligned, and a row logged twice is told apart from a single one."""
    seen: Counter = Counter()
    out = {}
    for r in rows:
        what = r.get("tag") or r.get("episode") or ""
        key = (int(r["step"]), what, seen[(r["step"], what)])
        seen[(r["step"], what)] += 1
        out[key] = r
    return out


def compare_rows(a: list[dict[str, str]], b: list[dict[str, str]]) -> dict:
    """Every row of either log: agreeing, differing, or in one log only (counted as differing)."""
    ka, kb = keyed(a), keyed(b)
    agreeing, differing = 0, []
    for key in sorted(ka.keys() | kb.keys()):
        ra, rb = ka.get(key), kb.get(key)
        if ra is not None and rb is not None and untimed(ra) == untimed(rb):
            agreeing += 1
        else:
            differing.append((key, ra, rb))
    first = {"a": differing[0][1], "b": differing[0][2]} if differing else None
    return {"rows_agreeing": agreeing, "rows_differing": len(differing),
            "steps_differing": sorted({key[0] for key, _, _ in differing}), "first_difference": first,
            "first_difference_text": describe(*differing[0]) if differing else None}  # fmt: skip


def describe(key: tuple[int, str, int], ra: dict[str, str] | None, rb: dict[str, str] | None) -> str:
    """One line for a differing row: where it is, and which columns differ (or which log lacks it)."""
    step, what, nth = key
    where = f"step {step}" + (f", {what}" if what else "") + (f" (its row {nth + 1})" if nth else "")
    if ra is None or rb is None:
        return f"{where}: only in {'b' if ra is None else 'a'}"
    ua, ub = untimed(ra), untimed(rb)
    cols = [c for c in dict.fromkeys([*ua, *ub]) if ua.get(c) != ub.get(c)]
    return f"{where}: " + "; ".join(f"{c} {ua.get(c, '(none)')} vs {ub.get(c, '(none)')}" for c in cols)


def last_step(episodes: list[dict[str, str]], scalars: list[dict[str, str]]) -> int:
    """The last step up to which a run's logs are complete on disk: the two files are flushed separately."""
    steps = [int(episodes[-1]["step"])]
    if scalars:
        steps.append(int(scalars[-1]["step"]))
    return min(steps)


def compare(run_a: Path, run_b: Path) -> dict:
    """Both logs, cut to the last step both reached, compared row by row."""
    episodes = {p: read_rows(p, "episodes.csv") for p in (run_a, run_b)}
    scalars = {p: read_rows(p, "scalars.csv") for p in (run_a, run_b)}
    if not episodes[run_a] or not episodes[run_b]:
        raise UserError("a run has no finished episode yet: nothing to compare")
    last = min(last_step(episodes[p], scalars[p]) for p in (run_a, run_b))
    out: dict = {"a": str(run_a), "b": str(run_b), "up_to_step": last}
    # scalars strictly before the last step: a run that ends there logs its final evaluation at it, and a live
    # run's last scalar step may not be complete yet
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
            verdict = f"{r['rows_differing']} differ, at steps {steps}; the first: {r['first_difference_text']}"
        print(f"{name}.csv up to step {out['up_to_step']}: {r['rows_agreeing']} rows agree; {verdict}")
    print("same run" if out["same"] else "NOT the same run")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0 if out["same"] else 1


if __name__ == "__main__":
    run_script(main)
