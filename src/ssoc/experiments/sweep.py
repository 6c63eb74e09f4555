"""Multi-seed sweeps: every (algorithm, seed) pair is an independent training run with its own run directory.

Layout: ``OUT/<algo>/seed<N>/`` (a normal run directory). A sweep is resumable: finished runs (``summary.json``
present) are skipped, interrupted ones resume from their checkpoint, missing ones start. Backends:

* ``local`` (default): a process pool of ``jobs`` workers; each run gets ``threads`` torch threads
  (1 when several runs share the machine);
* ``ray`` (optional extra ``ray``): the same runs as Ray tasks with CPU/GPU resource requests, on a local
  Ray instance or the cluster at ``address``.
"""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ssoc.errors import BudgetBelowStep, NothingToTrain, UserError


@dataclass(frozen=True)
class RunSpec:
    """One training run of a sweep: arm ``label`` (an algorithm, or a variant such as an ablation), one seed."""

    label: str
    algo: str
    seed: int
    preset: str | None
    out: str
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def run_dir(self) -> Path:
        return Path(self.out)


@dataclass(frozen=True)
class Arm:
    """One curve of an experiment: an algorithm with a preset and field overrides."""

    label: str
    algo: str
    preset: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)


def run_state(run_dir: Path, steps: int | None = None) -> str:
    """``done`` (summary.json, with at least ``steps`` steps when given), ``partial`` (a checkpoint to resume:
    an interrupted run, or a finished one asked for more steps) or ``new``."""
    path = run_dir / "summary.json"
    if path.is_file():
        summary = json.loads(path.read_text())
        used = summary.get("env_steps_total", 0) if summary.get("budget_steps") == "all" else summary.get("steps", 0)
        if steps is None or used >= steps or summary.get("agent_finished"):
            return "done"
    if (run_dir / "checkpoint.pt").is_file():
        return "partial"
    return "new"


def run_one(spec: RunSpec | dict, progress: bool = False) -> dict[str, Any]:
    """Train (or resume, or skip) one run; returns its summary. Runs in a worker process."""
    from ssoc.config import apply_overrides
    from ssoc.presets import build_config
    from ssoc.rundir import load_run_config
    from ssoc.trainer import Trainer

    if isinstance(spec, dict):
        spec = RunSpec(**spec)
    state = run_state(spec.run_dir, spec.overrides.get("steps"))
    if state == "done":
        return {"spec": asdict(spec), "state": "skipped", **json.loads((spec.run_dir / "summary.json").read_text())}
    if state == "partial":
        cfg = load_run_config(spec.run_dir)
        if "steps" in spec.overrides:
            cfg.steps = int(spec.overrides["steps"])
        kept = {k: spec.overrides[k] for k in RESUMED_WITH if k in spec.overrides}
        if kept:  # asked now of a run that started without them
            cfg = apply_overrides(cfg, kept)
        try:
            try:
                trainer = Trainer(cfg, spec.run_dir, resume=True, progress=progress)
            except BudgetBelowStep as e:  # interrupted beyond a smaller budget asked now: finalised where it stands
                cfg.steps = e.step
                trainer = Trainer(cfg, spec.run_dir, resume=True, progress=progress)
        except NothingToTrain:  # a summary short of the budget, without agent_finished (older runs), yet every
            # option done: run_state could not tell, the trainer can; its summary stands
            return {"spec": asdict(spec), "state": "skipped", **json.loads((spec.run_dir / "summary.json").read_text())}
    else:
        cfg = build_config(spec.preset, {**spec.overrides, "algo": spec.algo, "seed": spec.seed})
        trainer = Trainer(cfg, spec.run_dir, progress=progress)
    try:
        summary = trainer.train()
    finally:
        trainer.close()
    return {"spec": asdict(spec), "state": "resumed" if state == "partial" else "trained", **summary}


def plan_sweep(
    arms: list[Arm],
    seeds: list[int],
    out: str | Path,
    overrides: dict[str, Any] | None = None,
    arm_dir: Callable[[Arm], Path] | None = None,
) -> list[RunSpec]:
    """The runs of a sweep, ``OUT/<label>/seed<N>`` (or ``arm_dir(arm)/seed<N>``); validates every configuration
    before anything is written. ``overrides`` (e.g. ``steps``) apply to every arm, on top of the arm's own."""
    from ssoc.envs.factory import check_env_id
    from ssoc.presets import build_config

    specs = []
    labels = [a.label for a in arms]
    if len(set(labels)) != len(labels):
        raise UserError(f"arm labels must be unique, got {labels}")
    for arm in arms:
        ov = {**arm.overrides, **(overrides or {})}
        for seed in seeds:
            cfg = build_config(arm.preset, {**ov, "algo": arm.algo, "seed": seed})  # raises on bad input
            check_env_id(cfg.env)  # an unknown env is refused now, not at its first run
            run_dir = (Path(out) / arm.label if arm_dir is None else arm_dir(arm)) / f"seed{seed}"
            check_existing_run(run_dir, cfg)
            specs.append(RunSpec(arm.label, arm.algo, seed, arm.preset, str(run_dir), ov))
    return specs


# Fields in which a run already in a sweep's folder may differ from the sweep's config: the budget (a longer
# sweep resumes it) and settings that change neither what is learned nor what is reported.
SWEEP_FREE_FIELDS = ("steps", "device", "threads", "eval_every", "checkpoint_every", "log_every", "video_fps",
                     "option_end_checkpoints", "save_best", "best_metric")  # fmt: skip
# Of those, what a sweep also gives a run it resumes (the others keep the run's own values): threads too, which
# every sweep sets (1 per run beside others, every core with --jobs 1; --set threads=N), so a run started alone
# does not resume with every core beside another run
RESUMED_WITH = ("save_best", "best_metric", "threads")


