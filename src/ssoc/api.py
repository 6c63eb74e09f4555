"""The Python API: :func:`train` a run and :func:`load` a trained agent, with the CLI's config rules, errors and
artifacts (docs/own-env.md). Conventions follow Stable-Baselines3 where they fit: ``predict`` returns
``(action, state)`` with ``state`` None (no recurrent state)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np


def train(
    env: str,
    algo: str = "ssoc",
    steps: int | None = None,
    out: str | Path | None = None,
    *,
    preset: str | None = None,
    seed: int = 0,
    progress: bool = True,
    **fields: Any,
) -> Path:
    """Train ``algo`` on the Gymnasium id ``env`` (an ``ssoc/`` id, any registered id, or ``"module:EnvId"``) and
    return the run directory, which holds what ``ssoc train`` writes: config.json (seed, versions, commit),
    checkpoint.pt, CSV and TensorBoard logs, summary.json with the final evaluation.

    ``preset`` (default: the env's own, if it has one; else the library's defaults) gives the settings, ``steps``
    and any config field (``**fields``, e.g. ``max_options=2, alpha_min=0.1``; `ssoc presets --fields` lists them)
    override it. ``out`` defaults to ``runs/<env>-<algo>-s<seed>``. Bad input raises :class:`ssoc.errors.UserError`
    (a :class:`ssoc.config.ConfigError` for a bad field) before anything is written.

    Example::

        import ssoc
        run = ssoc.train("CartPole-v1", algo="sac-discrete", steps=20_000)
    """
    from ssoc.presets import DEFAULT_PRESET_FOR_ENV, build_config
    from ssoc.trainer import Trainer

    preset = preset if preset is not None else DEFAULT_PRESET_FOR_ENV.get(env)
    overrides = {**fields, "env": env, "algo": algo, "seed": seed}
    if steps is not None:
        overrides["steps"] = steps
    cfg = build_config(preset, overrides)
    if out is None:
        out = Path("runs") / f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', env)}-{algo}-s{seed}"
    trainer = Trainer(cfg, out, progress=progress)
    try:
        trainer.train()
    finally:
        trainer.close()
    return Path(out)


class Policy:
    """A trained agent for acting (:func:`load`). ``predict(obs)`` returns ``(action, None)``; call ``reset()`` (or
    pass ``episode_start=True``) at the start of each episode: SSOC's options and ``t_min`` follow the episode.
    ``last_option`` is the option that chose the last action (SSOC and SOC; None for SAC)."""

    def __init__(self, path: str | Path, device: str | None = None) -> None:
        self.path, self.device = Path(path), device
        self._agents: dict[bool | None, Any] = {}
        self.config, agent, self.env_spaces = self._load(None)
        self._agents[None] = agent
        self.last_option: int | None = None

    def _load(self, deterministic: bool | None) -> tuple[Any, Any, tuple]:
        from ssoc.rundir import load_agent

        cfg, agent, env = load_agent(self.path, self.device, eval_deterministic=deterministic, acting=True)
        spaces = (env.observation_space, env.action_space)
        env.close()
        agent.begin_episode(training=False)
        return cfg, agent, spaces

    @property
    def observation_space(self) -> Any:
        return self.env_spaces[0]

    @property
    def action_space(self) -> Any:
        return self.env_spaces[1]

    def _agent(self, deterministic: bool | None) -> Any:
        key = None if deterministic is None or deterministic == self.config.eval_deterministic else deterministic
        if key not in self._agents:
            self._agents[key] = self._load(key)[1]
        return self._agents[key]

    def reset(self) -> None:
        """Start a new episode."""
        for agent in self._agents.values():
            agent.begin_episode(training=False)
        self.last_option = None

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool | None = True
    ) -> tuple[np.ndarray | int, None]:
        """The action for one observation: the policy mean with ``deterministic=True`` (SB3's convention), a sample
        with False, the run's own rule (``eval_deterministic``) with None. ``state`` is ignored (no recurrent
        state); a true ``episode_start`` resets the episode first."""
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        agent = self._agent(deterministic)
        action = agent.act(observation, explore=False)
        option = agent.act_info().get("option")
        self.last_option = None if option is None else int(option)
        return action, None

    def close(self) -> None:
        for agent in self._agents.values():
            close = getattr(agent, "close", None)
            if close is not None:
                close()


def load(path: str | Path, device: str | None = None) -> Policy:
    """A trained agent from a run directory or a weights file (`ssoc export`), ready to ``predict``; it holds the
    networks acting reads and nothing else (no replay buffers, no optimizers: it does not train on). Loading is as
    safe as the CLI's: weights only (``torch.load(weights_only=True)``, no code from the file runs), and a missing
    or foreign path raises a one-line :class:`ssoc.errors.UserError`.

    Example::

        policy = ssoc.load("runs/demo")
        action, _ = policy.predict(obs)
    """
    from ssoc.errors import UserError

    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: no such run directory or weights file")
    return Policy(p, device)
