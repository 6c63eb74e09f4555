"""The corridor Gymnasium environments: API conformance, determinism, errors, vector envs."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ssoc  # noqa: F401  (registers the ids)
from ssoc.envs import CORRIDOR_IDS
from ssoc.envs.corridor import VehicleParams, generate_layout
from ssoc.envs.corridor.env import CorridorEnv

IDS = list(CORRIDOR_IDS)
INFO_KEYS = {"position", "heading", "distance", "step", "goal_reached", "success", "collision"}


def _image(obs):
    return obs["image"] if isinstance(obs, dict) else obs


def _rollout(env, seed, n=60, resets=3):
    """Observations of a fixed action sequence over several episodes."""
    rng = np.random.default_rng(123)
    out = []
    obs, _ = env.reset(seed=seed)
    out.append(_image(obs).copy())
    k = 0
    while k < resets:
        obs, _, term, trunc, _ = env.step(rng.uniform(-0.6, 0.6, 1).astype(np.float32))
        out.append(_image(obs).copy())
        if term or trunc:
            obs, _ = env.reset()
            out.append(_image(obs).copy())
            k += 1
    return out


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_and_info(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    img = _image(obs)
    assert img.dtype == np.uint8 and img.shape == ((36, 64, 3) if "Color" in env_id else (36, 64, 1))
    assert INFO_KEYS <= set(info)
    if "Instruction" in env_id:
        assert obs["instruction"].shape == (3,) and obs["instruction"].sum() == 1
        assert obs["instruction"][info["instruction"]] == 1
    if "Arrows" in env_id:
        assert obs["goal"].shape == (2,) and obs["goal"][info["goal"]] == 1
    obs, r, term, trunc, info = env.step(np.zeros(1, np.float32))
    assert info["step"] == 1 and info["distance"] == pytest.approx(0.5)
    assert env.spec.max_episode_steps == 1000
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_bit_exact_across_resets_and_instances(env_id):
    a = gym.make(env_id)
    ra = _rollout(a, seed=7)
    rb_env = gym.make(env_id)
    rb = _rollout(rb_env, seed=7)
    assert len(ra) == len(rb)
    assert all(np.array_equal(x, y) for x, y in zip(ra, rb, strict=True))
    # after many other episodes, reseeding reproduces the first episode exactly
    _rollout(a, seed=99)
    again = _rollout(a, seed=7)
    assert all(np.array_equal(x, y) for x, y in zip(ra, again, strict=True))
    a.close()
    rb_env.close()


def test_start_is_random_between_both_ends():
    env = gym.make("ssoc/Corridor-v0")
    starts = {tuple(np.round(env.reset(seed=s)[1]["position"], 3)) for s in range(12)}
    assert len(starts) == 2
    env.close()


def test_straight_into_wall_collides_with_minus_one():
    env = gym.make("ssoc/Corridor-v0")
    env.reset(seed=0, options={"start": 0})
    total, n = 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(np.zeros(1, np.float32))
        total += r
        n += 1
        if term or trunc:
            break
    assert term and not trunc and info["collision"] and not info["success"] and total == -1.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, np.float32))
    env.close()


def test_time_limit_truncates():
    env = gym.make("ssoc/Corridor-v0", max_episode_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, term, trunc, _ = env.step(np.zeros(1, np.float32))
    assert trunc and not term
    env.close()


def test_actions_are_clipped_and_checked():
    env = CorridorEnv()
    env.reset(seed=0, options={"start": 0})
    env.step(np.array([5.0], np.float32))  # clipped to full lock
    h1 = env.pose[2]
    env.reset(seed=0, options={"start": 0})
    env.step(np.array([1.0], np.float32))
    assert env.pose[2] == h1
    for bad in (np.array([np.nan]), "left", np.zeros(0)):
        with pytest.raises(ValueError):
            env.step(bad)
    env.close()


def test_positive_action_turns_right():
    env = CorridorEnv()
    env.reset(seed=0, options={"start": 0})
    h0 = env.pose[2]
    env.step(np.array([0.5], np.float32))
    assert env.pose[2] < h0
    env.close()


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(render_mode="human"),
        dict(image_size=(4, 4)),
        dict(image_size="big"),
        dict(fov_deg=300),
        dict(start=9),
        dict(start="left"),
        dict(layout="no-such-layout"),
        dict(layout_seeds=[1, 2]),
        dict(layout="random", layout_kwargs={"width": 3}),
        dict(vehicle="fast"),  # a VehicleParams or a dict of its fields (JSON env_kwargs)
        dict(vehicle={"speed": 3, "wings": 2}),
        dict(vehicle=VehicleParams(radius=1.5)),
    ],
)
def test_bad_kwargs_raise_clear_errors(kwargs):
    with pytest.raises((ValueError, TypeError)):
        CorridorEnv(**kwargs)


def test_bad_reset_options():
    env = gym.make("ssoc/CorridorInstruction-v0")
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"colour": 1})
    with pytest.raises(ValueError, match="out of range"):
        env.reset(seed=0, options={"instruction": 3})
    obs, info = env.reset(seed=0, options={"instruction": 2})
    assert info["instruction"] == 2 and obs["instruction"].tolist() == [0, 0, 1]
    env.close()


def test_custom_layout_image_size_and_rgb():
    lay = generate_layout(5, "plain", size=(5, 6))
    env = CorridorEnv(layout=lay, image_size=(18, 32), rgb=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (18, 32, 3)
    env.close()


def test_random_layouts_train_and_test_seeds():
    env = gym.make("ssoc/Corridor-v0", layout="random", layout_seeds=[10, 11])
    seen = set()
    for s in range(8):
        _, info = env.reset(seed=s)
        seen.add(info["layout_seed"])
        assert env.unwrapped.layout.name == f"random-plain-{info['layout_seed']}"
    assert seen == {10, 11}
    env.close()
    fresh = gym.make("ssoc/CorridorArrows-v0", layout="random")
    seeds = {fresh.reset(seed=s)[1]["layout_seed"] for s in range(3)}
    assert len(seeds) == 3
    fresh.step(np.zeros(1, np.float32))
    fresh.close()


def test_render_and_top_down():
    env = gym.make("ssoc/CorridorColor-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(1, np.float32))
    frame = env.render()
    assert frame.shape == (240, 426, 3) and frame.dtype == np.uint8
    top = env.unwrapped.top_down(scale=8)
    lay = env.unwrapped.layout
    assert top.shape == (lay.height * 8, lay.width * 8, 3) and top.dtype == np.uint8
    env.close()
    plain = CorridorEnv()
    plain.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert plain.render() is None  # no render_mode: warns, returns None
    plain.close()


def test_close_is_idempotent_and_final():
    env = gym.make("ssoc/Corridor-v0")
    env.reset(seed=0)
    env.close()
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.unwrapped.reset()


def test_several_envs_in_one_process_match_a_single_env():
    solo = gym.make("ssoc/CorridorArrows-v0")
    ref = _rollout(solo, seed=3, resets=1)
    solo.close()
    envs = [gym.make("ssoc/CorridorArrows-v0") for _ in range(3)]
    outs = [_rollout(e, seed=3, resets=1) for e in envs]
    for out in outs:
        assert all(np.array_equal(x, y) for x, y in zip(ref, out, strict=True))
    for e in envs:
        e.close()


@pytest.mark.parametrize("vector_cls", [gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv])
def test_vector_envs(vector_cls):
    venv = vector_cls([lambda: gym.make("ssoc/CorridorInstruction-v0") for _ in range(2)])
    obs, info = venv.reset(seed=[0, 1])
    assert obs["image"].shape == (2, 36, 64, 1) and obs["instruction"].shape == (2, 3)
    for _ in range(20):
        obs, r, term, trunc, info = venv.step(np.zeros((2, 1), np.float32))
    assert r.shape == (2,)
    venv.close()


def test_random_layout_cache_does_not_change_observations():
    kw = dict(layout="random", layout_seeds=[4, 5, 6])
    cached = gym.make("ssoc/CorridorColor-v0", **kw)
    uncached = gym.make("ssoc/CorridorColor-v0", layout_cache=0, **kw)
    a, b = _rollout(cached, seed=2, resets=6), _rollout(uncached, seed=2, resets=6)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert len(cached.unwrapped._bundles) >= 1 and not uncached.unwrapped._bundles
    cached.close()
    uncached.close()


def test_import_is_cheap_and_exit_without_close_is_clean():
    import subprocess
    import sys

    code = (
        "import sys, ssoc, gymnasium as gym\n"
        "assert 'panda3d' not in sys.modules  # registration loads nothing heavy\n"
        "envs = [gym.make('ssoc/CorridorColor-v0', render_mode='rgb_array') for _ in range(2)]\n"
        "for e in envs:\n"
        "    e.reset(seed=0); e.step(e.action_space.sample()); e.render()\n"
        "print('done')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "done"
