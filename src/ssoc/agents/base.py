"""The protocol every agent implements so the shared trainer can run it."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import torch

from ssoc.replay import ReplayBuffer


class Agent(Protocol):
    name: str
    finished: bool  # True when training is complete before the step budget (SSOC: last option done)

    def begin_episode(self, training: bool) -> None:
        """Called after every environment reset (training and evaluation episodes)."""

    def act(self, obs: Any, explore: bool = True) -> np.ndarray | int:
        """Action for one observation; ``explore=False`` is evaluation (the policy mean unless a preset
        says to sample)."""

    def act_info(self) -> dict[str, Any]:
        """Facts about the last action for logs and videos (SSOC: which option acted)."""

    def observe(
        self,
        obs: Any,
        action: Any,
        reward: float,
        next_obs: Any,
        terminated: bool,
        truncated: bool,
        info: dict,
    ) -> dict[str, float]:
        """Store one training transition, run the updates that are due, return scalar metrics."""

    def episode_info(self) -> dict[str, float]:
        """Per-episode scalars to log beside return and length (alpha, option usage, ...)."""

    def state_dict(self) -> dict: ...

    def load_state_dict(self, sd: dict) -> None: ...

    def buffers(self) -> dict[str, ReplayBuffer]:
        """Replay buffers to checkpoint for an exact resume."""

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """Every optimizer the agent holds (SSOC: every option's), by name; all made with ``lr``."""


def set_learning_rate(agent: Agent, lr: float) -> int:
    """Give every param group of every optimizer of ``agent`` the step size ``lr``; returns how many groups.

    A loaded optimizer state dict brings the learning rate it was saved with: the trainer calls this after
    loading a checkpoint, so that a run resumed with another ``lr`` (``ssoc train --resume RUN --set lr=...``)
    steps with it, its Adam moments kept. Setting the value a group already holds changes nothing, so a resume
    with the same ``lr`` stays bit-identical."""
    groups = 0
    for opt in agent.optimizers().values():
        for group in opt.param_groups:
            group["lr"] = lr
            groups += 1
    return groups
