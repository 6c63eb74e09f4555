"""The protocol every agent implements so the shared trainer can run it."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import torch

from ssoc.replay import ReplayBuffer

# what an agent built with acting=True (make_agent; ssoc.load, ssoc eval) answers to a training call
ACTING_ONLY = (
    "was built for acting only (ssoc.load, ssoc eval): no replay buffers, no optimizers; "
    "build it with make_agent(..., acting=False) to train"
)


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

    # The optional part, with no-op defaults in AgentBase (only SSOC fills it in)
    defer_option_end: bool
    option_end_pending: bool
    history: list[dict] | None
    side_env_steps: int
    side_env_steps_complete: bool

    def bind_env(self, env: Any) -> Any: ...

    def end_option(self) -> dict[str, float]: ...

    def evaluated(self, res: dict[str, Any]) -> None: ...

    def close(self) -> None: ...


class AgentBase:
    """No-op defaults of the protocol's optional parts, which only SSOC fills in; every agent derives from it, so
    the trainer calls them without asking what the agent is."""

    finished: bool = False
    # SSOC: the trainer ends each option itself (end_option) after checkpointing it (defer_option_end), and a
    # stopped option may wait for that (option_end_pending); its finished options' stats (history); the env steps
    # of its rollouts, which the trainer's loop does not see (side_env_steps; False below: a run resumed from a
    # checkpoint made before they were counted)
    defer_option_end: bool = False
    option_end_pending: bool = False
    history: list[dict] | None = None
    side_env_steps: int = 0
    side_env_steps_complete: bool = True

    def bind_env(self, env: Any) -> Any:
        """The environment the next decisions are made in (SSOC's termination oracle reads its state); returns
        the one bound before."""
        return None

    def end_option(self) -> dict[str, float]:
        """End the option whose stop rule fired (SSOC; see ``defer_option_end``)."""
        return {}

    def evaluated(self, res: dict[str, Any]) -> None:
        """The trainer's periodic evaluation of the agent (SSOC's plateau stop rule reads it)."""

    def close(self) -> None:
        """Release what the agent holds beyond its networks (SSOC: its rollout environments)."""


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
