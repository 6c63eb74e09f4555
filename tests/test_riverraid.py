"""ssoc/RiverRaid-v0: action set, crash-only reward at the exact crash step, preprocessing, seeding."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest

ale_py = pytest.importorskip("ale_py")
cv2 = pytest.importorskip("cv2")

from ssoc.envs.external import MissingExtraError  # noqa: E402
from ssoc.envs.factory import make_env  # noqa: E402
from ssoc.envs.riverraid import ACTION_NAMES, ALE_ACTIONS, CRASH_RAM_INDEX, RiverRaidEnv  # noqa: E402


@pytest.fixture(scope="module")
def env():
    e = RiverRaidEnv()
    yield e
    e.close()


def _crash_byte(env: RiverRaidEnv) -> int:
    return int(env.ale.getRAM()[CRASH_RAM_INDEX])


def test_spaces_and_action_mapping(env):
    assert env.action_space == gym.spaces.Discrete(6)
    assert env.observation_space == gym.spaces.Box(0, 255, (84, 84, 1), np.uint8)
    assert ALE_ACTIONS == (0, 1, 3, 4, 11, 12)
    assert (
        tuple(a.name for a in env._actions)
        == ACTION_NAMES
        == (
            "NOOP",
            "FIRE",
            "RIGHT",
            "LEFT",
            "RIGHTFIRE",
            "LEFTFIRE",
        )
    )
    # none of them is an UP or DOWN action (those change the plane's speed)
    assert not any("UP" in n or "DOWN" in n for n in ACTION_NAMES)


def test_reset_starts_in_flight(env):
    obs, info = env.reset(seed=0)
    assert obs.shape == (84, 84, 1) and obs.dtype == np.uint8
    assert _crash_byte(env) == 0  # flying: the opening scroll is over
    assert info["lives"] == 4 and info["score"] == 0.0
    assert 70 <= info["episode_frame_number"] <= 100  # the ~80-frame opening scroll, FIRE held


def test_reward_is_minus_one_exactly_at_the_crash(env):
    """Random play: 0 while flying, -1 and terminated on the step whose frames flip RAM byte 70 to non-zero;
    the lives counter drops later (the game's own, delayed crash signal), confirming a real crash."""
    rng = np.random.default_rng(1)
    for seed in (1, 2):
        env.reset(seed=seed)
        rewards, score = [], 0.0
        for _ in range(3000):
            assert _crash_byte(env) == 0  # still flying before every step
            obs, r, terminated, truncated, info = env.step(int(rng.integers(6)))
            rewards.append(r)
            score += info["game_reward"]
            assert not truncated
            if terminated:
                break
        assert terminated and info["crash"]
        assert rewards[-1] == -1.0 and all(r == 0.0 for r in rewards[:-1])
        assert _crash_byte(env) != 0
        assert info["score"] == score and info["lives"] == 4
        # the game keeps running underneath: its lives counter drops ~44 agent steps after the crash
        frames = 0
        while env.ale.lives() == 4 and frames < 400:
            env.ale.act(env._noop)
            frames += 1
        assert env.ale.lives() == 3 and 150 <= frames <= 200
        with pytest.raises(RuntimeError):
            env.step(0)


def test_observation_is_pooled_resized_gray(env):
    env.reset(seed=3)
    obs, *_ = env.step(1)
    pooled = np.maximum(env._frames[0], env._frames[1])
    expect = cv2.resize(pooled, (84, 84), interpolation=cv2.INTER_AREA)[:, :, None]
    assert np.array_equal(obs, expect)
    # the newest frame is ALE's grayscale screen
    assert np.array_equal(env._frames[env._last], env.ale.getScreenGrayscale())


def _roll(env, seed, actions):
    """Observations from a reset with ``seed`` through ``actions``, stopping at the crash."""
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, *_ = env.step(int(a))
        out.append(obs)
        if term:
            break
    return np.stack(out)


def test_seeding_is_reproducible():
    actions = np.random.default_rng(0).integers(6, size=60)
    a, b = RiverRaidEnv(), RiverRaidEnv()
    try:
        assert np.array_equal(_roll(a, 7, actions), _roll(b, 7, actions))
        assert np.array_equal(_roll(a, 7, actions), _roll(a, 7, actions))
    finally:
        a.close()
        b.close()


def test_seeds_differ_through_sticky_actions_only():
    # A seed that was silently ignored would pass the test above. River Raid itself is deterministic, so the
    # seed can only act through ALE's sticky actions: two seeds differ with them and agree without them.
    actions = [(2, 3)[(t // 8) % 2] for t in range(80)]  # RIGHT / LEFT in blocks of 8 steps
    sticky, plain = RiverRaidEnv(), RiverRaidEnv(repeat_action_probability=0.0)
    try:  # array_equal is False for rolls of different lengths too
        assert not np.array_equal(_roll(sticky, 0, actions), _roll(sticky, 1, actions))
        assert np.array_equal(_roll(plain, 0, actions), _roll(plain, 1, actions))
    finally:
        sticky.close()
        plain.close()


def test_check_env_and_make_env():
    from gymnasium.utils.env_checker import check_env

    e = gym.make("ssoc/RiverRaid-v0", render_mode="rgb_array").unwrapped
    check_env(e, skip_render_check=False)
    e.reset(seed=0)
    assert e.render().shape == (210, 160, 3)
    e.close()
    stacked = make_env("ssoc/RiverRaid-v0", frame_stack=4)
    obs, _ = stacked.reset(seed=0)
    assert obs.shape == (4, 84, 84, 1) and stacked.action_space.n == 6
    assert stacked.spec.max_episode_steps == 27_000
    stacked.close()


def test_no_op_starts_and_sticky_actions_kwargs():
    e = RiverRaidEnv(repeat_action_probability=0.0, noop_max=30)
    frames = set()
    for seed in range(4):
        _, info = e.reset(seed=seed)
        frames.add(info["episode_frame_number"])
        assert _crash_byte(e) == 0
    assert len(frames) > 1  # different numbers of no-op steps
    e.close()


def test_missing_extra_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "ale_py", None)
    with pytest.raises(MissingExtraError, match=r'pip install -e "\.\[atari\]"'):
        RiverRaidEnv()


@pytest.mark.parametrize("bad", [np.nan, np.float32(np.inf), -np.inf, 2.5, 6, -1, "x", np.array([1, 2]), None])
def test_bad_actions_are_refused_and_the_episode_goes_on(env, bad):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be an integer in \[0, 6\)"):
        env.step(bad)
    for good in (np.int64(1), np.array(2), 3.0):  # integer-valued numbers of any type are fine
        env.step(good)


def test_ram_observation_is_the_consoles_ram_and_the_game_is_the_same():
    """ssoc/RiverRaidRAM-v0: the 128 RAM bytes / 255 after each step; with the same seed and actions the same
    episode as the image version (same crash step, same score), since only the observation differs."""
    ram = gym.make("ssoc/RiverRaidRAM-v0")
    img = gym.make("ssoc/RiverRaid-v0")
    assert ram.observation_space == gym.spaces.Box(0.0, 1.0, (128,), np.float32)
    assert ram.action_space == img.action_space == gym.spaces.Discrete(6)
    assert make_env("ssoc/RiverRaidRAM-v0", frame_stack=4).observation_space.shape == (128,)  # vectors: no stack
    obs, _ = ram.reset(seed=3)
    img.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (128,) and 0.0 <= obs.min() and obs.max() <= 1.0
    rng = np.random.default_rng(0)
    for _ in range(3000):
        a = int(rng.integers(6))
        obs, r, term, _, info = ram.step(a)
        _, r_img, term_img, _, info_img = img.step(a)
        assert np.array_equal(np.round(obs * 255).astype(np.uint8), ram.unwrapped.ale.getRAM())
        assert (r, term, info["score"]) == (r_img, term_img, info_img["score"])
        if term:
            break
    assert term and r == -1.0 and obs[CRASH_RAM_INDEX] > 0
    with pytest.raises(ValueError, match="observation"):
        RiverRaidEnv(observation="pixels")
    ram.close()
    img.close()
