import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from conftest import full_and_resumed, tiny_config
from ssoc.agents.sac import SACConfig
from ssoc.agents.soc import OPTION_KEY, SOCAgent, SOCLearner, termination_loss
from ssoc.config import RunConfig
from ssoc.envs.factory import make_env
from ssoc.nets import EncoderConfig
from ssoc.trainer import evaluate

OBS = gym.spaces.Box(-1, 1, (3,), np.float32)
BOX = gym.spaces.Box(-2, 2, (1,), np.float32)


def tiny(action_space, n=2, lr=3e-4, **kw) -> SOCLearner:
    cfg = SACConfig(hidden=(8,), action_embed=4, lr=lr, encoder=EncoderConfig(mlp_hidden=(8,)))
    return SOCLearner(OBS, action_space, n, cfg, **kw)


def hand_batch(option: torch.Tensor, **extra: torch.Tensor) -> dict:
    """The 4-transition batch of the by-hand update tests (3-d vector observations, options ``option``)."""
    return {
        "obs": {"obs": torch.randn(4, 3)},
        "next_obs": {"obs": torch.randn(4, 3)},
        "action": torch.tensor([[0.5], [-1.0], [0.0], [1.5]]),
        "reward": torch.tensor([0.5, -1.0, 0.0, 0.2]),
        "terminated": torch.tensor([0.0, 1.0, 0.0, 0.0]),
        "weights": torch.ones(4),
        "extras": {OPTION_KEY: option.float()},
        **extra,
    }


def sampled(action_space, n=2, **kw) -> SOCLearner:
    """The estimator of runs made before issue 18: one sampled action per option, target critics."""
    return tiny(action_space, n, option_value="sampled", **kw)


def by_option(table: torch.Tensor):
    """A head that outputs row o of ``table`` for option o, whatever the state."""
    return lambda s, cond, *_: table[cond.argmax(1)]


def test_discrete_option_values_by_hand():
    learner = sampled(gym.spaces.Discrete(2))
    with torch.no_grad():
        learner.log_alpha.fill_(np.log(0.5))
    p = torch.tensor([[0.5, 0.5], [0.9, 0.1]])  # pi(.|s, o) per option
    q1, q2 = torch.tensor([[1.0, 2.0], [0.0, 4.0]]), torch.tensor([[1.5, 1.0], [1.0, 3.0]])  # min: [1,1], [0,3]
    learner.actor.forward = lambda s, cond: (p[cond.argmax(1)], p[cond.argmax(1)].log())
    learner.target_critic.forward = lambda s, cond: (q1[cond.argmax(1)], q2[cond.argmax(1)])
    s = torch.randn(3, learner.encoder.out_dim)
    q_omega = learner.option_values(s, s, learner.target_critic)
    qmin = np.array([[1.0, 1.0], [0.0, 3.0]])
    expected = (p.numpy() * (qmin - 0.5 * np.log(p.numpy()))).sum(-1)  # E_a[Q - alpha log pi], exact
    torch.testing.assert_close(q_omega, torch.tensor(np.tile(expected, (3, 1)), dtype=torch.float32))


def test_sampled_critic_target_by_hand(monkeypatch):
    learner = sampled(BOX, n=2, option_temperature=0.5)
    q = torch.tensor([[1.0, 0.0], [-1.0, 2.0], [0.5, 0.5]])  # Q_Omega(s', o) from the target critics
    beta = torch.tensor([[0.2, 0.9], [0.5, 0.1], [1.0, 0.0]])  # beta(s', o)
    monkeypatch.setattr(learner, "option_values", lambda *a: q)
    monkeypatch.setattr(learner, "termination_probs", lambda s: beta)
    option = torch.tensor([0, 1, 1])
    r, d = torch.tensor([0.5, -1.0, 0.0]), torch.tensor([0.0, 1.0, 0.0])
    y = learner.critic_target({"obs": torch.randn(3, 3)}, r, d, option)

    qn, bn = q.numpy().astype(np.float64), beta.numpy().astype(np.float64)
    pi = np.exp(qn / 0.5) / np.exp(qn / 0.5).sum(1, keepdims=True)  # softmax(Q_Omega / alpha_Omega)
    v = (pi * qn).sum(1)  # V_Omega(s') = E_{o ~ pi_Omega}[Q_Omega(s', o)]
    o = option.numpy()
    u = (1 - bn[range(3), o]) * qn[range(3), o] + bn[range(3), o] * v  # U(s', o)
    expected = r.numpy() + 0.99 * (1 - d.numpy()) * u
    assert expected[1] == -1.0  # terminal: no bootstrap
    assert np.isclose(u[2], 0.5)  # equal option values: V = Q whatever beta
    torch.testing.assert_close(y, torch.tensor(expected, dtype=torch.float32))


