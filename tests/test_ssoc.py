import copy
import csv
import dataclasses
import json
import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch

from conftest import tiny_config
from ssoc.agents.ssoc import (
    SSOCAgent,
    balanced_indices,
    bce_labels,
    labelled_buffer,
    nested_selection,
    segment_labels,
    termination_accuracy,
)
from ssoc.agents.ssoc.extensions import EarlierBetas
from ssoc.checkpoint import load_checkpoint
from ssoc.config import ConfigError, RunConfig, validate_config
from ssoc.envs.factory import make_env
from ssoc.nets import obs_to_tensors
from ssoc.replay import ReplayBuffer
from ssoc.trainer import Trainer, evaluate


@pytest.mark.parametrize(
    "terminate, bottom_up, top_down",
    [
        ([True], (0, True), (0, True)),
        ([False], (0, False), (0, False)),
        ([True, True, True], (2, True), (2, True)),  # nobody handles the state: the newest option acts
        ([False, False, False], (0, False), (0, False)),  # option 1 goes on
        ([True, False, False], (1, False), (1, False)),  # beta~_{1}=1, beta~_{1,2}=0: option 2
        ([False, True, False], (0, False), (2, False)),  # top-down stops its descent at option 3
        ([False, False, True], (0, False), (2, True)),  # top-down: beta~_{1,2,3}=1 hands option 3 the state
        ([True, True, False], (2, False), (2, False)),
    ],
)
def test_nested_selection(terminate, bottom_up, top_down):
    assert nested_selection(terminate, "bottom_up") == bottom_up
    assert nested_selection(terminate, "top_down") == top_down


def test_bottom_up_rule_respects_eq_beta():
    """eq. (beta): option i may act only where beta~_{1..i-1} = 0 fails, i.e. beta~_{1..i-1} = 1. Under the
    bottom-up rule that holds for every pattern of classifier outputs, monotone or not; the top-down rule breaks
    it (option 3 acts at [F, F, T] although options 1..2 handle the state)."""
    for n in range(1, 5):
        for bits in range(2**n):
            term = [bool(bits >> i & 1) for i in range(n)]
            i, flag = nested_selection(term, "bottom_up")
            assert i == 0 or term[i - 1]  # the previous nested classifier says terminate
            assert all(term[:i])  # ... and so do all before it: no earlier option takes the state
            assert flag == all(term)
    assert nested_selection([False, False, True], "top_down")[0] == 2


def hand_made_agent(n: int, pattern, **kw) -> SSOCAgent:
    """An agent with n options whose nested classifiers answer ``pattern(x, i)`` (True = terminate) at state
    x = obs[0]; each option i proposes the action 0.1 * (i + 1). The last option is the one in training."""
    cfg = tiny_config(algo="ssoc", max_options=n, learning_starts=0, **kw)
    env = make_env(cfg.env)
    agent = SSOCAgent(env.observation_space, env.action_space, cfg)
    for _ in range(n - 1):
        agent.current.freeze()
        agent._begin_option()
    for i, opt in enumerate(agent.options):
        opt.learner.act_tensor = lambda o, deterministic=False, i=i: torch.full((1, 1), 0.1 * (i + 1))
    agent._new_option_action = lambda obs: np.array([0.1 * n], np.float32)
    agent.asked = []

    def terminates(obs_t, i, a):
        x = float(next(iter(obs_t.values()))[0, 0])
        agent.asked.append(i)
        assert a.item() == pytest.approx(0.1 * (i + 1))  # beta_{1..i+1} is asked at option i+1's own action
        return torch.tensor([pattern(x, i)])

    agent.use_termination(terminates)  # the TerminationTest seam: a hand-made beta~
    return agent


def _pattern(x: float, i: int) -> bool:
    # a non-monotone set of classifiers: beta~_{1..i} as bits of a state id in 0..7
    return bool(int(round(x * 10)) >> i & 1)


@pytest.mark.parametrize("rule", ["bottom_up", "top_down"])
def test_execute_follows_the_selection_rule(rule):
    agent = hand_made_agent(3, _pattern, ssoc_selection=rule)
    for sid in range(8):
        obs = np.array([sid / 10, 1.0], np.float32)
        a, i, flag = agent.execute(obs)
        term = [_pattern(sid / 10, j) for j in range(3)]
        assert (i, flag) == nested_selection(term, rule), sid
        assert float(a[0]) == pytest.approx(0.1 * (i + 1))


def test_bottom_up_asks_only_the_classifiers_it_needs():
    agent = hand_made_agent(3, _pattern)
    agent.execute(np.array([0.0, 1.0], np.float32), need_flag=False)  # beta~_1 = 0: option 1, nothing more
    assert agent.asked == [0]
    agent.asked.clear()
    agent.execute(np.array([0.3, 1.0], np.float32), need_flag=False)  # 1 and 1..2 terminate: option 3 acts
    assert agent.asked == [0, 1]  # beta~_{1..3} is never needed to pick among 3 options


def _acting_option_in_training(agent: SSOCAgent, obs: np.ndarray) -> int:
    agent.begin_episode(training=True)
    agent.act(obs)
    return agent.act_info()["option"]


@pytest.mark.parametrize("rule", ["bottom_up", "top_down"])
def test_execution_selects_as_training_did(rule):
    """Execution with n options must give option n exactly the states option n trained in (Algorithm 1 over the
    frozen 1..n-1), and give options 1..n-1 the states they got before option n existed. Holds for the default
    bottom-up rule; the top-down rule (before 2026-12-16) fails it."""
    mismatches = 0
    for sid in range(8):
        obs = np.array([sid / 10, 1.0], np.float32)
        training3 = _acting_option_in_training(hand_made_agent(3, _pattern, ssoc_selection=rule), obs)
        executed3 = hand_made_agent(3, _pattern, ssoc_selection=rule).execute(obs)[1]
        executed2 = hand_made_agent(2, _pattern, ssoc_selection=rule).execute(obs)[1]
        trained_new = training3 == 2
        mismatches += (executed3 == 2) != trained_new
        if not trained_new:
            mismatches += executed3 != executed2  # the frozen options' choice is unchanged by adding option 3
    assert (mismatches == 0) == (rule == "bottom_up")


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
    cfg = tiny_config(**{"algo": "ssoc", "max_options": 2, "learning_starts": 0, **kw})
    env = make_env(cfg.env)
    agent = SSOCAgent(env.observation_space, env.action_space, cfg)
    agent.options[0].freeze()
    agent._begin_option()  # option 2 in training, option 1 frozen
    # frozen options "fail" (terminate) where x > 0.5; they act elsewhere
    agent.execute = lambda obs, n=None, deterministic=True, **kw: (np.array([0.0], np.float32), 0, bool(obs[0] > 0.5))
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
    """inter_option_reward=False: the hand-over (0.7 -> 0.2) is stored as an ordinary step, the environment's reward
    and no end of the option's return, like the step 0.6 -> 0.7 that stays with the new option."""
    ablation = _option_columns(scripted_agent(inter_option_reward=False), [0.0, 0.6, 0.7, 0.2], -0.1, "truncate")
    assert ablation == {0.6: (-0.1, 0.0), 0.7: (-0.1, 0.0)}
    assert _option_columns(scripted_agent(), [0.0, 0.6, 0.7, 0.2], -0.1, "truncate") == {0.6: (-0.1, 0.0),
                                                                                          0.7: (1.0, 1.0)}  # fmt: skip


