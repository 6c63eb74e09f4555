"""The environment loop shared by every agent: seeding, progress bar, TensorBoard and CSV metrics,
periodic evaluation, atomic checkpoints and exact resume.

Run directory::

    config.json      the full RunConfig, seed, versions, git commit, command line
    episodes.csv     one row per training episode (step, episode, return, length, success, agent scalars)
    scalars.csv      long format (step, tag, value): losses, alpha, entropy, evaluation results
    tb/              TensorBoard events of the same scalars
    checkpoint.pt    agent + replay + RNG states + counters, replaced atomically
    option{k}-end.pt SSOC: the checkpoint at the episode where option k's stop rule fired, before the refits of
                     its end (``option_end_checkpoints``); copied over checkpoint.pt in a copy of the run
                     directory, it branches the run there
    best.pt          ``save_best``: the agent's state (networks and optimizers, no replay) at its best
                     evaluation by ``best_metric``, with best.json (its step, score and evaluation);
                     ``ssoc eval RUN --checkpoint best``
    eval.json        written by ``ssoc eval``

Non-finite guard: the loop stops with :class:`ssoc.errors.NonFiniteError` (CLI exit code 3) at the first NaN or
inf action, reward or loss (the metrics agents return are host floats, so this adds no device sync), and a
checkpoint is written only from finite parameters (checked once per checkpoint): the last checkpoint stays the
last good state, and the logs keep everything logged before the failure.

SIGTERM (a scheduler's or a machine's shutdown): the loop finishes the episode it is in, writes a checkpoint there
and raises :class:`ssoc.errors.TrainingStopped` (CLI exit code 143); a second SIGTERM is the default one again.

Exact resume: checkpoints are taken only at episode boundaries, and every training episode is reset with a
seed drawn from the trainer's own generator, so a run resumed from its last checkpoint replays the same
episodes and reaches bit-identical parameters (on the same device) as one that was never interrupted.

A resume may change the fields of :data:`ssoc.config.RESUMABLE_FIELDS` (a diverged run goes on from its last good
checkpoint with a smaller ``lr``, say); any other change is refused before anything is written. After the
checkpoint is loaded every optimizer gets the config's ``lr``, and config.json records each change.
"""

from __future__ import annotations

import csv
import json
import math
import random
import shutil
import signal
import sys
import threading
import time
import typing
from collections import defaultdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ssoc.agents import make_agent
from ssoc.agents.base import Agent, set_learning_rate
from ssoc.allocator import tune_allocator
from ssoc.checkpoint import (
    CheckpointError,
    RunDirLock,
    load_checkpoint,
    mismatch_summary,
    save_atomic,
    write_atomic,
    write_json_atomic,
)
from ssoc.config import (
    EVAL_SEED_OFFSET,
    LEGACY_VALUES,
    RETIRED_FIELDS,
    SILENT_NEW_FIELDS,
    ConfigError,
    RunConfig,
    field_names,
    heldout_env_kwargs,
    resume_changes,
    retired_value_ok,
    validate_config,
)
from ssoc.envs.factory import make_env
from ssoc.errors import BudgetBelowStep, NonFiniteError, NothingToTrain, TrainingStopped, UserError
from ssoc.runinfo import run_info

CHECKPOINT_FORMAT = 1
BEST_CHECKPOINT = "best.pt"  # save_best: the agent at its best evaluation (Trainer._maybe_save_best)
EPISODE_FIELDS = ["step", "episode", "return", "length", "success", "wall_time"]


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def setup_torch(cfg: RunConfig) -> None:
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise UserError("--device cuda was asked for but torch sees no CUDA device")
    if cfg.device not in ("cpu",) and not cfg.device.startswith("cuda"):
        raise UserError(f"unknown device {cfg.device!r} (cpu, cuda, cuda:N)")
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    tune_allocator()  # glibc malloc thresholds: speed only (ssoc.allocator)


class RunLogger:
    """TensorBoard + CSV scalars of one run directory (a resume appends, dropping rows past its step)."""

    def __init__(self, run_dir: Path, resume_step: int | None = None, extra_episode_fields: list[str] = ()) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.run_dir = run_dir
        self.ep_path, self.sc_path = run_dir / "episodes.csv", run_dir / "scalars.csv"
        if resume_step is not None:
            _truncate_csv(self.ep_path, resume_step)
            _truncate_csv(self.sc_path, resume_step)
        self.tb = SummaryWriter(str(run_dir / "tb"), purge_step=resume_step)
        self.ep_fields = EPISODE_FIELDS + [f for f in extra_episode_fields if f not in EPISODE_FIELDS]
        self._ep_file = self._open(self.ep_path, self.ep_fields)
        self._sc_file = self._open(self.sc_path, ["step", "tag", "value"])
        self._ep_writer = csv.DictWriter(self._ep_file, self.ep_fields, extrasaction="ignore")
        self._sc_writer = csv.writer(self._sc_file)

    @staticmethod
    def _open(path: Path, header: list[str]):  # noqa: ANN205
        new = not path.exists() or path.stat().st_size == 0
        f = path.open("a", newline="")
        if new:
            csv.writer(f).writerow(header)
        return f

    def scalars(self, step: int, values: dict[str, float], prefix: str = "") -> None:
        for k, v in values.items():
            if v is None or (isinstance(v, float) and math.isnan(v)):
                continue
            tag = f"{prefix}{k}"
            self.tb.add_scalar(tag, float(v), step)
            self._sc_writer.writerow([step, tag, f"{float(v):.6g}"])

    def episode(self, row: dict[str, Any]) -> None:
        self._ep_writer.writerow(row)
        for k in ("return", "length"):
            self.tb.add_scalar(f"episode/{k}", float(row[k]), int(row["step"]))

    def flush(self) -> None:
        self._ep_file.flush()
        self._sc_file.flush()
        self.tb.flush()

    def close(self) -> None:
        if self._ep_file.closed:
            return
        self.flush()
        self._ep_file.close()
        self._sc_file.close()
        self.tb.close()


