import copy
import math

import gymnasium as gym
import numpy as np
import torch

from ssoc.agents.sac import SACConfig, SACLearner, polyak_update
from ssoc.nets import EncoderConfig
from ssoc.presets import build_config

OBS = gym.spaces.Box(-1, 1, (3,), np.float32)


def tiny(action_space, **kw) -> SACLearner:
    cfg = SACConfig(hidden=(8,), action_embed=4, encoder=EncoderConfig(mlp_hidden=(8,)), **kw)
    return SACLearner(OBS, action_space, cfg)


def const_out(linear: torch.nn.Linear, values) -> None:
    """Make a linear layer output ``values`` whatever its input."""
    with torch.no_grad():
        linear.weight.zero_()
        linear.bias.copy_(torch.as_tensor(values, dtype=torch.float32))


def batch(n, act):
    return {
        "obs": {"obs": torch.randn(n, 3)},
        "next_obs": {"obs": torch.randn(n, 3)},
        "action": act,
        "reward": torch.tensor([0.5, -1.0, 0.0])[:n],
        "terminated": torch.tensor([0.0, 1.0, 0.0])[:n],
        "weights": torch.ones(n),
        "extras": {},
    }


def test_discrete_critic_target_by_hand():
    learner = tiny(gym.spaces.Discrete(3), init_alpha=0.5)
    const_out(learner.actor.net[-1], [0.0, math.log(2.0), math.log(5.0)])  # probs 1/8, 2/8, 5/8
    const_out(learner.target_critic.q1.net[-1], [1.0, 2.0, 3.0])
    const_out(learner.target_critic.q2.net[-1], [1.5, 1.0, 4.0])  # min: 1, 1, 3
    b = batch(3, torch.tensor([0, 1, 2]))
    y = learner.critic_target(b["next_obs"], b["reward"], b["terminated"])
    p = np.array([1, 2, 5]) / 8
    v = float((p * (np.array([1.0, 1.0, 3.0]) - 0.5 * np.log(p))).sum())
    expected = [0.5 + 0.99 * v, -1.0, 0.0 + 0.99 * v]  # the terminal transition does not bootstrap
    torch.testing.assert_close(y, torch.tensor(expected, dtype=torch.float32), rtol=1e-5, atol=1e-5)


def test_continuous_critic_target_by_hand(monkeypatch):
    learner = tiny(gym.spaces.Box(-2, 2, (1,), np.float32), init_alpha=0.2)
    const_out(learner.target_critic.q1.net[-1], [3.0])
    const_out(learner.target_critic.q2.net[-1], [2.0])
    logp = torch.tensor([-0.7, 0.1, 1.3])
    monkeypatch.setattr(learner.actor, "sample", lambda s, cond=None, deterministic=False: (torch.zeros(3, 1), logp))
    b = batch(3, torch.zeros(3, 1))
    y = learner.critic_target(b["next_obs"], b["reward"], b["terminated"])
    v = 2.0 - 0.2 * logp
    torch.testing.assert_close(y, torch.stack([0.5 + 0.99 * v[0], torch.tensor(-1.0), 0.99 * v[2]]))


def test_truncation_bootstraps_termination_does_not():
    learner = tiny(gym.spaces.Discrete(2))
    nxt = {"obs": torch.randn(2, 3)}
    y_trunc = learner.critic_target(nxt, torch.zeros(2), torch.zeros(2))  # truncated: terminal flag 0
    y_term = learner.critic_target(nxt, torch.zeros(2), torch.ones(2))
    assert (y_trunc != 0).all() and (y_term == 0).all()


def _alpha_after_updates(target_entropy: float) -> float:
    torch.manual_seed(0)
    learner = tiny(gym.spaces.Box(-1, 1, (1,), np.float32), target_entropy=target_entropy)
    for _ in range(5):
        learner.update(batch(3, torch.zeros(3, 1)))
    return learner.alpha


def test_alpha_loss_sign():
    # A fresh tanh-Gaussian policy has entropy around 0 nats: above a target of -5, below a target of +5.
    assert _alpha_after_updates(-5.0) < 1.0  # entropy above target -> alpha decreases
    assert _alpha_after_updates(5.0) > 1.0  # entropy below target -> alpha increases


def test_default_target_entropies():
    assert tiny(gym.spaces.Box(-1, 1, (2,), np.float32)).target_entropy == -2.0
    assert math.isclose(tiny(gym.spaces.Discrete(6)).target_entropy, 0.98 * math.log(6))
    assert math.isclose(tiny(gym.spaces.Discrete(6), target_entropy_scale=0.5).target_entropy, 0.5 * math.log(6))