def test_the_ablations_handover_target_is_no_higher_than_continuing():
    """The critic target of a hand-over under the ablation is the target of an ordinary step to the same s' with
    the same reward: r + gamma V(s'), below the 0 that a terminal hand-over would give wherever V(s') < 0 (the
    return of a 0/-1 task). With the +1 the hand-over target is 1, above both."""
    xs = [0.0, 0.6, 0.7, 0.2]
    agent = scripted_agent()
    learner, agent_space = agent.current.learner, agent.observation_space
    with torch.no_grad():  # target critics that expect failure everywhere, a near-zero alpha: V(s') ~ -0.5 < 0
        for p in learner.target_critic.parameters():
            p.zero_()
        for q in (learner.target_critic.q1, learner.target_critic.q2):
            q.net[-1].bias.fill_(-0.5)
        learner.log_alpha.fill_(-30.0)
    next_obs = obs_to_tensors(np.array([[0.2, 1.0]], np.float32), agent_space, torch.device("cpu"))

    def target(r: float, d: float) -> float:
        torch.manual_seed(0)  # the same a' ~ pi(s') for every call
        return float(learner.critic_target(next_obs, torch.tensor([r]), torch.tensor([d]))[0])

    cols = {}
    for kw in ({"inter_option_reward": False}, {}):
        cols[bool(kw)] = _option_columns(scripted_agent(**kw), xs, 0.0, "truncate")[0.7]
    ablation, plus_one = target(*cols[True]), target(*cols[False])
    continuing = target(0.0, 0.0)
    assert ablation == continuing < target(0.0, 1.0) == 0.0 < plus_one == 1.0


def _option_columns(agent: SSOCAgent, xs: list[float], reward: float, end: str) -> dict[float, tuple]:
    """Play ``xs`` (each step's reward ``reward``; the episode ends after the last step by ``end``: "fail" or
    "truncate") and return {x of s_t: (r_option, done_option)} for every transition in the new option's replay."""
    agent.begin_episode(training=True)
    for t in range(len(xs) - 1):
        obs, nxt = np.array([xs[t], 1.0], np.float32), np.array([xs[t + 1], 1.0], np.float32)
        last = t == len(xs) - 2
        agent.observe(obs, agent.act(obs), reward, nxt, last and end == "fail", last and end == "truncate", {})
    out: dict[float, tuple] = {}
    while len(out) < len(agent.buffer):  # sampling is with replacement: draw until every transition was seen
        b = agent.buffer.sample(len(agent.buffer))
        cols = zip(b.obs, b.extras["r_option"], b.extras["done_option"], strict=True)
        out.update({round(float(o[0]), 2): (round(float(r), 3), float(d)) for o, r, d in cols})
    return out


def test_every_handover_is_paid_at_once_on_beta_s_word():
    # the paper's rule: the new option acts where x > 0.5, and each step from there into a state the frozen option
    # takes is a hand-over, paid +1 and ended at once, whatever happens after it (the verified hand-over, which
    # waited to see, was tried and dropped: docs/results.md, "Tried and dropped")
    xs = [0.6, 0.2, 0.1, 0.3, 0.7, 0.2, 0.8, 0.1, 0.05]
    assert _option_columns(scripted_agent(), xs, -0.1, "fail") == {0.6: (1.0, 1.0), 0.7: (1.0, 1.0), 0.8: (1.0, 1.0)}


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
    # every env step counts: the loop's and the rollouts' (buffer D and held-out accuracy of both options)
    assert agent.side_env_steps >= 2 * cfg.bce_rollout_transitions
    assert summary["env_steps_total"] == summary["steps"] + agent.side_env_steps == summary["env_steps_total"]
    assert summary["env_steps_side"] == agent.side_env_steps and "env_steps_uncounted" not in summary


def test_rollouts_count_every_env_step():
    agent = SSOCAgent(*_drift_spaces(), tiny_config(algo="ssoc", max_options=2))
    before = agent.side_env_steps
    episodes = agent.rollout(150) + agent.rollout(0, seeds=[3, 4], heldout=True)
    assert agent.side_env_steps - before == sum(len(e["obs"]) for e in episodes) >= 150
    agent.close()


def _drift_spaces() -> tuple[gym.Space, gym.Space]:
    env = make_env("ssoc/Drift-v0")
    env.close()
    return env.observation_space, env.action_space


def test_refit_check_starts_are_disjoint_from_the_evaluations():
    """The refit check's held-out starts (its seeds, in an env with the evaluation's start jitter) share no episode
    with the evaluation's: no seed, no start pose; the evaluation's own 20 starts are distinct."""
    from ssoc.config import EVAL_SEED_OFFSET, heldout_env_kwargs

    cfg = tiny_config(algo="ssoc", env="ssoc/CorridorRays-v0", max_options=2, eval_episodes=20)
    env = make_env(cfg.env, 0, heldout_env_kwargs(cfg))
    agent = SSOCAgent(env.observation_space, env.action_space, cfg)
    check = agent.check_seeds(500)
    evals = [EVAL_SEED_OFFSET + ep for ep in range(cfg.eval_episodes)]
    assert not set(check) & set(evals)

    def start(seed: int) -> tuple:
        env.reset(seed=seed)
        x, y, heading = env.unwrapped._pose
        return round(x, 9), round(y, 9), round(heading, 9)

    eval_starts = {start(s) for s in evals}
    assert len(eval_starts) == cfg.eval_episodes  # distinct by default (eval_start_jitter_deg)
    assert not eval_starts & {start(s) for s in check}
    assert agent._env(heldout=True).unwrapped.start_heading_jitter_deg == cfg.eval_start_jitter_deg
    assert agent._env().unwrapped.start_heading_jitter_deg == 0.0  # buffer D: the training env's starts
    env.close()
    agent.close()


def two_option_config(**overrides) -> RunConfig:
    """Two options on Drift, both ended by their stop rules within 500 steps: the resume and branch tests' run."""
    base = dict(algo="ssoc", max_options=2, steps=500, lr=3e-3, alpha_min=0.01, option_max_steps=200,
                learning_starts=30, bce_rollout_transitions=80, bce_steps=10)  # fmt: skip
    return tiny_config(**{**base, **overrides})


def scalars_without_wall_clock(run_dir) -> list[str]:
    """scalars.csv's lines but the wall-clock seconds an option took (``..._seconds``)."""
    return [row for row in (run_dir / "scalars.csv").read_text().splitlines() if "_seconds," not in row]


@pytest.mark.parametrize("earlier_beta_td, anchor", [(False, 0.0), (True, 0.0), (True, 1.0)])
def test_ssoc_resume_mid_option_is_exact(tmp_path, earlier_beta_td, anchor):
    cfg = two_option_config(checkpoint_every=20, earlier_beta_td=earlier_beta_td, earlier_beta_anchor=anchor)
    full = Trainer(cfg, tmp_path / "full", progress=False)
    full.train()
    full.close()
    cut = Trainer(cfg, tmp_path / "cut", progress=False)
    cut.train(stop_after=330)  # interrupted while option 2 trains
    cut.close()
    resumed = Trainer(cfg, tmp_path / "cut", resume=True, progress=False)
    assert resumed.agent.k == 2
    assert (resumed.agent.options[0].anchor is not None) == (anchor > 0)  # buffer D restored from the checkpoint
    resumed.train()
    resumed.close()
    for a, b in zip(full.agent.options, resumed.agent.options, strict=True):
        for (k, x), y in zip(a.learner.state_dict().items(), b.learner.state_dict().values(), strict=True):
            assert torch.equal(x, y), k
        for (k, x), y in zip(a.beta.state_dict().items(), b.beta.state_dict().values(), strict=True):
            assert torch.equal(x, y), k  # with earlier_beta_td, option 1's beta stepped on after its freeze
    # the logs too: train/ means (the window travels in the checkpoint), the option's end metrics, the evaluation;
    # all but the wall-clock seconds an option took
    logs = [scalars_without_wall_clock(tmp_path / run) for run in ("full", "cut")]
    assert logs[0] == logs[1] and len(logs[0]) > 20