def _truncate_csv(path: Path, step: int) -> None:
    if not path.exists():
        return
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    kept = [rows[0]] + [r for r in rows[1:] if r and int(float(r[0])) <= step]
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        csv.writer(f).writerows(kept)
    tmp.replace(path)


def load_run_config(run_dir: str | Path, *, warn: bool = True) -> RunConfig:
    """The config in ``run_dir/config.json``, fields it predates filled in (:data:`ssoc.config.LEGACY_VALUES`,
    else today's defaults; ``warn``: say so on stderr); an unreadable or invalid file raises :class:`UserError`."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise UserError(f"{run_dir} is not a run directory (no config.json)")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise UserError(f"unreadable {path}: {e}") from e
    return config_from_stored(data, path, warn=warn)


def config_from_stored(data: dict, path: Path, *, warn: bool = True) -> RunConfig:
    """The RunConfig of a stored ``{"config": {...}}`` (config.json, a weights export), retired fields dropped and
    fields it predates filled in (:data:`ssoc.config.LEGACY_VALUES`, else today's defaults; ``warn``: say so)."""
    try:
        raw = dict(data["config"])
        for k in RETIRED_FIELDS.keys() & raw.keys():
            if not retired_value_ok(k, raw[k]):
                raise UserError(f"{path}: {k}={raw[k]!r}: {RETIRED_FIELDS[k][1]}")
        stored = {k: v for k, v in raw.items() if k not in RETIRED_FIELDS}
        missing = sorted(set(field_names()) - set(stored))
        legacy = {k: LEGACY_VALUES[k] for k in missing if k in LEGACY_VALUES}
        cfg = RunConfig.from_dict({**stored, **legacy})
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise UserError(f"unreadable {path}: {e}") from e
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e
    if stored.get("algo") != "ssoc":  # the legacy fields all concern SSOC's termination learning
        missing = [k for k in missing if k not in LEGACY_VALUES]
    missing = [k for k in missing if k not in SILENT_NEW_FIELDS]
    if missing and warn:
        told = ", ".join(f"{k}={legacy[k]!r} (as when the run was made)" if k in legacy else k for k in missing)
        print(f"warning: {path} predates config field(s) {told}; the others take today's defaults", file=sys.stderr)
    return cfg


def finite_action(action: Any) -> bool:
    """False for an action holding a NaN or inf (an int, a float or an array)."""
    if isinstance(action, int | np.integer):
        return True
    a = np.asarray(action)
    return not np.issubdtype(a.dtype, np.inexact) or bool(np.isfinite(a).all())


def guarded_metric(name: str) -> bool:
    """Metrics the non-finite guard checks: every loss, and the temperature, entropy and Q estimate. Others may be
    NaN by design (an accuracy on an empty held-out set) and are only left out of the logs."""
    return name.endswith("loss") or name in ("alpha", "entropy", "q")


def first_nonfinite_tensor(tree: Any, prefix: str = "") -> str | None:
    """Dotted name of the first floating-point tensor in ``tree`` (nested dicts and lists, e.g. a state dict)
    that holds a NaN or inf, or None: one host-device sync per device, not one per tensor."""
    named: list[tuple[str, torch.Tensor]] = []

    def walk(x: Any, name: str) -> None:
        if isinstance(x, torch.Tensor):
            if x.is_floating_point() or x.is_complex():
                named.append((name, x))
        elif isinstance(x, dict):
            for k, v in x.items():
                walk(v, f"{name}.{k}" if name else str(k))
        elif isinstance(x, list | tuple):
            for i, v in enumerate(x):
                walk(v, f"{name}.{i}" if name else str(i))

    walk(tree, prefix)
    by_device: dict[torch.device, list[torch.Tensor]] = defaultdict(list)
    for _, t in named:
        by_device[t.device].append(torch.isfinite(t).all())
    if all(bool(torch.stack(flags).all()) for flags in by_device.values()):
        return None
    return next(name for name, t in named if not bool(torch.isfinite(t).all()))


def evaluate(
    agent: Agent,
    cfg: RunConfig,
    episodes: int,
    *,
    env: gym.Env | None = None,
    video: str | Path | None = None,
    seed_offset: int = EVAL_SEED_OFFSET,
    max_video_episodes: int = 1,
) -> dict[str, Any]:
    """Run ``episodes`` evaluation episodes (``explore=False``); the same seeds every time it is called.

    Episode ``ep`` is reset with seed ``seed_offset + ep`` whatever the run's seed, so every run and every
    evaluation sees the same test episodes. Goal tasks (an env whose ``unwrapped.n_goals`` is 2 or more: the
    corridor's instruction and arrow tasks, Duckietown's arrows) give episode ``ep`` goal ``ep % n_goals``, so
    every goal is tested equally often. Torch's global RNG is forked, so evaluating in the middle of training
    does not change the training run. Corridor starts are jittered by the config's ``eval_start_jitter_deg``
    (:func:`ssoc.config.heldout_env_kwargs`) when evaluate makes its own env; a caller's ``env`` is used as it is.
    """
    own_env = env is None
    if own_env:
        env = make_env(cfg.env, cfg.frame_stack, heldout_env_kwargs(cfg), render_mode="rgb_array" if video else None)
    n_goals = int(getattr(env.unwrapped, "n_goals", 0) or 0)
    frames: list[np.ndarray] = []
    results = []
    prev_env = agent.bind_env(env)  # SSOC's termination oracle reads the env's state
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed + seed_offset)
        for ep in range(episodes):
            goal = ep % n_goals if n_goals >= 2 else None
            obs, info = env.reset(seed=seed_offset + ep, options=None if goal is None else {"goal": goal})
            agent.begin_episode(training=False)
            ret, length, done, success = 0.0, 0, False, None
            options: list[int] = []
            while not done:
                action = agent.act(obs, explore=False)
                if not finite_action(action):
                    raise NonFiniteError(f"non-finite action in evaluation episode {ep}")
                act_info = agent.act_info()
                if "option" in act_info:
                    options.append(int(act_info["option"]))
                if video and ep < max_video_episodes:
                    from ssoc.viz import annotate_frame

                    frames.append(annotate_frame(env.render(), act_info))
                obs, r, terminated, truncated, info = env.step(action)
                ret += float(r)
                length += 1
                done = terminated or truncated
            if "success" in info:
                success = bool(info["success"])
            row = {"return": ret, "length": length, "success": success}
            if goal is not None:
                row["goal"] = goal
            if options:
                row["option_fraction"] = np.bincount(options).tolist()
            results.append(row)
    agent.bind_env(prev_env)
    if own_env:
        env.close()
    rets = np.array([r["return"] for r in results])
    lens = np.array([r["length"] for r in results])
    out: dict[str, Any] = {
        "episodes": episodes,
        "return_mean": float(rets.mean()),
        "return_std": float(rets.std()),
        "length_mean": float(lens.mean()),
        "length_std": float(lens.std()),
        "per_episode": results,
    }
    succ = [r["success"] for r in results if r["success"] is not None]
    if succ:
        out["success_rate"] = float(np.mean(succ))
    if video and frames:
        import imageio.v2 as imageio

        Path(video).parent.mkdir(parents=True, exist_ok=True)
        imageio.mimsave(str(video), frames, fps=cfg.video_fps, macro_block_size=1)
        out["video"] = str(video)
    return out