def test_update_moves_critics_and_polyak_targets():
    torch.manual_seed(1)
    learner = tiny(gym.spaces.Discrete(3))
    before = [p.clone() for p in learner.critic.parameters()]
    tbefore = [p.clone() for p in learner.target_critic.parameters()]
    m = learner.update(batch(3, torch.tensor([0, 1, 2])))
    assert {"critic_loss", "actor_loss", "alpha_loss", "alpha", "entropy"} <= m.keys()
    after = list(learner.critic.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
    for tb, ta, on in zip(tbefore, learner.target_critic.parameters(), after, strict=True):
        torch.testing.assert_close(ta, 0.995 * tb + 0.005 * on)


def test_polyak_update():
    a, b = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    wa, wb = a.weight.detach().clone(), b.weight.detach().clone()
    polyak_update(a, b, 0.25)
    torch.testing.assert_close(b.weight.detach(), 0.75 * wb + 0.25 * wa)


def test_action_scaling_roundtrip():
    learner = tiny(gym.spaces.Box(np.array([-2.0], np.float32), np.array([4.0], np.float32)))
    a = torch.tensor([[-2.0], [1.0], [4.0]])
    torch.testing.assert_close(learner.to_unit_action(a), torch.tensor([[-1.0], [0.0], [1.0]]))
    acts = learner.act_tensor({"obs": torch.randn(50, 3)})
    assert ((acts >= -2) & (acts <= 4)).all()


def test_riverraid_target_entropy_makes_alpha_fall_monotonically():
    # The paper's H_bar = -dim(A) lies below any discrete policy's entropy, so every alpha step is downwards
    # and SSOC's alpha < alpha_min test is eventually met (with 0.2 * log 6 alpha had settled near 0.1).
    assert build_config("riverraid").target_entropy == -1.0
    torch.manual_seed(0)
    learner = tiny(gym.spaces.Discrete(6), target_entropy=-1.0)
    alphas = [learner.alpha]
    for _ in range(20):
        learner.update(batch(3, torch.tensor([0, 3, 5])))
        alphas.append(learner.alpha)
    assert all(b < a for a, b in zip(alphas, alphas[1:], strict=False))


def test_sac_agent_evaluation_follows_eval_deterministic():
    # The Duckietown presets sample at evaluation (paper, Duckietown setup); plain SAC must obey the field like
    # SSOC, SOC and HER do, or the SAC baseline is scored under a different rule than SSOC.
    from ssoc.agents import make_agent

    assert build_config("duckietown-sac").eval_deterministic is False
    obs_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    obs = np.zeros(3, np.float32)
    for deterministic in (True, False):
        cfg = build_config(
            None,
            {
                "env": "ssoc/Drift-v0",
                "algo": "sac",
                "eval_deterministic": deterministic,
                "mlp_hidden": [8],
                "hidden": [8],
                "learning_starts": 0,
            },
        )
        torch.manual_seed(0)
        agent = make_agent(cfg, obs_space, act_space)
        actions = {float(agent.act(obs, explore=False)[0]) for _ in range(5)}
        assert (len(actions) == 1) is deterministic


def test_importance_weights_scale_the_critic_loss_and_td_errors_are_per_sample():
    """Prioritized replay's weights enter the critic loss (a zero weight removes a transition's gradient), and
    the learner returns each transition's |Q - y| (mean of the twin critics) for the new priorities. All the
    transitions are terminal, so y = r: no sampled next action, and the hand computation is exact."""
    torch.manual_seed(0)
    learner = tiny(gym.spaces.Discrete(3))
    twin = copy.deepcopy(learner)
    before = copy.deepcopy(learner)
    n = 8
    full = {
        "obs": {"obs": torch.randn(n, 3) * torch.tensor([[1.0]] * 4 + [[5.0]] * 4)},
        "next_obs": {"obs": torch.randn(n, 3)},
        "action": torch.tensor([0, 1, 2, 0, 1, 2, 0, 1]),
        "reward": torch.linspace(-1.0, 1.0, n),
        "terminated": torch.ones(n),
        "weights": torch.tensor([1.0] * 4 + [0.0] * 4),
        "extras": {},
    }
    half = {k: ({kk: vv[:4] for kk, vv in v.items()} if isinstance(v, dict) else v[:4]) for k, v in full.items()}
    half["weights"] = torch.ones(4)

    def critic_grads(agent: SACLearner, b: dict) -> tuple[list[torch.Tensor], dict]:
        grads, step = [], agent.critic_opt.step

        def record(*a, **kw):
            params = [p for g in agent.critic_opt.param_groups for p in g["params"]]
            grads.extend(torch.zeros_like(p) if p.grad is None else p.grad.clone() for p in params)
            return step(*a, **kw)

        agent.critic_opt.step = record
        return grads, agent.update(b)

    g_full, out = critic_grads(learner, full)
    g_half, _ = critic_grads(twin, half)
    assert len(g_full) == len(g_half) > 0
    for a, b in zip(g_full, g_half, strict=True):  # loss over 8 with 4 weighted 0 = half the loss over those 4
        torch.testing.assert_close(a, 0.5 * b, rtol=1e-5, atol=1e-7)
    with torch.no_grad():
        q1, q2 = before.critic(before.encoder(full["obs"]))
        idx = full["action"].view(-1, 1)
        q1, q2 = q1.gather(1, idx).squeeze(1), q2.gather(1, idx).squeeze(1)
    r = full["reward"]
    torch.testing.assert_close(out["td_error"], 0.5 * ((q1 - r).abs() + (q2 - r).abs()))
