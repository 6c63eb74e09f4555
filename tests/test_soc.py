import gymnasium as gym
import numpy as np
import pytest
import torch

from conftest import full_and_resumed, tiny_config
from ssoc.agents.sac import SACConfig
from ssoc.agents.soc import OPTION_KEY, SOCAgent, SOCLearner, termination_loss
from ssoc.envs.factory import make_env
from ssoc.nets import EncoderConfig
from ssoc.trainer import evaluate

OBS = gym.spaces.Box(-1, 1, (3,), np.float32)
BOX = gym.spaces.Box(-2, 2, (1,), np.float32)


def tiny(action_space, n=2, **kw) -> SOCLearner:
    cfg = SACConfig(hidden=(8,), action_embed=4, encoder=EncoderConfig(mlp_hidden=(8,)))
    return SOCLearner(OBS, action_space, n, cfg, **kw)


def by_option(table: torch.Tensor):
    """A head that outputs row o of ``table`` for option o, whatever the state."""
    return lambda s, cond, *_: table[cond.argmax(1)]


def test_discrete_option_values_by_hand():
    learner = tiny(gym.spaces.Discrete(2))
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


def test_critic_target_by_hand(monkeypatch):
    learner = tiny(BOX, n=2, option_temperature=0.5)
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


def test_update_regresses_on_the_arrival_target_and_moves_beta_by_the_advantage(monkeypatch):
    """The critic loss of ``update`` is the squared error to r + gamma (1 - terminated) U(s', o_t), with
    Q_Omega(s', .) from the *target* critics and truncated samples bootstrapped; its termination step lowers
    beta(s', o_t) where Q_Omega(s', o_t) - V_Omega(s') + xi > 0 and raises it elsewhere."""
    torch.manual_seed(0)
    learner = tiny(BOX, n=2, option_temperature=0.5, termination_margin=0.05)
    q = torch.tensor([[1.0, 0.0], [-1.0, 2.0], [0.5, 0.5], [0.0, 3.0]])  # Q_Omega(s', o)
    beta_logits = torch.zeros(4, 2, requires_grad=True)  # beta(s', o) = 0.5 everywhere, as a leaf we can watch

    def option_values(s_actor, s_critic, critic):
        assert critic is learner.target_critic
        return q

    monkeypatch.setattr(learner, "option_values", option_values)
    monkeypatch.setattr(learner, "termination_probs", lambda s: torch.sigmoid(beta_logits))
    option = torch.tensor([0, 1, 1, 0])
    batch = {
        "obs": {"obs": torch.randn(4, 3)},
        "next_obs": {"obs": torch.randn(4, 3)},
        "action": torch.tensor([[0.5], [-1.0], [0.0], [1.5]]),
        "reward": torch.tensor([0.5, -1.0, 0.0, 0.2]),
        "terminated": torch.tensor([0.0, 1.0, 0.0, 0.0]),
        "truncated": torch.tensor([0.0, 0.0, 1.0, 0.0]),  # bootstraps all the same
        "weights": torch.ones(4),
        "extras": {OPTION_KEY: option.float()},
    }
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


def test_soc_train_eval_resume_round_trip(tmp_path):
    cfg = tiny_config(algo="soc", max_options=2, steps=300, learning_starts=50, checkpoint_every=50)
    full, resumed = full_and_resumed(cfg, tmp_path, stop_after=170)
    assert full.agent.learner.updates > 0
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
