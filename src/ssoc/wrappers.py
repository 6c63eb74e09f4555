"""Gymnasium wrappers for using ssoc's agents on your own environments (docs/own-env.md).

:class:`SurvivalReward` turns any task into the paper's reward class ("prolong the episode"): 0 per step, -1 when
the episode terminates, 0 when it is truncated. The image wrappers the corridor and Duckietown use are here too.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym

from ssoc.envs.wrappers import Crop, FrameStack, GrayScale

__all__ = ["Crop", "FrameStack", "GrayScale", "SurvivalReward"]


class SurvivalReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The paper's reward: ``0`` on every step, ``failure_reward`` (-1) on the step that terminates the episode,
    ``0`` on a truncation (a time limit is not a failure). A termination with ``info["success"]`` true (a goal
    reached: the corridor's maze end) is not a failure either and also gives 0, as SSOC's termination functions read
    it. The wrapped env's own reward is kept in ``info["env_reward"]``.

    Example: ``SurvivalReward(gym.make("Hopper-v5"))``: the hopper gets -1 when it falls, 0 otherwise.
    """

    def __init__(self, env: gym.Env, failure_reward: float = -1.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, failure_reward=failure_reward)
        gym.Wrapper.__init__(self, env)
        self.failure_reward = float(failure_reward)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = {**info, "env_reward": float(reward)}
        failed = bool(terminated) and not info.get("success", False)
        return obs, self.failure_reward if failed else 0.0, terminated, truncated, info