def test_a_resume_after_an_option_end_does_not_end_it_twice(tmp_path):
    """Killed after option 1's end and before the next scheduled checkpoint, a run resumes from the checkpoint
    written after the end (not the one before it): the end's refits and log rows are not repeated, and the resumed
    run's logs equal the uninterrupted run's."""
    cfg = two_option_config(checkpoint_every=1000)
    full = Trainer(cfg, tmp_path / "full", progress=False)
    full.train()
    full.close()
    rows = csv.DictReader((tmp_path / "full" / "scalars.csv").open())
    end_step = next(int(r["step"]) for r in rows if r["tag"] == "train/option_finished")
    assert 0 < end_step < 480
    cut = Trainer(cfg, tmp_path / "cut", progress=False)
    cut.train(stop_after=end_step + 15)  # option 2 is training; no checkpoint since the end
    cut.close()
    assert load_checkpoint(tmp_path / "cut" / "checkpoint.pt")["step"] == end_step
    resumed = Trainer(cfg, tmp_path / "cut", resume=True, progress=False)
    assert resumed.agent.k == 2 and not resumed.agent.option_end_pending
    resumed.train()
    resumed.close()
    logs = [scalars_without_wall_clock(tmp_path / run) for run in ("full", "cut")]
    assert logs[0] == logs[1]
    assert [h["option"] for h in resumed.agent.history] == [h["option"] for h in full.agent.history]


def test_option_end_checkpoint_branches_the_run_exactly(tmp_path):
    """option_end_checkpoints: option1-end.pt is the state at the episode where option 1's stop rule fired, before
    its refits (option 1 still in training, the end pending). A copy of the run with it as checkpoint.pt, resumed,
    replays the end's refits and the rest of the run bit for bit; with the field off no copy is kept."""
    cfg = two_option_config(checkpoint_every=50)
    full = Trainer(cfg, tmp_path / "full", progress=False)
    full.train()
    full.close()
    assert full.agent.finished and [h["option"] for h in full.agent.history] == [1, 2]
    assert {p.name for p in (tmp_path / "full").glob("option*-end.pt")} == {"option1-end.pt", "option2-end.pt"}
    snap = load_checkpoint(tmp_path / "full" / "option1-end.pt")
    assert snap["agent"]["option_end_pending"] and len(snap["agent"]["options"]) == 1
    assert snap["agent"]["stop_reason"] == "step_budget" and json.loads(snap["agent"]["history"]) == []
    branch = tmp_path / "branch"
    shutil.copytree(tmp_path / "full", branch)
    shutil.copyfile(branch / "option1-end.pt", branch / "checkpoint.pt")
    resumed = Trainer(cfg, branch, resume=True, progress=False)
    assert resumed.step == snap["step"] and resumed.agent.option_end_pending
    resumed.train()
    resumed.close()

    def timeless(history: list[dict]) -> list[dict]:
        return [{k: v for k, v in h.items() if k != "train_seconds"} for h in history]

    assert timeless(resumed.agent.history) == timeless(full.agent.history)
    for a, b in zip(full.agent.options, resumed.agent.options, strict=True):
        for (k, x), y in zip(a.learner.state_dict().items(), b.learner.state_dict().values(), strict=True):
            assert torch.equal(x, y), k
        for (k, x), y in zip(a.beta.state_dict().items(), b.beta.state_dict().values(), strict=True):
            assert torch.equal(x, y), k
    off = Trainer(dataclasses.replace(cfg, option_end_checkpoints=False), tmp_path / "off", progress=False)
    off.train()
    off.close()
    assert off.agent.finished and not list((tmp_path / "off").glob("option*-end.pt"))


def test_an_agent_outside_the_trainer_ends_its_option_at_once_or_at_the_next_episode():
    def fresh() -> SSOCAgent:  # option 1 of 2 in training, its step budget 3 (no update: learning_starts 100)
        cfg = tiny_config(algo="ssoc", max_options=2, option_max_steps=3, learning_starts=100, batch_size=4)
        env = make_env(cfg.env)
        return SSOCAgent(env.observation_space, env.action_space, cfg)

    agent = fresh()
    obs = np.array([0.1, 0.5], np.float32)
    agent.begin_episode(training=True)
    for t in range(3):
        metrics = agent.observe(obs, agent.act(obs), 0.0, obs, False, t == 2, {})
    assert metrics["option_finished"] == 1.0 and agent.k == 2 and not agent.option_end_pending
    deferred = fresh()
    deferred.defer_option_end = True
    deferred.begin_episode(training=True)
    for t in range(3):
        metrics = deferred.observe(obs, deferred.act(obs), 0.0, obs, False, t == 2, {})
    assert "option_finished" not in metrics and deferred.option_end_pending and deferred.k == 1
    deferred.begin_episode(training=False)  # an evaluation episode does not end it
    assert deferred.k == 1
    deferred.begin_episode(training=True)
    assert deferred.k == 2 and not deferred.option_end_pending


def test_new_option_warms_up_on_its_own_transitions():
    """Options 2+: the uniform-random warm-up and the first update wait for learning_starts transitions of the
    new option itself (each option is a fresh SAC learner with a fresh replay), not for environment steps."""
    agent = scripted_agent(learning_starts=3, batch_size=2)
    agent.current.learner.act = lambda obs, deterministic=False: np.array([0.77], np.float32)
    updates = []
    agent._update = lambda: updates.append(agent.own_steps) or {}
    xs = [0.0, 0.1, 0.2, 0.1, 0.6, 0.7, 0.8, 0.9, 0.95]  # 4 frozen steps, then 4 of the new option
    agent.begin_episode(training=True)
    new_actions = []
    for t in range(len(xs) - 1):
        obs, nxt = np.array([xs[t], 1.0], np.float32), np.array([xs[t + 1], 1.0], np.float32)
        a = agent.act(obs)
        if agent.act_info()["new_option_acts"]:
            new_actions.append(float(a[0]))
        agent.observe(obs, a, 0.0, nxt, False, False, {})
    assert agent.own_steps == 4 and agent.option_steps == 8
    assert [v == pytest.approx(0.77) for v in new_actions] == [False, False, False, True]
    assert updates == [3, 4]  # from the new option's 3rd own transition on
    env_rule = scripted_agent(learning_starts=3, ssoc_warmup="env")
    env_rule.option_steps, env_rule.own_steps = 3, 0
    assert not env_rule._warming_up()  # the rule before: 3 env steps of the phase end the warm-up


def _xs(buf: ReplayBuffer) -> set[float]:
    """The first observation entries of every transition in ``buf`` (sampling with replacement until seen)."""
    seen: set[float] = set()
    for _ in range(200):
        seen |= {round(float(x), 1) for x in buf.sample(len(buf)).obs[:, 0]}
    return seen


def test_replay_end_episode_commits_the_staged_tail():
    space = make_env("ssoc/Drift-v0").observation_space
    act = make_env("ssoc/Drift-v0").action_space
    buf = ReplayBuffer(space, act, 100, tail=2, seed=0)
    o = np.zeros(space.shape, np.float32)
    for x in (0.1, 0.2, 0.3):
        buf.add(o + x, np.zeros(1, np.float32), 0.0, o + x, False, False)
    assert len(buf) == 0 and buf.num_staged == 2
    buf.end_episode()  # the episode ended elsewhere: its last 2 transitions are the tail
    assert len(buf) == 2 and buf.num_staged == 0
    assert _xs(buf) == {0.2, 0.3}  # 0.1 fell out of the tail


