"""Tests for ssoc.replay: frame-once storage, tail storage, prioritized replay, save / load."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from ssoc.envs.wrappers import FrameStack
from ssoc.replay import Batch, MinTree, PERConfig, ReplayBuffer, SumTree

H, W = 3, 4


class TagEnv(gym.Env):
    """Gray frames whose pixels encode (episode, t); episode lengths and endings follow a fixed script.

    ``ends[e]`` is "term" (terminated) or "trunc" (truncated) for episode ``e``. With ``dict_obs`` the
    observation is ``{"image", "instruction" (one-hot float32), "goal" (int64 pair)}``.
    """

    def __init__(self, lengths: list[int], ends: list[str], dict_obs: bool = False) -> None:
        self.lengths, self.ends, self.dict_obs = lengths, ends, dict_obs
        image = spaces.Box(0, 255, (H, W, 1), np.uint8)
        if dict_obs:
            self.observation_space = spaces.Dict(
                {
                    "image": image,
                    "instruction": spaces.Box(0.0, 1.0, (3,), np.float32),
                    "goal": spaces.Box(0, 1000, (2,), np.int64),
                }
            )
        else:
            self.observation_space = image
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.episode, self.t = -1, 0

    def frame(self) -> np.ndarray:
        img = np.full((H, W, 1), 200, np.uint8)
        img[0, 0, 0], img[0, 1, 0] = self.episode % 256, self.t % 256
        img[1, :, 0] = (self.episode * 31 + self.t * 7) % 256
        return img

    def obs(self) -> Any:
        if not self.dict_obs:
            return self.frame()
        instr = np.zeros(3, np.float32)
        instr[(self.episode + self.t) % 3] = 1.0
        return {"image": self.frame(), "instruction": instr, "goal": np.array([self.episode, self.t])}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.episode += 1
        self.t = 0
        return self.obs(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self.t += 1
        last = self.t >= self.lengths[self.episode % len(self.lengths)]
        end = self.ends[self.episode % len(self.ends)]
        return self.obs(), -float(last), last and end == "term", last and end == "trunc", {}


def rollout(
    rb: ReplayBuffer,
    env: gym.Env,
    n_episodes: int,
    keep: Any = None,
    check_every: int = 0,
    ref: dict[int, dict] | None = None,
) -> dict[int, dict]:
    """Run ``n_episodes`` with FrameStack observations, adding transitions (those with ``keep(uid)``)
    tagged by a unique ``uid`` extra; returns ``{uid: transition}`` of everything added."""
    ref = {} if ref is None else ref
    uid = max(ref, default=-1) + 1
    for _ in range(n_episodes):
        obs, _ = env.reset()
        done = False
        ep_t = 0
        while not done:
            action = np.array([uid % 7 / 7.0, -0.5], np.float32)
            next_obs, reward, term, trunc, _ = env.step(action)
            if keep is None or keep(uid):
                rb.add(obs, action, reward, next_obs, term, trunc, extras={"uid": float(uid), "t": ep_t})
                ref[uid] = {"obs": obs, "next_obs": next_obs, "term": term, "trunc": trunc, "action": action}
                if check_every and uid % check_every == 0 and len(rb) > 0:
                    check_batch(rb.sample(min(32, len(rb))), ref)
            uid += 1
            ep_t += 1
            obs = next_obs
            done = term or trunc
    return ref


def _assert_obs_equal(got: Any, want: Any, i: int) -> None:
    if isinstance(want, dict):
        assert set(got) == set(want)
        for key in want:
            np.testing.assert_array_equal(got[key][i], want[key])
            assert got[key].dtype == np.asarray(want[key]).dtype
    else:
        np.testing.assert_array_equal(got[i], want)


def check_batch(batch: Batch, ref: dict[int, dict]) -> None:
    """Every sampled transition equals, bit for bit, what FrameStack produced and add() received."""
    for i, uid in enumerate(batch.extras["uid"].astype(np.int64)):
        want = ref[int(uid)]
        _assert_obs_equal(batch.obs, want["obs"], i)
        _assert_obs_equal(batch.next_obs, want["next_obs"], i)
        assert batch.terminated[i] == float(want["term"]) and batch.truncated[i] == float(want["trunc"])
        np.testing.assert_array_equal(batch.action[i], want["action"])


def frame_tags(stack: np.ndarray) -> list[tuple[int, int]]:
    """(episode, t) of every frame of a (k, H, W, 1) stack."""
    return [(int(f[0, 0, 0]), int(f[0, 1, 0])) for f in stack]


def make_buffer(env: gym.Env, capacity: int, **kwargs: Any) -> ReplayBuffer:
    return ReplayBuffer(env.observation_space, env.action_space, capacity, seed=0, **kwargs)


# ------------------------------------------------------------------------------------------ indexing


def test_stacks_exact_across_episode_boundaries_and_wraparound() -> None:
    k = 4
    lengths = [1, 2, 3, 7, 5, 12, 4, 9]  # includes episodes shorter than k
    env = FrameStack(TagEnv(lengths, ["term", "trunc", "term"]), k=k)
    rb = make_buffer(env, capacity=37)  # not a multiple of anything: the rings wrap at odd places
    ref = rollout(rb, env, n_episodes=40, check_every=3)
    assert rb._written > 5 * rb.capacity  # wrapped many times
    committed = sorted(ref)
    newest = set(committed[-len(rb) :])
    for _ in range(40):
        batch = rb.sample(32)
        check_batch(batch, ref)
        assert set(batch.extras["uid"].astype(int)) <= newest  # only sampleable (non-evicted) ones
        for stack in np.concatenate([batch.obs, batch.next_obs]):
            tags = frame_tags(stack)
            assert len({e for e, _ in tags}) == 1, f"stack mixes episodes: {tags}"
            ts = [t for _, t in tags]
            assert ts == sorted(ts) and all(b - a in (0, 1) for a, b in zip(ts, ts[1:], strict=False))


def test_padding_at_episode_start_and_final_next_obs() -> None:
    k = 5
    env = FrameStack(TagEnv([3, 6], ["term", "trunc"]), k=k)
    rb = make_buffer(env, capacity=100)
    ref = rollout(rb, env, n_episodes=2)
    assert len(rb) == 9
    batch = rb._gather(np.arange(9))
    check_batch(batch, ref)
    # episode 0: obs at t=0 is the reset padding, next_obs of the terminal step still shows episode 0
    assert frame_tags(batch.obs[0]) == [(0, 0)] * k
    assert frame_tags(batch.next_obs[0]) == [(0, 0)] * 4 + [(0, 1)]
    assert frame_tags(batch.next_obs[2]) == [(0, 0)] * 2 + [(0, 1), (0, 2), (0, 3)]
    assert batch.terminated[2] == 1.0 and batch.truncated[2] == 0.0
    # episode 1 starts from its own reset frame, never from episode 0's
    assert frame_tags(batch.obs[3]) == [(1, 0)] * k
    assert frame_tags(batch.next_obs[8]) == [(1, 2), (1, 3), (1, 4), (1, 5), (1, 6)]
    assert batch.truncated[8] == 1.0 and batch.terminated[8] == 0.0
    np.testing.assert_array_equal(batch.extras["t"], [0, 1, 2, 0, 1, 2, 3, 4, 5])


def test_len_reaches_capacity_and_evicts_oldest() -> None:
    env = FrameStack(TagEnv([20], ["term"]), k=3)
    rb = make_buffer(env, capacity=50)
    ref = rollout(rb, env, n_episodes=2)
    assert len(rb) == 40
    rollout(rb, env, n_episodes=3, ref=ref)
    assert len(rb) == 50
    uids = set(rb._gather(np.arange(50)).extras["uid"].astype(int))
    assert uids == set(range(50, 100))


def test_frame_ring_eviction_is_exact() -> None:
    """A frame ring much smaller than the transition ring evicts by frames; stacks stay exact."""
    k = 4
    env = FrameStack(TagEnv([1, 2, 6, 3], ["term", "trunc"]), k=k)
    rb = make_buffer(env, capacity=64, frame_capacity=2 * k + 3)
    ref = rollout(rb, env, n_episodes=30, check_every=1)
    assert 0 < len(rb) < 64
    store = rb._frames["obs"]
    for slot in np.arange(rb._start, rb._written) % rb.capacity:
        assert store.valid(int(slot))
    check_batch(rb.sample(len(rb)), ref)


def test_gaps_within_episode_are_rebuilt_exactly() -> None:
    """SSOC stores only the steps where the new option acts: stacks across the gaps stay exact."""
    k = 4
    env = FrameStack(TagEnv([9, 14, 5], ["term", "trunc"]), k=k)
    rb = make_buffer(env, capacity=60)
    ref = rollout(rb, env, n_episodes=25, keep=lambda uid: (uid // 3) % 2 == 0 or uid % 5 == 0)
    for _ in range(10):
        check_batch(rb.sample(32), ref)


def test_arbitrary_stacks_are_stored_exactly() -> None:
    """Stacks that are not FrameStack shifts of each other (e.g. an auto-reset next_obs) are kept exactly."""
    k = 3
    space = spaces.Box(0, 255, (k, H, W, 1), np.uint8)
    rb = ReplayBuffer(space, spaces.Discrete(2), 20, seed=0)
    rng = np.random.default_rng(0)
    ref = {}
    for uid in range(50):
        obs = rng.integers(0, 3, size=(k, H, W, 1), dtype=np.uint8)  # values 0..2: frequent repeats
        nxt = np.concatenate([obs[1:], obs[-1:]]) if uid % 3 else rng.integers(0, 3, (k, H, W, 1), np.uint8)
        if uid % 4 == 0 and uid:
            obs = ref[uid - 1]["next_obs"]  # continues the previous transition
        rb.add(obs, uid % 2, 0.0, nxt, False, uid % 5 == 0, extras={"uid": uid})
        ref[uid] = {"obs": obs, "next_obs": nxt, "term": False, "trunc": uid % 5 == 0, "action": uid % 2}
    # up to 2k frames per transition here, so the frame ring (not the 20 slots) bounds what is kept
    assert 0 < len(rb) < 20
    check_batch(rb._gather(np.arange(rb._start, rb._written) % rb.capacity), ref)
    check_batch(rb.sample(len(rb)), ref)


def test_frames_stored_once() -> None:
    k = 10
    env = FrameStack(TagEnv([50], ["term"]), k=k)
    rb = make_buffer(env, capacity=1000)
    rollout(rb, env, n_episodes=4)
    # 4 episodes of 50 steps: 51 frames each (reset frame + one new frame per step)
    assert rb._frames["obs"].written == 4 * 51


def test_memory_of_paper_sized_buffer() -> None:
    capacity, k = 10_000, 10
    space = spaces.Box(0, 255, (k, 36, 64, 1), np.uint8)
    rb = ReplayBuffer(space, spaces.Box(-1, 1, (1,), np.float32), capacity)
    assert rb.frame_nbytes < 2 * capacity * 36 * 64  # not k * capacity (or 2k for obs + next_obs)
    assert rb.nbytes < 2 * capacity * 36 * 64


# -------------------------------------------------------------------------------------- tail storage


def test_tail_keeps_last_n_per_episode_with_exact_stacks() -> None:
    k, tail = 4, 5
    lengths = [12, 3, 5, 8, 1, 20]
    env = FrameStack(TagEnv(lengths, ["term", "trunc", "term"]), k=k)
    rb = make_buffer(env, capacity=1000, tail=tail)
    ref = rollout(rb, env, n_episodes=len(lengths))
    expected: list[int] = []
    start = 0
    for n in lengths:
        expected += list(range(start, start + n))[-tail:]
        start += n
    assert len(rb) == len(expected) and rb.num_staged == 0
    batch = rb._gather(np.arange(len(rb)))
    assert batch.extras["uid"].astype(int).tolist() == expected
    check_batch(batch, ref)
    # the first committed transition of episode 0 (t=7) still has its full stack t=4..7 (context frames)
    assert frame_tags(batch.obs[0]) == [(0, 4), (0, 5), (0, 6), (0, 7)]
    for _ in range(5):
        check_batch(rb.sample(16), ref)


def test_tail_stages_until_episode_end() -> None:
    env = FrameStack(TagEnv([10], ["term"]), k=3)
    rb = make_buffer(env, capacity=100, tail=4)
    obs, _ = env.reset()
    for t in range(9):
        nxt, r, term, trunc, _ = env.step(np.zeros(2, np.float32))
        rb.add(obs, np.zeros(2), r, nxt, term, trunc, extras={"uid": t, "t": t})
        obs = nxt
    assert len(rb) == 0 and rb.num_staged == 4
    with pytest.raises(ValueError, match="larger than the buffer"):
        rb.sample(1)
    nxt, r, term, trunc, _ = env.step(np.zeros(2, np.float32))
    assert term
    rb.add(obs, np.zeros(2), r, nxt, term, trunc, extras={"uid": 9, "t": 9})
    assert len(rb) == 4 and rb.num_staged == 0
    assert sorted(rb._gather(np.arange(4)).extras["uid"].astype(int).tolist()) == [6, 7, 8, 9]
    assert rb.sample(4).extras["uid"].min() >= 6


# ----------------------------------------------------------------------- dict obs, actions, extras


def test_dict_observations_with_vector_keys() -> None:
    env = FrameStack(TagEnv([6, 2, 9], ["term", "trunc"], dict_obs=True), k=3)
    rb = make_buffer(env, capacity=25)
    ref = rollout(rb, env, n_episodes=12, check_every=2)
    batch = rb.sample(25)
    assert isinstance(batch.obs, dict) and set(batch.obs) == {"image", "instruction", "goal"}
    assert batch.obs["image"].shape == (25, 3, H, W, 1) and batch.obs["image"].dtype == np.uint8
    assert batch.obs["instruction"].shape == (25, 3) and batch.obs["instruction"].dtype == np.float32
    assert batch.next_obs["goal"].dtype == np.int64
    check_batch(batch, ref)
    assert "goal" not in rb._frames and "image" in rb._frames


def test_vector_box_observations() -> None:
    obs_space = spaces.Box(-np.inf, np.inf, (5,), np.float64)
    rb = ReplayBuffer(obs_space, spaces.Box(-1, 1, (2,), np.float32), 10, seed=1)
    for i in range(15):
        rb.add(np.full(5, i), np.array([i, -i]) / 15, float(i), np.full(5, i + 1), i % 4 == 3, False)
    batch = rb.sample(8)
    assert batch.obs.dtype == np.float64 and batch.obs.shape == (8, 5)
    np.testing.assert_array_equal(batch.next_obs, batch.obs + 1)
    np.testing.assert_array_equal(batch.reward, batch.obs[:, 0].astype(np.float32))
    assert batch.obs[:, 0].min() >= 5  # the 5 oldest were evicted
    np.testing.assert_array_equal(batch.terminated, (batch.obs[:, 0] % 4 == 3).astype(np.float32))
    assert batch.extras == {}


def test_discrete_actions_and_dtypes() -> None:
    obs_space = spaces.Box(0, 255, (4, H, W, 1), np.uint8)
    rb = ReplayBuffer(obs_space, spaces.Discrete(6), 20, seed=2)
    stack = np.zeros((4, H, W, 1), np.uint8)
    for i in range(10):
        rb.add(stack, i % 6, 0.0, stack, False, False, extras={"r_beta": -0.5 * i, "env_reward": 1.0})
    batch = rb.sample(10)
    assert batch.action.dtype == np.int64 and batch.action.shape == (10,)
    np.testing.assert_array_equal(batch.action, batch.indices % 6)
    assert batch.reward.dtype == batch.terminated.dtype == batch.truncated.dtype == np.float32
    assert batch.indices.dtype == np.int64 and batch.weights.dtype == np.float32
    np.testing.assert_array_equal(batch.weights, np.ones(10, np.float32))
    assert set(batch.extras) == {"r_beta", "env_reward"} and batch.extras["r_beta"].dtype == np.float32
    np.testing.assert_array_equal(batch.extras["r_beta"], -0.5 * batch.indices)
    assert rb._frames["obs"].written == 11  # the reset stack costs one frame, then one per step
    with pytest.raises(ValueError, match="outside"):
        rb.add(stack, 6, 0.0, stack, False, False, extras={"r_beta": 0.0, "env_reward": 0.0})


def test_bad_input_raises() -> None:
    obs_space = spaces.Box(0, 255, (2, H, W, 1), np.uint8)
    stack = np.zeros((2, H, W, 1), np.uint8)
    rb = ReplayBuffer(obs_space, spaces.Box(-1, 1, (2,), np.float32), 10)
    with pytest.raises(ValueError, match="obs has shape"):
        rb.add(np.zeros((3, H, W, 1), np.uint8), np.zeros(2), 0.0, stack, False, False)
    with pytest.raises(ValueError, match="next_obs has shape"):
        rb.add(stack, np.zeros(2), 0.0, stack[0], False, False)
    with pytest.raises(ValueError, match="action has shape"):
        rb.add(stack, np.zeros(3), 0.0, stack, False, False)
    with pytest.raises(ValueError, match="reward"):
        rb.add(stack, np.zeros(2), np.zeros(2), stack, False, False)
    rb.add(stack, np.zeros(2), 0.0, stack, False, False, extras={"r_beta": 1.0})
    with pytest.raises(ValueError, match="extras keys"):
        rb.add(stack, np.zeros(2), 0.0, stack, False, False, extras={"other": 1.0})
    with pytest.raises(ValueError, match="extras keys"):
        rb.add(stack, np.zeros(2), 0.0, stack, False, False)
    with pytest.raises(ValueError, match="larger than the buffer"):
        rb.sample(2)
    with pytest.raises(ValueError, match="positive"):
        rb.sample(0)
    with pytest.raises(ValueError, match="Box or Discrete"):
        ReplayBuffer(obs_space, spaces.MultiDiscrete([2, 2]), 10)
    with pytest.raises(ValueError, match="Box or a Dict"):
        ReplayBuffer(spaces.Discrete(3), spaces.Discrete(2), 10)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(obs_space, spaces.Discrete(2), 0)
    with pytest.raises(ValueError, match="frame_capacity"):
        ReplayBuffer(obs_space, spaces.Discrete(2), 10, frame_capacity=3)
    dict_rb = ReplayBuffer(spaces.Dict({"image": obs_space}), spaces.Discrete(2), 10)
    with pytest.raises(ValueError, match="keys"):
        dict_rb.add({"img": stack}, 0, 0.0, {"image": stack}, False, False)
    with pytest.raises(ValueError, match="beta0"):
        PERConfig(beta0=1.5)


# ---------------------------------------------------------------------------------------- trees


def test_sum_tree_prefix_search_and_updates() -> None:
    rng = np.random.default_rng(0)
    for capacity in (1, 2, 5, 8, 13):
        tree = SumTree(capacity)
        leaves = rng.random(capacity) * (rng.random(capacity) > 0.3)
        leaves[rng.integers(capacity)] = 0.7  # at least one positive leaf
        tree.update(np.arange(capacity), leaves)
        assert tree.total == pytest.approx(leaves.sum())
        cum = np.cumsum(leaves)
        u = rng.random(1000) * cum[-1]
        np.testing.assert_array_equal(tree.find_prefixsum(u), np.searchsorted(cum, u, side="right"))
        # values at or beyond the total (rounding) never land on a zero leaf
        idx = tree.find_prefixsum(np.array([cum[-1], cum[-1] * (1 + 1e-12), 1e9]))
        assert np.all(leaves[idx] > 0) and np.all(idx == np.flatnonzero(leaves)[-1])
        # scalar and batched updates with a repeated index (last one wins)
        tree.update(0, 2.0)
        tree.update(np.array([capacity - 1, capacity - 1]), np.array([5.0, 3.0]))
        leaves[0], leaves[capacity - 1] = 2.0, 3.0
        np.testing.assert_allclose(tree.values, leaves)
        assert tree.total == pytest.approx(leaves.sum())
        assert tree[capacity - 1] == 3.0


def test_min_tree() -> None:
    tree = MinTree(6)
    assert tree.min == np.inf
    tree.update(np.array([0, 3, 5]), np.array([4.0, 2.0, 3.0]))
    assert tree.min == 2.0
    tree.update(3, np.inf)
    assert tree.min == 3.0
    with pytest.raises(ValueError):
        tree.update(6, 1.0)


# ------------------------------------------------------------------------------------------- PER


def _vector_buffer(n: int, capacity: int, per: PERConfig, seed: int = 0) -> ReplayBuffer:
    rb = ReplayBuffer(spaces.Box(-1e9, 1e9, (1,), np.float32), spaces.Discrete(2), capacity, prioritized=per, seed=seed)
    for i in range(n):
        rb.add(np.array([i], np.float32), 0, 0.0, np.array([i + 1], np.float32), False, False)
    return rb


def test_per_sampling_frequencies_match_priorities() -> None:
    per = PERConfig(alpha=0.7, beta0=0.5, beta_steps=10)
    n, classes = 1000, 8
    rb = _vector_buffer(n, n, per, seed=3)
    class_td = np.array([0.1, 2.0, 0.0, 0.5, 1.0, 3.0, 0.05, 0.8])
    cls = np.arange(n) % classes
    rb.update_priorities(np.arange(n), class_td[cls])
    mass = (np.abs(class_td[cls]) + per.eps) ** per.alpha
    expected_cls = np.bincount(cls, weights=mass) / mass.sum()
    counts = np.zeros(n)
    for _ in range(200):  # 200k draws
        counts += np.bincount(rb.sample(1000).indices, minlength=n)
    freq_cls = np.bincount(cls, weights=counts) / counts.sum()
    assert np.abs(freq_cls - expected_cls).max() < 0.003
    expected = mass / mass.sum() * counts.sum()
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < n + 5 * np.sqrt(2 * n)  # chi-square with n-1 dof: mean ~n, sd ~sqrt(2n)
    assert counts[cls == 2].sum() / counts.sum() < 1e-4  # td = 0: only eps


def test_per_importance_weights_by_hand() -> None:
    per = PERConfig(alpha=0.6, beta0=0.4, beta_steps=4)
    rb = _vector_buffer(5, 10, per)
    td = np.array([1.0, 0.5, 2.0, 0.25, 4.0])
    rb.update_priorities(np.arange(5), td)
    n = 5
    probs = (td + per.eps) ** 0.6 / ((td + per.eps) ** 0.6).sum()
    for call in range(6):
        beta = min(1.0, 0.4 + 0.6 * call / 4)
        assert rb.beta == pytest.approx(beta)
        batch = rb.sample(5)
        w_all = (n * probs) ** -beta
        want = w_all[batch.indices] / w_all.max()  # max over the whole buffer (min probability)
        np.testing.assert_allclose(batch.weights, want, rtol=1e-5)
        np.testing.assert_array_equal(batch.obs[:, 0], batch.indices)
    assert rb.beta == 1.0


def test_per_new_beta_steps_on_load_continues_from_the_beta_reached() -> None:
    """A run resumed with a larger budget: beta goes on from where it was, linearly to 1 at the new
    beta_steps (no jump back), through a second resume too; other PER settings must still match."""
    rb = _vector_buffer(5, 10, PERConfig(alpha=0.6, beta0=0.4, beta_steps=10))
    for _ in range(5):
        rb.sample(2)
    assert rb.beta == pytest.approx(0.7)
    longer = _vector_buffer(5, 10, PERConfig(alpha=0.6, beta0=0.4, beta_steps=25))
    longer.load_state_dict(rb.state_dict())
    assert longer.beta == pytest.approx(0.7)  # with beta_steps=25 from the start it would be 0.52
    longer.sample(2)
    kept = _vector_buffer(5, 10, PERConfig(alpha=0.6, beta0=0.4, beta_steps=25))
    kept.load_state_dict(longer.state_dict())  # same beta_steps again: the re-planned schedule is kept
    seen = [kept.beta]
    for _ in range(19):
        kept.sample(2)
        seen.append(kept.beta)
    np.testing.assert_allclose(seen, 0.7 + 0.3 * np.arange(1, 21) / 20)  # 1 exactly at call 25
    fresh = _vector_buffer(5, 10, PERConfig(alpha=0.6, beta0=0.4, beta_steps=25))
    for _ in range(10):
        fresh.sample(2)
    same = _vector_buffer(5, 10, PERConfig(alpha=0.6, beta0=0.4, beta_steps=25))
    same.load_state_dict(fresh.state_dict())
    assert same.beta == pytest.approx(0.4 + 0.6 * 10 / 25)  # never re-planned: the original schedule
    shorter = _vector_buffer(5, 10, PERConfig(alpha=0.6, beta0=0.4, beta_steps=3))
    shorter.load_state_dict(rb.state_dict())  # budget already spent: beta 1 from here
    assert shorter.beta == 1.0
    other_alpha = _vector_buffer(5, 10, PERConfig(alpha=0.5, beta0=0.4, beta_steps=25))
    with pytest.raises(ValueError, match="prioritized"):
        other_alpha.load_state_dict(rb.state_dict())


def test_per_update_priorities_new_max_and_eviction() -> None:
    per = PERConfig(alpha=1.0, beta0=0.4, beta_steps=100)
    rb = _vector_buffer(4, 6, per)
    np.testing.assert_allclose(rb.priorities()[:4], 1.0)  # initial max priority
    rb.update_priorities(np.array([0, 1, 2, 3]), np.array([0.0, 0.0, 10.0, 0.0]))
    hits = sum(np.bincount(rb.sample(4).indices, minlength=6) for _ in range(25))
    assert hits[2] > 95
    rb.add(np.array([4.0], np.float32), 0, 0.0, np.array([5.0], np.float32), False, False)
    assert rb.priorities()[4] == pytest.approx(10.0 + per.eps)  # new transitions get the max so far
    for i in range(5, 8):  # wrap: slots 0, 1 are overwritten
        rb.add(np.array([i], np.float32), 0, 0.0, np.array([i + 1], np.float32), False, False)
    assert len(rb) == 6
    pri = rb.priorities()
    assert pri[0] == pri[1] == pytest.approx(10.0 + per.eps)
    with pytest.raises(ValueError):
        rb.update_priorities(np.array([0, 6]), np.array([1.0, 1.0]))
    with pytest.raises(ValueError):
        rb.update_priorities(np.array([0]), np.array([np.nan]))


def test_per_evicted_by_frames_get_zero_priority() -> None:
    k = 3
    env = FrameStack(TagEnv([2, 5, 1], ["term", "trunc"]), k=k)
    rb = ReplayBuffer(env.observation_space, env.action_space, 40, prioritized=PERConfig(), seed=0, frame_capacity=12)
    ref = rollout(rb, env, n_episodes=20)
    pri = rb.priorities()
    live = np.arange(rb._start, rb._written) % rb.capacity
    assert len(rb) < rb.capacity and np.count_nonzero(pri) == len(rb)
    assert np.all(pri[live] > 0)
    for _ in range(10):
        batch = rb.sample(len(rb))
        assert np.isin(batch.indices, live).all()
        check_batch(batch, ref)
    stale = np.setdiff1d(np.arange(rb.capacity), live)
    rb.update_priorities(stale, np.ones(stale.size))  # evicted slots stay at 0
    assert np.count_nonzero(rb.priorities()) == len(rb)


# --------------------------------------------------------------------------------------- save / load


@pytest.mark.parametrize("mode", ["uniform", "per_tail_dict"])
def test_state_dict_roundtrip_weights_only(tmp_path: Any, mode: str) -> None:
    dict_obs = mode != "uniform"
    kwargs: dict[str, Any] = {}
    if mode == "per_tail_dict":
        kwargs = {"tail": 6, "prioritized": PERConfig(beta_steps=50)}

    def new() -> tuple[gym.Env, ReplayBuffer]:
        env = FrameStack(TagEnv([4, 11, 7], ["term", "trunc"], dict_obs=dict_obs), k=4)
        return env, make_buffer(env, capacity=30, **kwargs)

    env, rb = new()
    rollout(rb, env, n_episodes=9)
    # a half-finished episode (staged in tail mode) and some priority updates
    obs, _ = env.reset()
    for _ in range(3):
        nxt, r, term, trunc, _ = env.step(np.zeros(2, np.float32))
        rb.add(obs, np.zeros(2), r, nxt, term, trunc, extras={"uid": 10_000, "t": 0})
        obs = nxt
    if rb.per is not None:
        b = rb.sample(8)
        rb.update_priorities(b.indices, np.linspace(0.1, 2.0, 8))
    rb.sample(4)

    path = tmp_path / "replay.pt"
    torch.save(rb.state_dict(), path)
    sd = torch.load(path, weights_only=True)
    _, restored = new()
    restored.load_state_dict(sd)
    assert len(restored) == len(rb) and restored.num_staged == rb.num_staged

    def same(a: Batch, b: Batch) -> None:
        for field in ("action", "reward", "terminated", "truncated", "indices", "weights"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        for key in a.extras:
            np.testing.assert_array_equal(a.extras[key], b.extras[key])
        if isinstance(a.obs, dict):
            for key in a.obs:
                np.testing.assert_array_equal(a.obs[key], b.obs[key])
                np.testing.assert_array_equal(a.next_obs[key], b.next_obs[key])
        else:
            np.testing.assert_array_equal(a.obs, b.obs)
            np.testing.assert_array_equal(a.next_obs, b.next_obs)

    for _ in range(5):
        same(rb.sample(16), restored.sample(16))
    # both continue identically: the staged half episode ends (and is committed) after the restore
    steps = []
    for _ in range(8):
        nxt, r, term, trunc, _ = env.step(np.zeros(2, np.float32))
        steps.append((obs, r, nxt, term, trunc))
        obs = env.reset()[0] if term or trunc else nxt
    assert any(term or trunc for *_, term, trunc in steps)
    for buf in (rb, restored):
        for o, r, nxt, term, trunc in steps:
            buf.add(o, np.ones(2), r, nxt, term, trunc, extras={"uid": 10_001, "t": 0})
    assert len(restored) == len(rb)
    for _ in range(5):
        same(rb.sample(16), restored.sample(16))


def test_load_state_dict_rejects_other_config() -> None:
    space = spaces.Box(0, 255, (2, H, W, 1), np.uint8)
    rb = ReplayBuffer(space, spaces.Discrete(3), 10)
    other = ReplayBuffer(space, spaces.Discrete(3), 11)
    with pytest.raises(ValueError, match="capacity"):
        other.load_state_dict(rb.state_dict())
