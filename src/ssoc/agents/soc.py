"""Soft Option Critic (SOC): a maximum-entropy option-critic, the paper's hierarchical baseline.

The paper compares against the Soft Option Critic of Lobo & Jordan ("Soft options critic", arXiv 2019). That
preprint was withdrawn (its value-function definition is in error) and has no official code, so this module
does **not** follow its equations. It combines the option-critic of Bacon et al. (2017, "The Option-Critic
Architecture": call-and-return options, intra-option critic Q_U, termination gradient with a margin; the
deliberation cost of Harb et al. 2018, "When waiting is not an option") with SAC's soft values (Haarnoja et
al. 2018) for the intra-option policies. The definitions used, with ``n`` options:

* intra-option policy pi(a | s, o): tanh-Gaussian (continuous) or categorical (discrete, exact expectations);
  one temperature alpha shared by all options (learned, target entropy -dim(A), or scale * log|A|);
* twin critics Q_U(s, o, a);
* option value (soft):        Q_Omega(s, o) = E_{a ~ pi(.|s,o)}[ min_j Q_U,j(s, o, a) - alpha log pi(a|s, o) ];
* policy over options:        pi_Omega(o | s) = softmax_o(Q_Omega(s, o) / alpha_Omega), alpha_Omega fixed
  (``soc_option_temperature``);
* value over options:         V_Omega(s) = sum_o pi_Omega(o | s) Q_Omega(s, o), the expectation under the
  softmax we execute. We do not use the log-sum-exp alpha_Omega log sum_o exp(Q_Omega/alpha_Omega): that is
  the value *including* an entropy bonus for the option choice, which is >= max_o Q_Omega, so the advantage
  Q_Omega - V_Omega would be negative for every option and the termination gradient would push beta up
  everywhere (the "switch every step" failure mode) unless xi > alpha_Omega log n;
* value on arrival:           U(s', o) = (1 - beta(s', o)) Q_Omega(s', o) + beta(s', o) (V_Omega(s') - eta),
  eta = ``soc_deliberation_cost`` (Harb et al.: a cost paid at every termination, so switching must gain at
  least eta);
* critic target:              y = r + gamma (1 - d) U(s', o_t), beta from the current termination network,
  all without gradient; ``d`` is 1 only for termination (a truncated episode bootstraps);
* actor loss (SAC, per option): E_{s, o_t}[ alpha log pi(a|s, o_t) - min_j Q_U,j(s, o_t, a) ],  a ~ pi(.|s, o_t);
* termination loss (termination gradient theorem with margin xi = ``soc_termination_margin`` and the
  deliberation cost): L_beta = E[(1 - d) beta(s', o_t) (A(s', o_t) + xi + eta)] with the detached advantage
  A(s', o) = Q_Omega(s', o) - V_Omega(s'), i.e. beta(s', o) decreases where the option is not worse than the
  average choice by more than xi + eta, and increases where it is worse by more;
* call-and-return execution: at s_0 an option is drawn from pi_Omega; at every later state s_t the current
  option terminates with probability beta(s_t, o_{t-1}), and then a new option (possibly the same one) is
  drawn from pi_Omega(. | s_t).

How Q_Omega is estimated (``soc_option_value``):

* ``"learned"`` (the default): a value head V(s, .) with one output per option, V(s, o) ~ Q_Omega(s, o),
  regressed on the replay states s for *every* option towards the one-sample target
  min_j Q_U,j(s, o, a) - alpha log pi(a|s, o), a ~ pi(.|s, o) (the exact expectation for discrete actions),
  from the online critics, as SAC's first version trained its V (Haarnoja et al. 2018a). The squared loss is
  minimised by the conditional mean, so V averages the action noise out over the updates instead of carrying
  it into every decision. The critic target reads a polyak copy V' (on the target encoder's features of s'):
  Q_Omega(s', o) = V'(s', o), V_Omega(s') = sum_o softmax(V'(s', .) / alpha_Omega)_o V'(s', o); there are no
  target critics. Option choice (pi_Omega, and argmax_o V(s, o) in greedy evaluation) and the termination
  advantage A(s', o_t) = V(s', o_t) - sum_o pi_Omega(o|s') V(s', o) read the online V. V reads the critic
  encoder's features, detached, whatever ``shared_encoder``.
* ``"sampled"`` (runs made before 2026-12-16, issue 18): Q_Omega(s', o) = min_j Q'_U,j(s', o, a) - alpha log
  pi(a|s', o) with *one* action a ~ pi(.|s', o) per option and the target critics Q'_U (polyak copies), the
  same numbers in the critic target, in the termination advantage and, from the online critics, for the
  option choice. For continuous actions this is biased: V_Omega is the softmax-weighted mean of the same noisy
  samples, which puts more weight on the options whose sample came out high, so E[Q_Omega(s', o) -
  V_Omega(s')] < 0 even where every option has the same value (three equal options, alpha_Omega 0.1, sample
  noise std 0.05 / 0.1 / 0.3: mean advantage -0.015 / -0.05 / -0.23, against xi = 0.01). The termination loss
  then pushes beta to 1 everywhere: SOC switched option at nearly every step (termination rate 1.00,
  docs/results.md). For discrete actions the estimate is exact and unbiased.

Networks are shared by all options: the option's one-hot vector o_t is an extra input, passed through a
linear+ReLU layer (like the action) before concatenation with the state vector (the paper's "Details on the
Network Architecture"). beta(s, o) is a sigmoid head on the state vector and the embedded option one-hot.
With ``shared_encoder=True`` (the default, as in :mod:`ssoc.agents.sac`) the critic loss trains the image
encoder and the actor and the termination head read its features detached; ``shared_encoder=False`` gives
each of them its own encoder.

Learning is off-policy from a replay buffer that stores the option o_t of every transition (``extras``
column ``"option"``); only the stored option is updated on each sample by the critic (at (s, o_t, a_t)), the
actor (at (s, o_t)) and beta (at (s', o_t)); V is updated for every option at s. Evaluation
(``explore=False``) with ``eval_deterministic`` uses the policy mean and the greedy option argmax_o
Q_Omega(s, o) when an option ends; terminations are sampled with probability beta in training and evaluation
alike. Option and termination draws use torch's global generator (which the trainer checkpoints and
``evaluate`` forks), so evaluating mid-training does not change the training run.

Option usage is logged so that the known failure modes are visible: per training episode the share of its
steps each option was in control (``frac_option_i``), the mean length of a run of one option
(``mean_option_duration``; a termination that re-draws the same option continues the run, and the run cut by
the episode's end counts) and the share of decisions (every step after the first) at which beta fired
(``termination_rate``); per update the mean beta, the termination advantage, the entropy of pi_Omega and, with
learned option values, V's loss (``value_loss``) and the mean V_Omega(s') (``option_value``). Options collapsing
into one show as one ``frac_option_i`` near 1; switching every step as ``termination_rate`` near 1 and
``mean_option_duration`` near 1.
"""

