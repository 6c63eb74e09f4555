"""Soft Actor-Critic (Haarnoja et al. 2018, with the learned temperature of "SAC algorithms and
applications"),
for continuous (tanh-Gaussian) and discrete (Christodoulou 2019) action spaces.

:class:`SACLearner` is the reusable building block: networks, optimizers, temperature and one gradient
update on a batch whose rewards and terminal flags the caller may replace. SSOC trains each option with one
learner fed the option's own reward. :class:`SACAgent` adds the replay buffer and the act/observe protocol.

Critic target (continuous):  y = r + gamma (1 - d) [min_j Q'_j(s', a') - alpha log pi(a'|s')],  a' ~ pi(.|s')
Critic target (discrete):    y = r + gamma (1 - d) sum_a' pi(a'|s') [min_j Q'_j(s', a') - alpha log pi(a'|s')]
Temperature (paper, J(alpha)): J = E[-alpha log pi(a|s) - alpha H_bar], minimised over log alpha.
``d`` is 1 only for *termination*; a truncated episode bootstraps.

Encoder sharing: by default (``shared_encoder=True``) the two critics share one image encoder trained by the
critic loss, and the actor reads its features detached (as in SAC-AE / DrQ); this halves the encoder passes
per update. ``shared_encoder=False`` gives the actor its own encoder trained by the actor loss, the paper's
figure of separate policy and Q networks.
"""

from __future__ import annotations

import copy
import json
import math

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from ssoc.agents.base import ACTING_ONLY, AgentBase
from ssoc.nets import (
    CategoricalPolicy,
    DiscreteQHead,
    GaussianPolicy,
    ObservationEncoder,
    QHead,
    TwinQ,
    clear_frame_caches,
    fast_paths,
    obs_to_tensors,
)
from ssoc.replay import Batch, ReplayBuffer
from ssoc.specs import SACConfig


def make_adam(params, lr: float) -> torch.optim.Adam:  # noqa: ANN001 - an iterable of parameters
    """Adam with the fused kernel (CPU and CUDA): the same update rule, about 4x faster steps on CPU here."""
    return torch.optim.Adam(params, lr=lr, fused=True)


def polyak_update(online: nn.Module, target: nn.Module, tau: float) -> None:
    """target <- (1 - tau) target + tau online, in place."""
    with torch.no_grad():
        for p, tp in zip(online.parameters(), target.parameters(), strict=True):
            tp.lerp_(p, tau)


def batch_to_tensors(batch: Batch, observation_space: gym.Space, device: torch.device) -> dict:
    """Replay batch (numpy) -> tensors on ``device``."""
    return {
        "obs": obs_to_tensors(batch.obs, observation_space, device),
        "next_obs": obs_to_tensors(batch.next_obs, observation_space, device),
        "action": torch.as_tensor(batch.action, device=device),
        "reward": torch.as_tensor(batch.reward, device=device, dtype=torch.float32),
        "terminated": torch.as_tensor(batch.terminated, device=device, dtype=torch.float32),
        "weights": torch.as_tensor(batch.weights, device=device, dtype=torch.float32),
        "extras": {k: torch.as_tensor(v, device=device) for k, v in batch.extras.items()},
    }


