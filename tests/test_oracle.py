"""The termination oracle (ssoc.oracle) on ssoc/Drift-v0, whose dynamics are simple enough to compute by hand."""

import copy

import numpy as np
import pytest
import torch

from conftest import tiny_config
from ssoc.agents.ssoc import OracleTermination, SSOCAgent
from ssoc.envs.factory import make_env
from ssoc.oracle import OracleError, TerminationOracle, gamma_horizon, restore, roc_auc, snapshot


def two_option_agent(**kw) -> SSOCAgent:
    """Option 1 always steers +1, option 2 always -1; beta~_1 says terminate where x > 0.5 (hand-made)."""
    cfg = tiny_config(**{"algo": "ssoc", "max_options": 2, "learning_starts": 0, **kw})
    env = make_env(cfg.env)
    agent = SSOCAgent(env.observation_space, env.action_space, cfg)
    agent.current.freeze()
    agent._begin_option()
    for opt, a in zip(agent.options, (1.0, -1.0), strict=True):
        opt.learner.act_tensor = lambda o, deterministic=False, a=a: torch.full((1, 1), a)

    def terminates(obs_t, i, action):  # the hand-made beta~_1 in place of the learned one
        return torch.tensor([float(next(iter(obs_t.values()))[0, 0]) > 0.5])

    agent.use_termination(terminates)  # with ssoc_oracle="select" the oracle answers every level instead
    return agent


def drift_at(x: float, t: int = 0, sign: float = 1.0):
    env = make_env("ssoc/Drift-v0")
    env.reset(seed=0)
    env.unwrapped.set_state({"x": x, "t": t, "sign": sign})
    return env


def test_gamma_horizon():
    assert gamma_horizon(0.5) == 7  # 0.5^6 = 0.0156 >= 0.01 > 0.5^7
    assert gamma_horizon(0.95) == 90  # 0.95^89 = 0.0104, 0.95^90 = 0.0099
    with pytest.raises(ValueError):
        gamma_horizon(1.0)


def test_one_option_by_hand():
    """x += 0.2 a + 0.12 sign per step and |x| > 1 fails. Steering +1 with the drift: +0.32 per step."""
    agent = two_option_agent(gamma_beta=0.5)
    oracle = TerminationOracle.from_config(agent.cfg)
    # from 0.5: 0.82, then 1.14 fails: the failing action is the 2nd, j = 1
    assert oracle.value(agent, drift_at(0.5), 1, np.array([1.0], np.float32)) == pytest.approx(0.5)
    # from 0.0: 0.32, 0.64, 0.96, 1.28: j = 3
    assert oracle.value(agent, drift_at(0.0), 1, np.array([1.0], np.float32)) == pytest.approx(0.125)
    # the queried action itself fails: j = 0, y = 1
    assert oracle.value(agent, drift_at(0.9), 1, np.array([1.0], np.float32)) == pytest.approx(1.0)
    # against the drift (sign -1, +0.08 per step) no failure inside the horizon of 7 steps: 0
    assert oracle.value(agent, drift_at(0.0, sign=-1.0), 1, np.array([1.0], np.float32)) == 0.0


def test_query_leaves_the_source_env_alone():
    agent = two_option_agent(gamma_beta=0.9)
    oracle = TerminationOracle.from_config(agent.cfg)
    env = drift_at(0.3, t=4)
    before = dict(env.unwrapped.get_state())
    oracle.value(agent, env, 2, np.array([1.0], np.float32))
    assert env.unwrapped.get_state() == before
    obs, *_ = env.step(np.array([1.0], np.float32))
    assert obs[0] == pytest.approx(0.3 + 0.32)


def reference_value(agent: SSOCAgent, env, n: int, action, gamma: float, horizon: int) -> float:
    """The label by brute force on a deep copy of the env: step, then follow agent.execute over 1..n."""
    env = copy.deepcopy(env)
    a = action
    for j in range(horizon):
        obs, _, terminated, truncated, info = env.step(a)
        if terminated:
            return 0.0 if info.get("success") else gamma**j
        if truncated:
            return 0.0
        a = agent.execute(obs, n=n, need_flag=False)[0]
    return 0.0


@pytest.mark.parametrize("x, t, sign", [(0.3, 0, 1.0), (0.6, 3, 1.0), (-0.4, 8, -1.0), (0.0, 9, 1.0)])
def test_two_options_follow_the_agents_selection(x, t, sign):
    agent = two_option_agent(gamma_beta=0.9)
    oracle = TerminationOracle.from_config(agent.cfg)
    env = drift_at(x, t, sign)
    want = reference_value(agent, env, 2, np.array([1.0], np.float32), 0.9, oracle.horizon)
    assert oracle.value(agent, env, 2, np.array([1.0], np.float32)) == pytest.approx(want)


def test_truncation_counts_as_no_failure():
    agent = two_option_agent(gamma_beta=0.99)
    oracle = TerminationOracle.from_config(agent.cfg)
    # steering +1 with the drift from 0.0 fails at the 4th action, but the episode (horizon 40) ends after 2
    assert oracle.value(agent, drift_at(0.0, t=38), 1, np.array([1.0], np.float32)) == 0.0


def test_sampled_actions_average_continuations():
    agent = two_option_agent(gamma_beta=0.5, eval_deterministic=False, oracle_continuations=5)
    oracle = TerminationOracle.from_config(agent.cfg)
    assert oracle.continuations == 5
    # option 1's "samples": +1 in the first two continuations (each fails at its first draw), then -1 for the 6
    # steps each of the other three continue within the horizon of 7
    draws = iter([1.0, 1.0] + [-1.0] * 18)
    agent.options[0].learner.act_tensor = lambda o, deterministic=False: torch.full((1, 1), next(draws))
    # from 0.6, +1: 0.92, then +1 fails (j = 1) or -1: 0.84, 0.76, ... no failure within 7 steps
    v = oracle.value(agent, drift_at(0.6), 1, np.array([1.0], np.float32))
    assert v == pytest.approx(2 / 5 * 0.5)
    assert next(draws, None) is None  # every continuation ran its course