from __future__ import annotations

import copy
import json
import math
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ssoc.agents.base import ACTING_ONLY, AgentBase
from ssoc.agents.sac import SACConfig, SACLearner, batch_to_tensors, make_adam, polyak_update
from ssoc.config import RunConfig
from ssoc.nets import (
    CategoricalPolicy,
    DiscreteQHead,
    GaussianPolicy,
    ObservationEncoder,
    QHead,
    TwinQ,
    obs_to_tensors,
)
from ssoc.replay import ReplayBuffer

OPTION_KEY = "option"  # replay extras column holding o_t
OptionValue = Literal["learned", "sampled"]


def arrival_value(
    q_omega: torch.Tensor, v_omega: torch.Tensor, beta: torch.Tensor, deliberation_cost: float = 0.0
) -> torch.Tensor:
    """U(s', o) = (1 - beta(s', o)) Q_Omega(s', o) + beta(s', o) (V_Omega(s') - eta) (all of shape (B,))."""
    return (1.0 - beta) * q_omega + beta * (v_omega - deliberation_cost)


def termination_loss(
    beta: torch.Tensor, q_omega: torch.Tensor, v_omega: torch.Tensor, terminal: torch.Tensor, margin: float
) -> torch.Tensor:
    """L_beta = mean[(1 - d) beta(s', o) (Q_Omega(s', o) - V_Omega(s') + margin)], gradient through beta only;
    ``margin`` is xi + eta."""
    advantage = (q_omega - v_omega).detach()
    return ((1.0 - terminal) * beta * (advantage + margin)).mean()


