"""Shared test fixtures: tiny configurations on ssoc/Drift-v0, a failure-prone env that trains in seconds."""

from __future__ import annotations

import pytest
import torch

from ssoc.config import RunConfig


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