def check_existing_run(run_dir: Path, cfg: Any) -> None:
    """A run directory already in place must hold a run of the config asked for: a sweep skips or resumes it, so
    a run made with other settings would stand in the summary for this one (only :data:`SWEEP_FREE_FIELDS` may
    differ)."""
    from ssoc.config import reads
    from ssoc.rundir import load_run_config

    if not ((run_dir / "checkpoint.pt").is_file() or (run_dir / "summary.json").is_file()):
        return  # a folder whose run never reached a checkpoint starts afresh
    stored = load_run_config(run_dir, warn=False).to_dict()
    wanted = cfg.to_dict()

    # fields of another algorithm (SSOC's, on a SAC arm) do not make another run
    algo = wanted["algo"]
    differ = sorted(k for k in wanted if k not in SWEEP_FREE_FIELDS and reads(algo, k) and stored.get(k) != wanted[k])
    if differ:
        shown = ", ".join(f"{k} {stored.get(k)!r} (asked {wanted[k]!r})" for k in differ[:4])
        more = f" and {len(differ) - 4} more" if len(differ) > 4 else ""
        raise UserError(f"{run_dir} holds a run with other settings: {shown}{more}; use another --out or remove it")


def execute(
    specs: list[RunSpec], backend: str = "local", jobs: int = 1, address: str | None = None, gpus_per_run: float = 0
) -> list[dict[str, Any]]:
    """Run every spec; returns the summaries in the order of ``specs``."""
    if backend == "local":
        return _execute_local(specs, jobs)
    if backend == "ray":
        return _execute_ray(specs, address, gpus_per_run)
    raise UserError(f"unknown backend {backend!r} (local, ray)")


def _with_threads(spec: RunSpec, threads: int) -> RunSpec:
    if "threads" in spec.overrides:
        return spec
    return replace(spec, overrides={**spec.overrides, "threads": threads})


def _execute_local(specs: list[RunSpec], jobs: int) -> list[dict[str, Any]]:
    jobs = max(1, min(jobs, len(specs)))
    if jobs == 1:  # in this process, one run after another: every run with the code the sweep started with
        from ssoc.agents import import_all
        from ssoc.runinfo import loaded_commit

        import_all()
        loaded_commit()  # the commit those modules came from, recorded by every run of the sweep
        threads = max(1, os.cpu_count() or 1)
        return [run_one(_with_threads(s, threads)) for s in specs]
    results: dict[int, dict] = {}
    # one fresh worker per run (max_tasks_per_child=1): each run imports the tree once and records its commit
    pool_kw = {"max_workers": jobs, "mp_context": mp.get_context("spawn"), "max_tasks_per_child": 1}
    with ProcessPoolExecutor(**pool_kw) as pool:
        futures = {pool.submit(run_one, _with_threads(s, 1)): i for i, s in enumerate(specs)}
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
    return [results[i] for i in range(len(specs))]


def _execute_ray(specs: list[RunSpec], address: str | None, gpus_per_run: float) -> list[dict[str, Any]]:
    try:
        import ray
    except ImportError as e:
        raise UserError('the ray backend needs the extra: pip install "ssoc[ray]"') from e
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1, num_gpus=gpus_per_run)(run_one)
        refs = [remote.remote(asdict(_with_threads(s, 1))) for s in specs]
        return ray.get(refs)
    finally:
        if started:
            ray.shutdown()


def final_metrics(run_dir: Path) -> dict[str, float]:
    """Final evaluation of a finished run (summary.json), else empty."""
    path = run_dir / "summary.json"
    if not path.is_file():
        return {}
    s = json.loads(path.read_text())
    ev = s.get("final_eval", {})
    # env steps: env_steps_total (every env step but evaluation's) where the run counted it, else the loop's
    out = {
        "steps": float(s.get("env_steps_total", s.get("steps", np.nan))),
        "wall_time": float(s.get("wall_time", np.nan)),
    }
    for k in ("return_mean", "length_mean", "success_rate"):
        if k in ev:
            out[k] = float(ev[k])
    return out


def summarize(specs: list[RunSpec], out: str | Path) -> list[dict[str, Any]]:
    """Per arm: mean +- std over seeds of the final evaluation; written to OUT/summary.{csv,md}."""
    by_label: dict[str, list[dict[str, float]]] = {}
    for s in specs:
        m = final_metrics(s.run_dir)
        if m:
            by_label.setdefault(s.label, []).append(m)
    rows = []
    for label, ms in by_label.items():
        row: dict[str, Any] = {"arm": label, "seeds": len(ms)}
        for k in ("return_mean", "length_mean", "success_rate", "steps", "wall_time"):
            vals = [m[k] for m in ms if k in m]
            if vals:
                row[f"{k}"] = float(np.mean(vals))
                row[f"{k}_std"] = float(np.std(vals))
        rows.append(row)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    keys = sorted({k for r in rows for k in r}, key=lambda k: (k != "arm", k != "seeds", k))
    with (out / "summary.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    (out / "summary.md").write_text(format_table(rows) + "\n")
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| arm | seeds | eval return | eval episode length | success rate | env steps | wall-clock (s) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]

    def pm(r: dict, k: str, fmt: str = ".3g") -> str:
        return f"{r[k]:{fmt}} +- {r[k + '_std']:{fmt}}" if k in r else "-"

    for r in rows:
        lines.append(
            f"| {r['arm']} | {r['seeds']} | {pm(r, 'return_mean')} | {pm(r, 'length_mean', '.1f')} | "
            f"{pm(r, 'success_rate', '.2f')} | {pm(r, 'steps', '.0f')} | {pm(r, 'wall_time', '.0f')} |"
        )
    return "\n".join(lines)
