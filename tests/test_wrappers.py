"""Tests for ssoc.envs.wrappers: FrameStack, GrayScale, Crop."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.wrappers import FrameStackObservation

from ssoc.envs.wrappers import Crop, FrameStack, GrayScale, rgb_to_gray

H, W = 4, 5


class PatternEnv(gym.Env):
    """Deterministic images encoding (episode, t); episodes of ``length`` steps.

    ``mode``: "rgb" -> Box (H, W, 3); "gray2d" -> Box (H, W); "dict" -> Dict(image (H, W, 3), instruction).
    """

    def __init__(self, mode: str = "rgb", length: int = 6) -> None:
        self.mode, self.length = mode, length
        shape = (H, W) if mode == "gray2d" else (H, W, 3)
        image = spaces.Box(0, 255, shape, np.uint8)
        if mode == "dict":
            self.observation_space = spaces.Dict(
                {"image": image, "instruction": spaces.Box(0.0, 1.0, (3,), np.float32)}
            )
        else:
            self.observation_space = image
        self.action_space = spaces.Discrete(2)
        self.episode, self.t = -1, 0

    def image(self) -> np.ndarray:
        shape = self.observation_space["image"].shape if self.mode == "dict" else self.observation_space.shape
        rng = np.random.default_rng(1000 * self.episode + self.t)
        img = rng.integers(0, 256, size=shape, dtype=np.uint8)
        img.flat[0], img.flat[1] = self.episode, self.t  # exact (episode, t) tag
        return img

    def obs(self) -> Any:
        if self.mode == "dict":
            instr = np.zeros(3, np.float32)
            instr[self.episode % 3] = 1.0
            return {"image": self.image(), "instruction": instr}
        return self.image()

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.episode += 1
        self.t = 0
        return self.obs(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self.t += 1
        return self.obs(), 0.0, self.t >= self.length, False, {}


def _tags(stack: np.ndarray) -> list[tuple[int, int]]:
    """(episode, t) tags of every frame of a (k, H, W, C) stack."""
    flat = stack.reshape(stack.shape[0], -1)
    return [(int(f[0]), int(f[1])) for f in flat]


# ------------------------------------------------------------------------------------------- FrameStack


def test_framestack_space_and_reset_padding() -> None:
    env = FrameStack(PatternEnv("rgb"), k=4)
    assert env.observation_space == spaces.Box(0, 255, (4, H, W, 3), np.uint8)
    obs, _ = env.reset()
    assert obs.shape == (4, H, W, 3) and obs.dtype == np.uint8 and obs.flags.c_contiguous
    assert env.observation_space.contains(obs)
    first = env.unwrapped.image()
    for frame in obs:
        np.testing.assert_array_equal(frame, first)


def test_framestack_state_round_trip_continues_the_same_observations() -> None:
    """get_state/set_state (the termination oracle's snapshots): a stack put back continues as the original."""
    env = FrameStack(PatternEnv("rgb", length=20), k=3)
    env.reset(seed=0)
    for _ in range(4):
        env.step(env.action_space.sample())
    saved = env.get_state()
    a = [env.step(0)[0] for _ in range(3)]
    env.set_state(saved)
    env.unwrapped.t -= 3  # the simulator's own state: PatternEnv's frames follow its step count
    b = [env.step(0)[0] for _ in range(3)]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="frame stack of shape"):
        FrameStack(PatternEnv("rgb"), k=2).set_state(saved)


def test_framestack_matches_gymnasium_reset_padding() -> None:
    ours = FrameStack(PatternEnv("rgb", length=5), k=3)
    ref = FrameStackObservation(PatternEnv("rgb", length=5), 3, padding_type="reset")
    for _ in range(3):
        a, _ = ours.reset()
        b, _ = ref.reset()
        np.testing.assert_array_equal(a, b)
        done = False
        while not done:
            a, _, term, trunc, _ = ours.step(0)
            b, *_ = ref.step(0)
            np.testing.assert_array_equal(a, np.asarray(b))
            done = term or trunc


def test_framestack_window_order_and_episode_isolation() -> None:
    k = 4
    env = FrameStack(PatternEnv("rgb", length=6), k=k)
    for ep in range(2):
        obs, _ = env.reset()
        assert _tags(obs) == [(ep, 0)] * k
        for t in range(1, 7):
            obs, *_ = env.step(0)
            assert _tags(obs) == [(ep, max(0, s)) for s in range(t - k + 1, t + 1)]


def test_framestack_returns_independent_arrays() -> None:
    env = FrameStack(PatternEnv("rgb"), k=3)
    first, _ = env.reset()
    keep = first.copy()
    second, *_ = env.step(0)
    np.testing.assert_array_equal(first, keep)  # not changed by the next step
    second[:] = 0
    third, *_ = env.step(0)
    assert _tags(third) == [(0, 0), (0, 1), (0, 2)]  # not changed by writing into a returned array


def test_framestack_2d_image_gets_channel_axis() -> None:
    env = FrameStack(PatternEnv("gray2d"), k=2)
    assert env.observation_space.shape == (2, H, W, 1)
    obs, _ = env.reset()
    obs, *_ = env.step(0)
    assert obs.shape == (2, H, W, 1)
    assert _tags(obs) == [(0, 0), (0, 1)]
    np.testing.assert_array_equal(obs[1, :, :, 0], env.unwrapped.image())