def test_oracle_selection_mode():
    """ssoc_oracle="select": options are chosen by the oracle's failure value of 1..i at a_i, not by beta."""
    agent = two_option_agent(gamma_beta=0.5, ssoc_oracle="select")
    # option 1 (+1 with the drift, +0.32 per step) fails from 0.0 at its 4th action (y = 0.125), from 0.1 at its
    # 3rd (0.25), from 0.5 at its 2nd (0.5, not above the 0.5 threshold) and from 0.7 at once (1.0)
    for x, want in [(0.0, 0), (0.1, 0), (0.5, 0), (0.7, 1)]:
        env = drift_at(x)
        agent.bind_env(env)
        _, i, _ = agent.execute(env.unwrapped._obs(), need_flag=False)
        assert i == want, x
    with pytest.raises(RuntimeError, match="bind_env"):
        agent.bind_env(None)
        agent.execute(np.array([0.0, 1.0], np.float32))
    with pytest.raises(ValueError, match="bottom_up"):
        two_option_agent(ssoc_oracle="select", ssoc_selection="top_down")


def test_snapshot_restores_the_whole_wrapper_stack():
    env = make_env("Pendulum-v1")
    env.reset(seed=0)
    with pytest.raises(OracleError):
        snapshot(env)
    drift = drift_at(0.2, t=5)
    snap = snapshot(drift)
    drift.step(np.array([1.0], np.float32))
    restore(drift, snap)
    assert drift.unwrapped.get_state() == {"x": 0.2, "t": 5, "sign": 1.0}


def test_roc_auc_by_hand():
    assert roc_auc(np.array([0.1, 0.4, 0.35, 0.8]), np.array([0, 0, 1, 1])) == pytest.approx(0.75)
    assert roc_auc(np.array([0.5, 0.5]), np.array([0, 1])) == pytest.approx(0.5)  # a tie counts one half
    assert roc_auc(np.array([0.9, 0.1]), np.array([1, 0])) == 1.0
    assert np.isnan(roc_auc(np.array([0.2, 0.3]), np.array([1, 1])))


def test_corridor_rays_oracle_matches_a_brute_force_rollout():
    """On the rays corridor (deterministic given the simulator state): option 1 drives straight; the oracle's
    value from a mid-episode state equals gamma^j for the j a plain replay of the episode finds."""
    cfg = tiny_config(algo="ssoc", env="ssoc/CorridorRays-v0", max_options=1, gamma_beta=0.95)
    env = make_env(cfg.env)
    agent = SSOCAgent(env.observation_space, env.action_space, cfg)
    agent.options[0].learner.act_tensor = lambda o, deterministic=False: torch.zeros((1, 1))
    oracle = TerminationOracle.from_config(agent.cfg)
    env.reset(seed=3)
    for _ in range(3):
        assert not env.step(np.array([0.1], np.float32))[2]
    state = env.unwrapped.get_state()
    replay = make_env(cfg.env)
    replay.reset(seed=3)
    for _ in range(3):
        replay.step(np.array([0.1], np.float32))
    j = 0
    while not replay.step(np.array([0.0], np.float32))[2]:
        j += 1
    want = 0.95**j if j < oracle.horizon else 0.0
    assert oracle.value(agent, env, 1, np.array([0.0], np.float32)) == pytest.approx(want)
    assert 0 < j < oracle.horizon  # the case is not trivial
    assert env.unwrapped.get_state()["pose"] == state["pose"]  # the source env is where it was


def test_decision_horizon_decides_the_threshold_exactly():
    agent = two_option_agent(gamma_beta=0.9)
    oracle = TerminationOracle.from_config(agent.cfg)
    assert oracle.horizon == 44 and oracle.decision_horizon(0.5) == 7  # 0.9^6 = 0.53 > 0.5 > 0.9^7 = 0.48
    for x in np.linspace(-0.9, 0.9, 19):
        env = drift_at(float(x), sign=-1.0)
        full = oracle.value(agent, env, 1, np.array([-1.0], np.float32))
        short = oracle.value(agent, env, 1, np.array([-1.0], np.float32), threshold=0.5)
        assert (full > 0.5) == (short > 0.5)
        assert short == full or short == 0.0


def test_the_oracle_can_stand_in_at_chosen_levels_only():
    """OracleTermination(levels): the termination oracle answers beta~_{1..i} for the named levels, the learned
    classifier the others (the TerminationTest seam that oracle-per-level evaluations inject)."""
    agent = two_option_agent(gamma_beta=0.5)
    seen = []
    agent.use_termination(OracleTermination(agent, levels={2}))
    agent.termination.learned = lambda obs_t, i, a: (seen.append(i), torch.tensor([True]))[1]
    env = drift_at(0.1)
    agent.bind_env(env)
    obs = np.array([0.1, 1.0], np.float32)
    agent.execute(obs, need_flag=True)
    # level 1 asked the learned test (here: terminate), level 2 never did (the oracle answered it; its replay of
    # options 1..2 selects with the same test, so level 1's learned answer is asked again inside it)
    assert seen and set(seen) == {0}
    with pytest.raises(ValueError, match="one state at a time"):
        OracleTermination(agent)(agent._obs(np.stack([obs, obs])), 0, torch.zeros(2, 1))