class Trainer:
    """Trains ``cfg.algo`` on ``cfg.env`` into ``run_dir`` (or resumes the run found there)."""

    def __init__(self, cfg: RunConfig, run_dir: str | Path, *, resume: bool = False, progress: bool = True) -> None:
        self.cfg, self.run_dir, self.progress = validate_config(cfg), Path(run_dir), progress
        # on resume, the fields changed from config.json ({name: (old, new)}); only resumable ones, checked first
        self.changes = resume_changes(load_run_config(self.run_dir, warn=False), cfg) if resume else {}
        setup_torch(cfg)
        seed_everything(cfg.seed)
        self.env = make_env(cfg.env, cfg.frame_stack, cfg.env_kwargs)
        self.agent = make_agent(cfg, self.env.observation_space, self.env.action_space)
        self.agent.bind_env(self.env)
        self.agent.defer_option_end = True  # SSOC: the trainer ends each option itself (_end_option)
        self.rng = np.random.default_rng(cfg.seed)
        self.step = self.episode = 0
        self.last_checkpoint = 0
        self.last_eval = 0
        self.wall_time = 0.0
        self.log_window: dict[str, list[float]] = defaultdict(list)  # train/ metrics since the last log row
        self.ckpt_path = self.run_dir / "checkpoint.pt"
        self.best_path = self.run_dir / BEST_CHECKPOINT
        # save_best: the best kept so far, as each checkpoint carries it ({step, score, metric, eval_episodes};
        # None: no best yet); best_score derives from it
        self.best_record: dict[str, Any] | None = None
        self._warned_best_metric = False
        self._eval_env: gym.Env | None = None
        resume_step = None
        self._lock = RunDirLock(self.run_dir)
        try:
            if resume:
                self._lock.acquire()  # before the checkpoint is read: another live process may be replacing it
                self._load(load_checkpoint(self.ckpt_path, cfg.device))
                # A finished run may stand beyond its budget by its last rollouts (budget_steps "all"): only a budget
                # below its loop's steps is refused there
                finished = self._finished_at_checkpoint()
                reached = self.step if finished else self.used_steps
                if cfg.steps < reached:
                    raise BudgetBelowStep(
                        f"{self.run_dir} is at step {reached}: a budget of {cfg.steps} steps is below it", reached
                    )
                if finished:
                    raise NothingToTrain(
                        f"{self.run_dir} finished at step {self.step}: nothing to train (`ssoc eval {self.run_dir}` "
                        "evaluates it; a larger --steps trains on, unless every option is done)"
                    )
                resume_step = self.step
                self._record_resume()
                self._resume_best()
            else:
                if self.ckpt_path.exists():
                    raise UserError(f"{self.run_dir} already holds a run: use --resume, or another --out")
                self.run_dir.mkdir(parents=True, exist_ok=True)
                self._lock.acquire()
                info = {"config": cfg.to_dict(), "seed": cfg.seed, **run_info()}
                write_json_atomic(self.run_dir / "config.json", info)
            extra = list(self.agent.episode_info().keys())
            self.logger = RunLogger(self.run_dir, resume_step, extra)
        except BaseException:
            self._lock.release()  # a bad checkpoint, say: the folder is free again at once, not at exit
            self.env.close()
            raise

    def _finished_at_checkpoint(self) -> bool:
        """The loaded checkpoint is the run's end (the budget reached or the agent finished) and summary.json was
        written there: its final evaluation is done. A checkpoint at the budget without that summary (the process
        ended before its final evaluation) or a branch from an earlier checkpoint still has work to do."""
        if self.used_steps < self.cfg.steps and not self.agent.finished:
            return False
        if self.agent.option_end_pending:  # an option{k}-end.pt branch: the end is still to run
            return False
        try:
            summary = json.loads((self.run_dir / "summary.json").read_text())
        except (OSError, json.JSONDecodeError):
            return False
        return summary.get("steps") == self.step

    def _record_resume(self) -> None:
        """Keep config.json true across resumes (which may change the resumable fields): the config is
        rewritten and each resume appended to its ``resumes`` list: step, steps, device, the fields it
        ``changed`` (``{name: {"from": old, "to": new}}``), command, commit, host."""
        path = self.run_dir / "config.json"
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            return  # load_run_config already vetted it; a vanished file is not ours to recreate
        data["config"] = self.cfg.to_dict()
        info = run_info()
        entry: dict[str, Any] = {"step": self.step, "steps": self.cfg.steps, "device": self.cfg.device}
        entry["changed"] = {name: {"from": old, "to": new} for name, (old, new) in self.changes.items()}
        entry.update({key: info[key] for key in ("git_commit", "command", "host")})
        data.setdefault("resumes", []).append(entry)
        write_json_atomic(path, data)

    # ------------------------------------------------------------------ checkpoints
    def _state(self) -> dict:
        return {
            "format": CHECKPOINT_FORMAT,
            "algo": self.cfg.algo,
            "step": self.step,
            "episode": self.episode,
            "last_eval": self.last_eval,
            "wall_time": self.wall_time,
            "agent": self.agent.state_dict(),
            "buffers": {k: b.state_dict() for k, b in self.agent.buffers().items()},
            "rng": json.dumps(self.rng.bit_generator.state),
            "torch_rng": torch.get_rng_state(),
            # the train/ metrics since the last log row: a resumed run logs the same means as an uninterrupted one
            "log_window": json.dumps(self.log_window),
            "best": json.dumps(self.best_record),  # save_best: the best kept so far (Trainer._resume_best)
        }

    def save(self) -> None:
        """Checkpoint the run, unless a parameter (or optimizer state) is non-finite: then NonFiniteError, and the
        last checkpoint stays as it was."""
        state = self._state()
        bad = first_nonfinite_tensor(state["agent"])
        if bad is not None:
            self._diverged(f"parameter {bad}", self.step)
        save_atomic(state, self.ckpt_path)
        if self.agent.history:  # SSOC: why and when each option finished
            write_json_atomic(self.run_dir / "options.json", self.agent.history)
        self.last_checkpoint = self.step

    def _load(self, ck: dict) -> None:
        if ck.get("algo") != self.cfg.algo:
            raise CheckpointError(f"checkpoint is for algo {ck.get('algo')!r}, config says {self.cfg.algo!r}")
        try:
            self.agent.load_state_dict(ck["agent"])
            for k, b in self.agent.buffers().items():
                b.load_state_dict(ck["buffers"][k])
            self.rng.bit_generator.state = json.loads(ck["rng"])
            torch.set_rng_state(ck["torch_rng"])
            # a checkpoint without it (before 2026-12-21) resumes with an empty window: the first train/ means
            # logged after the resume then average fewer steps (unless it was made at a multiple of log_every)
            window = json.loads(ck.get("log_window", "{}"))
            self.log_window = defaultdict(list, {str(k): [float(v) for v in vs] for k, vs in window.items()})
            self.best_record = json.loads(ck.get("best", "null"))
        except (KeyError, RuntimeError, ValueError, TypeError, AttributeError) as e:
            raise CheckpointError(
                f"checkpoint {self.ckpt_path} does not match this configuration: {mismatch_summary(e)}"
            ) from e
        set_learning_rate(self.agent, self.cfg.lr)  # the saved optimizer states bring the lr they were saved with
        self.step, self.episode = int(ck["step"]), int(ck["episode"])
        self.last_eval, self.wall_time = int(ck["last_eval"]), float(ck["wall_time"])
        self.last_checkpoint = self.step

    def _comparable(self, record: dict[str, Any] | None) -> bool:
        """A best kept under this run's ranking: the same best_metric over the same evaluation episodes."""
        return (
            record is not None
            and record.get("metric") == self.cfg.best_metric
            and record.get("eval_episodes") == self.cfg.eval_episodes
        )

    @property
    def best_score(self) -> float | None:
        """The score a new evaluation must beat to replace best.pt (None: rank afresh): the recorded best's, if
        save_best is on and the record was ranked as this run ranks."""
        rec = self.best_record
        return float(rec["score"]) if self.cfg.save_best and self._comparable(rec) else None

    def _resume_best(self) -> None:
        """On resume: settle best.pt and the record against the checkpoint (which best_score then derives from).

        The checkpoint records the best kept when it was written. A best.pt from an evaluation after the
        checkpoint came from steps this resume discards (the run was stopped before its next checkpoint, or this
        is a branch such as an option{k}-end.pt copy; at the checkpoint's own step too when the branch reruns an
        option's end, unless it is the recorded one): it is removed, and the ranking goes on from the checkpoint's
        record, so that a resume which replays the same steps writes the same best.pt again and one whose replay
        scores lower keeps no worse agent. So does a missing or unreadable best.pt. A best.pt at or before the
        checkpoint is the run's own. A record or best.pt ranked by another best_metric or eval_episodes: rank
        afresh. With save_best off nothing is ranked, and a best.pt of the run's own steps stays."""
        cfg, rec = self.cfg, self.best_record
        rec = rec if self._comparable(rec) else None
        beat = f"the first evaluation that beats step {rec['step']}'s score ({rec['score']:g})" if rec else (
            "the next evaluation")  # fmt: skip
        header = None
        if self.best_path.is_file():
            try:
                best = load_checkpoint(self.best_path)
                header = {k: best.get(k) for k in ("step", "score", "metric", "eval_episodes")}
                header["step"], header["score"] = int(header["step"]), float(header["score"])
            except (CheckpointError, TypeError, ValueError) as e:
                then = f"{beat} replaces it" if cfg.save_best else "save_best is off: it stays as it is"
                print(f"warning: {self.best_path} is unreadable ({e}); {then}", file=sys.stderr)
                return  # the checkpoint's record stands
        if header is not None:
            recorded = rec is not None and (rec["step"], rec["score"]) == (header["step"], header["score"])
            rerun_end = self.agent.option_end_pending and header["step"] == self.step
            if header["step"] > self.step or (rerun_end and not recorded):
                self.best_path.unlink(missing_ok=True)
                (self.run_dir / "best.json").unlink(missing_ok=True)
                then = f"{beat} writes it again" if cfg.save_best else "save_best is off: no new one is kept"
                print(f"warning: {self.best_path} (step {header['step']}) came from training after the checkpoint "
                      f"at step {self.step}, which this resume discards: removed; {then}", file=sys.stderr)  # fmt: skip
                header = None
        if not cfg.save_best:
            if header is not None:
                print(f"warning: save_best is off: {self.best_path} (step {header['step']}) stays as it is and is "
                      "no longer updated", file=sys.stderr)  # fmt: skip
            return
        if header is None:  # none, or removed above: the checkpoint's record stands
            return
        if not self._comparable(header):
            print(f"warning: {self.best_path} was ranked by {header['metric']} over {header['eval_episodes']} "
                  f"evaluation episodes, this run ranks by {cfg.best_metric} over {cfg.eval_episodes}: the next "
                  "evaluation replaces it", file=sys.stderr)  # fmt: skip
            self.best_record = None
            return
        self.best_record = header

    def _best_score(self, res: dict[str, Any]) -> tuple[float, str]:
        """This evaluation's score by cfg.best_metric, and the result field it was read from."""
        key = {"return": "return_mean", "length": "length_mean", "success_rate": "success_rate"}[self.cfg.best_metric]
        if key not in res:  # an env that reports no info["success"]
            if not self._warned_best_metric:
                print(f"warning: best_metric success_rate: {self.cfg.env} reports no success; best.pt is ranked by "
                      "the mean return instead", file=sys.stderr)  # fmt: skip
                self._warned_best_metric = True
            key = "return_mean"
        return float(res[key]), key

    def _maybe_save_best(self, res: dict[str, Any]) -> None:
        """save_best: keep the agent as best.pt (atomically, then best.json beside it) when this evaluation beats
        every earlier one of the run by cfg.best_metric; a tie keeps the earlier agent, a non-finite score never
        counts."""
        score, key = self._best_score(res)
        best = self.best_score
        if not math.isfinite(score) or (best is not None and not score > best):
            return
        agent = self.agent.state_dict()
        if first_nonfinite_tensor(agent) is not None:  # the next checkpoint reports it; never keep such a best
            return
        record = {"step": self.step, "score": score, "metric": self.cfg.best_metric,
                  "eval_episodes": self.cfg.eval_episodes}  # fmt: skip
        save_atomic({"format": CHECKPOINT_FORMAT, "algo": self.cfg.algo, **record, "agent": agent}, self.best_path)
        write_json_atomic(self.run_dir / "best.json", {**record, "ranked_by": key, "eval": res})
        self.best_record = record

    def _diverged(self, what: str, step: int) -> typing.NoReturn:
        last = f"step {self.last_checkpoint}" if self.ckpt_path.is_file() else "none"
        raise NonFiniteError(f"non-finite {what} at step {step} (last good checkpoint: {last})")

    # ------------------------------------------------------------------ loop
    def train(self, stop_after: int | None = None) -> dict[str, Any]:
        """Train until ``cfg.steps`` environment steps, as ``cfg.budget_steps`` counts them (or the agent reports
        ``finished``).

        ``stop_after`` ends the loop after that many steps of this call without a final checkpoint, as an
        interruption would (used by the resume tests). A non-finite action, reward or loss raises
        :class:`NonFiniteError` with no checkpoint written after it; SIGTERM raises :class:`TrainingStopped` after a
        checkpoint at the end of the episode it came in. Either way the logs are flushed and closed."""
        try:
            return self._train(stop_after)
        except (NonFiniteError, TrainingStopped):
            self.logger.close()  # scalars.csv and TensorBoard keep what was logged up to the failure
            raise

    def _train(self, stop_after: int | None) -> dict[str, Any]:
        cfg = self.cfg
        bar = None
        if self.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=cfg.steps, initial=self.used_steps, unit="step", dynamic_ncols=True, smoothing=0.05)
        window = self.log_window
        start, steps_this_call = time.perf_counter(), 0
        wall0 = self.wall_time
        last_ep: dict[str, Any] = {}
        stop = threading.Event()
        prev_handler = None
        if threading.current_thread() is threading.main_thread():

            def on_sigterm(signum: int, frame: Any) -> None:  # noqa: ARG001
                stop.set()  # checkpoint at the episode's end; a second SIGTERM ends the process at once
                signal.signal(signal.SIGTERM, signal.SIG_DFL)

            prev_handler = signal.signal(signal.SIGTERM, on_sigterm)
        try:
            while self.used_steps < cfg.steps and not self.agent.finished:
                if self.agent.option_end_pending:  # the last episode ended the option
                    self._end_option()
                    if bar is not None:  # its rollouts count when the budget counts them
                        bar.update(self.used_steps - bar.n)
                    continue
                obs, _ = self.env.reset(seed=int(self.rng.integers(2**31 - 1)))
                self.agent.begin_episode(training=True)
                ep_ret, ep_len, done, info = 0.0, 0, False, {}
                while not done:
                    action = self.agent.act(obs, explore=True)
                    if not finite_action(action):
                        self._diverged("action", self.step + 1)
                    next_obs, r, terminated, truncated, info = self.env.step(action)
                    r = float(r)
                    if not math.isfinite(r):
                        self._diverged(f"reward ({r})", self.step + 1)
                    metrics = self.agent.observe(obs, action, r, next_obs, terminated, truncated, info)
                    for k, v in metrics.items():
                        if not math.isfinite(v) and guarded_metric(k):  # host floats: no device sync
                            self._diverged(f"{k} ({v})", self.step + 1)
                        if cfg.log_every:  # else nothing logs train/ means: keep no window
                            window[k].append(float(v))
                    obs = next_obs
                    ep_ret += r
                    ep_len += 1
                    done = terminated or truncated
                    self.step += 1
                    steps_this_call += 1
                    if bar is not None:
                        bar.update(1)
                    if cfg.log_every and self.step % cfg.log_every == 0 and window:
                        self.logger.scalars(self.step, {k: float(np.mean(v)) for k, v in window.items()}, "train/")
                        self.logger.flush()  # a running job can be followed in its CSVs
                        window.clear()
                    if stop_after is not None and steps_this_call >= stop_after:
                        return {"interrupted_at": self.step}
                    if self.used_steps >= cfg.steps:
                        break
                self.episode += 1
                self.wall_time = wall0 + time.perf_counter() - start
                last_ep = {
                    "step": self.step,
                    "episode": self.episode,
                    "return": ep_ret,
                    "length": ep_len,
                    "success": info.get("success", ""),
                    "wall_time": round(self.wall_time, 2),
                    **self.agent.episode_info(),
                }
                if done:
                    self.logger.episode(last_ep)
                if bar is not None:
                    post: dict[str, Any] = {"ep_len": ep_len, "ep": self.episode}
                    for key in ("option", "alpha", "updates"):
                        if key in last_ep:
                            post[key] = f"{last_ep[key]:.3g}" if key == "alpha" else int(last_ep[key])
                    bar.set_postfix(post, refresh=False)
                if cfg.eval_every and self.step - self.last_eval >= cfg.eval_every:
                    self.run_eval()
                if done and self.step - self.last_checkpoint >= cfg.checkpoint_every:
                    self.save()
                    self.logger.flush()
                if done and stop.is_set() and self.used_steps < cfg.steps and not self.agent.finished:
                    if self.last_checkpoint != self.step:  # not when the schedule just wrote this one
                        self.save()
                        self.logger.flush()
                    raise TrainingStopped(self.step, self.run_dir)
        finally:
            if prev_handler is not None:
                signal.signal(signal.SIGTERM, prev_handler)
            if bar is not None:
                bar.close()
        if self.agent.option_end_pending:  # the step budget ran out at the option's end
            self._end_option()
        self.wall_time = wall0 + time.perf_counter() - start
        if cfg.eval_episodes:
            self.last_eval = self.step  # the final evaluation below: a resume counts its next periodic one from it
        self.save()  # before the evaluation, so that a failing evaluation cannot cost the trained steps
        summary: dict[str, Any] = {
            "steps": self.step,
            **self.env_steps_total(),
            "episodes": self.episode,
            "wall_time": self.wall_time,
            "agent_finished": bool(self.agent.finished),  # SSOC: every option done before the step budget
        }
        if cfg.eval_episodes:
            kept = self.best_record
            summary["final_eval"] = self.run_eval()
            if self.best_record != kept:  # save_best: the final evaluation is the best; the checkpoint records it
                self.save()
        self.logger.close()
        write_json_atomic(self.run_dir / "summary.json", summary)
        return summary

    @property
    def side_steps(self) -> int:
        """Env steps the agent took on envs of its own (SSOC's rollouts; 0 for the other agents)."""
        return int(self.agent.side_env_steps)

    @property
    def used_steps(self) -> int:
        """The steps the budget ``cfg.steps`` has used: env_steps_total (``budget_steps="all"``) or the loop's."""
        return self.step + (self.side_steps if self.cfg.budget_steps == "all" else 0)

    def env_steps_total(self) -> dict[str, Any]:
        """``env_steps_total``: every env step of the run but evaluation's, i.e. the loop's ``steps`` plus the steps
        an agent takes on envs of its own (SSOC's rollouts: buffer D, held-out accuracy, anchors, refit checks).
        Equal-budget comparisons use it. A run resumed from a checkpoint older than that count also gets
        ``env_steps_uncounted``, naming what the total misses."""
        side = self.side_steps
        out: dict[str, Any] = {
            "env_steps_total": self.step + side,
            "env_steps_side": side,
            "budget_steps": self.cfg.budget_steps,
        }
        if not self.agent.side_env_steps_complete:
            out["env_steps_uncounted"] = "rollouts before the checkpoint this run resumed from (made before the count)"
        return out

    def _end_option(self) -> None:
        """SSOC: the option's stop rule fired at the last episode's end. Checkpoint that state (kept as
        option{k}-end.pt with ``option_end_checkpoints``), then let the agent end the option (its refits) and log
        what it reports. Exact resume holds from either file: the end runs at the start of the next loop."""
        k = int(self.agent.k)
        if self.cfg.option_end_checkpoints:
            if self.last_checkpoint != self.step or not self.ckpt_path.is_file():
                self.save()
            with self.ckpt_path.open("rb") as src:
                write_atomic(self.run_dir / f"option{k}-end.pt", lambda f: shutil.copyfileobj(src, f))
        metrics = self.agent.end_option()
        self.logger.scalars(self.step, metrics, "train/")
        # checkpoint.pt then holds the state after the end: a resume from it does not end the option (and log
        # its rows at this step) a second time. Flushed after the save, so no crash between leaves both.
        self.save()
        self.logger.flush()

    def run_eval(self) -> dict[str, Any]:
        if self._eval_env is None:
            self._eval_env = make_env(self.cfg.env, self.cfg.frame_stack, heldout_env_kwargs(self.cfg))
        try:
            res = evaluate(self.agent, self.cfg, self.cfg.eval_episodes, env=self._eval_env)
        except NonFiniteError as e:
            self._diverged(str(e).removeprefix("non-finite "), self.step)
        self.last_eval = self.step
        scal = {"return": res["return_mean"], "length": res["length_mean"]}
        if "success_rate" in res:
            scal["success_rate"] = res["success_rate"]
        self.logger.scalars(self.step, scal, "eval/")
        if self.cfg.save_best:
            self._maybe_save_best(res)
        return res

    def close(self) -> None:
        self.logger.close()  # already closed after a finished or diverged run; not after an interruption
        self._lock.release()
        self.env.close()
        if self._eval_env is not None:
            self._eval_env.close()
        self.agent.close()  # SSOC keeps envs for its termination rollouts


