import json

import numpy as np
import pytest
import torch

from conftest import tiny_config
from ssoc.agents.ssoc import SSOCAgent, balanced_indices, bce_labels, nested_selection, termination_accuracy
from ssoc.envs.factory import make_env
from ssoc.trainer import Trainer, evaluate


@pytest.mark.parametrize(
    "terminate, chosen",
    [
        ([True], 0),
        ([False], 0),
        ([True, True, True], 2),  # nobody handles the state: the newest option acts
        ([False, False, False], 0),  # descend to the first option
        ([True, False, False], 1),  # beta~_{1}=1 stops the descent at option 2
        ([False, True, False], 2),  # beta~_{1,2}=1 stops it at option 3
        ([False, False, True], 2),  # beta~_{1,2,3}=1: the newest option acts
    ],
)
def test_nested_selection(terminate, chosen):
    assert nested_selection(terminate) == chosen


def test_selection_rule_matches_eq_beta():
    """eq. (beta): option i terminates iff beta~_{1..i-1} = 0 or beta~_{1..i} = 1. With nested classifiers
    that are monotone (a state handled by 1..i is handled by 1..i+1), exactly the chosen option does not."""
    for n in range(1, 5):
        for first_handled in range(n + 1):  # beta~_{1..i} = 0 for i >= first_handled (0-based)
            term = [i < first_handled for i in range(n)]
            i = nested_selection(term)
            beta_i = [(i_ > 0 and not term[i_ - 1]) or term[i_] for i_ in range(n)]
            if first_handled < n:
                assert not beta_i[i] and sum(not b for b in beta_i) == 1
            else:
                assert i == n - 1


def test_bce_labels():
    np.testing.assert_allclose(bce_labels(4, True, 0.5), [0.125, 0.25, 0.5, 1.0])
    np.testing.assert_array_equal(bce_labels(3, False, 0.5), [0, 0, 0])


def test_balanced_sampling():
    y = np.array([1.0, 0.9] + [0.0] * 98, np.float32)
    idx = balanced_indices(y, 64, np.random.default_rng(0))
    assert (y[idx] >= 0.5).sum() == 32 and (y[idx] < 0.5).sum() == 32
    only_neg = balanced_indices(np.zeros(10, np.float32), 8, np.random.default_rng(0))
    assert len(only_neg) == 8


def test_termination_accuracy_plain_and_balanced():
    y = np.array([1.0, 0.9, 0.8, 0.7, 0.0], np.float32)  # 4 termination states, 1 non-termination
    p = np.array([0.9, 0.9, 0.9, 0.9, 0.9])  # "terminate" everywhere
    acc = termination_accuracy(p, y)
    assert acc["beta_accuracy"] == pytest.approx(0.8) and acc["beta_balanced_accuracy"] == pytest.approx(0.5)
    assert acc["beta_positive_fraction"] == pytest.approx(0.8)


def scripted_agent(**kw) -> SSOCAgent:
    cfg = tiny_config(algo="ssoc", max_options=2, learning_starts=0, **kw)
    env = make_env(cfg.env)
    agent = SSOCAgent(env.observation_space, env.action_space, cfg)
    agent.options[0].freeze()
    agent._begin_option()  # option 2 in training, option 1 frozen
    # frozen options "fail" (terminate) where x > 0.5; they act elsewhere
    agent.execute = lambda obs, n=None, deterministic=True: (np.array([0.0], np.float32), 0, bool(obs[0] > 0.5))
    agent._update = lambda: {}
    return agent


def play(agent: SSOCAgent, xs: list[float]):
    agent.begin_episode(training=True)
    acted = []
    for t in range(len(xs) - 1):
        obs, nxt = np.array([xs[t], 1.0], np.float32), np.array([xs[t + 1], 1.0], np.float32)
        a = agent.act(obs)
        acted.append(agent.act_info()["option"])
        agent.observe(obs, a, 0.0, nxt, False, t == len(xs) - 2, {})
    return acted