def test_sampled_update_regresses_on_the_arrival_target_and_moves_beta_by_the_advantage(monkeypatch):
    """The critic loss of ``update`` is the squared error to r + gamma (1 - terminated) U(s', o_t), with
    Q_Omega(s', .) from the *target* critics and truncated samples bootstrapped; its termination step lowers
    beta(s', o_t) where Q_Omega(s', o_t) - V_Omega(s') + xi > 0 and raises it elsewhere."""
    torch.manual_seed(0)
    learner = sampled(BOX, n=2, option_temperature=0.5, termination_margin=0.05)
    q = torch.tensor([[1.0, 0.0], [-1.0, 2.0], [0.5, 0.5], [0.0, 3.0]])  # Q_Omega(s', o)
    beta_logits = torch.zeros(4, 2, requires_grad=True)  # beta(s', o) = 0.5 everywhere, as a leaf we can watch

    def option_values(s_actor, s_critic, critic):
        assert critic is learner.target_critic
        return q

    monkeypatch.setattr(learner, "option_values", option_values)
    monkeypatch.setattr(learner, "termination_probs", lambda s: torch.sigmoid(beta_logits))
    option = torch.tensor([0, 1, 1, 0])
    batch = hand_batch(option, truncated=torch.tensor([0.0, 0.0, 1.0, 0.0]))  # truncation bootstraps all the same
    with torch.no_grad():
        s = learner.encoder(batch["obs"])
        q1, q2 = learner.critic(s, learner.to_unit_action(batch["action"]), learner.onehot(option))
    m = learner.update(batch)

    qn = q.numpy().astype(np.float64)
    pi = np.exp(qn / 0.5) / np.exp(qn / 0.5).sum(1, keepdims=True)
    v = (pi * qn).sum(1)
    q_o = qn[range(4), option.numpy()]
    y = batch["reward"].numpy() + 0.99 * (1 - batch["terminated"].numpy()) * (0.5 * q_o + 0.5 * v)
    q1n, q2n = q1.numpy().astype(np.float64), q2.numpy().astype(np.float64)
    assert np.isclose(m["critic_loss"], 0.5 * (((q1n - y) ** 2).mean() + ((q2n - y) ** 2).mean()), rtol=1e-5)
    # termination: gradient of mean[(1 - d) beta (A + xi)] w.r.t. the logit of beta(s', o_t), beta = 0.5
    grad = beta_logits.grad.numpy()
    expected = (1 - batch["terminated"].numpy()) * 0.25 * (q_o - v + 0.05) / 4
    torch.testing.assert_close(grad[range(4), option.numpy()], expected.astype(np.float32))
    assert not grad[range(4), 1 - option.numpy()].any()  # the options not stored get no termination gradient