# ssoc-weights-1 held every network (targets and critics too); -2 only those acting reads (a third of the size)
EXPORT_FORMAT = "ssoc-weights-2"
EXPORT_FORMATS = ("ssoc-weights-1", EXPORT_FORMAT)
_NOT_FOR_ACTING = ("target_", "beta_target")


def _acting_only(tree: Any, drop: tuple[str, ...]) -> Any:
    """An agent state dict without optimizer states (the ``optim`` / ``beta_opt`` entries, emptied) and without
    the entries whose name starts with one of ``drop`` (:data:`_NOT_FOR_ACTING`: the polyak targets and SSOC's
    ``beta_target``; ``"critic."``: the SAC family's critic heads)."""
    if isinstance(tree, dict):
        return {
            k: {} if k in ("optim", "beta_opt") else _acting_only(v, drop)
            for k, v in tree.items()
            if not k.startswith(drop)
        }
    if isinstance(tree, list):
        return [_acting_only(v, drop) for v in tree]
    return tree


def _overlay(base: Any, part: Any) -> Any:
    """``base`` (a fresh agent's state dict) with every entry ``part`` holds put in its place. A list longer in
    ``part`` (a trained SSOC's options; a fresh agent has one) takes base's last element as every extra one's
    template: the options' networks have one structure."""
    if isinstance(base, dict) and isinstance(part, dict):
        return {**base, **{k: _overlay(base[k], v) if k in base else v for k, v in part.items()}}
    if isinstance(base, list) and isinstance(part, list) and base:
        return [_overlay(base[min(i, len(base) - 1)], p) for i, p in enumerate(part)]
    return part