def test_tail_of_an_episode_that_ends_under_a_frozen_option():
    """River Raid stores only each episode's last 25 transitions of the new option. When the episode ends while
    a frozen option acts, the new option's staged steps belong to that episode and are committed with it, not
    with a later episode's tail."""
    agent = scripted_agent(buffer_tail=2)
    play(agent, [0.0, 0.6, 0.7, 0.8, 0.2, 0.1])  # new option at 0.6, 0.7, 0.8; the episode ends under option 1
    assert len(agent.buffer) == 2 and agent.buffer.num_staged == 0
    assert _xs(agent.buffer) == {0.7, 0.8}
    play(agent, [0.9, 0.2])  # the next episode: one transition of the new option, truncated on the spot
    assert len(agent.buffer) == 3


@pytest.mark.parametrize("deterministic", [True, False])
def test_frozen_options_follow_the_runs_action_rule(deterministic):
    """One action rule (``eval_deterministic``) for the frozen options in training, the BCE rollouts and
    evaluation, so that beta's labels describe the policy that is evaluated."""
    agent = scripted_agent(eval_deterministic=deterministic)
    asked = []
    agent.execute = lambda obs, n=None, deterministic=True, **kw: (
        asked.append(deterministic) or (np.array([0.0], np.float32), 0, False)
    )
    play(agent, [0.0, 0.1, 0.2])
    agent.begin_episode(training=False)
    agent.act(np.array([0.0, 1.0], np.float32), explore=False)
    assert asked and set(asked) == {deterministic}


def test_option_figures_of_random_mazes_use_one_maze():
    from ssoc.agents.ssoc import FIGURE_LAYOUT_SEED, figure_env_kwargs

    cfg = tiny_config(algo="ssoc", env="ssoc/CorridorRays-v0", env_kwargs={"layout": "random"})
    kwargs = figure_env_kwargs(cfg)
    assert kwargs == {"layout": "random", "layout_seeds": [FIGURE_LAYOUT_SEED]} and cfg.env_kwargs == {
        "layout": "random"
    }
    env = make_env(cfg.env, 0, kwargs)
    assert {(env.reset(seed=s)[0] is not None) and env.unwrapped.layout_seed for s in range(4)} == {FIGURE_LAYOUT_SEED}
    fixed = tiny_config(algo="ssoc", env="ssoc/CorridorRays-v0")
    assert figure_env_kwargs(fixed) == {}


def _agent_with_frozen_options(n: int, **kw) -> SSOCAgent:
    """n options with random networks, options 1..n-1 frozen, option n in training."""
    cfg = tiny_config(algo="ssoc", max_options=n, learning_starts=0, batch_size=4, **kw)
    env = make_env(cfg.env)
    agent = SSOCAgent(env.observation_space, env.action_space, cfg)
    for _ in range(n - 1):
        agent.current.freeze()
        agent._begin_option()
    return agent


@pytest.mark.parametrize("rule", ["bottom_up", "top_down"])
def test_batched_selection_matches_execute(rule):
    """One rule, written once (selection.select): the batched form (the earlier betas' TD targets) picks for every
    row what execute picks for that state alone, under either selection rule."""
    torch.manual_seed(0)
    agent = _agent_with_frozen_options(3, ssoc_selection=rule)
    rng = np.random.default_rng(0)
    states = [np.array([rng.uniform(-1, 1), rng.uniform(0, 1)], np.float32) for _ in range(64)]
    obs_t = agent._obs(np.stack(states))
    # a threshold at the median of beta_1 over these states, so that both branches of the rule occur
    a1 = agent.options[0].learner.act_tensor(obs_t, True)
    p1 = torch.sigmoid(agent.options[0].beta(obs_t, agent.beta_action(agent.options[0], a1)))
    agent.set_config(dataclasses.replace(agent.cfg, beta_threshold=float(p1.median())))
    for n in (1, 2, 3):
        batched = agent.select_actions(obs_t, n)
        chosen = set()
        for s, a in zip(states, batched, strict=True):
            a_ref, i, _ = agent.execute(s, n=n, deterministic=True, need_flag=False)
            chosen.add(i)
            assert float(a[0]) == pytest.approx(float(a_ref[0]), abs=1e-6)
        if n > 1:
            assert len(chosen) > 1  # the case tests a mix of options, not one


def _batch(agent: SSOCAgent) -> dict:
    obs = agent._obs(np.array([[0.1, 1.0], [0.5, 0.5], [-0.3, 0.2], [0.9, 0.0]], np.float32))
    nxt = agent._obs(np.array([[0.2, 0.9], [0.6, 0.4], [-0.2, 0.1], [1.0, 0.0]], np.float32))
    return {
        "obs": obs,
        "next_obs": nxt,
        "action": torch.tensor([[0.3], [-0.5], [0.0], [0.9]]),
        "terminated": torch.tensor([0.0, 0.0, 1.0, 1.0]),
        "extras": {"r_beta": torch.tensor([0.0, 0.0, 1.0, 0.0])},  # row 3 fails, row 4 ends in success
    }


def test_earlier_beta_td_step_against_hand_computation():
    torch.manual_seed(0)
    agent = _agent_with_frozen_options(2, earlier_beta_td=True, gamma_beta=0.9)
    one = agent.options[0]
    b = _batch(agent)
    seen = []
    one.beta_target.forward = lambda o, a: (seen.append(a.clone()), torch.full((len(a),), 0.4))[1]
    with torch.no_grad():
        logits = one.beta(b["obs"], one.learner.to_unit_action(b["action"]))
    y = torch.tensor([0.0, 0.0, 1.0, 0.0]) + 0.9 * torch.tensor([1.0, 1.0, 0.0, 0.0]) * torch.sigmoid(torch.tensor(0.4))
    expected = torch.nn.functional.binary_cross_entropy_with_logits(logits, y)
    before = [p.clone() for p in one.beta.parameters()]
    policy_before = [p.clone() for p in one.learner.parameters()]
    loss = agent.ext.td_step(0, b)["beta_td_loss_1"]
    assert loss == pytest.approx(float(expected), rel=1e-5)
    # a_{t+1}: what option 1 alone takes at s_{t+1} by the run's action rule (the mean), as beta's input
    pi1 = one.learner.to_unit_action(one.learner.act_tensor(b["next_obs"], True).float())
    assert torch.allclose(seen[0], pi1)
    assert any(not torch.equal(p, q) for p, q in zip(before, one.beta.parameters(), strict=True))
    assert all(torch.equal(p, q) for p, q in zip(policy_before, one.learner.parameters(), strict=True))
    assert not any(p.requires_grad for p in one.beta.parameters())  # frozen again after its step


def test_earlier_beta_anchor_needs_earlier_beta_td():
    with pytest.raises(ConfigError, match="earlier_beta_anchor needs earlier_beta_td"):
        validate_config(RunConfig(algo="ssoc", earlier_beta_anchor=1.0))
    validate_config(RunConfig(algo="ssoc", earlier_beta_anchor=1.0, earlier_beta_td=True))


