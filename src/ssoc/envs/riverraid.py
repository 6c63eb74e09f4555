"""Atari River Raid as the paper uses it (``ssoc/RiverRaid-v0``): survive as long as possible.

Needs the optional extra ``atari`` (``pip install -e ".[atari]"``: ``ale-py``, whose wheel ships the River Raid
ROM, and ``opencv-python-headless`` for the resize). This module never imports torch or the agents.

What differs from ``ALE/Riverraid-v5`` (see ``docs/envs.md``):

- **Actions**: ``Discrete(6)``, the six actions that never change the plane's speed: NOOP, FIRE, RIGHT, LEFT,
  RIGHTFIRE, LEFTFIRE (ALE indices ``[0, 1, 3, 4, 11, 12]``; any UP speeds the scroll up, any DOWN slows it).
- **Reward**: ``-1`` on the agent step in which the plane crashes (collision or empty fuel), and the episode ends
  there (``terminated``); ``0`` on every other step. The game's points are not part of the reward; they are kept
  in ``info["score"]`` (episode total) and ``info["game_reward"]`` (this step), with ``info["lives"]``.
- **Crash signal**: RAM byte 70. It counts down 127 -> 48 during the opening scroll, stays 48 while the game waits
  for the first non-NOOP input, is 0 in flight and turns non-zero on the very frame of a crash (the lives counter
  only drops ~44 agent steps later, when the next plane launches). A crash is a 0 -> non-zero change of that
  byte after flight has started, checked after every emulator frame.
- **Start of an episode**: ``reset`` presses FIRE through the ~80-frame opening scroll until the plane flies
  (RAM byte 70 == 0), so the first observation already shows the plane in flight. Without this, NOOP would stall
  the game forever, and a policy that never starts would collect the best possible return (0) without ever
  flying. Then ``noop_max`` > 0 adds a uniform 0..noop_max NOOP agent steps in flight (no-op starts).
- **Preprocessing** (Mnih et al. 2015, as Gymnasium's ``AtariPreprocessing``): frame skip 4 (the action is
  repeated on 4 emulator frames), the max over the last two frames' ALE grayscale screens (Atari sprites
  flicker), resized from 210x160 to 84x84 with ``cv2.INTER_AREA``. Observation: ``(84, 84, 1)`` ``uint8``.
  Frame stacking (K = 4) is *not* done here: ``ssoc.envs.make_env(id, frame_stack=4)`` adds
  :class:`ssoc.envs.wrappers.FrameStack`. On a crash the frame loop stops at the crash frame (as
  ``AtariPreprocessing`` stops at a terminal frame).
- **Stochasticity**: sticky actions with ``repeat_action_probability=0.25`` (Machado et al. 2018, the ALE v5
  default) and no no-op starts by default. River Raid itself is deterministic (one fixed river, and ``reset``
  always reaches the same first flight frame), so without sticky actions an open-loop action sequence could
  score arbitrarily well; sticky actions are the ALE's recommended way to prevent that, and they replace no-op
  starts in that protocol. ``repeat_action_probability=0.0, noop_max=30`` gives the Mnih et al. protocol.
- **RAM observations** (``observation="ram"``, id ``ssoc/RiverRaidRAM-v0``): the console's 128 bytes of RAM after
  the agent step, scaled to [0, 1] (``Box(0, 1, (128,), float32)``), for an MLP; no screen is read or resized on
  the step path. Actions, reward, crash signal, start and stochasticity are those of the image version.
- **Time limit**: the id is registered with ``max_episode_steps=27_000`` (108 000 frames, the v5 cap).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ssoc.envs.external import ATARI_INSTALL, MissingExtraError

__all__ = ["ACTION_NAMES", "ALE_ACTIONS", "CRASH_RAM_INDEX", "OBSERVATIONS", "RiverRaidEnv"]

ALE_ACTIONS: tuple[int, ...] = (0, 1, 3, 4, 11, 12)
ACTION_NAMES: tuple[str, ...] = ("NOOP", "FIRE", "RIGHT", "LEFT", "RIGHTFIRE", "LEFTFIRE")
CRASH_RAM_INDEX = 70
OBSERVATIONS = ("image", "ram")
_FIRE = 1
_START_FRAMES = 2000  # the opening scroll takes ~80 frames; this is only a guard against a broken ROM


def _import_ale() -> Any:
    try:
        import ale_py
    except ImportError as e:
        raise MissingExtraError(f"ssoc/RiverRaid-v0 needs the atari extra (ale-py): {ATARI_INSTALL}") from e
    return ale_py


def _import_cv2() -> Any:
    try:
        import cv2
    except ImportError as e:
        raise MissingExtraError(
            f"ssoc/RiverRaid-v0 needs the atari extra (opencv-python-headless): {ATARI_INSTALL}"
        ) from e
    return cv2


def _discrete_action(action: Any, n: int) -> int:
    """``action`` as an index into ``Discrete(n)``; ValueError for anything else (NaN, inf, 2.5, out of range),
    where ``int()`` would fail obscurely or truncate."""
    try:
        v = np.asarray(action).reshape(-1)
        a = float(v[0]) if v.size == 1 and v.dtype != object else math.nan
    except (TypeError, ValueError):
        a = math.nan
    if not (math.isfinite(a) and a.is_integer() and 0 <= a < n):
        raise ValueError(f"action must be an integer in [0, {n}) (Discrete({n})), got {action!r}")
    return int(a)


class RiverRaidEnv(gym.Env):
    """River Raid with a crash-only reward: ``-1`` and ``terminated`` on the first crash, ``0`` otherwise.

    Args:
        render_mode: ``None`` or ``"rgb_array"`` (the full 210x160 RGB screen).
        frame_skip: emulator frames per agent step (4).
        screen_size: side of the square observation (84).
        repeat_action_probability: ALE sticky-action probability, applied per emulator frame (0.25).
        noop_max: at most this many NOOP agent steps after the plane starts flying (0: none).
        observation: ``"image"`` (84x84 gray screens) or ``"ram"`` (the 128 RAM bytes / 255).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(
        self,
        render_mode: str | None = None,
        frame_skip: int = 4,
        screen_size: int = 84,
        repeat_action_probability: float = 0.25,
        noop_max: int = 0,
        observation: str = "image",
    ) -> None:
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        self.observation = observation
        self._ram_obs = observation == "ram"
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if frame_skip < 1:
            raise ValueError(f"frame_skip must be >= 1, got {frame_skip}")
        if noop_max < 0:
            raise ValueError(f"noop_max must be >= 0, got {noop_max}")
        ale_py = _import_ale()
        self._cv2 = _import_cv2()
        self.render_mode = render_mode
        self.frame_skip = int(frame_skip)
        self.screen_size = int(screen_size)
        self.repeat_action_probability = float(repeat_action_probability)
        self.noop_max = int(noop_max)

        self._rom = ale_py.roms.get_rom_path("riverraid")
        self.ale = ale_py.ALEInterface()
        self.ale.setLoggerMode(ale_py.LoggerMode.Error)
        self.ale.setFloat("repeat_action_probability", self.repeat_action_probability)
        self._ale_seed: int | None = None
        self._load(seed=0)
        legal = list(self.ale.getLegalActionSet())
        self._actions = [legal[i] for i in ALE_ACTIONS]
        self._fire = legal[_FIRE]
        self._noop = legal[0]

        self.action_space = spaces.Discrete(len(ALE_ACTIONS))
        if self._ram_obs:
            self.observation_space = spaces.Box(0.0, 1.0, shape=(int(self.ale.getRAMSize()),), dtype=np.float32)
        else:
            self.observation_space = spaces.Box(0, 255, shape=(self.screen_size, self.screen_size, 1), dtype=np.uint8)
        h, w = self.ale.getScreenDims()
        self._frames = np.zeros((2, h, w), dtype=np.uint8)  # the last two emulator frames (ring)
        self._last = 0  # index of the newest frame in the ring
        self._ram = np.zeros(self.ale.getRAMSize(), dtype=np.uint8)
        self._score = 0.0
        self._flying = False
        self._crashed = False
        self._done = True
        self._prev_byte = 0
        self._steps = 0

    # ------------------------------------------------------------------ emulator helpers
    def _load(self, seed: int) -> None:
        """(Re)seed ALE's RNG (sticky actions) and load the ROM; ALE reads the seed at ROM load."""
        self.ale.setInt("random_seed", int(seed))
        self.ale.loadROM(self._rom)
        self._ale_seed = int(seed)

    def _crash_byte(self) -> int:
        self.ale.getRAM(self._ram)
        return int(self._ram[CRASH_RAM_INDEX])

    def _act(self, action: Any) -> tuple[float, bool]:
        """One emulator frame: (game reward, crashed on this frame)."""
        r = float(self.ale.act(action))
        if not self._ram_obs:
            self._last ^= 1
            self.ale.getScreenGrayscale(self._frames[self._last])
        b = self._crash_byte()
        crashed = False
        if b == 0:
            self._flying = True
        elif self._flying and self._prev_byte == 0:
            crashed = True
        self._prev_byte = b
        return r, crashed

    def _observation(self) -> np.ndarray:
        if self._ram_obs:
            return self._ram.astype(np.float32) / 255.0  # _ram holds the RAM read after the last frame
        pooled = np.maximum(self._frames[0], self._frames[1])
        small = self._cv2.resize(pooled, (self.screen_size, self.screen_size), interpolation=self._cv2.INTER_AREA)
        return small[:, :, None]

    def _info(self, game_reward: float = 0.0) -> dict[str, Any]:
        return {
            "score": self._score,
            "game_reward": game_reward,
            "lives": int(self.ale.lives()),
            "crash": self._crashed,
            "episode_frame_number": int(self.ale.getEpisodeFrameNumber()),
        }

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is not None:
            # Derive ALE's seed from the Gymnasium seed (as ale_py's AtariEnv does) so both RNGs follow it.
            ale_seed = int(np.random.SeedSequence(seed).generate_state(1)[0] & 0x7FFFFFFF)
            self._load(ale_seed)
        while True:
            self.ale.reset_game()
            self._score = 0.0
            self._flying = False
            self._crashed = False
            self._steps = 0
            self._prev_byte = self._crash_byte()
            self.ale.getScreenGrayscale(self._frames[self._last])
            self._frames[self._last ^ 1] = self._frames[self._last]
            for _ in range(_START_FRAMES):
                r, _ = self._act(self._fire)
                self._score += r
                if self._flying:
                    break
            else:  # pragma: no cover
                raise RuntimeError("River Raid: the plane did not start flying after the opening scroll")
            noops = int(self.np_random.integers(0, self.noop_max + 1)) if self.noop_max > 0 else 0
            crashed = False
            for _ in range(noops * self.frame_skip):
                r, crashed = self._act(self._noop)
                self._score += r
                if crashed:
                    break
            if not crashed:  # a crash during the no-op start (never seen) just starts over
                break
        self._done = False
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._done:
            raise RuntimeError("River Raid: step() after the episode ended; call reset()")
        a = _discrete_action(action, len(self._actions))
        ale_action = self._actions[a]
        game_reward = 0.0
        crashed = False
        for _ in range(self.frame_skip):
            r, crashed = self._act(ale_action)
            game_reward += r
            if crashed or self.ale.game_over():
                break
        self._score += game_reward
        self._steps += 1
        self._crashed = crashed
        # game_over without a crash flag cannot happen in flight; keep it terminal for safety.
        terminated = crashed or self.ale.game_over()
        self._done = terminated
        reward = -1.0 if crashed else 0.0
        return self._observation(), reward, bool(terminated), False, self._info(game_reward)

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            return self.ale.getScreenRGB()
        return None

    def close(self) -> None:
        pass
