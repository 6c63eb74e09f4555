"""The environment loop shared by every agent: seeding, progress bar, TensorBoard and CSV metrics,
periodic evaluation, atomic checkpoints and exact resume. Beside it: :mod:`ssoc.rundir` (the run directory's
files, the config reader, loading a trained agent), :mod:`ssoc.evaluation` (the fixed test episodes) and
:mod:`ssoc.best` (best.pt).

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

import json
import math
import shutil
import signal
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
from ssoc.agents.base import set_learning_rate
from ssoc.best import BestKeeper
from ssoc.checkpoint import (
    CHECKPOINT_FORMAT,
    CheckpointError,
    RunDirLock,
    first_nonfinite_tensor,
    load_checkpoint,
    mismatch_summary,
    save_atomic,
    write_atomic,
    write_json_atomic,
)
from ssoc.config import (
    RunConfig,
    heldout_env_kwargs,
    resume_changes,
    validate_config,
)
from ssoc.envs.factory import make_env
from ssoc.errors import BudgetBelowStep, NonFiniteError, NothingToTrain, TrainingStopped, UserError
from ssoc.evaluation import evaluate, finite_action
from ssoc.rundir import (  # noqa: F401 - re-exported: ssoc.trainer has always offered them
    EXPORT_FORMAT,
    RunLogger,
    config_from_stored,
    export_weights,
    load_agent,
    load_run_config,
    seed_everything,
    setup_torch,
)
from ssoc.runinfo import run_info


def guarded_metric(name: str) -> bool:
    """Metrics the non-finite guard checks: every loss, and the temperature, entropy and Q estimate. Others may be
    NaN by design (an accuracy on an empty held-out set) and are only left out of the logs."""
    return name.endswith("loss") or name in ("alpha", "entropy", "q")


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
        self.best = BestKeeper(cfg, self.run_dir)  # save_best: best.pt and its ranking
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
                self.best.resume(self.step, self.agent.option_end_pending)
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
            "best": json.dumps(self.best.record),  # save_best: the best kept so far (BestKeeper.resume)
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
            self.best.record = json.loads(ck.get("best", "null"))
        except (KeyError, RuntimeError, ValueError, TypeError, AttributeError) as e:
            raise CheckpointError(
                f"checkpoint {self.ckpt_path} does not match this configuration: {mismatch_summary(e)}"
            ) from e
        set_learning_rate(self.agent, self.cfg.lr)  # the saved optimizer states bring the lr they were saved with
        self.step, self.episode = int(ck["step"]), int(ck["episode"])
        self.last_eval, self.wall_time = int(ck["last_eval"]), float(ck["wall_time"])
        self.last_checkpoint = self.step

    @property
    def best_score(self) -> float | None:
        """The score a new evaluation must beat to replace best.pt (None: rank afresh): see :class:`BestKeeper`."""
        return self.best.score

    @property
    def best_record(self) -> dict[str, Any] | None:
        return self.best.record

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
                    self.agent.evaluated(self.run_eval())  # SSOC's plateau stop rule reads the periodic ones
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
            kept = self.best.record
            summary["final_eval"] = self.run_eval()
            if self.best.record != kept:  # save_best: the final evaluation is the best; the checkpoint records it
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
            self.best.maybe_save(res, self.step, self.agent)
        return res

    def close(self) -> None:
        self.logger.close()  # already closed after a finished or diverged run; not after an interruption
        self._lock.release()
        self.env.close()
        if self._eval_env is not None:
            self._eval_env.close()
        self.agent.close()  # SSOC keeps envs for its termination rollouts