def test_inter_option_reward_on_scripted_sequence():
    agent = scripted_agent()
    acted = play(agent, [0.0, 0.6, 0.7, 0.2, 0.1, 0.8, 0.3])
    assert acted == [0, 1, 1, 0, 0, 1]  # the new option (index 1) acts only where beta~_{1} = 1
    assert len(agent.buffer) == 3  # only the new option's transitions are stored
    b = agent.buffer.sample(3)
    while len({round(float(o[0]), 1) for o in b.obs}) < 3:
        b = agent.buffer.sample(3)
    cols = zip(b.obs, b.extras["r_option"], b.extras["done_option"], strict=True)
    by_x = {round(float(o[0]), 1): (r, d) for o, r, d in cols}
    assert set(by_x) == {0.6, 0.7, 0.8}
    assert by_x[0.6] == (0.0, 0.0)  # 0.6 -> 0.7: still a state the frozen option fails in
    assert by_x[0.7] == (1.0, 1.0)  # 0.7 -> 0.2: hand-over, +1 and the option's return ends
    assert by_x[0.8] == (1.0, 1.0)


def test_beta_td_data_covers_the_combined_policy():
    agent = scripted_agent()
    play(agent, [0.0, 0.6, 0.7, 0.2, 0.1, 0.8, 0.3])
    assert len(agent.buffer) == 3  # the new option's SAC data: its own steps
    assert len(agent.beta_buffer) == 6  # beta_{1,2}'s TD data: every step, frozen options' too
    assert set(agent.buffers()) == {"replay", "beta_replay"}
    only_new = scripted_agent(beta_td_on_all_steps=False)
    assert only_new.beta_buffer is None and set(only_new.buffers()) == {"replay"}


def _beta_target_actions(next_action_mode: str, next_new_acts: float) -> torch.Tensor:
    """The a_{t+1} that beta's TD target sees, for a buffer of one transition whose stored next action is -0.9
    and whose current policy would now answer 0.5."""
    cfg = tiny_config(algo="ssoc", max_options=2, learning_starts=0, batch_size=4, beta_td_next_action=next_action_mode)
    env = make_env(cfg.env)
    agent = SSOCAgent(env.observation_space, env.action_space, cfg)
    opt = agent.current
    extras = {"r_option": 0.0, "done_option": 0.0, "r_beta": 0.0, "next_action_0": -0.9}
    if next_action_mode == "policy":
        extras["next_new_acts"] = next_new_acts
    obs = np.array([0.1, 1.0], np.float32)
    for _ in range(4):
        agent.buffer.add(obs, np.array([0.2], np.float32), 0.0, obs, False, False, extras)
    opt.learner.act_tensor = lambda o, deterministic=False: torch.full((len(next(iter(o.values()))), 1), 0.5)
    seen = []
    forward = opt.beta_target.forward
    opt.beta_target.forward = lambda o, a: (seen.append(a.clone()), forward(o, a))[1]
    agent._update()
    return seen[0]


def test_beta_td_target_draws_the_new_options_next_action_afresh():
    assert torch.allclose(_beta_target_actions("policy", 1.0), torch.full((4, 1), 0.5))  # pi_k acts at s': now
    assert torch.allclose(_beta_target_actions("policy", 0.0), torch.full((4, 1), -0.9))  # a frozen option: stored
    assert torch.allclose(_beta_target_actions("stored", 1.0), torch.full((4, 1), -0.9))


def test_next_decision_flag_is_recorded():
    agent = scripted_agent()
    play(agent, [0.0, 0.6, 0.7, 0.2, 0.1, 0.8, 0.3])
    flags = {}
    while len(flags) < 6:  # sampling is with replacement: draw until every transition was seen
        b = agent.beta_buffer.sample(6)
        flags.update({round(float(o[0]), 1): f for o, f in zip(b.obs, b.extras["next_new_acts"], strict=True)})
    # the new option decides at s_{t+1} exactly where the frozen option fails (x > 0.5)
    assert flags == {0.0: 1.0, 0.6: 1.0, 0.7: 0.0, 0.2: 0.0, 0.1: 1.0, 0.8: 0.0}