def export_weights(run_dir: str | Path, out: str | Path | None = None, checkpoint: str = "last") -> Path:
    """Write the run's trained agent as a weights-only file (default ``RUN_DIR/agent.pt``): its config and the
    networks it acts with (SSOC: every option's policy, its encoder and its nested beta), no replay, no optimizer
    state, no target networks, no critic heads (SOC keeps its critic: it picks options by their values). ``ssoc eval``
    and :func:`load_agent` take the file in place of a run directory, so the agent stays checkable after its
    machine is gone; it evaluates, it does not train on."""
    run_dir = Path(run_dir)
    cfg, agent, env = load_agent(run_dir, checkpoint=checkpoint)
    env.close()
    info = json.loads((run_dir / "config.json").read_text())
    state = {
        "format": EXPORT_FORMAT,
        "algo": cfg.algo,
        "config": info["config"],
        "run": {k: v for k, v in info.items() if k != "config"},
        "source": f"{run_dir.name}/{'checkpoint.pt' if checkpoint == 'last' else BEST_CHECKPOINT}",
        "agent": _acting_only(agent.state_dict(), _NOT_FOR_ACTING + (() if cfg.algo == "soc" else ("critic.",))),
    }
    for name in ("summary.json", "options.json"):
        if (run_dir / name).is_file():
            state[name.removesuffix(".json")] = (run_dir / name).read_text()
    out = run_dir / "agent.pt" if out is None else Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_atomic(state, out)
    agent.close()
    return out


