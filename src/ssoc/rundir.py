"""A run directory's files and how a run starts: seeding and torch setup, the CSV and TensorBoard logger, the
config.json reader (retired and legacy fields), and loading a trained agent (from a run directory or a weights-only
export) for evaluation. The training loop itself is :class:`ssoc.trainer.Trainer`."""

from __future__ import annotations

import csv
import json
import math
import random
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ssoc.agents import make_agent
from ssoc.agents.base import Agent
from ssoc.allocator import tune_allocator
from ssoc.best import BEST_CHECKPOINT
from ssoc.checkpoint import CheckpointError, load_checkpoint, mismatch_summary, save_atomic
from ssoc.config import (
    LEGACY_VALUES,
    RETIRED_FIELDS,
    SILENT_NEW_FIELDS,
    ConfigError,
    RunConfig,
    field_names,
    retired_value_ok,
)
from ssoc.envs.factory import make_env
from ssoc.errors import UserError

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
    cfg, agent, env = load_agent(run_dir, checkpoint=checkpoint, acting=True)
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
    *,
    acting: bool = False,
) -> tuple[RunConfig, Agent, gym.Env]:
    """Config, agent (weights from the run's checkpoint) and an environment, for evaluation.

    ``run_dir``: a run directory, or a weights-only file written by :func:`export_weights`.
    ``eval_deterministic`` replaces the run's rule for evaluation actions (policy mean vs. sampled).
    ``checkpoint``: "last" (checkpoint.pt) or "best" (best.pt, kept by ``save_best``).
    ``acting``: build the agent for acting alone (its networks; no replay buffers, no optimizers: see
    :func:`ssoc.agents.make_agent`), as ``ssoc eval`` and :func:`ssoc.load` do; it evaluates, it does not train."""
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
    agent = make_agent(cfg, env.observation_space, env.action_space, acting=acting)
    state = ck["agent"]
    if run_dir.is_file() and ck["format"] != "ssoc-weights-1":  # the networks acting does not read stay as built
        state = _overlay(_acting_only(agent.state_dict(), ()), state)  # the fresh agent, optimizers emptied
    try:
        agent.load_state_dict(state)
    except (KeyError, RuntimeError, ValueError) as e:
        raise CheckpointError(f"{mismatch}: {mismatch_summary(e)}") from e
    return cfg, agent, env