class SOCLearner(nn.Module):
    """Shared option-conditioned actor, twin critics Q_U(s, o, a), termination beta(s, o), log_alpha and (with
    ``option_value="learned"``) the option-value head V(s, .)."""

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        n_options: int,
        cfg: SACConfig | None = None,
        *,
        option_temperature: float = 0.1,
        termination_margin: float = 0.01,
        deliberation_cost: float = 0.0,
        option_value: OptionValue = "learned",
        device: str | torch.device = "cpu",
        acting: bool = False,
    ) -> None:
        """``acting=True``: the networks alone, no optimizers (:func:`ssoc.load`); :meth:`update` cannot run."""
        super().__init__()
        if n_options < 1:
            raise ValueError(f"SOC needs at least one option, got {n_options}")
        if not option_temperature > 0:
            raise ValueError(f"soc_option_temperature must be > 0, got {option_temperature}")
        if option_value not in ("learned", "sampled"):
            raise ValueError(f"soc_option_value must be 'learned' or 'sampled', got {option_value!r}")
        self.cfg = cfg = cfg or SACConfig()
        self.observation_space, self.action_space = observation_space, action_space
        self.n_options = n = int(n_options)
        self.option_temperature, self.termination_margin = float(option_temperature), float(termination_margin)
        self.deliberation_cost = float(deliberation_cost)
        self.learned = option_value == "learned"
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        if not self.discrete and not isinstance(action_space, gym.spaces.Box):
            raise ValueError(f"SOC needs a Box or Discrete action space, got {action_space}")
        self.device = torch.device(device)

        self.encoder = ObservationEncoder(observation_space, cfg.encoder)
        d = self.encoder.out_dim
        if self.discrete:
            n_act = int(action_space.n)
            self.critic = TwinQ(lambda: DiscreteQHead(d, n_act, cfg.hidden, cond_dim=n))
            self.actor: nn.Module = CategoricalPolicy(d, n_act, cfg.hidden, cond_dim=n)
            default_h = cfg.target_entropy_scale * math.log(n_act)
        else:
            act_dim = int(np.prod(action_space.shape))
            self.critic = TwinQ(lambda: QHead(d, act_dim, cfg.hidden, cfg.action_embed, cond_dim=n))
            self.actor = GaussianPolicy(d, act_dim, cfg.hidden, cond_dim=n)
            default_h = -float(act_dim)
            low, high = action_space.low.astype(np.float32), action_space.high.astype(np.float32)
            self.register_buffer("action_scale", torch.as_tensor((high - low) / 2.0))
            self.register_buffer("action_bias", torch.as_tensor((high + low) / 2.0))
        # beta(s, o): state vector + embedded option one-hot -> MLP -> one logit
        self.termination = DiscreteQHead(d, 1, cfg.hidden, cond_dim=n)
        separate = not cfg.shared_encoder
        self.actor_encoder = ObservationEncoder(observation_space, cfg.encoder) if separate else None
        self.termination_encoder = ObservationEncoder(observation_space, cfg.encoder) if separate else None
        self.target_encoder = copy.deepcopy(self.encoder).requires_grad_(False)
        # the sampled estimate bootstraps from target critics; the learned one from the target value head
        self.target_critic = None if self.learned else copy.deepcopy(self.critic).requires_grad_(False)
        self.target_entropy = float(cfg.target_entropy if cfg.target_entropy is not None else default_h)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(cfg.init_alpha)))
        self.register_buffer("eye", torch.eye(n))
        # V(s, .): one output per option (created last: the sampled mode keeps the parameters of older runs)
        self.value = DiscreteQHead(d, n, cfg.hidden) if self.learned else None
        self.target_value = copy.deepcopy(self.value).requires_grad_(False) if self.learned else None
        self.to(self.device)
        self.updates = 0
        self.acting = acting
        if acting:
            self.critic_opt = self.actor_opt = self.termination_opt = self.alpha_opt = self.value_opt = None
            return

        def params(*modules: nn.Module | None) -> list[nn.Parameter]:
            return [p for m in modules if m is not None for p in m.parameters()]

        self.critic_opt = make_adam(params(self.encoder, self.critic), lr=cfg.lr)
        self.actor_opt = make_adam(params(self.actor, self.actor_encoder), lr=cfg.lr)
        self.termination_opt = make_adam(params(self.termination, self.termination_encoder), lr=cfg.lr)
        self.alpha_opt = make_adam([self.log_alpha], lr=cfg.lr)
        self.value_opt = make_adam(params(self.value), lr=cfg.lr) if self.learned else None

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    # ------------------------------------------------------------------ features
    def _actor_features(self, obs: dict, critic_features: torch.Tensor) -> torch.Tensor:
        return critic_features.detach() if self.actor_encoder is None else self.actor_encoder(obs)

    def _termination_features(self, obs: dict, critic_features: torch.Tensor) -> torch.Tensor:
        return critic_features.detach() if self.termination_encoder is None else self.termination_encoder(obs)

    def onehot(self, option: torch.Tensor) -> torch.Tensor:
        """(B,) option indices -> (B, n) one-hot rows."""
        return self.eye[option.long()]

    def _per_option(self, s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, d) -> (B*n, d) with each row repeated once per option, and the matching (B*n, n) one-hots."""
        return s.repeat_interleave(self.n_options, 0), self.eye.repeat(s.shape[0], 1)

    def to_unit_action(self, action: torch.Tensor) -> torch.Tensor:
        """Environment-unit continuous action -> the tanh range [-1, 1] the critics were trained on."""
        return (action - self.action_bias) / self.action_scale

    # ------------------------------------------------------------------ the option-critic quantities
    def option_values(self, s_actor: torch.Tensor, s_critic: torch.Tensor, critic: TwinQ) -> torch.Tensor:
        """min_j Q_j(s, o, a) - alpha log pi(a|s, o) for every option, a ~ pi(.|s, o) one sample per option (the
        exact expectation over a for discrete actions): (B, n). The sampled Q_Omega, and V's regression target."""
        b, alpha = s_actor.shape[0], self.log_alpha.detach().exp()
        sa, oh = self._per_option(s_actor)
        sc, _ = self._per_option(s_critic)
        if self.discrete:
            probs, logp = self.actor(sa, oh)
            q = torch.min(*critic(sc, oh))
            values = (probs * (q - alpha * logp)).sum(-1)
        else:
            a, logp = self.actor.sample(sa, oh)
            values = torch.min(*critic(sc, a, oh)) - alpha * logp
        return values.view(b, self.n_options)

    def learned_values(self, s_critic: torch.Tensor, target: bool = False) -> torch.Tensor:
        """V(s, .) (or the polyak copy V'(s, .) with ``target``) on critic-encoder features: (B, n)."""
        head = self.target_value if target else self.value
        if head is None:
            raise RuntimeError("no value head: soc_option_value is 'sampled'")
        return head(s_critic.detach())

    def option_policy(self, q_omega: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """pi_Omega(. | s) = softmax(Q_Omega / alpha_Omega) and V_Omega(s) = sum_o pi_Omega(o|s) Q_Omega(s, o)."""
        probs = F.softmax(q_omega / self.option_temperature, dim=-1)
        return probs, (probs * q_omega).sum(-1)

    def termination_probs(self, s_termination: torch.Tensor) -> torch.Tensor:
        """beta(s, o) for every option: (B, n)."""
        s, oh = self._per_option(s_termination)
        return torch.sigmoid(self.termination(s, oh)).view(s_termination.shape[0], self.n_options)

    def next_state_values(self, next_obs: dict) -> dict[str, torch.Tensor]:
        """Without gradient, at s': ``q_all`` Q_Omega(s', .) (B, n) for the critic target (V' on the target
        encoder, or the sampled estimate from the target critics), ``adv_all`` Q_Omega(s', .) for the termination
        advantage and option choice (the online V, or the same sampled numbers) and ``s_next``, the online
        encoder's features of s' (for the actor and the termination head)."""
        with torch.no_grad():
            s_next = self.encoder(next_obs)
            s_next_target = self.target_encoder(next_obs)
            if self.learned:
                q_all, adv_all = self.learned_values(s_next_target, target=True), self.learned_values(s_next)
            else:
                q_all = self.option_values(self._actor_features(next_obs, s_next), s_next_target, self.target_critic)
                adv_all = q_all
        return {"q_all": q_all, "adv_all": adv_all, "s_next": s_next}

    def arrival_terms(self, next_obs: dict, option: torch.Tensor) -> dict[str, torch.Tensor]:
        """What the critic target and the termination loss need at s' for the stored option o_t (no gradient
        except ``beta``): ``q_all`` (B, n), ``q_omega`` Q_Omega(s', o_t) and ``v_omega`` V_Omega(s') for the
        critic target; ``adv_q`` Q_Omega(s', o_t), ``adv_v`` V_Omega(s') and ``pi`` pi_Omega(. | s') for the
        termination advantage (the same numbers as the target's in the sampled mode); ``beta`` beta(s', o_t),
        which keeps its gradient for the termination loss."""
        values = self.next_state_values(next_obs)
        idx = option.long().view(-1, 1)
        _, v_omega = self.option_policy(values["q_all"])
        pi, adv_v = self.option_policy(values["adv_all"])
        s_term = self._termination_features(next_obs, values["s_next"])
        beta = self.termination_probs(s_term).gather(1, idx).squeeze(1)
        return {
            "q_all": values["q_all"],
            "q_omega": values["q_all"].gather(1, idx).squeeze(1),
            "v_omega": v_omega,
            "adv_q": values["adv_all"].gather(1, idx).squeeze(1),
            "adv_v": adv_v,
            "pi": pi,
            "beta": beta,
        }

    def td_target(self, reward: torch.Tensor, terminal: torch.Tensor, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        """y = r + gamma (1 - d) U(s', o), U(s', o) = (1 - beta) Q_Omega(s', o) + beta (V_Omega(s') - eta)."""
        u = arrival_value(terms["q_omega"], terms["v_omega"], terms["beta"].detach(), self.deliberation_cost)
        return reward + self.cfg.gamma * (1.0 - terminal) * u

    @torch.no_grad()
    def critic_target(
        self, next_obs: dict, reward: torch.Tensor, terminal: torch.Tensor, option: torch.Tensor
    ) -> torch.Tensor:
        """The critics' regression target y (see ``td_target``); ``update`` computes the same."""
        return self.td_target(reward, terminal, self.arrival_terms(next_obs, option))

    def value_loss(self, s_actor: torch.Tensor, s_critic: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """0.5 mean_{s, o} w (V(s, o) - [min_j Q_j(s, o, a) - alpha log pi(a|s, o)])^2 over every option, the
        target from the online critics and actor without gradient (``option_values``)."""
        with torch.no_grad():
            target = self.option_values(s_actor.detach(), s_critic.detach(), self.critic)
        return 0.5 * (weights.view(-1, 1) * (self.learned_values(s_critic) - target).pow(2)).mean()

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def features(self, obs: dict) -> dict[str, torch.Tensor]:
        """The state vectors of one batch of observations for the critic, the actor and the termination."""
        s = self.encoder(obs)
        return {"critic": s, "actor": self._actor_features(obs, s), "termination": self._termination_features(obs, s)}

    @torch.no_grad()
    def option_estimates(self, feats: dict[str, torch.Tensor]) -> torch.Tensor:
        """Q_Omega(s, .) as the option choice reads it: the online V, or a sampled estimate from the online
        critics: (B, n)."""
        if self.learned:
            return self.learned_values(feats["critic"])
        return self.option_values(feats["actor"], feats["critic"], self.critic)

    @torch.no_grad()
    def option_probs(self, feats: dict[str, torch.Tensor], greedy: bool = False) -> torch.Tensor:
        """pi_Omega(. | s): (B, n); ``greedy`` puts all mass on argmax_o Q_Omega(s, o)."""
        q_omega = self.option_estimates(feats)
        if greedy:
            return self.eye[q_omega.argmax(-1)]
        return self.option_policy(q_omega)[0]

    @torch.no_grad()
    def act_tensor(
        self, feats: dict[str, torch.Tensor], option: torch.Tensor, deterministic: bool = False
    ) -> torch.Tensor:
        """Actions of ``option`` (B,) in the environment's units."""
        s, oh = feats["actor"], self.onehot(option)
        if self.discrete:
            probs, _ = self.actor(s, oh)
            return probs.argmax(-1) if deterministic else torch.multinomial(probs, 1).squeeze(-1)
        a, _ = self.actor.sample(s, oh, deterministic=deterministic)
        return a * self.action_scale + self.action_bias

    # ------------------------------------------------------------------ learning
    def update(self, batch: dict) -> dict[str, Any]:
        """One gradient step for critics, actor, value head, termination and temperature on a tensor batch whose
        ``extras["option"]`` holds o_t. Everything at s' is computed first, with the networks as the step
        found them. Returns scalar metrics and the per-sample ``td_error``."""
        if self.acting:
            raise RuntimeError(f"SOC learner {ACTING_ONLY}")
        cfg = self.cfg
        obs, next_obs, act = batch["obs"], batch["next_obs"], batch["action"]
        r, done, w = batch["reward"], batch["terminated"], batch["weights"]
        option = batch["extras"][OPTION_KEY].long()
        oh = self.onehot(option)
        alpha = self.log_alpha.detach().exp()

        # critic: Q_U(s, o_t, a_t) -> r + gamma (1 - d) U(s', o_t)
        terms = self.arrival_terms(next_obs, option)
        y = self.td_target(r, done, terms)
        s = self.encoder(obs)
        if self.discrete:
            q1_all, q2_all = self.critic(s, oh)
            a_idx = act.long().view(-1, 1)
            q1, q2 = q1_all.gather(1, a_idx).squeeze(1), q2_all.gather(1, a_idx).squeeze(1)
        else:
            q1, q2 = self.critic(s, self.to_unit_action(act.float()), oh)
        critic_loss = 0.5 * ((w * (q1 - y).pow(2)).mean() + (w * (q2 - y).pow(2)).mean())
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        # actor: E[alpha log pi(a|s, o_t) - min_j Q_j(s, o_t, a)]
        s_actor, s_crit = self._actor_features(obs, s), s.detach()
        if self.discrete:
            probs, logp = self.actor(s_actor, oh)
            with torch.no_grad():
                q_min = torch.min(*self.critic(s_crit, oh))
            actor_loss = (probs * (alpha * logp - q_min)).sum(-1).mean()
            entropy = -(probs * logp).sum(-1)
            alpha_term = (probs.detach() * (logp.detach() + self.target_entropy)).sum(-1)
        else:
            a_pi, logp = self.actor.sample(s_actor, oh)
            actor_loss = (alpha * logp - torch.min(*self.critic(s_crit, a_pi, oh))).mean()
            entropy = -logp.detach()
            alpha_term = logp.detach() + self.target_entropy
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()

        metrics: dict[str, Any] = {}
        if self.learned:  # V(s, o) -> min_j Q_j(s, o, a) - alpha log pi(a|s, o), every option
            v_loss = self.value_loss(s_actor, s_crit, w)
            self.value_opt.zero_grad(set_to_none=True)
            v_loss.backward()
            self.value_opt.step()
            metrics["value_loss"] = float(v_loss.detach())
            metrics["option_value"] = float(terms["adv_v"].mean())

        # termination: E[(1 - d) beta(s', o_t) (A(s', o_t) + xi + eta)]
        margin = self.termination_margin + self.deliberation_cost
        beta_next = terms["beta"]
        beta_loss = termination_loss(beta_next, terms["adv_q"], terms["adv_v"], done, margin)
        self.termination_opt.zero_grad(set_to_none=True)
        beta_loss.backward()
        self.termination_opt.step()

        # temperature, J(alpha) = E[-alpha (log pi + H_bar)]
        alpha_loss = -(self.log_alpha * alpha_term).mean()
        if cfg.autotune_alpha:
            self.alpha_opt.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_opt.step()

        polyak_update(self.encoder, self.target_encoder, cfg.tau)
        if self.learned:
            polyak_update(self.value, self.target_value, cfg.tau)
        else:
            polyak_update(self.critic, self.target_critic, cfg.tau)
        self.updates += 1
        pi_next = terms["pi"]
        return {
            "critic_loss": float(critic_loss.detach()),
            "actor_loss": float(actor_loss.detach()),
            "alpha_loss": float(alpha_loss.detach()),
            "termination_loss": float(beta_loss.detach()),
            **metrics,
            "alpha": self.alpha,
            "entropy": float(entropy.detach().mean()),
            "q": float(q1.detach().mean()),
            "beta": float(beta_next.detach().mean()),
            "advantage": float((terms["adv_q"] - terms["adv_v"]).mean()),
            "option_policy_entropy": float(-(pi_next * pi_next.clamp_min(1e-12).log()).sum(-1).mean()),
            "td_error": (0.5 * ((q1 - y).abs() + (q2 - y).abs())).detach(),
        }

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """The optimizers by name; none for an acting learner."""
        if self.acting:
            return {}
        opts = {
            "critic_opt": self.critic_opt,
            "actor_opt": self.actor_opt,
            "termination_opt": self.termination_opt,
            "alpha_opt": self.alpha_opt,
        }
        if self.value_opt is not None:
            opts["value_opt"] = self.value_opt
        return opts

    # the same (de)serialisation as SAC's, over this learner's optimizers
    optim_state_dict = SACLearner.optim_state_dict
    load_optim_state_dict = SACLearner.load_optim_state_dict


class SOCAgent(AgentBase):
    """SOC behind the trainer's agent protocol: call-and-return execution, replay with o_t, SAC-style updates.

    Random actions (with options still executed call-and-return) for the first ``learning_starts`` steps, then
    ``gradient_steps`` updates every ``train_every`` environment steps."""

    name = "soc"

    def __init__(
        self, observation_space: gym.Space, action_space: gym.Space, cfg: RunConfig, *, acting: bool = False
    ) -> None:
        self.cfg = cfg
        self.observation_space, self.action_space = observation_space, action_space
        self.learner = SOCLearner(
            observation_space,
            action_space,
            cfg.max_options,
            cfg.sac_config(),
            option_temperature=cfg.soc_option_temperature,
            termination_margin=cfg.soc_termination_margin,
            deliberation_cost=cfg.soc_deliberation_cost,
            option_value=cfg.soc_option_value,
            device=cfg.device,
            acting=acting,
        )
        self.n_options = cfg.max_options
        self.buffer = (
            None
            if acting
            else ReplayBuffer(observation_space, action_space, cfg.buffer_size, tail=cfg.buffer_tail, seed=cfg.seed)
        )
        self.rng = np.random.default_rng(cfg.seed + 11)  # random warm-up actions
        self.steps = 0
        self.finished = False
        self.option: int | None = None  # the option in control, None before the first step of an episode
        self._terminated = False  # the last act() ended the previous option
        self._new_stats()

    # ------------------------------------------------------------------ call-and-return execution
    def _new_stats(self) -> None:
        self._counts = np.zeros(self.n_options, dtype=np.int64)  # steps each option was in control
        self._segments: list[int] = []  # lengths of the finished runs of an option
        self._run = 0  # length of the current run
        self._terminations = 0  # terminations fired (a re-drawn option may be the same one)
        self._decisions = 0  # steps at which beta was consulted

    def begin_episode(self, training: bool) -> None:
        self.option, self._terminated = None, False
        if training:
            self._new_stats()

    def _draw_option(self, feats: dict[str, torch.Tensor], greedy: bool) -> int:
        probs = self.learner.option_probs(feats, greedy=greedy).cpu()  # CPU generator whatever the device
        return int(torch.multinomial(probs, 1)[0, 0])

    @torch.no_grad()
    def act(self, obs: Any, explore: bool = True) -> np.ndarray | int:
        greedy = (not explore) and self.cfg.eval_deterministic
        feats = self.learner.features(obs_to_tensors(obs, self.observation_space, self.learner.device))
        self._terminated = False
        if self.option is None:
            self.option = self._draw_option(feats, greedy)
        else:
            # beta(s_t, o_{t-1}): the current option ends with this probability, then pi_Omega picks again
            beta = float(self.learner.termination_probs(feats["termination"])[0, self.option])
            self._terminated = bool(torch.rand(()) < beta)
            if explore:
                self._decisions += 1
                self._terminations += int(self._terminated)
            if self._terminated:
                previous, self.option = self.option, self._draw_option(feats, greedy)
                if explore and self.option != previous:
                    self._segments.append(self._run)
                    self._run = 0
        if explore:
            self._counts[self.option] += 1
            self._run += 1
        if explore and self.steps < self.cfg.learning_starts:
            return self._random_action()
        o = torch.tensor([self.option], device=self.learner.device)
        a = self.learner.act_tensor(feats, o, deterministic=not explore and self.cfg.eval_deterministic)[0]
        return int(a) if self.learner.discrete else a.cpu().numpy()

    def _random_action(self) -> np.ndarray | int:
        sp = self.action_space
        if isinstance(sp, gym.spaces.Discrete):
            return int(self.rng.integers(sp.n))
        return self.rng.uniform(sp.low, sp.high).astype(np.float32)

    def act_info(self) -> dict[str, Any]:
        return {"option": self.option, "option_terminated": self._terminated}

    # ------------------------------------------------------------------ learning
    def observe(self, obs, action, reward, next_obs, terminated, truncated, info) -> dict[str, float]:  # noqa: ANN001
        if self.buffer is None:
            raise RuntimeError(f"this SOC agent {ACTING_ONLY}")
        self.buffer.add(obs, action, reward, next_obs, terminated, truncated, {OPTION_KEY: float(self.option)})
        self.steps += 1
        metrics: dict[str, float] = {"option_termination": float(self._terminated)}
        metrics.update({f"option_{i + 1}_active": float(self.option == i) for i in range(self.n_options)})
        cfg = self.cfg
        ready = len(self.buffer) >= cfg.batch_size
        if self.steps >= cfg.learning_starts and self.steps % cfg.train_every == 0 and ready:
            for _ in range(cfg.gradient_steps):
                batch = batch_to_tensors(
                    self.buffer.sample(cfg.batch_size), self.observation_space, self.learner.device
                )
                update = self.learner.update(batch)
                update.pop("td_error")
                metrics.update(update)
        return metrics

    def episode_info(self) -> dict[str, float]:
        """Option usage of the last training episode: ``frac_option_i`` (share of its steps), the mean length
        of a run of one option (``mean_option_duration``; a termination that re-draws the same option does
        not end the run) and the share of decisions at which beta fired (``termination_rate``)."""
        total = max(int(self._counts.sum()), 1)
        info = {"alpha": self.learner.alpha, "updates": float(self.learner.updates)}
        info.update({f"frac_option_{i + 1}": float(self._counts[i] / total) for i in range(self.n_options)})
        runs = self._segments + ([self._run] if self._run else [])
        info["mean_option_duration"] = float(np.mean(runs)) if runs else 0.0
        info["termination_rate"] = self._terminations / self._decisions if self._decisions else 0.0
        return info

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        return {
            "learner": self.learner.state_dict(),
            "optim": self.learner.optim_state_dict(),
            "steps": self.steps,
            "option": -1 if self.option is None else int(self.option),
            "terminated": self._terminated,
            "stats": json.dumps(
                {
                    "counts": self._counts.tolist(),
                    "segments": self._segments,
                    "run": self._run,
                    "terminations": self._terminations,
                    "decisions": self._decisions,
                }
            ),
            "rng": json.dumps(self.rng.bit_generator.state),
        }

    def load_state_dict(self, sd: dict) -> None:
        self.learner.load_state_dict(sd["learner"])
        self.learner.load_optim_state_dict(sd["optim"])
        self.steps = int(sd["steps"])
        self.option = None if int(sd["option"]) < 0 else int(sd["option"])
        self._terminated = bool(sd["terminated"])
        stats = json.loads(sd["stats"])
        self._counts = np.asarray(stats["counts"], dtype=np.int64)
        self._segments = [int(x) for x in stats["segments"]]
        self._run, self._terminations, self._decisions = int(stats["run"]), stats["terminations"], stats["decisions"]
        self.rng.bit_generator.state = json.loads(sd["rng"])

    def buffers(self) -> dict[str, ReplayBuffer]:
        return {} if self.buffer is None else {"replay": self.buffer}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return self.learner.optimizers()


__all__ = ["SOCAgent", "SOCLearner", "arrival_value", "termination_loss", "OPTION_KEY"]