def test_framestack_dict_stacks_only_image() -> None:
    base = PatternEnv("dict")
    env = FrameStack(base, k=3)
    space = env.observation_space
    assert isinstance(space, spaces.Dict) and list(space.spaces) == ["image", "instruction"]
    assert space["image"].shape == (3, H, W, 3)
    assert space["instruction"] == base.observation_space["instruction"]
    obs, _ = env.reset()
    obs, *_ = env.step(0)
    assert set(obs) == {"image", "instruction"}
    assert _tags(obs["image"]) == [(0, 0), (0, 0), (0, 1)]
    np.testing.assert_array_equal(obs["instruction"], base.obs()["instruction"])
    assert space.contains(obs)


def test_framestack_k1_and_bad_arguments() -> None:
    env = FrameStack(PatternEnv("rgb"), k=1)
    obs, _ = env.reset()
    obs, *_ = env.step(0)
    assert obs.shape == (1, H, W, 3) and _tags(obs) == [(0, 1)]
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError):
            FrameStack(PatternEnv("rgb"), k=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="no key"):
        FrameStack(PatternEnv("dict"), k=2, key="pixels")


def test_wrappers_reject_non_image_spaces() -> None:
    class VecEnv(PatternEnv):
        def __init__(self) -> None:
            super().__init__()
            self.observation_space = spaces.Box(-1, 1, (3,), np.float32)

    with pytest.raises(ValueError, match="Box image"):
        FrameStack(VecEnv(), k=2)
    with pytest.raises(ValueError, match="RGB"):
        GrayScale(PatternEnv("gray2d"))


# -------------------------------------------------------------------------------------------- GrayScale


def test_rgb_to_gray_values() -> None:
    pixels = np.array([[[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255], [0, 0, 0]]], np.uint8)
    # cv2.cvtColor(pixels, cv2.COLOR_RGB2GRAY) gives these values
    assert rgb_to_gray(pixels)[..., 0].tolist() == [[76, 150, 29, 255, 0]]
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, size=(16, 16, 3), dtype=np.uint8)
    exact = img.astype(np.float64) @ np.array([0.299, 0.587, 0.114])
    gray = rgb_to_gray(img)
    assert gray.shape == (16, 16, 1) and gray.dtype == np.uint8
    # 15-bit fixed-point weights (9798, 19235, 3735) / 2**15 round to within ~0.01 of the float result
    assert np.abs(gray[..., 0].astype(np.float64) - exact).max() <= 0.51


def test_rgb_to_gray_matches_opencv() -> None:
    cv2 = pytest.importorskip("cv2")
    img = np.random.default_rng(1).integers(0, 256, size=(256, 256, 3), dtype=np.uint8)
    np.testing.assert_array_equal(rgb_to_gray(img)[..., 0], cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))


def test_grayscale_wrapper_box_and_dict() -> None:
    env = GrayScale(PatternEnv("rgb"))
    assert env.observation_space == spaces.Box(0, 255, (H, W, 1), np.uint8)
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs, rgb_to_gray(env.unwrapped.image()))

    denv = GrayScale(PatternEnv("dict"))
    assert denv.observation_space["image"].shape == (H, W, 1)
    obs, _ = denv.reset()
    assert obs["image"].shape == (H, W, 1) and obs["instruction"].shape == (3,)


# ------------------------------------------------------------------------------------------------- Crop


def test_crop_values_and_composition() -> None:
    env = Crop(PatternEnv("rgb"), rows=(1, 3), cols=(None, -1))
    assert env.observation_space.shape == (2, W - 1, 3)
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs, env.unwrapped.image()[1:3, :-1])
    assert obs.flags.c_contiguous

    stacked = FrameStack(GrayScale(Crop(PatternEnv("dict"), rows=(1, None))), k=4)
    assert stacked.observation_space["image"].shape == (4, H - 1, W, 1)
    obs, _ = stacked.reset()
    assert stacked.observation_space.contains(obs)
    with pytest.raises(ValueError, match="empty"):
        Crop(PatternEnv("rgb"), rows=(3, 3))


@pytest.mark.parametrize("env_id", ["ssoc/SurvivalCartPole-v0", "ssoc/SurvivalHopper-v0", "ssoc/SurvivalWalker2d-v0"])
def test_the_survival_suite_has_the_papers_reward_and_the_tasks_time_limit(env_id):
    """0 on every step, -1 on the fall that ends a random episode; the wrapped task's own limit and reward kept."""
    from ssoc.envs.survival import SURVIVAL_IDS

    base, limit = SURVIVAL_IDS[env_id]
    if base != "CartPole-v1":
        pytest.importorskip("mujoco")
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == limit
    env.reset(seed=0)
    env.action_space.seed(0)
    rewards, env_rewards = [], []
    while True:
        _, r, terminated, truncated, info = env.step(env.action_space.sample())
        rewards.append(r)
        env_rewards.append(info["env_reward"])
        if terminated or truncated:
            break
    assert terminated and not truncated  # random actions fall long before the limit
    assert rewards[:-1] == [0.0] * (len(rewards) - 1) and rewards[-1] == -1.0
    assert any(x != 0.0 for x in env_rewards)  # the task's reward travels in info
    env.close()


def test_a_survival_task_without_its_extra_names_the_install(monkeypatch):
    from ssoc.envs import survival
    from ssoc.envs.external import MissingExtraError

    def missing(*args, **kwargs):  # noqa: ANN002, ANN003
        raise gym.error.DependencyNotInstalled("mujoco is not installed")

    monkeypatch.setattr(survival.gym, "make", missing)
    with pytest.raises(MissingExtraError, match=r"Hopper-v5 needs MuJoCo.*\[mujoco\]"):
        survival.make_survival("Hopper-v5")