def test_ablation_without_plus_one():
    agent = scripted_agent(inter_option_reward=False)
    play(agent, [0.0, 0.6, 0.7, 0.2])
    b = agent.buffer.sample(len(agent.buffer))
    while len(set(b.extras["done_option"])) < 2:
        b = agent.buffer.sample(len(agent.buffer))
    assert set(np.round(b.extras["r_option"], 3)) == {0.0}
    assert set(b.extras["done_option"]) == {0.0, 1.0}  # the hand-over still ends the option's return


def test_t_min_keeps_the_acting_option():
    agent = scripted_agent(t_min=3)
    acted = play(agent, [0.0, 0.6, 0.7, 0.8, 0.2, 0.1, 0.1])
    assert acted == [0, 0, 0, 1, 1, 1]  # option 1 keeps control 3 steps, then the new one runs 3 steps


def test_two_options_end_to_end(tmp_path):
    cfg = tiny_config(
        algo="ssoc", max_options=2, steps=3000, lr=3e-3, alpha_min=0.8, option_max_steps=400,
        learning_starts=30, bce_rollout_transitions=120, bce_steps=20, refit_first_beta=True,
        checkpoint_every=200,
    )  # fmt: skip
    trainer = Trainer(cfg, tmp_path / "run", progress=False)
    agent: SSOCAgent = trainer.agent
    frozen_snapshot = {}

    original = agent._begin_option

    def begin_and_snapshot():
        if agent.options:
            frozen_snapshot.update({k: v.clone() for k, v in agent.options[0].learner.state_dict().items()})
            frozen_snapshot.update({f"beta.{k}": v.clone() for k, v in agent.options[0].beta.state_dict().items()})
        original()

    agent._begin_option = begin_and_snapshot
    summary = trainer.train()
    trainer.close()
    assert agent.finished and agent.k == 2 and summary["steps"] < 3000
    assert [h["option"] for h in agent.history] == [1, 2]
    for h in agent.history:
        assert h["stop_reason"] in ("alpha_min", "step_budget") and "heldout_beta_accuracy" in h
    assert json.loads((tmp_path / "run" / "options.json").read_text()) == agent.history  # the run dir has it too
    # option 1 never changed while option 2 trained
    now = agent.options[0].learner.state_dict()
    now_beta = agent.options[0].beta.state_dict()
    for k, v in frozen_snapshot.items():
        cur = now_beta[k[5:]] if k.startswith("beta.") else now[k]
        assert torch.equal(cur, v), k
    res = evaluate(agent, cfg, 2)
    assert res["episodes"] == 2 and all("option_fraction" in r for r in res["per_episode"])


def test_ssoc_resume_mid_option_is_exact(tmp_path):
    cfg = tiny_config(
        algo="ssoc", max_options=2, steps=500, lr=3e-3, alpha_min=0.01, option_max_steps=200,
        learning_starts=30, bce_rollout_transitions=80, bce_steps=10, checkpoint_every=20,
    )  # fmt: skip
    full = Trainer(cfg, tmp_path / "full", progress=False)
    full.train()
    full.close()
    cut = Trainer(cfg, tmp_path / "cut", progress=False)
    cut.train(stop_after=330)  # interrupted while option 2 trains
    cut.close()
    resumed = Trainer(cfg, tmp_path / "cut", resume=True, progress=False)
    assert resumed.agent.k == 2
    resumed.train()
    resumed.close()
    for a, b in zip(full.agent.options, resumed.agent.options, strict=True):
        for (k, x), y in zip(a.learner.state_dict().items(), b.learner.state_dict().values(), strict=True):
            assert torch.equal(x, y), k
