from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch

from conftest import full_and_resumed, tiny_config
from ssoc.agents.her import GoalSpec, HERAgent, Step, goal_spec_from_config, relabel_episode
from ssoc.errors import UserError
from ssoc.trainer import Trainer, evaluate


class GoalLine(gym.Env):
    """x moves by 0.3*a from 0; x <= -1 reaches goal 0, x >= 1 goal 1 (+1 if it is the goal in the
    observation, -0.5 otherwise; both end the episode). Dict(obs=(x, t/H), goal=one-hot(2)), like the arrows
    corridor. Truncated after ``horizon`` steps."""

    metadata = {"render_modes": []}

    def __init__(self, horizon: int = 20) -> None:
        self.observation_space = gym.spaces.Dict(
            {"obs": gym.spaces.Box(-2, 2, (2,), np.float32), "goal": gym.spaces.Box(0, 1, (2,), np.float32)}
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.horizon = horizon

    def _obs(self) -> dict:
        return {
            "obs": np.array([self.x, self.t / self.horizon], np.float32),
            "goal": np.eye(2, dtype=np.float32)[self.g],
        }

    def reset(self, *, seed=None, options=None):  # noqa: ANN001
        super().reset(seed=seed)
        self.x, self.t, self.g = 0.0, 0, int(self.np_random.integers(2))
        return self._obs(), {"goal_reached": None}

    def step(self, action):  # noqa: ANN001
        self.t += 1
        self.x += 0.3 * float(np.clip(action[0], -1, 1))
        reached = 0 if self.x <= -1 else (1 if self.x >= 1 else None)
        reward = 0.0 if reached is None else (1.0 if reached == self.g else -0.5)
        info = {"goal_reached": reached, "success": reached == self.g}
        done = reached is not None
        return self._obs(), reward, done, self.t >= self.horizon and not done, info


if "ssoc-test/GoalLine-v0" not in gym.registry:
    gym.register("ssoc-test/GoalLine-v0", entry_point=GoalLine)

SPEC3 = GoalSpec(key="instruction", n_goals=3)


def obs(x: float, instruction: int) -> dict:
    return {
        "image": np.full((2, 4, 4, 1), int(10 * x), np.uint8),
        "instruction": np.eye(3, dtype=np.float32)[instruction],
    }


def scripted(instruction: int, end: int | None, end_reward: float, truncated: bool = False) -> list[Step]:
    """Three steps with instruction ``instruction``; the last one reaches goal ``end`` (None: no goal)."""
    xs = [0.0, 0.1, 0.2, 0.3]
    return [
        Step(obs(xs[t], instruction), np.array([0.1 * t], np.float32), end_reward if t == 2 else 0.0,
             obs(xs[t + 1], instruction), t == 2 and not truncated, t == 2 and truncated, end if t == 2 else None)
        for t in range(3)
    ]  # fmt: skip


def test_relabel_wrong_goal_episode():
    episode = scripted(instruction=0, end=2, end_reward=-0.5)  # told "left", reached "right"
    relabelled = relabel_episode(episode, SPEC3)
    assert len(relabelled) == 3
    assert [st.reward for st in relabelled] == [0.0, 0.0, 1.0]  # the final transition becomes a success
    assert [st.terminated for st in relabelled] == [False, False, True]
    assert [st.truncated for st in relabelled] == [False, False, False]
    for new, old in zip(relabelled, episode, strict=True):
        np.testing.assert_array_equal(new.obs["instruction"], [0, 0, 1])
        np.testing.assert_array_equal(new.next_obs["instruction"], [0, 0, 1])
        assert new.obs["image"] is old.obs["image"] and new.action is old.action  # only the goal changes
        np.testing.assert_array_equal(old.obs["instruction"], [1, 0, 0])  # the original is untouched
    assert [st.reward for st in episode] == [0.0, 0.0, -0.5]


@pytest.mark.parametrize(
    "episode",
    [
        scripted(instruction=1, end=1, end_reward=1.0),  # success: a copy would be a duplicate
        scripted(instruction=1, end=None, end_reward=-1.0),  # collision: no goal reached
        scripted(instruction=1, end=None, end_reward=0.0, truncated=True),  # time limit
    ],
)
def test_no_relabel_without_another_goal(episode):
    assert relabel_episode(episode, SPEC3) == []


def test_goal_spec_rewards_and_custom_reward_fn():
    assert SPEC3.reward(-1.0, None, 2) == -1.0  # a collision does not depend on the goal
    assert SPEC3.reward(0.0, 2, 2) == 1.0 and SPEC3.reward(1.0, 1, 2) == -0.5
    spec = GoalSpec(key="goal", n_goals=2, reward_fn=lambda r, achieved, g: 10.0 * (achieved == g))
    episode = [Step({"goal": np.eye(2)[0]}, 0.0, -0.5, {"goal": np.eye(2)[0]}, True, False, 1)]
    (st,) = relabel_episode(episode, spec)
    assert st.reward == 10.0
    np.testing.assert_array_equal(st.obs["goal"], [0, 1])


def test_goal_spec_from_config():
    space = GoalLine().observation_space
    spec = goal_spec_from_config(tiny_config(env_kwargs={"goal_reward": 2.0}), space)
    assert (spec.key, spec.n_goals, spec.success_reward, spec.wrong_goal_reward) == ("goal", 2, 2.0, -0.5)
    spec = goal_spec_from_config(tiny_config(her_wrong_goal_reward=-0.25), space)
    assert (spec.success_reward, spec.wrong_goal_reward) == (1.0, -0.25)
    with pytest.raises(UserError, match="goal entry"):
        goal_spec_from_config(tiny_config(her_goal_key="instruction"), space)
    with pytest.raises(UserError, match="goal in the observation.*her_goal_key=tail:N"):
        goal_spec_from_config(tiny_config(), gym.spaces.Box(-1, 1, (2,)))
    flat = gym.spaces.Box(0, 1, (19,), np.float32)  # 16 rays, then a 3-goal one-hot
    spec = goal_spec_from_config(tiny_config(her_goal_key="tail:3"), flat)
    assert (spec.key, spec.n_goals) == (None, 3)
    for key, bad in (("tail:3", gym.spaces.Box(0, 1, (3,))), ("tail:1", flat), ("tail:3", space)):
        with pytest.raises(UserError, match=f"her_goal_key={key} needs a flat vector"):
            goal_spec_from_config(tiny_config(her_goal_key=key), bad)


def test_relabel_a_flat_vector_goal():
    """With the goal as a flat vector's tail, relabelling rewrites only those entries, in a copy."""
    spec = GoalSpec(key=None, n_goals=3)
    o = [np.array([0.5, 0.25, 1, 0, 0], np.float32), np.array([0.75, 0.125, 1, 0, 0], np.float32)]
    episode = [Step(o[0], np.zeros(1), -0.5, o[1], True, False, 2)]
    (st,) = relabel_episode(episode, spec)
    np.testing.assert_array_equal(st.obs, [0.5, 0.25, 0, 0, 1])
    np.testing.assert_array_equal(st.next_obs, [0.75, 0.125, 0, 0, 1])
    assert st.reward == 1.0 and spec.desired(o[0]) == 0
    np.testing.assert_array_equal(o[0], [0.5, 0.25, 1, 0, 0])  # the original is untouched


def her_agent(**kw) -> HERAgent:
    cfg = tiny_config(env="ssoc-test/GoalLine-v0", algo="sac-her", **kw)
    env = GoalLine()
    return HERAgent(env.observation_space, env.action_space, cfg)


def run_episode(agent: HERAgent, goal: int, push: float) -> None:
    env = GoalLine()
    env.reset(seed=0)
    env.g = goal
    o = env._obs()
    agent.begin_episode(training=True)
    done = False
    while not done:
        a = np.array([push], np.float32)
        nxt, r, term, trunc, info = env.step(a)
        agent.observe(o, a, r, nxt, term, trunc, info)
        o, done = nxt, term or trunc


def test_agent_stages_episodes_and_commits_relabelled_copies():
    agent = her_agent(learning_starts=10_000)
    run_episode(agent, goal=0, push=1.0)  # 4 steps to x = 1.2: goal 1, the wrong one
    assert len(agent.buffer) == 8 and agent.episode_info()["her_relabelled"] == 1.0
    b = agent.buffer.sample(8)  # equal priorities, stratified: every transition once
    pairs = {
        (int(np.argmax(g)), float(r), bool(d)) for g, r, d in zip(b.obs["goal"], b.reward, b.terminated, strict=True)
    }
    assert pairs == {(0, 0.0, False), (0, -0.5, True), (1, 0.0, False), (1, 1.0, True)}
    run_episode(agent, goal=1, push=1.0)  # success: stored once
    assert len(agent.buffer) == 12 and agent.episode_info()["her_relabelled_fraction"] == 0.5
    agent.begin_episode(training=True)
    o = GoalLine().reset(seed=0)[0]
    agent.observe(o, np.zeros(1, np.float32), 0.0, o, False, False, {"goal_reached": None})
    assert len(agent.buffer) == 12  # staged, not sampleable until the episode ends


def test_no_relabel_flag():
    agent = her_agent(learning_starts=10_000, her_relabel=False)
    run_episode(agent, goal=0, push=1.0)
    assert len(agent.buffer) == 4


def test_prioritized_replay_is_wired():
    torch.manual_seed(0)
    agent = her_agent(learning_starts=8, steps=1000, batch_size=8)
    assert agent.buffer.per is not None and agent.buffer.per.beta_steps == 992  # one sample per step after warm-up
    seen = []
    update = agent.learner.update
    agent.learner.update = lambda batch, **kw: seen.append(batch["weights"].clone()) or update(batch, **kw)
    for goal, push in [(0, 1.0), (1, -1.0), (0, -1.0), (1, 1.0)]:
        run_episode(agent, goal, push)
    assert len(seen) == agent.learner.updates > 0
    p = agent.buffer.priorities()[: len(agent.buffer)]
    assert len(np.unique(p)) > 2  # |TD error| + eps replaced the initial max priority
    assert agent.buffer.beta > 0.4  # annealed towards 1
    assert (seen[-1] < 1.0).any() and (seen[-1] > 0).all()  # importance weights reach the critic loss


def test_priorities_go_to_the_sampled_transitions():
    """Each sampled transition gets p = (|td| + eps)^alpha from the TD error the learner returned for it."""
    agent = her_agent(learning_starts=10_000, batch_size=6)
    for goal, push in [(0, 1.0), (1, -1.0), (0, -1.0)]:
        run_episode(agent, goal, push)
    sampled = []
    sample = agent.buffer.sample
    agent.buffer.sample = lambda n: sampled.append(sample(n)) or sampled[-1]
    td = np.array([0.3, -2.0, 0.0, 1.5, -0.7, 4.0])
    agent.learner.update = lambda batch: {"td_error": torch.tensor(td, dtype=torch.float32)}
    agent._update()
    idx = sampled[0].indices
    last = {int(i): k for k, i in enumerate(idx)}  # for a repeated index the last error wins
    want = {i: (abs(float(np.float32(td[k]))) + agent.per.eps) ** agent.per.alpha for i, k in last.items()}
    got = agent.buffer.priorities()
    for i, w in want.items():
        assert got[i] == pytest.approx(w, rel=1e-6), i
    untouched = np.setdiff1d(np.arange(len(agent.buffer)), idx)
    np.testing.assert_allclose(got[untouched], 1.0)  # the others keep the initial max priority


def test_her_train_eval_resume_round_trip(tmp_path):
    cfg = tiny_config(env="ssoc-test/GoalLine-v0", algo="sac-her", steps=300, learning_starts=50, checkpoint_every=50)
    full, resumed = full_and_resumed(cfg, tmp_path, stop_after=170)
    assert full.agent.relabelled_episodes > 0
    assert evaluate(full.agent, cfg, 2)["episodes"] == 2
    a, b = full.agent.learner.state_dict(), resumed.agent.learner.state_dict()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    np.testing.assert_array_equal(full.agent.buffer.priorities(), resumed.agent.buffer.priorities())


def test_her_resume_with_a_larger_budget(tmp_path):
    """``ssoc train --resume RUN --steps N`` on a sac-her run: the buffer's PER schedule is re-planned
    (beta goes on from where it was to 1 at the new end) instead of the checkpoint being refused."""
    cfg = tiny_config(env="ssoc-test/GoalLine-v0", algo="sac-her", steps=200, learning_starts=50, checkpoint_every=50)
    first = Trainer(cfg, tmp_path / "run", progress=False)
    first.train()
    first.close()
    assert first.agent.buffer.beta == 1.0
    longer = Trainer(replace(cfg, steps=400), tmp_path / "run", resume=True, progress=False)
    assert longer.step == 200 and longer.agent.buffer.beta == 1.0
    longer.train()
    longer.close()
    assert longer.step == 400 and longer.agent.buffer.beta == 1.0


def test_goal_spec_of_the_instruction_corridor_matches_the_env():
    """The spec HER builds for the paper's instruction corridor reads the env's goal entry and info key, and its
    reward rule gives what the env gives at every step, for every instruction and every goal driven to; the
    relabelled reward at the goal reached is the env's success reward."""
    from ssoc.envs.corridor.controller import CenterlineController
    from ssoc.presets import build_config

    env = gym.make("ssoc/CorridorInstruction-v0")
    spec = goal_spec_from_config(build_config("corridor-instruction-her"), env.observation_space)
    n = env.unwrapped.task.n_goals
    assert spec.n_goals == n
    for target in range(n):
        for goal in range(n):
            obs, info = env.reset(seed=0, options={"goal": target})
            driver, done = CenterlineController(env, goal=goal), False
            while not done:
                assert spec.desired(obs) == target
                obs, r, term, trunc, info = env.step(driver.act())
                done = term or trunc
                assert spec.reward(r, spec.achieved(info), target) == r, (target, goal, info)
            assert spec.achieved(info) == goal and not info["collision"]
            assert spec.reward(r, goal, goal) == 1.0 and info["success"] == (goal == target)
    env.close()


def test_her_on_the_rays_instruction_corridor_relabels_the_vector_tail():
    """The rays preset's spec reads the instruction from the vector's tail; an episode driven to a wrong goal is
    stored with a relabelled copy in which only the tail changed and the final transition is a success."""
    from ssoc.envs.corridor.controller import CenterlineController
    from ssoc.presets import build_config

    cfg = replace(build_config("corridor-instruction-rays-her"), learning_starts=10**6, buffer_size=2000)
    env = gym.make(cfg.env)
    agent = HERAgent(env.observation_space, env.action_space, cfg)
    assert (agent.goal_spec.key, agent.goal_spec.n_goals) == (None, 3)
    obs, _ = env.reset(seed=0, options={"goal": 0})
    agent.begin_episode(training=True)
    driver, done, n = CenterlineController(env, goal=2), False, 0
    while not done:
        assert agent.goal_spec.desired(obs) == 0
        action = driver.act()
        nxt, r, term, trunc, info = env.step(action)
        agent.observe(obs, action, r, nxt, term, trunc, info)
        obs, done, n = nxt, term or trunc, n + 1
    assert info["goal_reached"] == 2 and r == -0.5
    assert len(agent.buffer) == 2 * n and agent.episode_info()["her_relabelled"] == 1.0
    b = agent.buffer.sample(2 * n)  # equal priorities, stratified: every transition once
    goals = np.argmax(b.obs[:, -3:], axis=1)
    assert sorted(set(goals)) == [0, 2] and (goals == 2).sum() == n
    assert sorted(b.reward[b.terminated.astype(bool)]) == [-0.5, 1.0]  # the copy's end is a success
    wrong = replace(cfg, her_goal_key="tail:2")  # the vector ends in 3 goals: its last 2 entries are no one-hot
    spec = goal_spec_from_config(wrong, env.observation_space)
    with pytest.raises(UserError, match=r"the goal \(last 2 entries of the observation\) is not a one-hot of 2"):
        spec.check(env.reset(seed=0, options={"goal": 0})[0])
    env.close()


@pytest.mark.parametrize(
    "preset, algo", [("corridor-instruction-rays-her", "sac-her"), ("corridor-instruction-rays", "ssoc")]
)
def test_instruction_rays_presets_train(tmp_path, preset, algo):
    """The two arms of the instruction comparison at rays cost: the pixel presets' task settings, tiny sizes."""
    from ssoc.presets import DEFAULT_PRESET_FOR_ENV, build_config

    tiny = dict(steps=160, learning_starts=40, batch_size=8, hidden=(16,), mlp_hidden=(16,), eval_every=0)
    tiny.update(eval_episodes=1, checkpoint_every=160, log_every=80, threads=1, option_max_steps=80)
    tiny.update(bce_rollout_transitions=60, bce_steps=5)
    cfg = build_config(preset, tiny)
    assert (cfg.env, cfg.algo, cfg.frame_stack, cfg.steps) == ("ssoc/CorridorInstructionRays-v0", algo, 0, 160)
    pixel = build_config("corridor-instruction" if algo == "ssoc" else "corridor-instruction-her").to_dict()
    rays = build_config(preset).to_dict()
    vector_obs = {"env", "frame_stack", "encoder", "mlp_hidden", "eval_every", "her_goal_key"}
    assert {k for k in rays if rays[k] != pixel[k]} <= vector_obs
    assert DEFAULT_PRESET_FOR_ENV["ssoc/CorridorInstructionRays-v0"] == "corridor-instruction-rays"
    trainer = Trainer(cfg, tmp_path / "run", progress=False)
    trainer.train()
    trainer.close()
    assert trainer.used_steps == 160 and (tmp_path / "run" / "checkpoint.pt").exists()  # rollouts count too


@pytest.mark.parametrize("env_id", ["ssoc/CorridorInstructionRays-v0", "ssoc/CorridorArrowsRays-v0"])
def test_sac_her_reads_the_goal_on_each_goal_rays_envs_default_preset(env_id):
    """`ssoc train --env ID --algo sac-her` takes the env's default preset: its her_goal_key must find the one-hot
    (a flat vector has no key for "auto"), and the SSOC arm of the same preset ignores the field."""
    from ssoc.config import unread_fields
    from ssoc.presets import DEFAULT_PRESET_FOR_ENV, build_config

    cfg = build_config(DEFAULT_PRESET_FOR_ENV[env_id], {"algo": "sac-her"})
    env = gym.make(env_id)
    spec = goal_spec_from_config(cfg, env.observation_space)
    assert spec.n_goals == env.unwrapped.task.n_goals
    for goal in range(spec.n_goals):
        spec.check(env.reset(seed=goal, options={"goal": goal})[0])  # the tail is that goal's one-hot
    env.close()
    assert unread_fields(build_config(DEFAULT_PRESET_FOR_ENV[env_id]), ["her_goal_key"]) == ["her_goal_key"]
