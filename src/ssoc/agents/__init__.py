"""Agents: one module per algorithm (sac, ssoc, soc, her), built by :func:`make_agent`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import gymnasium as gym

from ssoc.errors import UserError

if TYPE_CHECKING:
    from ssoc.agents.base import Agent
    from ssoc.config import RunConfig

__all__ = ["import_all", "make_agent"]

# every module a training run may import after it started (make_agent imports the algorithm's on demand)
TRAINING_MODULES = ("ssoc.agents.sac", "ssoc.agents.soc", "ssoc.agents.her", "ssoc.agents.ssoc", "ssoc.oracle",
                    "ssoc.trainer")  # fmt: skip


def import_all() -> None:
    """Import every algorithm's module (and the trainer and the oracle) now. A process that trains run after run
    (``ssoc reproduce`` / ``ssoc sweep`` with one job) then runs each with the code it started with, whatever
    happens to the source tree meanwhile: without it, a module first imported by a later run is read from the tree
    as it is then, and can clash with the ones imported before (a name it imports that the loaded module lacks)."""
    import importlib

    for name in TRAINING_MODULES:
        importlib.import_module(name)


def make_agent(cfg: RunConfig, observation_space: gym.Space, action_space: gym.Space, *, acting: bool = False) -> Agent:
    """The agent named by ``cfg.algo`` for these spaces. ``acting=True`` builds what acting reads alone: the
    networks, without replay buffers and optimizers (:func:`ssoc.load`, ``ssoc eval``); it cannot train."""
    discrete = isinstance(action_space, gym.spaces.Discrete)
    if cfg.algo in ("sac", "sac-discrete"):
        from ssoc.agents.sac import SACAgent

        if cfg.algo == "sac" and discrete:
            raise UserError(f"{cfg.env} has discrete actions: use --algo sac-discrete")
        if cfg.algo == "sac-discrete" and not discrete:
            raise UserError(f"{cfg.env} has continuous actions: use --algo sac")
        return SACAgent(
            observation_space,
            action_space,
            cfg.sac_config(),
            buffer_size=cfg.buffer_size,
            learning_starts=cfg.learning_starts,
            train_every=cfg.train_every,
            gradient_steps=cfg.gradient_steps,
            buffer_tail=cfg.buffer_tail,
            eval_deterministic=cfg.eval_deterministic,
            seed=cfg.seed,
            device=cfg.device,
            acting=acting,
        )
    if cfg.algo == "ssoc":
        from ssoc.agents.ssoc import SSOCAgent

        return SSOCAgent(observation_space, action_space, cfg, acting=acting)
    if cfg.algo == "soc":
        from ssoc.agents.soc import SOCAgent

        return SOCAgent(observation_space, action_space, cfg, acting=acting)
    if cfg.algo == "sac-her":
        from ssoc.agents.her import HERAgent

        return HERAgent(observation_space, action_space, cfg, acting=acting)
    from ssoc.config import ALGOS  # the names; config.py's rule refuses any other before this point

    raise UserError(f"unknown algorithm {cfg.algo!r}; known: {', '.join(ALGOS)}")