def test_anchor_buffer_is_labelled_rollouts_of_the_earlier_options():
    """Buffer D of beta_{1..i} (earlier_beta_anchor): exactly the episodes a rollout of options 1..i gives (the
    run's action rule), in order, labelled by eq. (bce_loss); built for every frozen option when option k begins."""
    torch.manual_seed(0)
    agent = _agent_with_frozen_options(2, earlier_beta_td=True, earlier_beta_anchor=1.0, bce_rollout_transitions=40)
    assert agent.options[0].anchor is not None and agent.current.anchor is None
    state = copy.deepcopy(agent.rng.bit_generator.state)
    buf, labels = agent.ext.anchor_buffer(1)
    agent.rng.bit_generator.state = state
    eps = agent.rollout(40, 1)
    assert len(buf) == len(labels) == sum(len(e["obs"]) for e in eps) >= 40
    expected = np.concatenate([bce_labels(len(e["obs"]), e["failed"], agent.cfg.gamma_beta) for e in eps])
    np.testing.assert_allclose(labels, expected)
    got = buf.get(np.arange(len(buf)))
    np.testing.assert_allclose(got.reward, expected)
    np.testing.assert_allclose(got.obs, np.stack([o for e in eps for o in e["obs"]]))
    np.testing.assert_allclose(got.action.reshape(-1), np.concatenate([np.ravel(a) for e in eps for a in e["actions"]]))
    assert any(e["failed"] for e in eps) and (labels > 0.5).any() and (labels < 0.5).any()  # both classes occur


def test_labelled_buffer_keeps_stacked_frames_of_short_episodes():
    """Frames stored once, with episodes of 1 to 9 steps (the frame ring's worst case: full stacks at each end)."""
    rng = np.random.default_rng(0)
    k, shape = 3, (4, 5, 1)
    space = gym.spaces.Box(0, 255, (k, *shape), np.uint8)
    act = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    episodes = []
    for T in (1, 2, 9, 1, 4):
        frames = rng.integers(0, 256, (T, *shape), dtype=np.uint8)
        obs = [np.stack([frames[max(t - j, 0)] for j in range(k - 1, -1, -1)]) for t in range(T)]  # FrameStack's
        episodes.append({"obs": obs, "actions": [rng.uniform(-1, 1, 1).astype(np.float32) for _ in range(T)]})
    labels = rng.uniform(0, 1, 17).astype(np.float32)
    buf = labelled_buffer(episodes, labels, space, act)
    got = buf.get(np.arange(17))
    np.testing.assert_array_equal(got.obs, np.stack([o for e in episodes for o in e["obs"]]))
    np.testing.assert_allclose(got.reward, labels)
    np.testing.assert_array_equal(buf.get(np.array([16, 0])).obs, got.obs[[16, 0]])
    with pytest.raises(ValueError, match="16 labels for 17 transitions"):
        labelled_buffer(episodes, labels[:16], space, act)
    with pytest.raises(IndexError, match="positions must lie in"):
        buf.get(np.array([17]))


def test_earlier_beta_anchor_step_against_hand_computation():
    """One anchored step: the loss is TD + w * BCE on a balanced batch of buffer D, in one Adam step."""
    torch.manual_seed(0)
    w = 0.7
    agent = _agent_with_frozen_options(2, earlier_beta_td=True, earlier_beta_anchor=w, gamma_beta=0.9)
    one = agent.options[0]
    b = _batch(agent)
    ref_beta, ref_opt_state = copy.deepcopy(one.beta), copy.deepcopy(one.beta_opt.state_dict())
    state = copy.deepcopy(agent.rng.bit_generator.state)
    out = agent.ext.td_step(0, b)
    # by hand, on a copy: the same batch of D (same rng draw), the same target
    agent.rng.bit_generator.state = state
    idx = balanced_indices(one.anchor_labels, agent.cfg.batch_size, agent.rng, agent.cfg.beta_threshold)
    d = one.anchor.get(idx)
    assert {float(y >= 0.5) for y in d.reward} == {0.0, 1.0}  # balanced: both classes in the batch
    with torch.no_grad():
        na = one.learner.to_unit_action(agent.select_actions(b["next_obs"], 1).float())
        y = b["extras"]["r_beta"] + 0.9 * (1 - b["terminated"]) * torch.sigmoid(ref_beta(b["next_obs"], na))
    ref_beta.requires_grad_(True)
    td = torch.nn.functional.binary_cross_entropy_with_logits(
        ref_beta(b["obs"], one.learner.to_unit_action(b["action"])), y
    )
    d_obs = agent._obs(d.obs)
    d_act = one.learner.to_unit_action(torch.as_tensor(d.action))
    bce = torch.nn.functional.binary_cross_entropy_with_logits(ref_beta(d_obs, d_act), torch.as_tensor(d.reward))
    assert out["beta_td_loss_1"] == pytest.approx(float(td.detach()), rel=1e-5)
    assert out["beta_anchor_loss_1"] == pytest.approx(float(bce.detach()), rel=1e-5)
    ref_optim = torch.optim.Adam(ref_beta.parameters(), lr=agent.cfg.lr)
    ref_optim.load_state_dict(ref_opt_state)
    ref_optim.zero_grad()
    (td + w * bce).backward()
    ref_optim.step()
    for p, q in zip(ref_beta.parameters(), one.beta.parameters(), strict=True):
        assert torch.allclose(p, q, atol=1e-7)


def test_earlier_beta_anchor_batch_is_balanced():
    torch.manual_seed(0)
    agent = _agent_with_frozen_options(2, earlier_beta_td=True, earlier_beta_anchor=1.0)
    one, seen = agent.options[0], []
    get = one.anchor.get
    one.anchor.get = lambda idx: (seen.append(np.asarray(idx)), get(idx))[1]
    agent.ext.td_step(0, _batch(agent))
    fails = one.anchor_labels[seen[0]] >= agent.cfg.beta_threshold
    assert len(seen[0]) == agent.cfg.batch_size
    assert fails.sum() == agent.cfg.batch_size // 2  # balanced, as the BCE refit: half of the batch fails


def test_earlier_beta_anchor_keeps_the_failures_of_options_1_to_i():
    """TD batches that never fail (the later option saves every episode) pull beta_1 down everywhere; the anchor
    keeps it above the threshold where option 1 alone fails (buffer D's terminal states)."""

    def run(anchor: float) -> float:
        torch.manual_seed(0)
        agent = _agent_with_frozen_options(
            2, earlier_beta_td=True, earlier_beta_anchor=1.0, lr=3e-3, bce_rollout_transitions=200
        )
        agent.set_config(dataclasses.replace(agent.cfg, earlier_beta_anchor=anchor))  # the same D, read or not
        one = agent.options[0]
        fail = np.flatnonzero(one.anchor_labels >= 0.9)
        assert len(fail) > 0
        rng = np.random.default_rng(1)
        for _ in range(300):
            s = rng.uniform([-1, 0], [1, 1], (8, 2)).astype(np.float32)
            b = {
                "obs": agent._obs(s),
                "next_obs": agent._obs(s),
                "action": torch.as_tensor(rng.uniform(-1, 1, (8, 1)).astype(np.float32)),
                "terminated": torch.ones(8),  # every episode ends here, none fails
                "extras": {"r_beta": torch.zeros(8)},
            }
            agent.ext.td_step(0, b)
        d = one.anchor.get(fail)
        with torch.no_grad():
            p = torch.sigmoid(one.beta(agent._obs(d.obs), one.learner.to_unit_action(torch.as_tensor(d.action))))
        return float(p.mean())

    assert run(0.0) < 0.5 < run(1.0)


