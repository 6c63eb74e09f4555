"""Paper-style learning curves: mean over seeds with a band of +- std/2, one colour per algorithm.

Training-episode metrics (``episode_length``, ``episode_return``, ``success``) are smoothed per run with a
trailing mean over the last ``window`` episodes (default 20), then read on a common grid of environment steps
(the value of the latest episode that ended at or before each grid step). Evaluation metrics (``eval_length``,
``eval_return``, ``eval_success_rate``) are the periodic evaluations in ``scalars.csv``, unsmoothed.
The mean and the standard deviation (numpy's default, ddof = 0) are taken across seeds at each grid step, over
the runs that have a value there; the paper draws mean +- std/2.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ssoc.errors import UserError

EPISODE_METRICS = {"episode_length": "length", "episode_return": "return", "success": "success"}
EVAL_METRICS = {"eval_length": "eval/length", "eval_return": "eval/return", "eval_success_rate": "eval/success_rate"}
METRICS = sorted([*EPISODE_METRICS, *EVAL_METRICS])


def find_runs(paths: list[str | Path]) -> list[Path]:
    """Run directories in ``paths`` (each a run directory or a folder holding run directories)."""
    runs: list[Path] = []
    for p in map(Path, paths):
        if (p / "config.json").is_file():
            runs.append(p)
        elif p.is_dir():
            runs += sorted(c.parent for c in p.rglob("config.json"))
        else:
            raise UserError(f"{p} is neither a run directory nor a folder of runs")
    if not runs:
        raise UserError(f"no run directories (config.json) under {', '.join(map(str, paths))}")
    return runs


def run_label(run: Path, by: str = "algo") -> str:
    if by == "dir":
        return run.parent.name
    cfg = json.loads((run / "config.json").read_text())["config"]
    return str(cfg["algo"])


def trailing_mean(values: np.ndarray, window: int) -> np.ndarray:
    """out[i] = mean(values[max(0, i - window + 1) : i + 1])."""
    v = np.asarray(values, float)
    if window <= 1 or len(v) == 0:
        return v
    c = np.concatenate([[0.0], np.cumsum(v)])
    i = np.arange(1, len(v) + 1)
    lo = np.maximum(0, i - window)
    return (c[i] - c[lo]) / (i - lo)


def read_curve(run: Path, metric: str, window: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of one run's metric."""
    if metric in EPISODE_METRICS:
        col = EPISODE_METRICS[metric]
        path = run / "episodes.csv"
        if not path.is_file():
            return np.zeros(0), np.zeros(0)
        rows = list(csv.DictReader(path.open()))
        steps, vals = [], []
        for r in rows:
            v = r.get(col, "")
            if v in ("", None):
                continue
            steps.append(float(r["step"]))
            vals.append(1.0 if v == "True" else 0.0 if v == "False" else float(v))
        return np.asarray(steps), trailing_mean(np.asarray(vals), window)
    if metric in EVAL_METRICS:
        tag = EVAL_METRICS[metric]
        path = run / "scalars.csv"
        if not path.is_file():
            return np.zeros(0), np.zeros(0)
        pts = [(float(r["step"]), float(r["value"])) for r in csv.DictReader(path.open()) if r["tag"] == tag]
        last: dict[float, float] = dict(pts)  # the final evaluation may repeat the last periodic one
        s = np.array(sorted(last))
        return s, np.array([last[k] for k in s])
    raise UserError(f"unknown metric {metric!r}; known: {', '.join(METRICS)}")


def on_grid(steps: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Value of the latest point at or before each grid step (NaN before the first point)."""
    idx = np.searchsorted(steps, grid, side="right") - 1
    out = np.full(len(grid), np.nan)
    ok = idx >= 0
    out[ok] = values[idx[ok]]
    return out


def mean_and_band(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Across seeds (rows): mean, lower = mean - std/2, upper = mean + std/2, and the number of seeds."""
    curves = np.asarray(curves, float)
    n = np.sum(~np.isnan(curves), axis=0)
    with np.errstate(invalid="ignore"):
        mean = np.where(n > 0, np.nansum(curves, axis=0) / np.maximum(n, 1), np.nan)
        var = np.where(n > 0, np.nansum((curves - mean) ** 2, axis=0) / np.maximum(n, 1), np.nan)
    std = np.sqrt(var)
    return mean, mean - std / 2, mean + std / 2, n


def plot_runs(
    paths: list[str | Path],
    metric: str = "episode_length",
    out: str | Path = "curves.png",
    window: int = 20,
    label_by: str = "algo",
    points: int = 200,
    title: str | None = None,
    rename: dict[str, str] | None = None,
) -> dict[str, dict[str, np.ndarray]]:
    """Plot ``metric`` of the runs under ``paths`` into ``out`` (PNG) and ``out`` with suffix .csv; ``rename`` maps
    a curve's label (algorithm or folder name) to the one shown."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    runs = find_runs(paths)
    groups: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for run in runs:
        s, v = read_curve(run, metric, window)
        if len(s):
            label = run_label(run, label_by)
            groups.setdefault((rename or {}).get(label, label), []).append((s, v))
    if not groups:
        raise UserError(f"no data for metric {metric!r} in {len(runs)} run(s)")
    ends = {label: max(s[-1] for s, _ in g) for label, g in groups.items()}  # where each curve ends
    grid = np.union1d(np.linspace(0.0, max(ends.values()), points), list(ends.values()))  # ends on the grid
    result: dict[str, dict[str, np.ndarray]] = {}
    fig = Figure(figsize=(6.4, 4.2), dpi=120)
    ax = fig.add_subplot(111)
    colors = matplotlib.colormaps["tab10"]
    for i, (label, curves) in enumerate(sorted(groups.items())):
        mat = np.stack([on_grid(s, v, grid) for s, v in curves])
        mat[:, grid > ends[label]] = np.nan  # a curve ends where its longest run ends
        mean, lo, hi, n = mean_and_band(mat)
        result[label] = {"step": grid, "mean": mean, "lower": lo, "upper": hi, "seeds": n}
        ax.plot(grid, mean, color=colors(i), label=f"{label} ({len(curves)} seeds)")
        ax.fill_between(grid, lo, hi, color=colors(i), alpha=0.25, linewidth=0)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(
        metric.replace("_", " ") + (f" (trailing mean of {window} episodes)" if metric in EPISODE_METRICS else "")
    )
    ax.set_title(title or "mean over seeds, band = +- std/2", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    with out.with_suffix(".csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["label", "step", "mean", "lower", "upper", "seeds"])
        for label, d in result.items():
            for j in range(len(grid)):
                w.writerow([label, f"{grid[j]:.0f}", f"{d['mean'][j]:.6g}", f"{d['lower'][j]:.6g}",
                            f"{d['upper'][j]:.6g}", int(d["seeds"][j])])  # fmt: skip
    return result
