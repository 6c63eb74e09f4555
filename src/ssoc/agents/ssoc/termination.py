"""The nested termination functions beta_{1..k}(s, a) and the tests that stand in for them at selection.

:class:`TerminationNet` is the network (the Q architecture + sigmoid, as the paper's appendix); :func:`beta_td_target`
is its TD target, eq. (td_update). A :class:`TerminationTest` answers Algorithm 2's question "do options 1..i fail
from (s, a)?" for a batch: :class:`LearnedTermination` asks beta~_{1..i} = [beta_{1..i}(s, a) > threshold] (the
paper), :class:`OracleTermination` the termination oracle (``ssoc.oracle``) at some or all levels. The agent holds
one (``SSOCAgent.termination``); evaluation code may inject another.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from ssoc.config import RunConfig
from ssoc.nets import DiscreteTerminationHead, ObservationEncoder, TerminationHead


class Options(Protocol):
    """What a termination test reads of an agent (an :class:`~ssoc.agents.ssoc.agent.SSOCAgent`)."""

    options: list
    cfg: RunConfig

    def beta_action(self, opt: Any, a: torch.Tensor) -> torch.Tensor: ...
    def to_env_action(self, a: torch.Tensor) -> Any: ...
    def oracle_value(self, n: int, action: Any, env: Any = None, *, threshold: float | None = None) -> float: ...


class TerminationNet(nn.Module):
    """beta(s, a): an image encoder's features + the Q architecture + sigmoid (``forward`` returns logits).

    Without ``encoder`` (``beta_encoder="own"``, the default) beta has its own encoder, trained by its loss (the
    paper's separate network). With ``encoder`` (``"critic"``: the option's critic encoder; its polyak target for
    beta's target network) beta is a head on that encoder's features, read without gradients: the encoder is not a
    submodule (not in ``parameters()``, ``state_dict()`` or ``.to()``), so neither beta's TD loss nor the BCE refit
    of a frozen option can change the option's policy or critics, and an update needs no encoder pass of its own
    (the agent passes the features of the SAC step on the same batch)."""

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        cfg: RunConfig,
        encoder: ObservationEncoder | None = None,
    ) -> None:
        super().__init__()
        self.encoder = ObservationEncoder(observation_space, cfg.encoder_config()) if encoder is None else None
        self._shared = None if encoder is None else (encoder,)  # a tuple: not registered as a submodule
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        d = (self.encoder or encoder).out_dim
        if self.discrete:
            self.head: nn.Module = DiscreteTerminationHead(d, int(action_space.n), cfg.hidden)
        else:
            self.head = TerminationHead(d, int(np.prod(action_space.shape)), cfg.hidden, cfg.action_embed)

    def features(self, obs: dict) -> torch.Tensor:
        if self._shared is None:
            return self.encoder(obs)
        with torch.no_grad():
            return self._shared[0](obs)

    def forward(self, obs: dict, action: torch.Tensor, features: torch.Tensor | None = None) -> torch.Tensor:
        """Logits of beta(s, a); ``features``: the encoder's features of ``obs`` where the caller has them."""
        s = self.features(obs) if features is None else features
        if self.discrete:
            return self.head(s).gather(1, action.long().view(-1, 1)).squeeze(1)
        return self.head(s, action.float())


@torch.no_grad()
def beta_td_target(
    beta_target: TerminationNet,
    next_obs: dict,
    next_action: torch.Tensor,
    r_beta: torch.Tensor,
    terminated: torch.Tensor,
    gamma_beta: float,
    features: torch.Tensor | None = None,
) -> torch.Tensor:
    """eq. (td_update): y = r_beta + gamma_beta (1 - d) beta'(s', a'), beta' the polyak target of beta. The loss
    is the cross-entropy of beta's logits against y (the squared error's fixed point, better conditioned)."""
    logits = beta_target(next_obs, next_action) if features is None else beta_target(next_obs, next_action, features)
    nxt = torch.sigmoid(logits)
    return r_beta.float() + gamma_beta * (1.0 - terminated) * nxt


class TerminationTest(Protocol):
    """beta~_{1..i+1}(s, a) for a batch (0-based ``i``): True where options 1..i+1 are judged to fail from s
    taking ``actions`` (in the environment's units), i.e. where Algorithm 2 looks past option i+1."""

    def __call__(self, obs_t: dict, i: int, actions: torch.Tensor) -> torch.Tensor: ...


class LearnedTermination:
    """The paper's test: beta~_{1..i+1}(s, a) = [sigmoid(beta_{1..i+1}(s, a)) > beta_threshold]."""

    def __init__(self, agent: Options) -> None:
        self.agent = agent

    @torch.no_grad()
    def __call__(self, obs_t: dict, i: int, actions: torch.Tensor) -> torch.Tensor:
        opt = self.agent.options[i]
        return torch.sigmoid(opt.beta(obs_t, self.agent.beta_action(opt, actions))) > self.agent.cfg.beta_threshold


class OracleTermination:
    """The termination oracle's failure value of options 1..i+1 in place of beta~ at the 1-based ``levels`` (all
    by default), the learned test elsewhere. It reads the state of the env bound to the agent
    (``SSOCAgent.bind_env``), so it answers one state at a time."""

    def __init__(self, agent: Options, levels: Iterable[int] | None = None) -> None:
        self.agent = agent
        self.levels = None if levels is None else frozenset(int(v) for v in levels)
        self.learned = LearnedTermination(agent)

    def __call__(self, obs_t: dict, i: int, actions: torch.Tensor) -> torch.Tensor:
        if self.levels is not None and i + 1 not in self.levels:
            return self.learned(obs_t, i, actions)
        if len(actions) != 1:
            raise ValueError("the termination oracle answers one state at a time (batch of 1)")
        thr = self.agent.cfg.beta_threshold
        value = self.agent.oracle_value(i + 1, self.agent.to_env_action(actions), threshold=thr)
        return torch.tensor([value > thr], device=actions.device)
