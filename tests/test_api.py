"""The Python API (ssoc.train, ssoc.load), ssoc.wrappers.SurvivalReward, and docs/own-env.md's example."""

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ssoc
from ssoc.errors import UserError
from ssoc.wrappers import SurvivalReward

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(learning_starts=30, batch_size=8, hidden=(16,), mlp_hidden=(16,), action_embed=8, eval_every=0,
            eval_episodes=2, checkpoint_every=100, log_every=50, threads=1)  # fmt: skip


class _Scripted(gym.Env):
    """Ends by ``how`` ("fail", "success" or "truncate") after 3 steps, with an env reward of 5 per step."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, how: str) -> None:
        self.how, self.t = how, 0

    def reset(self, *, seed=None, options=None):  # noqa: ANN001
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, np.float32), {}

    def step(self, action):  # noqa: ANN001
        self.t += 1
        end = self.t == 3
        info = {"success": True} if end and self.how == "success" else {}
        return np.zeros(2, np.float32), 5.0, end and self.how != "truncate", end and self.how == "truncate", info


@pytest.mark.parametrize("how, last", [("fail", -1.0), ("success", 0.0), ("truncate", 0.0)])
def test_survival_reward(how, last):
    env = SurvivalReward(_Scripted(how))
    env.reset(seed=0)
    rewards, infos = [], []
    for _ in range(3):
        _, r, terminated, truncated, info = env.step(0)
        rewards.append(r)
        infos.append(info)
    assert rewards == [0.0, 0.0, last] and all(i["env_reward"] == 5.0 for i in infos)
    assert (terminated, truncated) == (how != "truncate", how == "truncate")  # ends pass through unchanged
    assert SurvivalReward(_Scripted("fail"), failure_reward=-2.0).failure_reward == -2.0


def test_survival_reward_on_a_gymnasium_task():
    env = SurvivalReward(gym.make("CartPole-v1"))
    env.reset(seed=0)
    total, done, r = 0.0, False, 0.0
    while not done:
        _, r, terminated, truncated, info = env.step(0)  # always left: the pole falls
        total += r
        done = terminated or truncated
    assert terminated and r == -1.0 and total == -1.0 and info["env_reward"] == 1.0


def test_the_own_env_page_runs_as_written(tmp_path, monkeypatch):
    """docs/own-env.md's example, with a tiny budget and sizes added to its train call and the run put in tmp."""
    text = (ROOT / "docs" / "own-env.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert "steps=20_000" in code and len(code.strip().splitlines()) <= 9
    tiny = ", ".join(f"{k}={v!r}" for k, v in TINY.items())
    code = code.replace("steps=20_000", f"steps=200, {tiny}, option_max_steps=80, bce_rollout_transitions=40, "
                                        f"bce_steps=5, progress=False")  # fmt: skip
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(code, "own-env.md", "exec"), scope)  # noqa: S102 - the page's own example
    run = scope["run"]
    assert (tmp_path / run / "summary.json").is_file() and (tmp_path / run / "checkpoint.pt").is_file()
    action, state = scope["action"], None
    assert state is None and scope["policy"].action_space.contains(action)
    assert scope["policy"].last_option in (0, 1)


def test_load_predicts_as_the_cli_evaluates(tmp_path):
    run = ssoc.train("ssoc/Drift-v0", algo="ssoc", steps=150, out=tmp_path / "run", progress=False,
                     frame_stack=0, max_options=2, option_max_steps=60, bce_rollout_transitions=40, bce_steps=5,
                     **TINY)  # fmt: skip
    assert run == tmp_path / "run"
    policy = ssoc.load(run)
    env = gym.make("ssoc/Drift-v0")
    obs, _ = env.reset(seed=3)
    a1, s = policy.predict(obs, episode_start=True)
    a2, _ = policy.predict(obs, episode_start=True)
    assert s is None and np.array_equal(a1, a2) and env.action_space.contains(a1)
    assert policy.last_option in (0, 1)
    sampled = [policy.predict(obs, deterministic=False, episode_start=True)[0] for _ in range(5)]
    assert len({float(np.ravel(a)[0]) for a in sampled}) > 1  # a sample, not the mean
    policy.close()


def test_load_refuses_what_is_not_a_run(tmp_path):
    with pytest.raises(UserError, match="no such run directory or weights file"):
        ssoc.load(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="not a run directory"):
        ssoc.load(tmp_path / "empty")
    with pytest.raises(UserError, match="unknown environment"):
        ssoc.train("NoSuchEnv-v9", algo="sac", steps=10, out=tmp_path / "x", progress=False)
    assert not (tmp_path / "x").exists()  # nothing written half-way


@pytest.mark.parametrize("algo", ["sac", "ssoc", "soc", "sac-her"])
def test_an_acting_agent_has_no_replay_no_optimizer_and_acts_as_the_full_one(algo):
    """make_agent(acting=True), which ssoc.load and ssoc eval use, builds the networks alone: its state dict loads
    into it from a full agent, it picks the same actions, and a training call fails with a clear message."""
    import torch

    from ssoc.agents import make_agent
    from ssoc.presets import build_config

    her = algo == "sac-her"  # HER needs a goal in the observation: the instruction corridor's (its last 3)
    env_id, extra = ("ssoc/CorridorInstructionRays-v0", {"her_goal_key": "tail:3"}) if her else ("ssoc/Drift-v0", {})
    cfg = build_config(None, {"env": env_id, "algo": algo, "frame_stack": 0, "max_options": 2,
                              "eval_deterministic": True, **TINY, **extra})  # fmt: skip
    env = gym.make(cfg.env)
    full = make_agent(cfg, env.observation_space, env.action_space)
    lean = make_agent(cfg, env.observation_space, env.action_space, acting=True)
    assert full.buffers() and full.optimizers()
    assert lean.buffers() == {} and lean.optimizers() == {}
    lean.load_state_dict(full.state_dict())
    obs, _ = env.reset(seed=1)
    for agent in (full, lean):
        agent.begin_episode(training=False)
    torch.manual_seed(0)
    a_full = full.act(obs, explore=False)
    torch.manual_seed(0)
    a_lean = lean.act(obs, explore=False)
    assert np.array_equal(np.asarray(a_full), np.asarray(a_lean))
    lean.begin_episode(training=True)
    a = lean.act(obs)
    nxt, r, term, trunc, info = env.step(a)
    with pytest.raises(RuntimeError, match="built for acting only"):
        lean.observe(obs, a, r, nxt, term, trunc, info)


def test_load_builds_an_acting_agent(tmp_path):
    """ssoc.load's agent holds no replay buffer and no optimizer, from a run directory or a weights export."""
    from ssoc.rundir import export_weights

    run = ssoc.train("ssoc/Drift-v0", algo="sac", steps=60, out=tmp_path / "run", progress=False, frame_stack=0,
                     **TINY)  # fmt: skip
    for path in (run, export_weights(run)):
        policy = ssoc.load(path)
        agent = policy._agent(None)
        assert agent.buffers() == {} and agent.optimizers() == {}
        policy.close()
