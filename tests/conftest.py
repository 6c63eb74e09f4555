"""Shared test fixtures: tiny configurations on ssoc/Drift-v0, a failure-prone env that trains in seconds."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from ssoc.config import RunConfig
from ssoc.trainer import Trainer


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)
    yield


def tiny_config(**overrides) -> RunConfig:
    """Small networks and budgets on ssoc/Drift-v0 (vector observations, MLP encoder)."""
    base = dict(
        env="ssoc/Drift-v0",
        algo="sac",
        frame_stack=0,
        steps=300,
        batch_size=8,
        buffer_size=500,
        learning_starts=50,
        hidden=(16,),
        mlp_hidden=(16,),
        action_embed=8,
        eval_every=0,
        eval_episodes=1,
        checkpoint_every=100,
        log_every=50,
        threads=1,
    )
    base.update(overrides)
    return RunConfig.from_dict(base)


def train_tiny_rays_ssoc(run_dir) -> Path:  # noqa: ANN001
    """Train SSOC with preset ``corridor-rays`` at tiny sizes (120 steps, options of 60) into ``run_dir``."""
    from ssoc.presets import build_config

    tiny = dict(steps=120, learning_starts=40, batch_size=8, hidden=(16,), mlp_hidden=(16,), eval_every=0)
    tiny.update(eval_episodes=1, checkpoint_every=120, log_every=60, threads=1, option_max_steps=60)
    tiny.update(bce_rollout_transitions=60, bce_steps=5)
    trainer = Trainer(build_config("corridor-rays", tiny), run_dir, progress=False)
    trainer.train()
    trainer.close()
    return Path(run_dir)


def full_and_resumed(cfg: RunConfig, tmp_path, stop_after: int) -> tuple[Trainer, Trainer]:  # noqa: ANN001
    """Train ``cfg`` once uninterrupted (``tmp_path/full``) and once interrupted after ``stop_after`` steps and
    resumed from its last checkpoint (``tmp_path/cut``); both trainers are returned closed."""
    full = Trainer(cfg, tmp_path / "full", progress=False)
    full.train()
    full.close()
    cut = Trainer(cfg, tmp_path / "cut", progress=False)
    cut.train(stop_after=stop_after)
    cut.close()
    resumed = Trainer(cfg, tmp_path / "cut", resume=True, progress=False)
    resumed.train()
    resumed.close()
    return full, resumed