@pytest.mark.parametrize(
    "q_omega, falls",
    [
        (0.0, True),  # Q_Omega - V_Omega + xi = +0.55: the option is better than the average choice, keep it
        (-0.53, True),  # -0.03 + xi = +0.02: slightly worse, within the margin, keep it
        (-0.6, False),  # -0.1 + xi = -0.05: worse by more than the margin, terminate
    ],
)
def test_termination_loss_direction(q_omega, falls):
    """Minimising beta(s', o) (Q_Omega(s', o) - V_Omega(s') + xi) lowers beta where the bracket is > 0."""
    torch.manual_seed(0)
    learner = tiny(BOX, n=2, termination_margin=0.05)
    s = torch.randn(1, learner.encoder.out_dim)
    q, v, option = torch.tensor([q_omega]), torch.tensor([-0.5]), 1
    before = float(learner.termination_probs(s)[0, option].detach())
    for _ in range(5):
        loss = termination_loss(learner.termination_probs(s)[:, option], q, v, torch.zeros(1), 0.05)
        learner.termination_opt.zero_grad()
        loss.backward()
        learner.termination_opt.step()
    after = float(learner.termination_probs(s)[0, option].detach())
    assert (after < before) == falls


def test_no_termination_gradient_at_terminal_states():
    learner = tiny(BOX, n=2)
    beta = learner.termination_probs(torch.randn(3, learner.encoder.out_dim))[:, 0]
    termination_loss(beta, torch.zeros(3), torch.ones(3), torch.ones(3), 0.01).backward()
    assert all(not p.grad.any() for p in learner.termination.parameters())


def test_learned_critic_target_by_hand(monkeypatch):
    """Learned option values: the critic target reads the *target* value head V'(s', .), the option policy its
    softmax, and a termination pays the deliberation cost eta."""
    learner = tiny(BOX, n=2, option_temperature=0.5, deliberation_cost=0.1)
    assert learner.target_critic is None and learner.value is not None
    v_target = torch.tensor([[1.0, 0.0], [-1.0, 2.0], [0.5, 0.5]])  # V'(s', o)
    beta = torch.tensor([[0.2, 0.9], [0.5, 0.1], [1.0, 0.0]])

    def learned_values(s, target=False):
        return v_target if target else torch.zeros(3, 2)

    monkeypatch.setattr(learner, "learned_values", learned_values)
    monkeypatch.setattr(learner, "termination_probs", lambda s: beta)
    option = torch.tensor([0, 1, 0])
    r, d = torch.tensor([0.5, -1.0, 0.0]), torch.tensor([0.0, 1.0, 0.0])
    y = learner.critic_target({"obs": torch.randn(3, 3)}, r, d, option)

    vn, bn, o = v_target.numpy().astype(np.float64), beta.numpy().astype(np.float64), option.numpy()
    pi = np.exp(vn / 0.5) / np.exp(vn / 0.5).sum(1, keepdims=True)
    v_omega = (pi * vn).sum(1)
    u = (1 - bn[range(3), o]) * vn[range(3), o] + bn[range(3), o] * (v_omega - 0.1)
    assert np.isclose(u[2], 0.5 - 0.1)  # equal options, beta 1: the option value less the deliberation cost
    expected = r.numpy() + 0.99 * (1 - d.numpy()) * u
    torch.testing.assert_close(y, torch.tensor(expected, dtype=torch.float32))