@pytest.mark.parametrize("on", [False, True])
def test_earlier_betas_step_only_when_asked(on):
    torch.manual_seed(0)
    agent = _agent_with_frozen_options(3, earlier_beta_td=on)
    extras = {"r_option": 0.0, "done_option": 0.0, "r_beta": 0.0, "next_action_0": 0.1, "next_new_acts": 0.0}
    obs = np.array([0.1, 1.0], np.float32)
    for buf in (agent.buffer, agent.beta_buffer):
        for _ in range(4):
            buf.add(obs, np.array([0.2], np.float32), 0.0, obs, False, False, extras)
    before = [[p.clone() for p in o.beta.parameters()] for o in agent.options[:2]]
    m = agent._update()
    for o, ps in zip(agent.options[:2], before, strict=True):
        changed = any(not torch.equal(p, q) for p, q in zip(ps, o.beta.parameters(), strict=True))
        assert changed == on
    assert ("beta_td_loss_1" in m and "beta_td_loss_2" in m) == on


def test_segment_labels_by_hand():
    g = 0.5
    # only options 1..level act: the paper's labels of the whole episode
    idx, y = segment_labels([0, 0, 0, 0], True, 1, g)
    np.testing.assert_array_equal(idx, [0, 1, 2, 3])
    np.testing.assert_allclose(y, bce_labels(4, True, g))
    # option 1 for 6 steps, then option 2 to a failure: option 1 alone did not fail before step 6, so steps t with
    # 0.5^(6 - t) <= 0.1 (t <= 2) are known negatives; steps 3-5 (labels up to 0.5) are unknown; option 2's are not
    # beta_1's
    idx, y = segment_labels([0] * 6 + [1, 1], True, 1, g)
    np.testing.assert_array_equal(idx, [0, 1, 2])
    np.testing.assert_array_equal(y, [0, 0, 0])
    # option 2 hands back to option 1, which fails: exact labels of option 1 alone from the hand-back on
    idx, y = segment_labels([0, 0, 1, 0, 0], True, 1, g)
    np.testing.assert_array_equal(idx, [3, 4])
    np.testing.assert_allclose(y, [0.5, 1.0])
    # for beta_{1..2} the same episode is a rollout of options 1..2 alone
    idx, y = segment_labels([0, 0, 1, 0, 0], True, 2, g)
    np.testing.assert_allclose(y, bce_labels(5, True, g))
    # an unfailed end: zeros, or left out with bce_success_label="drop"
    assert segment_labels([2, 0, 0], False, 1, g)[1].tolist() == [0.0, 0.0]
    assert len(segment_labels([2, 0, 0], False, 1, g, drop_unfailed_end=True)[0]) == 0
    assert len(segment_labels([2, 2], True, 1, g)[0]) == 0


def test_refit_earlier_betas_changes_only_earlier_betas():
    torch.manual_seed(0)
    agent = _agent_with_frozen_options(3, bce_rollout_transitions=60, bce_steps=5)
    agent.current.freeze()
    betas = [[p.clone() for p in o.beta.parameters()] for o in agent.options]
    policies = [[p.clone() for p in o.learner.parameters()] for o in agent.options]
    stats = agent.refit_earlier_betas()
    assert set(stats) == {"refit_beta_1", "refit_beta_2"}
    for level in (1, 2):
        assert stats[f"refit_beta_{level}"]["states"] >= 60  # its own rollouts (D), plus the later options' labels
    for i, o in enumerate(agent.options):
        changed = any(not torch.equal(p, q) for p, q in zip(betas[i], o.beta.parameters(), strict=True))
        assert changed == (i < 2), i
        assert all(torch.equal(p, q) for p, q in zip(policies[i], o.learner.parameters(), strict=True))


def test_refit_earlier_betas_can_refit_one_level():
    """levels=[2] refits beta_{1..2} alone: beta_1 (and every policy) stays as it was; bad levels are refused."""
    torch.manual_seed(0)
    agent = _agent_with_frozen_options(3, bce_rollout_transitions=60, bce_steps=5)
    agent.current.freeze()
    betas = [[p.clone() for p in o.beta.parameters()] for o in agent.options]
    stats = agent.refit_earlier_betas(levels=[2])
    assert set(stats) == {"refit_beta_2"}
    for i, o in enumerate(agent.options):
        changed = any(not torch.equal(p, q) for p, q in zip(betas[i], o.beta.parameters(), strict=True))
        assert changed == (i == 1), i
    for bad in ([0], [3], [1, 4]):
        with pytest.raises(ValueError, match=r"levels must lie in 1..2"):
            agent.refit_earlier_betas(levels=bad)


def test_refit_earlier_betas_runs_when_an_option_ends():
    agent = _agent_with_frozen_options(2, bce_rollout_transitions=40, bce_steps=3, refit_earlier_betas=True)
    agent.set_config(dataclasses.replace(agent.cfg, max_options=3))  # option 2 is not the last one
    calls = []
    original = agent.ext.refit
    agent.ext.refit = lambda: (calls.append(agent.k), original())[1]
    agent.stop_reason, agent.option_updates = "step_budget", 5  # trained a little: kept
    agent._finish_option()  # option 2 ends: beta_1 is refit, then beta_{1,2}
    assert calls == [2]
    assert set(agent.history[-1]["earlier_betas"]) == {"refit_beta_1"}
    assert agent.history[-1]["bce_refit"] == "done"
    plain = _agent_with_frozen_options(2, bce_rollout_transitions=40, bce_steps=3)
    plain.stop_reason, plain.option_updates = "step_budget", 5
    plain._finish_option()
    assert "earlier_betas" not in plain.history[-1]
    # after the last option only if alpha_min finished it: the step budget stopped it half-trained, and the refit
    # would hand it states it never trained in
    last = _agent_with_frozen_options(2, bce_rollout_transitions=40, bce_steps=3, refit_earlier_betas=True)
    last.stop_reason, last.option_updates = "step_budget", 5
    last._finish_option()
    assert last.finished and "earlier_betas" not in last.history[-1]
    done = _agent_with_frozen_options(2, bce_rollout_transitions=40, bce_steps=3, refit_earlier_betas=True)
    done.stop_reason, done.option_updates = "alpha_min", 5
    done._finish_option()
    assert done.finished and set(done.history[-1]["earlier_betas"]) == {"refit_beta_1"}
    # with the check on, also after a budget-ended last option: a refit that hands it states it cannot handle
    # shortens the episodes and is undone
    checked = _agent_with_frozen_options(
        2, bce_rollout_transitions=40, bce_steps=3, refit_earlier_betas=True, refit_check_episodes=2
    )
    checked.stop_reason, checked.option_updates = "step_budget", 5
    checked._finish_option()
    assert checked.finished and set(checked.history[-1]["earlier_betas"]) == {"refit_beta_1", "check"}