def load_agent(
    run_dir: str | Path,
    device: str | None = None,
    eval_deterministic: bool | None = None,
    checkpoint: str = "last",
) -> tuple[RunConfig, Agent, gym.Env]:
    """Config, agent (weights from the run's checkpoint) and an environment, for evaluation.

    ``run_dir``: a run directory, or a weights-only file written by :func:`export_weights`.
    ``eval_deterministic`` replaces the run's rule for evaluation actions (policy mean vs. sampled).
    ``checkpoint``: "last" (checkpoint.pt) or "best" (best.pt, kept by ``save_best``)."""
    run_dir = Path(run_dir)
    if checkpoint not in ("last", "best"):
        raise UserError(f"checkpoint {checkpoint!r}: choose last or best")
    if run_dir.is_file():  # a weights export: its config travels inside it
        ck = load_checkpoint(run_dir, device or "cpu")
        if ck.get("format") not in EXPORT_FORMATS:
            raise CheckpointError(f"{run_dir} is not an ssoc weights export (ssoc export RUN_DIR writes one)")
        cfg, mismatch = config_from_stored(ck, run_dir), f"{run_dir} does not match its own config"
    else:
        cfg = load_run_config(run_dir)
        path = run_dir / ("checkpoint.pt" if checkpoint == "last" else BEST_CHECKPOINT)
        if checkpoint == "best" and not path.is_file():
            why = (
                "none is kept now (a resume removes one made in the steps it discards, until an evaluation beats the "
                "best its checkpoint recorded)"
                if cfg.save_best
                else "it is kept only by runs trained with --set save_best=true"
            )
            raise CheckpointError(f"{run_dir} has no {BEST_CHECKPOINT}: {why}")
        ck = load_checkpoint(path, device or cfg.device)
        if ck.get("algo") != cfg.algo:
            raise CheckpointError(f"{path} is for algo {ck.get('algo')!r}, its config.json says {cfg.algo!r}")
        mismatch = f"checkpoint in {run_dir} does not match its config.json"
    if device:
        cfg.device = device
    if eval_deterministic is not None:
        cfg.eval_deterministic = eval_deterministic
    setup_torch(cfg)
    env = make_env(cfg.env, cfg.frame_stack, cfg.env_kwargs)
    agent = make_agent(cfg, env.observation_space, env.action_space)
    state = ck["agent"]
    if run_dir.is_file() and ck["format"] != "ssoc-weights-1":  # the networks acting does not read stay as built
        state = _overlay(_acting_only(agent.state_dict(), ()), state)  # the fresh agent, optimizers emptied
    try:
        agent.load_state_dict(state)
    except (KeyError, RuntimeError, ValueError) as e:
        raise CheckpointError(f"{mismatch}: {mismatch_summary(e)}") from e
    return cfg, agent, env