def test_learned_update_by_hand(monkeypatch):
    """One ``update`` with learned option values: the critic regresses on the target head V', V(s, o) on the
    one-sample soft value of every option from the *online* critics, and beta(s', o_t) moves by the online
    head's advantage plus xi + eta."""
    torch.manual_seed(0)
    learner = tiny(BOX, n=2, option_temperature=0.5, termination_margin=0.05, deliberation_cost=0.02)
    v_target = torch.tensor([[1.0, 0.0], [-1.0, 2.0], [0.5, 0.5], [0.0, 3.0]])  # V'(s', .) -> critic target
    v_online = torch.tensor([[0.0, 1.0], [2.0, -1.0], [0.3, 0.1], [3.0, 0.0]])  # V(s', .) -> termination
    soft_q = torch.tensor([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0.7, 0.8]])  # min Q - alpha log pi at s
    beta_logits = torch.zeros(4, 2, requires_grad=True)
    head = learner.value

    def learned_values(s, target=False):
        if target:
            return v_target
        if torch.is_grad_enabled():  # V's regression at s: the real head, so that it can be trained
            return head(s.detach())
        return v_online  # the advantage at s' (computed without gradients)

    def option_values(s_actor, s_critic, critic):
        assert critic is learner.critic  # V's target: the online critics
        return soft_q

    monkeypatch.setattr(learner, "learned_values", learned_values)
    monkeypatch.setattr(learner, "option_values", option_values)
    monkeypatch.setattr(learner, "termination_probs", lambda s: torch.sigmoid(beta_logits))
    option = torch.tensor([0, 1, 1, 0])
    batch = hand_batch(option)
    with torch.no_grad():
        s = learner.encoder(batch["obs"])
        q1, q2 = learner.critic(s, learner.to_unit_action(batch["action"]), learner.onehot(option))
    value_before = head(s).detach().double().numpy()
    target_before = [p.clone() for p in learner.target_value.parameters()]
    m = learner.update(batch)

    o, done = option.numpy(), batch["terminated"].numpy()
    vt = v_target.numpy().astype(np.float64)
    pi = np.exp(vt / 0.5) / np.exp(vt / 0.5).sum(1, keepdims=True)
    u = 0.5 * vt[range(4), o] + 0.5 * ((pi * vt).sum(1) - 0.02)
    y = batch["reward"].numpy() + 0.99 * (1 - done) * u
    q1n, q2n = q1.numpy().astype(np.float64), q2.numpy().astype(np.float64)
    assert np.isclose(m["critic_loss"], 0.5 * (((q1n - y) ** 2).mean() + ((q2n - y) ** 2).mean()), rtol=1e-5)
    # V(s, o) for both options of every sample, towards the online soft values
    assert np.isclose(m["value_loss"], 0.5 * ((value_before - soft_q.numpy()) ** 2).mean(), rtol=1e-5)
    vo = v_online.numpy().astype(np.float64)
    pi_o = np.exp(vo / 0.5) / np.exp(vo / 0.5).sum(1, keepdims=True)
    adv = vo[range(4), o] - (pi_o * vo).sum(1)
    grad = beta_logits.grad.numpy()
    expected = (1 - done) * 0.25 * (adv + 0.05 + 0.02) / 4
    torch.testing.assert_close(grad[range(4), o], expected.astype(np.float32))
    assert np.isclose(m["advantage"], adv.mean(), rtol=1e-5)
    # the target head trails the online one by polyak averaging
    for p, tp, before in zip(head.parameters(), learner.target_value.parameters(), target_before, strict=True):
        torch.testing.assert_close(tp, 0.995 * before + 0.005 * p)


def noisy_equal_options(learner: SOCLearner, monkeypatch, noise: float) -> None:
    """Every option has soft value 0 at every state, but a single action sample of it is N(0, noise^2): the
    policy's sample a ~ N(0, noise^2), log pi = 0 and Q_U(s, o, a) = a."""

    def sample(s, cond, deterministic=False):
        return noise * torch.randn(s.shape[0], 1), torch.zeros(s.shape[0])

    monkeypatch.setattr(learner.actor, "sample", sample)
    critic_q = lambda s, a, cond: (a.squeeze(1), a.squeeze(1))  # noqa: E731
    monkeypatch.setattr(learner.critic, "forward", critic_q)
    if learner.target_critic is not None:
        monkeypatch.setattr(learner.target_critic, "forward", critic_q)


def mean_beta_after_termination_steps(learner: SOCLearner, next_obs: dict, option: torch.Tensor) -> tuple:
    """Mean advantage A(s', o_t) the termination loss sees, and mean beta before / after 20 of its steps."""
    done = torch.zeros(len(option))
    margin = learner.termination_margin + learner.deliberation_cost
    with torch.no_grad():
        t = learner.arrival_terms(next_obs, option)
    before = float(t["beta"].mean())
    for _ in range(20):
        t = learner.arrival_terms(next_obs, option)
        loss = termination_loss(t["beta"], t["adv_q"], t["adv_v"], done, margin)
        learner.termination_opt.zero_grad()
        loss.backward()
        learner.termination_opt.step()
    with torch.no_grad():
        after = float(learner.arrival_terms(next_obs, option)["beta"].mean())
    return float((t["adv_q"] - t["adv_v"]).mean()), before, after


