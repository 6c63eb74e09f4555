"""``ssoc/Drift-v0``: a tiny vector environment with the paper's reward structure, for quick checks of option
learners (it trains in seconds, so the test suite and users can run SSOC end to end without rendering).

The state is ``x`` on a line. Each step ``x += 0.2 * a + 0.12 * sign``, where ``sign`` is a drift direction that
flips every 10 steps; leaving ``|x| <= 1`` ends the episode with reward -1 (the failure), every other step gives
0, and the episode is truncated after ``horizon`` steps. Observation: ``(x, sign)``. A policy must push against
the drift, whose direction changes: a natural place for two options.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


class DriftEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, horizon: int = 40) -> None:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.observation_space = gym.spaces.Box(-2.0, 2.0, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.horizon = horizon
        self.x, self.t, self.sign = 0.0, 0, 1.0

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.sign], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.x, self.t = 0.0, 0
        self.sign = float(self.np_random.choice([-1.0, 1.0]))
        return self._obs(), {}

    def get_state(self) -> dict[str, Any]:
        """The simulator state (for :mod:`ssoc.oracle`): ``x``, the step count and the drift direction."""
        return {"x": self.x, "t": self.t, "sign": self.sign}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`; the next :meth:`step` continues from it exactly."""
        self.x, self.t, self.sign = float(state["x"]), int(state["t"]), float(state["sign"])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.t += 1
        if self.t % 10 == 0:
            self.sign = -self.sign
        self.x += 0.2 * float(np.clip(np.asarray(action).reshape(-1)[0], -1, 1)) + 0.12 * self.sign
        crashed = abs(self.x) > 1.0
        truncated = self.t >= self.horizon and not crashed
        return self._obs(), (-1.0 if crashed else 0.0), crashed, truncated, {"success": False}
