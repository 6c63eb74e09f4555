"""The survival suite: standard tasks that no ssoc preset was tuned on, in the paper's reward class.

Each id wraps a Gymnasium task in :class:`ssoc.wrappers.SurvivalReward` (0 per step, -1 on the step that
terminates the episode, 0 on a truncation), with the task's own time limit:

- ``ssoc/SurvivalHopper-v0``: ``Hopper-v5``, -1 when the hopper falls (its "healthy" test), limit 1000;
- ``ssoc/SurvivalWalker2d-v0``: ``Walker2d-v5``, the same, limit 1000;
- ``ssoc/SurvivalCartPole-v0``: ``CartPole-v1``, -1 when the pole falls or the cart leaves the track, limit 500.

The MuJoCo tasks need the extra ``mujoco`` (``gymnasium[mujoco]``); making them without it raises
:class:`ssoc.envs.external.MissingExtraError` with the install command. ``base_kwargs`` reach the task's own
``gym.make`` (e.g. ``env_kwargs={"base_kwargs": {"reset_noise_scale": 0.01}}``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import register, registry

from ssoc.envs.external import MissingExtraError

MUJOCO_INSTALL = 'pip install -e ".[mujoco]" (or `make venv`, which installs it)'

# id -> (the task it wraps, its time limit)
SURVIVAL_IDS: dict[str, tuple[str, int]] = {
    "ssoc/SurvivalHopper-v0": ("Hopper-v5", 1000),
    "ssoc/SurvivalWalker2d-v0": ("Walker2d-v5", 1000),
    "ssoc/SurvivalCartPole-v0": ("CartPole-v1", 500),
}


def make_survival(base: str, base_kwargs: dict[str, Any] | None = None, render_mode: str | None = None) -> gym.Env:
    """``SurvivalReward(gym.make(base))``: the entry point of the suite's ids."""
    from ssoc.wrappers import SurvivalReward

    try:
        env = gym.make(base, render_mode=render_mode, **(base_kwargs or {}))
    except (gym.error.DependencyNotInstalled, ImportError) as e:
        raise MissingExtraError(f"{base} needs MuJoCo, which is not installed: {MUJOCO_INSTALL}") from e
    return SurvivalReward(env)


for _id, (_base, _limit) in SURVIVAL_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point="ssoc.envs.survival:make_survival", max_episode_steps=_limit,
                 kwargs={"base": _base})  # fmt: skip

__all__ = ["MUJOCO_INSTALL", "SURVIVAL_IDS", "make_survival"]