@pytest.mark.parametrize("discard", [True, False])
def test_an_option_that_never_updated_is_discarded(discard, tmp_path):
    """Option 3 ends by the step budget without an update: by default the run ends with options 1..2 (no
    refit, no rollouts), and a checkpoint of that run loads with two options; with the flag off it is kept."""
    agent = _agent_with_frozen_options(3, bce_rollout_transitions=40, bce_steps=3, discard_untrained_options=discard)
    first_two = [o.learner for o in agent.options[:2]]
    rollouts = []
    original = agent.rollout
    agent.rollout = lambda *a, **kw: (rollouts.append(a), original(*a, **kw))[1]
    agent.stop_reason, agent.option_steps = "step_budget", agent.cfg.option_max_steps
    agent._finish_option()
    assert agent.finished
    assert agent.history[-1]["option"] == 3 and agent.history[-1]["updates"] == 0
    if discard:
        assert agent.k == 2 and [o.learner for o in agent.options] == first_two
        assert agent.history[-1]["discarded"].startswith("no update") and rollouts == []
        _, i, _ = agent.execute(np.array([0.1, 0.5], np.float32), deterministic=True, need_flag=False)
        assert i in (0, 1)
        again = _agent_with_frozen_options(1, bce_rollout_transitions=40, discard_untrained_options=discard)
        again.set_config(agent.cfg)
        again.load_state_dict(agent.state_dict())
        assert again.k == 2 and again.finished and again.history == agent.history
    else:
        assert agent.k == 3 and "discarded" not in agent.history[-1] and rollouts
    # an option with an update is kept whatever the flag
    kept = _agent_with_frozen_options(3, bce_rollout_transitions=40, bce_steps=3)
    kept.stop_reason, kept.option_updates = "step_budget", 1
    kept._finish_option()
    assert kept.k == 3 and "discarded" not in kept.history[-1]


def test_option_idle_steps_ends_an_option_that_updates_no_more():
    """option_idle_steps N: an option k > 1 ends after N steps of its phase without an update. With none at all
    ("no_updates") it is discarded; with updates but none in the last N steps ("idle": the earlier options stopped
    handing it states) it is kept. Option 1 is never ended so; 0 turns the rule off."""
    agent = _agent_with_frozen_options(3, option_idle_steps=100, option_max_steps=10_000)
    agent.option_steps, agent.option_updates = 99, 0
    agent._check_finished()
    assert agent.stop_reason is None
    agent.option_steps = 100
    agent._check_finished()
    assert agent.stop_reason == "no_updates"
    agent._finish_option()
    assert agent.finished and agent.k == 2 and agent.history[-1]["stop_reason"] == "no_updates"
    busy = _agent_with_frozen_options(3, option_idle_steps=100, option_max_steps=10_000)
    busy.option_steps, busy.option_updates, busy.last_update_step = 5000, 7, 4901
    busy._check_finished()
    assert busy.stop_reason is None  # 99 steps since its last update; alpha is still above alpha_min
    busy.option_steps = 5001
    busy._check_finished()
    assert busy.stop_reason == "idle"
    again = _agent_with_frozen_options(1, option_idle_steps=100, option_max_steps=10_000)
    again.set_config(busy.cfg)
    again.load_state_dict(busy.state_dict())
    assert again.last_update_step == 4901
    busy.set_config(dataclasses.replace(busy.cfg, bce_rollout_transitions=40, bce_steps=3))
    busy._finish_option()
    assert busy.finished and busy.k == 3 and "discarded" not in busy.history[-1]
    assert busy.history[-1]["stop_reason"] == "idle" and busy.history[-1]["updates"] == 7
    first = _agent_with_frozen_options(1, option_idle_steps=100, option_max_steps=10_000)
    first.option_steps, first.option_updates = 5000, 0
    first._check_finished()
    assert first.stop_reason is None
    off = _agent_with_frozen_options(3, option_max_steps=10_000)
    off.option_steps, off.option_updates = 5000, 0
    off._check_finished()
    assert off.stop_reason is None
    with pytest.raises(ConfigError, match="option_idle_steps needs discard_untrained_options"):
        validate_config(RunConfig(algo="ssoc", option_idle_steps=100, discard_untrained_options=False))


def test_an_update_restarts_the_idle_count():
    """last_update_step follows the option's own updates: the step of the phase at which the last one ran."""
    agent = _agent_with_frozen_options(2, beta_threshold=0.0, option_idle_steps=5, option_max_steps=10_000)
    obs = np.array([0.1, 0.5], np.float32)
    agent.begin_episode(training=True)
    before = (0, 0)
    for _ in range(8):  # beta~_1 = 1 everywhere (threshold 0): option 2 acts at every step
        agent.observe(obs, agent.act(obs), 0.0, obs, False, False, {})
        assert agent.act_info()["new_option_acts"]
        updated = agent.option_updates > before[0]
        assert agent.last_update_step == (agent.option_steps if updated else before[1])
        before = (agent.option_updates, agent.last_update_step)
    assert agent.option_updates > 0 and agent.last_update_step == 8 and agent.stop_reason is None


@pytest.mark.parametrize("lengths, kept", [((100.0, 50.0), False), ((50.0, 50.0), True), ((50.0, 80.0), True)])
def test_refit_check_undoes_a_refit_that_shortens_the_episodes(lengths, kept):
    """refit_check_episodes: the earlier betas' refit is kept only if options 1..k, run from the same held-out
    starts, are not shorter after it than before; otherwise beta_{1..i} and their targets are put back."""
    agent = _agent_with_frozen_options(
        2, bce_rollout_transitions=40, bce_steps=3, refit_earlier_betas=True, refit_check_episodes=3
    )
    agent.set_config(dataclasses.replace(agent.cfg, max_options=3))
    before = [p.clone() for p in agent.options[0].beta.parameters()]
    before_t = [p.clone() for p in agent.options[0].beta_target.parameters()]
    calls = iter(lengths)
    seen = []
    agent.ext.mean_length = lambda seeds: (seen.append(list(seeds)), next(calls))[1]
    out = agent.refit_earlier_betas()
    assert len(seen) == 2 and seen[0] == seen[1] and len(seen[0]) == 3  # paired: the same starts twice
    assert out["check"] == {"episodes": 3, "length_before": lengths[0], "length_after": lengths[1], "kept": kept}
    same = all(torch.equal(p, q) for p, q in zip(before, agent.options[0].beta.parameters(), strict=True))
    same_t = all(torch.equal(p, q) for p, q in zip(before_t, agent.options[0].beta_target.parameters(), strict=True))
    assert same == (not kept) and same_t == (not kept)


def test_refit_check_per_level_keeps_the_level_that_lengthens():
    """refit_check_scope="per_level": beta_1 is refit and checked first, then beta_{1..2} on its own. Here beta_1's
    refit shortens the episodes (undone) and beta_{1..2}'s lengthens them (kept); checked together, beta_1's loss
    would have undone both. Four checks, each paired on its own held-out starts."""
    torch.manual_seed(0)
    agent = _agent_with_frozen_options(
        3, bce_rollout_transitions=40, bce_steps=3, refit_earlier_betas=True, refit_check_episodes=2,
        refit_check_scope="per_level",
    )  # fmt: skip
    agent.current.freeze()
    params = [[p.clone() for p in o.beta.parameters()] for o in agent.options]
    calls = iter([100.0, 60.0, 100.0, 120.0])  # level 1: 100 -> 60 (undo); level 2: 100 -> 120 (keep)
    seen = []
    agent.ext.mean_length = lambda seeds: (seen.append(list(seeds)), next(calls))[1]
    out = agent.refit_earlier_betas()
    assert set(out) == {"refit_beta_1", "check_1", "refit_beta_2", "check_2"}
    assert out["check_1"] == {"episodes": 2, "length_before": 100.0, "length_after": 60.0, "kept": False}
    assert out["check_2"] == {"episodes": 2, "length_before": 100.0, "length_after": 120.0, "kept": True}
    assert len(seen) == 4 and seen[0] == seen[1] and seen[2] == seen[3]
    same = [all(torch.equal(p, q) for p, q in zip(params[i], o.beta.parameters(), strict=True))
            for i, o in enumerate(agent.options)]  # fmt: skip
    assert same == [True, False, True]  # beta_1 put back, beta_{1..2} refit, beta_{1..3} untouched
    together = _agent_with_frozen_options(
        3, bce_rollout_transitions=40, bce_steps=3, refit_earlier_betas=True, refit_check_episodes=2
    )
    together.current.freeze()
    params = [[p.clone() for p in o.beta.parameters()] for o in together.options]
    calls = iter([100.0, 60.0])
    together.ext.mean_length = lambda seeds: next(calls)
    assert together.refit_earlier_betas()["check"]["kept"] is False
    assert all(torch.equal(p, q) for o, ps in zip(together.options, params, strict=True)
               for p, q in zip(ps, o.beta.parameters(), strict=True))  # fmt: skip