@pytest.mark.parametrize("noise", [0.1, 0.3])
def test_single_sample_option_values_bias_the_advantage_and_push_beta_up(monkeypatch, noise):
    """Issue 18, reproduced: with three options of equal value, Q_Omega from one noisy action sample and V_Omega
    the softmax over those same samples give a negative mean advantage (about -0.05 at noise 0.1, -0.23 at 0.3,
    alpha_Omega 0.1), far beyond xi = 0.01, and the termination loss raises beta."""
    torch.manual_seed(0)
    learner = sampled(BOX, n=3, lr=1e-2)
    noisy_equal_options(learner, monkeypatch, noise)
    next_obs = {"obs": torch.rand(3000, 3) * 2 - 1}
    option = torch.randint(0, 3, (3000,))
    advantage, before, after = mean_beta_after_termination_steps(learner, next_obs, option)
    assert advantage < -0.3 * noise - learner.termination_margin
    assert after > before + 0.1


def test_learned_option_values_remove_the_bias(monkeypatch):
    """The same noisy equal options: V(s, o) regressed on the one-sample targets converges to their mean, so the
    advantage is ~0 (|mean| well below xi) and the termination loss, with its margin, lowers beta."""
    torch.manual_seed(0)
    noise = 0.3
    learner = tiny(BOX, n=3, lr=1e-2)
    noisy_equal_options(learner, monkeypatch, noise)
    for i in range(400):  # V's regression on replay states, with fresh action samples each step
        if i == 200:  # a smaller step for the last half: less of Adam's own jitter left in V
            learner.value_opt.param_groups[0]["lr"] = 1e-3
        s = learner.encoder({"obs": torch.rand(64, 3) * 2 - 1}).detach()
        loss = learner.value_loss(s, s, torch.ones(64))
        learner.value_opt.zero_grad()
        loss.backward()
        learner.value_opt.step()
    learner.target_value.load_state_dict(learner.value.state_dict())
    next_obs = {"obs": torch.rand(3000, 3) * 2 - 1}
    option = torch.randint(0, 3, (3000,))
    advantage, before, after = mean_beta_after_termination_steps(learner, next_obs, option)
    assert abs(advantage) < 0.2 * learner.termination_margin
    assert after < before - 0.1


def test_option_choice_reads_the_learned_values(monkeypatch):
    learner = tiny(BOX, n=3, option_temperature=0.5)
    v = torch.tensor([[0.0, 1.0, 0.5]])
    monkeypatch.setattr(learner, "learned_values", lambda s, target=False: v)
    feats = learner.features({"obs": torch.zeros(1, 3)})
    torch.testing.assert_close(learner.option_probs(feats), torch.softmax(v / 0.5, -1))
    torch.testing.assert_close(learner.option_probs(feats, greedy=True), torch.tensor([[0.0, 1.0, 0.0]]))


def test_learned_values_for_discrete_actions_use_the_exact_expectation():
    torch.manual_seed(0)
    learner = tiny(gym.spaces.Discrete(3), n=2)
    s = torch.randn(5, learner.encoder.out_dim)
    a, b = learner.value_loss(s, s, torch.ones(5)), learner.value_loss(s, s, torch.ones(5))
    assert torch.equal(a, b)  # no action sampling in V's target
    assert learner.learned_values(s).shape == (5, 2)