class SACLearner(nn.Module):
    """Actor, twin critics with polyak targets, and log_alpha; one ``update`` per gradient step."""

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        cfg: SACConfig | None = None,
        device: str | torch.device = "cpu",
        *,
        acting: bool = False,
    ) -> None:
        """``acting=True``: the networks alone, no optimizers (an agent built to act, :func:`ssoc.load`); its
        :meth:`update` cannot run."""
        super().__init__()
        self.cfg = cfg = cfg or SACConfig()
        self.observation_space, self.action_space = observation_space, action_space
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        if not self.discrete and not isinstance(action_space, gym.spaces.Box):
            raise ValueError(f"SAC needs a Box or Discrete action space, got {action_space}")
        self.device = torch.device(device)

        self.encoder = ObservationEncoder(observation_space, cfg.encoder)
        d = self.encoder.out_dim
        if self.discrete:
            n = int(action_space.n)
            self.critic = TwinQ(lambda: DiscreteQHead(d, n, cfg.hidden))
            self.actor = CategoricalPolicy(d, n, cfg.hidden)
            default_h = cfg.target_entropy_scale * math.log(n)
        else:
            act_dim = int(np.prod(action_space.shape))
            self.critic = TwinQ(lambda: QHead(d, act_dim, cfg.hidden, cfg.action_embed))
            self.actor = GaussianPolicy(d, act_dim, cfg.hidden)
            default_h = -float(act_dim)
            low, high = action_space.low.astype(np.float32), action_space.high.astype(np.float32)
            self.register_buffer("action_scale", torch.as_tensor((high - low) / 2.0))
            self.register_buffer("action_bias", torch.as_tensor((high + low) / 2.0))
        self.actor_encoder = None if cfg.shared_encoder else ObservationEncoder(observation_space, cfg.encoder)
        self.target_encoder = copy.deepcopy(self.encoder).requires_grad_(False)
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.target_entropy = float(cfg.target_entropy if cfg.target_entropy is not None else default_h)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(cfg.init_alpha)))
        self.to(self.device)

        self.updates = 0
        self.acting = acting
        if acting:  # the first Adam of a process costs ~1.8 s of imports here: an acting agent skips it
            self.critic_opt = self.actor_opt = self.alpha_opt = None
            return
        actor_params = list(self.actor.parameters())
        if self.actor_encoder is not None:
            actor_params += list(self.actor_encoder.parameters())
        self.critic_opt = make_adam(list(self.encoder.parameters()) + list(self.critic.parameters()), lr=cfg.lr)
        self.actor_opt = make_adam(actor_params, lr=cfg.lr)
        self.alpha_opt = make_adam([self.log_alpha], lr=cfg.lr)

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    # ------------------------------------------------------------------ acting
    def _actor_features(self, obs: dict, critic_features: torch.Tensor | None = None) -> torch.Tensor:
        if self.actor_encoder is not None:
            return self.actor_encoder(obs)
        return self.encoder(obs) if critic_features is None else critic_features.detach()

    @torch.no_grad()
    def act_tensor(self, obs: dict, deterministic: bool = False) -> torch.Tensor:
        """Actions in the environment's units for a batch of observation tensors."""
        return self.act_from_features(self._actor_features(obs), deterministic)

    @torch.no_grad()
    def act_from_features(self, s_actor: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """:meth:`act_tensor` from the actor's features at hand."""
        if self.discrete:
            probs, _ = self.actor(s_actor)
            return probs.argmax(-1) if deterministic else torch.multinomial(probs, 1).squeeze(-1)
        if fast_paths():
            a = self.actor.act(s_actor, deterministic=deterministic)
        else:
            a, _ = self.actor.sample(s_actor, deterministic=deterministic)
        return a * self.action_scale + self.action_bias

    @torch.no_grad()
    def batch_features(self, obs: dict, next_obs: dict) -> dict[str, torch.Tensor]:
        """The features ``update(..., features=)`` reports, for another batch with today's weights."""
        s, s_next = self.encoder.forward_pair(obs, next_obs)
        s_next_actor = s_next if self.actor_encoder is None else self.actor_encoder(next_obs)
        return {"obs": s, "next_actor": s_next_actor, "next_target": self.target_encoder(next_obs)}

    def clear_frame_caches(self) -> None:
        """Drop the encoders' acting caches (episode starts; see :func:`ssoc.nets.clear_frame_caches`)."""
        clear_frame_caches(self)

    def act(self, obs: object, deterministic: bool = False) -> np.ndarray | int:
        """One numpy observation -> one action (numpy array, or int for discrete)."""
        a = self.act_tensor(obs_to_tensors(obs, self.observation_space, self.device), deterministic)[0]
        return int(a) if self.discrete else a.cpu().numpy()

    def to_unit_action(self, action: torch.Tensor) -> torch.Tensor:
        """Environment-unit continuous action -> the tanh range [-1, 1] the critics were trained on."""
        return (action - self.action_bias) / self.action_scale

    # ------------------------------------------------------------------ learning
    @torch.no_grad()
    def critic_target(
        self,
        next_obs: dict,
        reward: torch.Tensor,
        terminal: torch.Tensor,
        s_next_actor: torch.Tensor | None = None,
        features: dict | None = None,
    ) -> torch.Tensor:
        """y = r + gamma (1 - d) V'(s'): the soft value V' of the target critics under the current actor.

        ``s_next_actor``: the actor's features of s' where the caller has them (``update`` gets them from
        :meth:`ObservationEncoder.forward_pair`). ``features``: filled with the target encoder's features of s'
        (``"next_target"``) and the actor features of s' (``"next_actor"``)."""
        alpha = self.log_alpha.exp()
        if s_next_actor is None:
            s_next_actor = self._actor_features(next_obs)
        s_next_targ = self.target_encoder(next_obs)
        if features is not None:
            features.update(next_target=s_next_targ, next_actor=s_next_actor)
        if self.discrete:
            p_next, logp_next = self.actor(s_next_actor)
            q1t, q2t = self.target_critic(s_next_targ)
            v_next = (p_next * (torch.min(q1t, q2t) - alpha * logp_next)).sum(-1)
        else:
            a_next, logp_next = self.actor.sample(s_next_actor)
            q1t, q2t = self.target_critic(s_next_targ, a_next)
            v_next = torch.min(q1t, q2t) - alpha * logp_next
        return reward + self.cfg.gamma * (1.0 - terminal) * v_next

    def update(
        self,
        batch: dict,
        reward: torch.Tensor | None = None,
        terminal: torch.Tensor | None = None,
        features: dict | None = None,
    ) -> dict[str, float]:
        """One SAC gradient step on a tensor batch (see :func:`batch_to_tensors`).

        ``reward`` / ``terminal`` replace the batch's reward and termination flags (SSOC's option reward
        and hand-over). Returns the scalar metrics of the step and, under ``"td_error"``, the per-sample
        absolute TD errors (for prioritized replay). ``features``: filled with this step's encoder features,
        detached, as computed before its optimizer steps: the critic encoder's of s (``"obs"``), the target
        encoder's of s' (``"next_target"``) and the actor's of s' (``"next_actor"``), for SSOC's termination
        network on the critic encoder (``beta_encoder="critic"``).

        The online encoder of the actor's features encodes s' (no gradients, for the target's action) with the
        weights it encodes s with (the critic's encoder before the critic step, or the actor's own encoder,
        which the critic step does not touch), so both come from one :meth:`ObservationEncoder.forward_pair`
        call that encodes the K + 1 distinct frames of (s, s') once. The target encoder has other weights and
        encodes s' on its own.
        """
        if self.acting:
            raise RuntimeError(f"SAC learner {ACTING_ONLY}")
        cfg = self.cfg
        obs, next_obs, act = batch["obs"], batch["next_obs"], batch["action"]
        r = batch["reward"] if reward is None else reward
        done = batch["terminated"] if terminal is None else terminal
        w = batch["weights"]
        alpha = self.log_alpha.detach().exp()

        s = s_actor_own = None
        if self.actor_encoder is None:
            s, s_next_actor = self.encoder.forward_pair(obs, next_obs)
        else:  # the actor's encoder on s (with gradients, for the actor loss) and s' (the target's action)
            s_actor_own, s_next_actor = self.actor_encoder.forward_pair(obs, next_obs)
        y = self.critic_target(next_obs, r, done, s_next_actor=s_next_actor, features=features)

        if s is None:
            s = self.encoder(obs)
        if features is not None:
            features["obs"] = s.detach()
        if self.discrete:
            q1_all, q2_all = self.critic(s)
            idx = act.long().view(-1, 1)
            q1, q2 = q1_all.gather(1, idx).squeeze(1), q2_all.gather(1, idx).squeeze(1)
        else:
            q1, q2 = self.critic(s, self.to_unit_action(act.float()))
        critic_loss = 0.5 * ((w * (q1 - y).pow(2)).mean() + (w * (q2 - y).pow(2)).mean())
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        s_actor = s.detach() if s_actor_own is None else s_actor_own
        s_crit = s.detach()
        if self.discrete:
            probs, logp = self.actor(s_actor)
            with torch.no_grad():
                q_min = torch.min(*self.critic(s_crit))
            actor_loss = (probs * (alpha * logp - q_min)).sum(-1).mean()
            entropy = -(probs * logp).sum(-1)
            alpha_term = (probs.detach() * (logp.detach() + self.target_entropy)).sum(-1)
        else:
            a_pi, logp = self.actor.sample(s_actor)
            q_pi = torch.min(*self.critic(s_crit, a_pi))
            actor_loss = (alpha * logp - q_pi).mean()
            entropy = -logp.detach()
            alpha_term = logp.detach() + self.target_entropy
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()

        alpha_loss = -(self.log_alpha * alpha_term).mean()  # J(alpha) = E[-alpha (log pi + H_bar)]
        if cfg.autotune_alpha:
            self.alpha_opt.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_opt.step()

        polyak_update(self.encoder, self.target_encoder, cfg.tau)
        polyak_update(self.critic, self.target_critic, cfg.tau)
        self.updates += 1
        return {
            "critic_loss": float(critic_loss.detach()),
            "actor_loss": float(actor_loss.detach()),
            "alpha_loss": float(alpha_loss.detach()),
            "alpha": self.alpha,
            "entropy": float(entropy.detach().mean()),
            "q": float(q1.detach().mean()),
            "td_error": (0.5 * ((q1 - y).abs() + (q2 - y).abs())).detach(),
        }

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """The three optimizers by name; none for an acting learner."""
        if self.acting:
            return {}
        return {"critic_opt": self.critic_opt, "actor_opt": self.actor_opt, "alpha_opt": self.alpha_opt}

    def optim_state_dict(self) -> dict:
        return {**{k: o.state_dict() for k, o in self.optimizers().items()}, "updates": self.updates}

    def load_optim_state_dict(self, sd: dict) -> None:
        if not sd:  # a weights-only export (ssoc export): acting needs no optimizer
            return
        for k, o in self.optimizers().items():  # an acting learner has none: it keeps the count alone
            o.load_state_dict(sd[k])
        self.updates = int(sd["updates"])


class SACAgent(AgentBase):
    """SAC with a replay buffer: random actions for ``learning_starts`` steps, then ``gradient_steps``
    updates every ``train_every`` environment steps. Evaluation acts with the policy mean (argmax for
    discrete actions) when ``eval_deterministic``, else samples (the paper's Duckietown rule)."""

    name = "sac"

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        cfg: SACConfig,
        *,
        buffer_size: int = 10_000,
        learning_starts: int = 1000,
        train_every: int = 1,
        gradient_steps: int = 1,
        buffer_tail: int | None = None,
        eval_deterministic: bool = True,
        seed: int = 0,
        device: str | torch.device = "cpu",
        acting: bool = False,
    ) -> None:
        self.learner = SACLearner(observation_space, action_space, cfg, device, acting=acting)
        self.eval_deterministic = eval_deterministic
        self.buffer = None if acting else ReplayBuffer(observation_space, action_space, buffer_size, tail=buffer_tail,
                                                       seed=seed)  # fmt: skip
        self.action_space = action_space
        self.learning_starts, self.train_every, self.gradient_steps = (
            learning_starts,
            train_every,
            gradient_steps,
        )
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        self.finished = False

    def begin_episode(self, training: bool) -> None:
        self.learner.clear_frame_caches()

    def act_info(self) -> dict:
        return {}

    def act(self, obs: object, explore: bool = True) -> np.ndarray | int:
        if explore and self.steps < self.learning_starts:
            return self._random_action()
        return self.learner.act(obs, deterministic=not explore and self.eval_deterministic)

    def _random_action(self) -> np.ndarray | int:
        sp = self.action_space
        if isinstance(sp, gym.spaces.Discrete):
            return int(self.rng.integers(sp.n))
        return self.rng.uniform(sp.low, sp.high).astype(np.float32)

    def observe(self, obs, action, reward, next_obs, terminated, truncated, info) -> dict[str, float]:  # noqa: ANN001
        if self.buffer is None:
            raise RuntimeError(f"this SAC agent {ACTING_ONLY}")
        self.buffer.add(obs, action, reward, next_obs, terminated, truncated)
        self.steps += 1
        metrics: dict[str, float] = {}
        ready = len(self.buffer) >= self.learner.cfg.batch_size
        if self.steps >= self.learning_starts and self.steps % self.train_every == 0 and ready:
            for _ in range(self.gradient_steps):
                batch = batch_to_tensors(
                    self.buffer.sample(self.learner.cfg.batch_size),
                    self.learner.observation_space,
                    self.learner.device,
                )
                metrics = self.learner.update(batch)
            metrics.pop("td_error", None)
        return metrics

    def episode_info(self) -> dict[str, float]:
        return {"alpha": self.learner.alpha, "updates": float(self.learner.updates)}

    def state_dict(self) -> dict:
        return {
            "learner": self.learner.state_dict(),
            "optim": self.learner.optim_state_dict(),
            "steps": self.steps,
            "rng": _rng_state(self.rng),
        }

    def load_state_dict(self, sd: dict) -> None:
        self.learner.load_state_dict(sd["learner"])
        self.learner.load_optim_state_dict(sd["optim"])
        self.steps = int(sd["steps"])
        _set_rng_state(self.rng, sd["rng"])

    def buffers(self) -> dict[str, ReplayBuffer]:
        return {} if self.buffer is None else {"replay": self.buffer}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return self.learner.optimizers()


def _rng_state(rng: np.random.Generator) -> str:
    return json.dumps(rng.bit_generator.state)


def _set_rng_state(rng: np.random.Generator, state: str) -> None:
    rng.bit_generator.state = json.loads(state)


__all__ = ["SACConfig", "SACLearner", "SACAgent", "make_adam", "polyak_update", "batch_to_tensors"]
