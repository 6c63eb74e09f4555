"""The verdict rule of a campaign figure, written down before its runs (docs/campaign.md).

A figure's claim is "the subject arm (SSOC) does better than each comparator arm" (for the ablations: SSOC with the
+1 better than without). Per seed, two measures of the figure's metric (episode length, or return on the goal tasks):

* **final**: the final evaluation (``summary.json``: 20 or more distinct starts per seed);
* **area**: the mean of the periodic evaluations on a common grid of env steps, ``eval_every`` apart up to the
  budget (each grid point takes the latest evaluation at or before it; a run that ended early, an SSOC whose last
  option finished, keeps its final value): the normalised area under the evaluation curve, i.e. learning speed.

For each comparator and measure, with ``spread`` the larger of the two arms' standard deviations across seeds
(ddof = 0): **ahead** if mean(subject) - mean(comparator) > spread, **behind** if < -spread, else **level**.
The pair is **at the ceiling** when every seed of both arms has a final success rate >= 0.95 (envs that report
success) or a final episode length >= 0.95 x the time limit (the others).

At the ceiling the final measure cannot tell the arms apart, so such a pair is judged by its area alone (the
learning speed the curves show); otherwise by both measures. Figure verdict:

* ``supported``: against every comparator, every measure judged ahead;
* ``cannot discriminate``: every pair at the ceiling with its area level;
* ``not supported``: against no comparator is any judged measure ahead;
* ``mixed``: anything else;
* ``pending``: an arm has fewer than ``min_seeds`` finished seeds (no verdict yet).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ssoc.experiments.plot import EVAL_METRICS, read_curve

CEILING_FRACTION = 0.95
FINAL_KEYS = {"eval_length": "length_mean", "eval_return": "return_mean", "eval_success_rate": "success_rate"}


@dataclass(frozen=True)
class SeedResult:
    seed_dir: str
    final: float
    area: float
    success_rate: float | None
    successes: int | None
    episodes: int
    env_steps_total: int
    at_ceiling: bool


def _time_limit(run: Path) -> int | None:
    import gymnasium as gym

    import ssoc  # noqa: F401 - registers the ssoc/ ids

    cfg = json.loads((run / "config.json").read_text())["config"]
    try:
        return gym.spec(cfg["env"]).max_episode_steps
    except gym.error.Error:
        return None


def seed_result(run: Path, metric: str, budget: int, every: int) -> SeedResult | None:
    """One finished run's two measures (None while it has no summary.json with a final evaluation)."""
    path = run / "summary.json"
    if not path.is_file():
        return None
    summary = json.loads(path.read_text())
    ev = summary.get("final_eval")
    if not ev or FINAL_KEYS[metric] not in ev:
        return None
    final = float(ev[FINAL_KEYS[metric]])
    steps, values = read_curve(run, metric)
    grid = np.arange(every, budget + 1, every, dtype=float)
    idx = np.searchsorted(steps, grid, side="right") - 1
    pts = np.where(idx >= 0, values[np.maximum(idx, 0)], np.nan)
    area = float(np.nanmean(pts)) if np.isfinite(pts).any() else final
    eps = ev.get("per_episode", [])
    succ = [bool(e["success"]) for e in eps if e.get("success") is not None]
    rate = float(np.mean(succ)) if succ else None
    if rate is not None:
        ceiling = rate >= CEILING_FRACTION
    else:
        limit = _time_limit(run)
        ceiling = limit is not None and float(ev["length_mean"]) >= CEILING_FRACTION * limit
    return SeedResult(
        seed_dir=run.name,
        final=final,
        area=area,
        success_rate=rate,
        successes=int(sum(succ)) if succ else None,
        episodes=int(ev.get("episodes", len(eps))),
        env_steps_total=int(summary.get("env_steps_total", summary.get("steps", 0))),
        at_ceiling=bool(ceiling),
    )


def compare(subject: list[SeedResult], other: list[SeedResult]) -> dict[str, Any]:
    """The rule for one pair of arms: per measure ahead / behind / level, and whether the pair is at the ceiling."""
    out: dict[str, Any] = {}
    for measure in ("final", "area"):
        a = np.array([getattr(r, measure) for r in subject])
        b = np.array([getattr(r, measure) for r in other])
        diff, spread = float(a.mean() - b.mean()), float(max(a.std(), b.std()))
        out[measure] = {
            "subject_mean": float(a.mean()),
            "comparator_mean": float(b.mean()),
            "difference": diff,
            "spread": spread,
            "status": "ahead" if diff > spread else "behind" if diff < -spread else "level",
        }
    out["at_ceiling"] = all(r.at_ceiling for r in subject + other)
    return out


def judged(pair: dict[str, Any]) -> list[str]:
    """The statuses a pair is judged by: its area alone at the ceiling, else final and area."""
    return [pair["area"]["status"]] if pair["at_ceiling"] else [pair["final"]["status"], pair["area"]["status"]]


def figure_verdict(pairs: dict[str, dict[str, Any]]) -> str:
    """The figure's verdict word from its pairs (see the module docstring)."""
    statuses = [judged(p) for p in pairs.values()]
    if all(set(s) == {"ahead"} for s in statuses):
        return "supported"
    if all(p["at_ceiling"] for p in pairs.values()) and all(s == ["level"] for s in statuses):
        return "cannot discriminate"
    if all("ahead" not in s for s in statuses):
        return "not supported"
    return "mixed"


def judge(
    arm_dirs: dict[str, Path],
    subject: str,
    comparators: list[str],
    metric: str,
    budget: int,
    every: int,
    min_seeds: int = 3,
) -> dict[str, Any]:
    """The verdict of one figure from its arms' run folders (``ARM/seedN``): the per-seed table, every pair's
    comparison and the verdict word."""
    if metric not in EVAL_METRICS:
        raise ValueError(f"metric must be one of {sorted(EVAL_METRICS)}, got {metric!r}")
    results: dict[str, list[SeedResult]] = {}
    for arm, folder in arm_dirs.items():
        runs = sorted(p for p in Path(folder).glob("seed*") if p.is_dir())
        results[arm] = [r for r in (seed_result(p, metric, budget, every) for p in runs) if r is not None]
    out: dict[str, Any] = {
        "metric": metric,
        "budget": budget,
        "subject": subject,
        "arms": {arm: [r.__dict__ for r in rs] for arm, rs in results.items()},
    }
    short = {arm: len(rs) for arm, rs in results.items() if len(rs) < min_seeds}
    if short:
        out["verdict"] = "pending"
        out["pending"] = {arm: f"{n} of {min_seeds}+ seeds finished" for arm, n in short.items()}
        return out
    out["pairs"] = {c: compare(results[subject], results[c]) for c in comparators}
    out["verdict"] = figure_verdict(out["pairs"])
    return out