@pytest.mark.parametrize("space", [BOX, gym.spaces.Discrete(3)])
def test_option_onehot_conditions_every_head(space):
    torch.manual_seed(0)
    learner = tiny(space, n=3)
    s = torch.randn(1, learner.encoder.out_dim)
    o0, o1 = learner.onehot(torch.tensor([0])), learner.onehot(torch.tensor([1]))
    if learner.discrete:
        assert not torch.allclose(learner.actor(s, o0)[0], learner.actor(s, o1)[0])
        assert not torch.allclose(learner.critic.q1(s, o0), learner.critic.q1(s, o1))
    else:
        assert not torch.allclose(learner.actor(s, o0)[0], learner.actor(s, o1)[0])
        a = torch.zeros(1, 1)
        assert not torch.allclose(learner.critic.q1(s, a, o0), learner.critic.q1(s, a, o1))
    beta = learner.termination_probs(s)[0]
    assert beta.shape == (3,) and len(set(beta.tolist())) == 3
    # one update on a batch that stores o_t runs for both action kinds
    act = torch.zeros(4, 1) if not learner.discrete else torch.tensor([0, 1, 2, 0])
    batch = {
        "obs": {"obs": torch.randn(4, 3)},
        "next_obs": {"obs": torch.randn(4, 3)},
        "action": act,
        "reward": torch.zeros(4),
        "terminated": torch.tensor([0.0, 0.0, 1.0, 0.0]),
        "weights": torch.ones(4),
        "extras": {OPTION_KEY: torch.tensor([0.0, 1.0, 2.0, 1.0])},
    }
    before = [p.clone() for p in learner.termination.parameters()]
    m = learner.update(batch)
    assert {"critic_loss", "actor_loss", "termination_loss", "beta", "advantage", "option_policy_entropy"} <= m.keys()
    assert {"value_loss", "option_value"} <= m.keys()
    assert m["td_error"].shape == (4,)
    assert any(not torch.equal(a, b) for a, b in zip(before, learner.termination.parameters(), strict=True))


def soc_agent(**kw) -> SOCAgent:
    cfg = tiny_config(algo="soc", max_options=2, learning_starts=1000, **kw)
    env = make_env(cfg.env)
    return SOCAgent(env.observation_space, env.action_space, cfg)


def play(agent: SOCAgent, steps: int) -> list[int]:
    agent.begin_episode(training=True)
    options, obs = [], np.zeros(2, np.float32)
    for t in range(steps):
        a = agent.act(obs)
        options.append(agent.act_info()["option"])
        nxt = np.array([0.01 * t, 1.0], np.float32)
        agent.observe(obs, a, 0.0, nxt, False, t == steps - 1, {})
        obs = nxt
    return options


def test_call_and_return_execution(monkeypatch):
    torch.manual_seed(0)
    agent = soc_agent()
    never = lambda s: torch.zeros(s.shape[0], 2)  # noqa: E731
    monkeypatch.setattr(agent.learner, "termination_probs", never)
    options = play(agent, 12)
    assert len(set(options)) == 1  # never terminates: one option for the whole episode
    info = agent.episode_info()
    assert info["termination_rate"] == 0.0 and info["mean_option_duration"] == 12.0
    assert info[f"frac_option_{options[0] + 1}"] == 1.0

    always = lambda s: torch.ones(s.shape[0], 2)  # noqa: E731
    monkeypatch.setattr(agent.learner, "termination_probs", always)
    alternate = iter([0, 1] * 20)
    monkeypatch.setattr(agent, "_draw_option", lambda feats, greedy: next(alternate))
    options = play(agent, 6)
    assert options == [0, 1, 0, 1, 0, 1]  # terminates at every state, pi_Omega picks again
    info = agent.episode_info()
    assert info["termination_rate"] == 1.0 and info["mean_option_duration"] == 1.0
    assert info["frac_option_1"] == info["frac_option_2"] == 0.5
    # the replay stores the option that chose each action
    b = agent.buffer.sample(len(agent.buffer))
    assert set(b.extras[OPTION_KEY].tolist()) == {0.0, 1.0}
    assert agent.act_info().keys() >= {"option"}


