"""Evaluation: the trainer's fixed test episodes (seeds ``EVAL_SEED_OFFSET + ep``), the same for every run and
every arm, goals in turn on goal tasks, start headings jittered on the corridor family; never the training run's
random streams."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ssoc.agents.base import Agent
from ssoc.config import EVAL_SEED_OFFSET, RunConfig, heldout_env_kwargs
from ssoc.envs.factory import make_env
from ssoc.errors import NonFiniteError


def finite_action(action: Any) -> bool:
    """False for an action holding a NaN or inf (an int, a float or an array)."""
    if isinstance(action, int | np.integer):
        return True
    a = np.asarray(action)
    return not np.issubdtype(a.dtype, np.inexact) or bool(np.isfinite(a).all())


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