def test_rollout_from_given_seeds_is_one_episode_each_and_repeatable():
    agent = _agent_with_frozen_options(2)
    a = agent.rollout(0, seeds=[3, 4, 5])
    b = agent.rollout(0, seeds=[3, 4, 5])
    assert len(a) == 3
    assert [len(e["obs"]) for e in a] == [len(e["obs"]) for e in b]
    assert all(np.array_equal(x, y) for e, f in zip(a, b, strict=True) for x, y in zip(e["obs"], f["obs"], strict=True))
    check = EarlierBetas(agent)  # the refit check's measure (an extension beyond the paper)
    assert check.mean_length([3, 4, 5]) == pytest.approx(np.mean([len(e["obs"]) for e in a]))
    assert check.mean_length([]) != check.mean_length([])  # nan: no episodes, no length


@pytest.mark.parametrize("budget, steps", [("all", 400), ("loop", 250)])
def test_the_budget_counts_the_rollouts_unless_told_otherwise(tmp_path, budget, steps):
    """budget_steps="all" (the default): the step budget is env_steps_total, the loop's steps plus the rollouts';
    "loop": the loop's steps alone (runs before 2026-12-22). Either way the summary says what was taken."""
    cfg = two_option_config(steps=steps, budget_steps=budget, option_max_steps=150)
    trainer = Trainer(cfg, tmp_path / "run", progress=False)
    summary = trainer.train()
    trainer.close()
    side = summary["env_steps_side"]
    assert not summary["agent_finished"] and side > 0 and summary["budget_steps"] == budget
    assert summary["env_steps_total"] == summary["steps"] + side
    if budget == "all":
        assert summary["env_steps_total"] == steps > summary["steps"]
    else:
        assert summary["steps"] == steps < summary["env_steps_total"]


# ------------------------------------------------------------------ the plateau stop rule (issue 40)
def _plateau_agent(**kw) -> SSOCAgent:
    cfg = tiny_config(algo="ssoc", max_options=2, stop_rule="plateau", stop_patience=2, stop_min_updates=5,
                      eval_every=50, best_metric="length", **kw)  # fmt: skip
    env = make_env(cfg.env)
    return SSOCAgent(env.observation_space, env.action_space, cfg)


def test_plateau_rule_ends_an_option_after_patience_evaluations_without_a_new_best():
    agent = _plateau_agent()
    opt = agent.current
    agent.option_updates = 0
    agent.evaluated({"return_mean": -1.0, "length_mean": 99.0})  # in its warm-up: not counted
    assert agent.stop.best is None and agent.stop_reason is None
    agent.option_updates = 3
    for length in (10.0, 30.0, 20.0):  # a best at 30, then one below it
        agent.evaluated({"return_mean": -1.0, "length_mean": length})
    assert agent.stop.best == (30.0, 30.0) and agent.stop.stale == 1 and agent.stop_reason is None
    agent.evaluated({"return_mean": -1.0, "length_mean": 25.0})  # patience used up, but only 3 updates (< 5)
    assert agent.stop_reason is None
    agent.option_updates = 6
    agent.evaluated({"return_mean": -1.0, "length_mean": 29.0})
    assert agent.stop_reason == "plateau" and agent.current is opt
    agent.option_updates = 0
    agent._check_finished()  # alpha_min is not the rule here: alpha far above it changes nothing either way
    assert agent.stop_reason == "plateau"


def test_plateau_rule_freezes_the_option_as_it_was_at_its_best_evaluation():
    torch.manual_seed(0)
    agent = _plateau_agent(bce_rollout_transitions=40, bce_steps=2)
    opt = agent.current
    agent.option_updates = 10
    agent.evaluated({"return_mean": -1.0, "length_mean": 50.0})
    at_best = {k: v.clone() for k, v in opt.learner.state_dict().items()}
    beta_at_best = {k: v.clone() for k, v in opt.beta.state_dict().items()}
    with torch.no_grad():  # training goes on after the best evaluation
        for p in list(opt.learner.parameters()) + list(opt.beta.parameters()):
            p.add_(0.5)
    for length in (40.0, 45.0):
        agent.evaluated({"return_mean": -1.0, "length_mean": length})
    assert agent.stop_reason == "plateau"
    agent._finish_option()
    assert all(torch.equal(v, at_best[k]) for k, v in opt.learner.state_dict().items())
    stats = agent.history[-1]
    assert stats["stop_reason"] == "plateau" and stats["stop_restored_best"] == 50.0
    # refit_first_beta is off (the tiny config's default): option 1's beta is its best copy, untouched by a refit
    assert stats["bce_refit"].startswith("skipped")
    assert all(torch.equal(v, beta_at_best[k]) for k, v in opt.beta.state_dict().items())
    assert agent.k == 2 and agent.stop.best is None  # the next option starts afresh


def test_plateau_rule_state_survives_a_checkpoint():
    agent = _plateau_agent()
    agent.option_updates = 4
    for length in (12.0, 11.0):
        agent.evaluated({"return_mean": -1.0, "length_mean": length})
    again = _plateau_agent()
    again.load_state_dict(agent.state_dict())
    assert (again.stop.best, again.stop.stale, again.stop.best_step) == ((12.0, 12.0), 1, agent.stop.best_step)
    assert all(torch.equal(v, agent.stop.weights["learner"][k]) for k, v in again.stop.weights["learner"].items())


def test_plateau_rule_sees_longer_failing_episodes_as_better_under_the_return():
    """On a 0/-1 task every failing episode returns -1: ranked by the return alone (best_metric's default) nothing
    would ever beat the first evaluation; the length breaks the tie."""
    agent = _plateau_agent()
    agent.set_config(dataclasses.replace(agent.cfg, best_metric="return"))
    agent.stop.metric = "return"
    agent.option_updates = 10
    for length in (12.0, 40.0, 90.0):
        agent.evaluated({"return_mean": -1.0, "length_mean": length})
    assert agent.stop.best == (-1.0, 90.0) and agent.stop.stale == 0 and agent.stop_reason is None
    agent.evaluated({"return_mean": 0.0, "length_mean": 50.0})  # a success ranks first, shorter or not
    assert agent.stop.best == (0.0, 50.0)


def test_plateau_rule_needs_periodic_evaluations():
    with pytest.raises(ConfigError, match="stop_rule=plateau reads the periodic evaluations"):
        validate_config(RunConfig(algo="ssoc", stop_rule="plateau", eval_every=0))


def test_a_plateau_run_trains_end_to_end(tmp_path):
    cfg = two_option_config(stop_rule="plateau", stop_patience=1, stop_min_updates=1, eval_every=40,
                            eval_episodes=2, alpha_min=1e-9)  # fmt: skip
    trainer = Trainer(cfg, tmp_path / "run", progress=False)
    trainer.train()
    trainer.close()
    options = json.loads((tmp_path / "run" / "options.json").read_text())
    assert options[0]["stop_reason"] == "plateau" and "stop_restored_best" in options[0]