@pytest.mark.parametrize("option_value", ["learned", "sampled"])
def test_soc_train_eval_resume_round_trip(tmp_path, option_value):
    cfg = tiny_config(
        algo="soc", max_options=2, steps=300, learning_starts=50, checkpoint_every=50, soc_option_value=option_value
    )
    full, resumed = full_and_resumed(cfg, tmp_path, stop_after=170)
    assert full.agent.learner.updates > 0
    keys = full.agent.learner.state_dict().keys()
    assert any(k.startswith("value.") for k in keys) == any(k.startswith("target_value.") for k in keys)
    assert any(k.startswith("value.") for k in keys) == (option_value == "learned")
    assert ("value_opt" in full.agent.learner.optim_state_dict()) == (option_value == "learned")
    res = evaluate(full.agent, cfg, 2)
    assert all("option_fraction" in r for r in res["per_episode"])
    a, b = full.agent.learner.state_dict(), resumed.agent.learner.state_dict()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert full.agent.episode_info() == resumed.agent.episode_info()


def test_option_is_drawn_afresh_at_every_episode_start(monkeypatch):
    """Where beta never terminates, the only new draws are at resets: an episode must not inherit the
    previous episode's option."""
    agent = soc_agent()
    monkeypatch.setattr(agent.learner, "termination_probs", lambda s: torch.zeros(s.shape[0], 2))
    draws = iter([0, 1, 0])
    calls = []

    def draw(feats, greedy):
        calls.append(1)
        return next(draws)

    monkeypatch.setattr(agent, "_draw_option", draw)
    assert play(agent, 4) == [0] * 4
    assert play(agent, 3) == [1] * 3
    assert play(agent, 2) == [0] * 2
    assert len(calls) == 3  # one draw per episode, none within


def test_a_termination_that_redraws_the_same_option_continues_its_run(monkeypatch):
    """beta fires at every decision, pi_Omega re-draws 0, 0, 1, 1, 1, 0: runs of 3, 3 and 1 steps (7 steps, 6
    decisions, all of them terminations)."""
    agent = soc_agent()
    monkeypatch.setattr(agent.learner, "termination_probs", lambda s: torch.ones(s.shape[0], 2))
    draws = iter([0, 0, 0, 1, 1, 1, 0] + [1, 0])  # the last two for the evaluation episode
    monkeypatch.setattr(agent, "_draw_option", lambda feats, greedy: next(draws))
    assert play(agent, 7) == [0, 0, 0, 1, 1, 1, 0]
    info = agent.episode_info()
    assert info["termination_rate"] == 1.0
    assert info["mean_option_duration"] == pytest.approx(7 / 3)
    assert info["frac_option_1"] == pytest.approx(4 / 7) and info["frac_option_2"] == pytest.approx(3 / 7)
    # evaluation episodes neither count nor reset the training episode's statistics
    agent.begin_episode(training=False)
    agent.act(np.zeros(2, np.float32), explore=False)
    agent.act(np.zeros(2, np.float32), explore=False)
    assert agent.episode_info() == info


def test_old_soc_run_resumes_with_the_sampled_option_values(tmp_path, capsys):
    """A SOC run made before soc_option_value existed (sampled estimate, no value head in its checkpoint)
    resumes with the estimator it was trained with."""
    from ssoc.trainer import Trainer, load_run_config

    cfg = tiny_config(algo="soc", max_options=2, steps=120, learning_starts=50, soc_option_value="sampled")
    t = Trainer(cfg, tmp_path / "run", progress=False)
    t.train()
    t.close()
    path = tmp_path / "run" / "config.json"
    info = json.loads(path.read_text())
    del info["config"]["soc_option_value"], info["config"]["soc_deliberation_cost"]
    path.write_text(json.dumps(info))
    old = load_run_config(tmp_path / "run")
    assert old.soc_option_value == "sampled" and old.soc_deliberation_cost == 0.0
    resumed = Trainer(dataclasses.replace(old, steps=160), tmp_path / "run", resume=True, progress=False)
    assert resumed.agent.learner.value is None
    resumed.train()
    resumed.close()
    assert resumed.step == 160
    assert RunConfig().soc_option_value == "learned"  # new runs get the learned estimate
