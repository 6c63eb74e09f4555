"""Shared test fixtures: a tiny failure-prone environment that trains in seconds."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from ssoc.config import RunConfig


class Drift1D(gym.Env):
    """x moves by 0.2*a plus a drift whose sign flips every 10 steps; |x| > 1 ends the episode with -1.

    The episode is truncated after ``horizon`` steps. Observation: (x, drift sign)."""

    metadata = {"render_modes": []}

    def __init__(self, horizon: int = 40) -> None:
        self.observation_space = gym.spaces.Box(-2.0, 2.0, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.horizon = horizon

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.sign], dtype=np.float32)

    def reset(self, *, seed=None, options=None):  # noqa: ANN001
        super().reset(seed=seed)
        self.x, self.t = 0.0, 0
        self.sign = float(self.np_random.choice([-1.0, 1.0]))
        return self._obs(), {}

    def step(self, action):  # noqa: ANN001
        self.t += 1
        if self.t % 10 == 0:
            self.sign = -self.sign
        self.x += 0.2 * float(np.clip(action[0], -1, 1)) + 0.12 * self.sign
        crashed = abs(self.x) > 1.0
        return self._obs(), (-1.0 if crashed else 0.0), crashed, self.t >= self.horizon and not crashed, {}


if "ssoc-test/Drift1D-v0" not in gym.registry:
    gym.register("ssoc-test/Drift1D-v0", entry_point=Drift1D)


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)
    yield


def tiny_config(**overrides) -> RunConfig:
    """Small networks and budgets on Drift1D (vector observations, MLP encoder)."""
    base = dict(
        env="ssoc-test/Drift1D-v0",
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
