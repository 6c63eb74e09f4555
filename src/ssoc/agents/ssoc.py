"""Sequential Soft Option Critic (SSOC): the paper's Algorithm 1 (training one option at a time) and
Algorithm 2 (executing trained options), with nested termination functions.

An option k is a SAC policy pi_k (its own critics and temperature, alpha starting at 1) together with the
*nested* termination function beta_{1..k}(s, a): the probability that options 1..k together fail from
(s, a). Options are trained one after the other; options 1..k-1 are frozen while option k learns.

Execution (Algorithm 2, eq. (beta)), ``ssoc_selection="bottom_up"``: each option i = 1..n proposes its own
action a_i; the first option whose nested classifier beta~_{1..i}(s, a_i) says "go on" acts; where all say
"terminate", the newest option acts. The same loop over the frozen options decides who acts while option n
trains, so execution selects as training did (docs/design.md, "Selection rule"; ``"top_down"`` is the rule used
before). Frozen options act by the run's one action rule ``eval_deterministic`` in training, rollouts and
evaluation. ``ssoc_oracle="select"`` uses the termination oracle (``ssoc.oracle``) in place of beta~.

Training option k (Algorithm 1):

* the frozen options act through Algorithm 2 over 1..k-1; where all of beta~_{1..i}(s_t, a_i), i < k, say
  terminate, the new option acts instead (always for k = 1). Its uniform-random warm-up lasts ``learning_starts``
  of its own transitions;
* reward of the new option, eq. (plus_one_reward): +1 when it acted at t and the frozen options take over at
  t+1 (beta~_{1..k-1}(s_{t+1}, a_{t+1}) = 0), else the environment reward. We end the new option's return at
  such a hand-over (``handover_terminal``: its critic does not bootstrap past it), the natural reading of
  "steer back into states that earlier options handle". ``inter_option_reward=False`` is the ablation: the
  environment's reward only, and the hand-over is an ordinary, bootstrapped step (:meth:`SSOCAgent._option_reward`);
* beta_{1..k} is learned like a Q-function, eq. (td_update): beta(s_t, a_t) <- r_beta + gamma_beta beta(s_{t+1},
  a_{t+1}), r_beta = 1 when the episode ends in failure at s_{t+1} (terminated without ``info["success"]``:
  collision, wrong goal, crash), 0 otherwise. "Trained like a standard Q-value function": where the new option
  acts at s_{t+1}, a_{t+1} is drawn from the current pi_k at update time, as in a SAC critic target
  (``beta_td_next_action="policy"``); where a frozen option acts, a_{t+1} is the stored action (frozen policies
  do not change). ``"stored"`` uses the executed action everywhere, which makes beta estimate the failures of
  the older, more random pi_k that filled the buffer. beta_{1..k} estimates failure of options 1..k *together*,
  so (``beta_td_on_all_steps``, our default) its TD batches come from every transition of the combined policy,
  also where a frozen option acted; the new policy's SAC batches only from its own transitions. With the flag
  off, beta is trained only where the new option acted (the pseudocode's single if-block): then beta_{1..k}
  never sees the states the frozen options handle, and Algorithm 2 run on it before the BCE refit hands the
  newest option control almost everywhere (observed on the corridor, docs/results.md). We regress with
  cross-entropy against the soft TD target (same fixed point as the squared error through the sigmoid, better
  conditioned) and use a polyak target copy, as for the critics;
* the option is finished when alpha_k < alpha_min (or after ``option_max_steps`` steps, logged; an option k > 1
  that ends so without one update is discarded and the run ends with options 1..k-1, ``discard_untrained_options``;
  ``option_idle_steps`` N ends such an option sooner, and also one whose last update lies N steps back);
* then trajectories are rolled out with options 1..k (Algorithm 2, the run's action rule) into a buffer D of at
  most ``bce_rollout_transitions`` transitions, each labelled y_t = gamma_beta^(T-1-t) on a trajectory that
  fails after its action at step T-1 (so the failing action has y = 1, the TD solution for a fixed policy;
  the paper writes gamma_beta^(T-t) with T the index of the last state), and 0 on trajectories that succeed
  or are truncated (``bce_success_label="drop"`` leaves truncated ones out), and beta_{1..k} is refit by
  binary cross-entropy, eq. (bce_loss), on batches with equal numbers of likely-termination (y >= 0.5) and
  non-termination states. ``refit_first_beta=False`` (corridor) skips this for option 1, as in the paper.

Note on the pseudocode: Algorithm 1 stores and updates "if beta~_t = 0", which would never store anything for
the first option (beta~_t starts at 1 and nothing sets it to 0 when Omega is empty). The text says the new
policy is trained in the states where the previous options terminate, i.e. where beta~_t = 1: we store and
update exactly on the steps where the new option acted.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ssoc.agents.sac import SACLearner, batch_to_tensors, make_adam, polyak_update
from ssoc.checkpoint import write_json_atomic
from ssoc.config import EVAL_SEED_OFFSET, RunConfig, heldout_env_kwargs
from ssoc.nets import DiscreteTerminationHead, ObservationEncoder, TerminationHead, obs_to_tensors
from ssoc.replay import ReplayBuffer, _is_frame_space


class TerminationNet(nn.Module):
    """beta(s, a): an image encoder's features + the Q architecture + sigmoid (``forward`` returns logits).

    Without ``encoder`` (``beta_encoder="own"``, the default) beta has its own encoder, trained by its loss (the
    paper's separate network). With ``encoder`` (``"critic"``: the option's critic encoder; its polyak target for
    beta's target network) beta is a head on that encoder's features, read without gradients: the encoder is not a
    submodule (not in ``parameters()``, ``state_dict()`` or ``.to()``), so neither beta's TD loss nor the BCE refit
    of a frozen option can change the option's policy or critics, and an update needs no encoder pass of its own
    (:meth:`SSOCAgent._update` passes the features of the SAC step on the same batch)."""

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


@dataclass
class Option:
    """Option k: its SAC learner and the nested termination function beta_{1..k}."""

    learner: SACLearner
    beta: TerminationNet
    beta_target: TerminationNet
    beta_opt: torch.optim.Optimizer
    frozen: bool = False
    stats: dict[str, Any] = field(default_factory=dict)
    # earlier_beta_anchor: buffer D of beta_{1..i} (labelled rollouts of options 1..i) and its labels
    anchor: ReplayBuffer | None = None
    anchor_labels: np.ndarray | None = None

    def freeze(self) -> None:
        self.frozen = True
        for m in (self.learner, self.beta, self.beta_target):
            m.requires_grad_(False)
            m.eval()


@dataclass
class Decision:
    action: np.ndarray | int
    option: int  # 0-based index of the acting option
    new_acts: bool  # the option being trained acts (beta~_{1..k-1} = 1, or k = 1)


def nested_selection(beta_terminate: list[bool], rule: str = "bottom_up") -> tuple[int, bool]:
    """Algorithm 2's choice given beta~_{1..i}(s, a_i) for i = 1..n (True = terminate), each evaluated at
    option i's own proposed action. Returns the 0-based index of the option that acts and the flag that
    :meth:`SSOCAgent.execute` returns with it (see there for both rules)."""
    n = len(beta_terminate)
    if n == 0:
        raise ValueError("no options to choose from")
    if rule == "bottom_up":
        for i, term in enumerate(beta_terminate):
            if not term:
                return i, False
        return n - 1, True
    if rule != "top_down":
        raise ValueError(f"unknown selection rule {rule!r}")
    i = n - 1
    if beta_terminate[i]:
        return i, True  # even the newest nested classifier says terminate: the newest option acts
    while i > 0 and not beta_terminate[i - 1]:
        i -= 1
    return i, False


def bce_labels(length: int, failed: bool, gamma_beta: float) -> np.ndarray:
    """Labels y_t for the ``length`` state-action pairs of one rollout: gamma_beta^(T-1-t) when the rollout
    fails after its last action, zeros otherwise."""
    if not failed:
        return np.zeros(length, dtype=np.float32)
    t = np.arange(length)
    return (gamma_beta ** (length - 1 - t)).astype(np.float32)


KNOWN_NEGATIVE = 0.1  # segment_labels: a state counts as a known negative (label 0) once its label is below this


def segment_labels(
    options: list[int], failed: bool, level: int, gamma_beta: float, drop_unfailed_end: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The labels of beta_{1..level} that a rollout of *more* options still determines (``refit_earlier_betas``).

    ``options``: the 0-based option acting at each step of one episode; ``failed``: it ended in failure. Where
    options 1..level act (index < level), they act exactly as options 1..level alone would (the bottom-up rule
    picks among them the same way). A run of such steps that lasts to the episode's end has the exact labels of a
    rollout of options 1..level (:func:`bce_labels`). A run cut by a hand-over to a later option at step t1 tells
    only that options 1..level did not fail before t1: the label at t is at most gamma_beta^(t1 - t), so a state
    with gamma_beta^(t1 - t) <= KNOWN_NEGATIVE is a known negative (label 0) and nearer ones are left out.
    ``drop_unfailed_end``: leave out a run that ends with an unfailed episode (``bce_success_label="drop"``).
    Returns (step indices, labels). With only options 1..level acting it gives the paper's labels of the episode.
    """
    idx: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    T, t = len(options), 0
    while t < T:
        if options[t] >= level:
            t += 1
            continue
        t0 = t
        while t < T and options[t] < level:
            t += 1
        steps = np.arange(t0, t)
        if t == T:  # runs to the episode's end: exact labels
            if failed or not drop_unfailed_end:
                idx.append(steps)
                ys.append(bce_labels(T, failed, gamma_beta)[t0:])
        else:  # cut at t by a hand-over: known negatives only
            keep = gamma_beta ** (t - steps) <= KNOWN_NEGATIVE
            idx.append(steps[keep])
            ys.append(np.zeros(int(keep.sum()), np.float32))
    if not idx:
        return np.zeros(0, np.int64), np.zeros(0, np.float32)
    return np.concatenate(idx).astype(np.int64), np.concatenate(ys).astype(np.float32)


def termination_accuracy(prob: np.ndarray, labels: np.ndarray, threshold: float = 0.5) -> dict[str, float]:
    """Accuracy of beta~ = (prob > threshold) against y >= threshold, plain and balanced (the mean of the
    accuracies on termination and on non-termination states: the held-out rollouts are mostly one class)."""
    if len(labels) == 0:
        return {"beta_accuracy": float("nan"), "beta_balanced_accuracy": float("nan"), "beta_states": 0}
    pred, true = prob > threshold, labels >= threshold
    per_class = [float((pred[true == c] == c).mean()) for c in (True, False) if (true == c).any()]
    return {
        "beta_accuracy": float((pred == true).mean()),
        "beta_balanced_accuracy": float(np.mean(per_class)),
        "beta_states": int(len(labels)),
        "beta_positive_fraction": float(true.mean()),
    }


def _stack_depth(space: gym.Space) -> int:
    """Frames per stacked-frame observation (the replay's frame rings), 0 if the space has none."""
    spaces_ = space.spaces.values() if isinstance(space, gym.spaces.Dict) else [space]
    return max((s.shape[0] for s in spaces_ if _is_frame_space(s)), default=0)


def labelled_buffer(
    episodes: list[dict], labels: np.ndarray, observation_space: gym.Space, action_space: gym.Space, seed: int = 0
) -> ReplayBuffer:
    """The transitions of these rollout episodes (``obs`` and ``actions`` lists, in order) in a replay buffer of
    exactly their number, frames stored once, each with its label as the reward (``earlier_beta_anchor``'s
    buffer D). Read back with ``ReplayBuffer.get``; ``next_obs`` of an episode's last step is its own ``obs``."""
    labels = np.asarray(labels, np.float32)
    n = sum(len(e["obs"]) for e in episodes)
    if n != len(labels):
        raise ValueError(f"{len(labels)} labels for {n} transitions")
    depth = _stack_depth(observation_space)
    buf = ReplayBuffer(
        observation_space,
        action_space,
        max(n, 1),
        seed=seed,
        # every transition costs one frame, every episode at most two full stacks (its first s_t, its last s')
        frame_capacity=n + len(episodes) * (2 * depth + 2) if depth else None,
    )
    j = 0
    for e in episodes:
        T = len(e["obs"])
        for t in range(T):
            nxt = e["obs"][t + 1] if t + 1 < T else e["obs"][t]  # the final s_T is not kept; never read
            buf.add(e["obs"][t], e["actions"][t], float(labels[j]), nxt, False, t == T - 1)
            j += 1
    if len(buf) != n:
        raise RuntimeError(f"buffer D holds {len(buf)} of its {n} transitions (frame ring too small)")
    return buf


def balanced_indices(
    labels: np.ndarray, batch_size: int, rng: np.random.Generator, threshold: float = 0.5
) -> np.ndarray:
    """Indices with (as near as possible) equal numbers of likely-termination (y >= threshold) and
    non-termination states, sampled with replacement."""
    pos = np.flatnonzero(labels >= threshold)
    neg = np.flatnonzero(labels < threshold)
    if len(pos) == 0 or len(neg) == 0:
        pool = pos if len(pos) else neg
        return rng.choice(pool, size=batch_size)
    half = batch_size // 2
    return np.concatenate([rng.choice(pos, size=half), rng.choice(neg, size=batch_size - half)])


class SSOCAgent:
    """SSOC behind the trainer's agent protocol. ``finished`` becomes True when the last option is done."""

    name = "ssoc"

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, cfg: RunConfig) -> None:
        if cfg.max_options < 1:
            raise ValueError("max_options must be >= 1")
        if cfg.ssoc_oracle == "select" and cfg.ssoc_selection != "bottom_up":
            raise ValueError(
                "ssoc_oracle='select' needs ssoc_selection='bottom_up' (the top-down rule asks the "
                "newest level first, which an oracle query would ask again without end)"
            )
        self.cfg = cfg
        self.observation_space, self.action_space = observation_space, action_space
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        self.device = torch.device(cfg.device)
        self.rng = np.random.default_rng(cfg.seed + 7)
        self.options: list[Option] = []
        self.finished = False
        # The option's stop rule fired at an episode's end and end_option() has not run yet (only with
        # defer_option_end, which the trainer sets: it checkpoints the trained option before its end's refits)
        self.defer_option_end = False
        self.option_end_pending = False
        self.option_steps = 0  # env steps while the current option trains
        self.option_updates = 0
        self.last_update_step = 0  # option_steps at the current option's last update (0: none yet)
        self.option_start_time = time.perf_counter()
        self._option_elapsed = 0.0
        self.stop_reason: str | None = None
        self._rollout_env: gym.Env | None = None
        self._check_env: gym.Env | None = None  # the refit check's held-out starts (heldout_env_kwargs)
        # env steps of the rollouts (buffer D, held-out accuracy, anchors, refit checks): training steps the
        # trainer's loop does not see; its summary adds them to env_steps_total
        self.side_env_steps = 0
        self.side_env_steps_complete = True  # False for a run resumed from a checkpoint made before the count
        self._bound_env: gym.Env | None = None
        self._oracle = None
        self.own_steps = 0  # transitions of the option in training (its replay), for the warm-up
        self.history: list[dict] = []  # stats of each finished option
        self._begin_option()
        self._reset_episode_state(training=True)

    # ------------------------------------------------------------------ options
    @property
    def k(self) -> int:
        """Number of options, the one in training included."""
        return len(self.options)

    @property
    def current(self) -> Option:
        return self.options[-1]

    def _make_option(self) -> Option:
        learner = SACLearner(self.observation_space, self.action_space, self.cfg.sac_config(), self.device)
        shared = learner.encoder if self.cfg.beta_encoder == "critic" else None
        beta = TerminationNet(self.observation_space, self.action_space, self.cfg, shared).to(self.device)
        # a polyak copy of beta; on the critic encoder, it reads the critic's target encoder
        beta_target = copy.deepcopy(beta, {id(learner.encoder): learner.target_encoder}).requires_grad_(False)
        return Option(learner, beta, beta_target, make_adam(beta.parameters(), lr=self.cfg.lr))

    def _make_buffers(self) -> None:
        """Algorithm 1: "Initialize replay buffer R" for every new option. ``buffer`` holds the new option's own
        transitions (its SAC updates); with ``beta_td_on_all_steps`` and k > 1, ``beta_buffer`` holds every
        transition of the combined policy for the TD updates of beta_{1..k} (for k = 1 both are the same)."""

        def make(offset: int) -> ReplayBuffer:
            return ReplayBuffer(
                self.observation_space,
                self.action_space,
                self.cfg.buffer_size,
                tail=self.cfg.buffer_tail,
                seed=self.cfg.seed + 1000 * self.k + offset,
            )

        self.buffer = make(0)
        self.beta_buffer = make(1) if (self.k > 1 and self.cfg.beta_td_on_all_steps) else None

    def _begin_option(self) -> None:
        if self.cfg.earlier_beta_anchor > 0:
            for level, o in enumerate(self.options, start=1):  # all frozen: the new option is not made yet
                o.anchor, o.anchor_labels = self._anchor_buffer(level)
        self.options.append(self._make_option())
        self._make_buffers()
        self.option_steps = self.option_updates = self.own_steps = self.last_update_step = 0
        self._option_elapsed = 0.0
        self.option_start_time = time.perf_counter()
        self.stop_reason = None

    # ------------------------------------------------------------------ Algorithm 2
    def _obs(self, obs: Any) -> dict:
        return obs_to_tensors(obs, self.observation_space, self.device)

    def bind_env(self, env: gym.Env | None) -> gym.Env | None:
        """Set the environment whose current state the agent's next decisions are made in; returns the one bound
        before. Only the termination oracle (``ssoc_oracle="select"``) reads it; the trainer binds its training
        env, and :func:`ssoc.trainer.evaluate` its evaluation env for the length of an evaluation."""
        prev, self._bound_env = self._bound_env, env
        return prev

    @torch.no_grad()
    def _terminates(self, obs_t: dict, i: int, action_env: torch.Tensor) -> bool:
        """beta~_{1..i+1}(s, a): the nested classifier of options 1..i+1 (0-based ``i``) at option i+1's action,
        or, in oracle mode, the oracle's failure probability of options 1..i+1 from the bound env's state."""
        if self.cfg.ssoc_oracle == "select":
            thr = self.cfg.beta_threshold
            return self.oracle_value(i + 1, self._to_env(action_env), threshold=thr) > thr
        option = self.options[i]
        a = action_env if self.discrete else option.learner.to_unit_action(action_env.float())
        return bool(torch.sigmoid(option.beta(obs_t, a))[0] > self.cfg.beta_threshold)

    def oracle_value(self, n: int, action: Any, env: gym.Env | None = None, *, threshold: float | None = None) -> float:
        """Ground-truth failure value of options 1..n taking ``action`` in ``env``'s current state (the
        bound env by default): see :class:`ssoc.oracle.TerminationOracle`."""
        from ssoc.oracle import TerminationOracle

        if self._oracle is None:
            self._oracle = TerminationOracle.from_config(self.cfg)
        env = env if env is not None else self._bound_env
        if env is None:
            raise RuntimeError("oracle selection needs the environment: call agent.bind_env(env) first")
        return self._oracle.value(self, env, n, action, threshold=threshold)

    @torch.no_grad()
    def execute(
        self,
        obs: Any,
        n: int | None = None,
        deterministic: bool = True,
        *,
        env: gym.Env | None = None,
        need_flag: bool = True,
    ) -> tuple[Any, int, bool]:
        """Algorithm 2 over options 1..n: (action, 0-based acting option, none of 1..n takes the state).

        ``ssoc_selection="bottom_up"`` (default): option i acts at the first i = 1..n with beta~_{1..i}(s, a_i) = 0
        ("options 1..i go on from here"); where every nested classifier says terminate, option n acts and the
        flag is True. By eq. (beta) option i acts only where beta~_{1..i-1} = 1, and the flag is exactly the
        condition under which the new option n+1 acts while it trains (Algorithm 1), so execution with n options
        selects as the training of each option did. ``"top_down"``: option n acts wherever beta~_{1..n}(s, a_n)
        = 1, otherwise control descends while beta~_{1..i-1}(s, a_{i-1}) = 0; the flag is beta~_{1..n}(s, a_n).
        ``env``: the state the oracle reads (oracle mode; default: the bound env). ``need_flag=False`` (bottom-up
        only): the caller ignores the flag, so beta~_{1..n} itself is not asked (it never changes who acts)."""
        opts = self.options[: (self.k if n is None else n)]
        if not opts:
            raise ValueError("no options to choose from")
        prev = self._bound_env
        if env is not None:
            self._bound_env = env
        try:
            obs_t = self._obs(obs)
            if self.cfg.ssoc_selection == "bottom_up":
                for i, opt in enumerate(opts):
                    a = opt.learner.act_tensor(obs_t, deterministic)
                    if i == len(opts) - 1 and not need_flag:
                        return self._to_env(a), i, False
                    if not self._terminates(obs_t, i, a):
                        return self._to_env(a), i, False
                return self._to_env(a), len(opts) - 1, True
            i = len(opts) - 1
            a = opts[i].learner.act_tensor(obs_t, deterministic)
            top_terminates = self._terminates(obs_t, i, a)
            if not top_terminates:
                while i > 0:
                    a_prev = opts[i - 1].learner.act_tensor(obs_t, deterministic)
                    if self._terminates(obs_t, i - 1, a_prev):
                        break
                    a, i = a_prev, i - 1
            return self._to_env(a), i, top_terminates
        finally:
            if env is not None:
                self._bound_env = prev

    def _to_env(self, a: torch.Tensor) -> Any:
        return int(a[0]) if self.discrete else a[0].cpu().numpy()

    # ------------------------------------------------------------------ acting (protocol)
    def _reset_episode_state(self, training: bool) -> None:
        self._cached: Decision | None = None
        self._pending: list | None = None  # a hand-over transition waiting for its check (handover_check)
        self._active: int | None = None
        self._run_len = 0
        self._last: dict[str, Any] = {}
        if training:
            self._ep_counts = np.zeros(self.cfg.max_options, dtype=np.int64)
            self._segments: list[int] = []

    def begin_episode(self, training: bool) -> None:
        if training and self.option_end_pending:  # a caller that deferred the end and did not end it
            self.end_option()
        self._reset_episode_state(training)

    def _decide_training(self, obs: Any) -> Decision:
        """Who acts in training: Algorithm 1's choice between the frozen options and the new one."""
        cfg = self.cfg
        k = self.k
        det = cfg.eval_deterministic  # the frozen options act by the run's one action rule
        if self._active is not None and self._run_len < cfg.t_min:
            # t_min: the acting option keeps control for at least t_min steps.
            if self._active == k - 1:
                return Decision(self._new_option_action(obs), k - 1, True)
            a = self.options[self._active].learner.act(obs, deterministic=det)
            return Decision(a, self._active, False)
        if k == 1:
            return Decision(self._new_option_action(obs), 0, True)
        a, i, terminate = self.execute(obs, n=k - 1, deterministic=det)
        if terminate:
            return Decision(self._new_option_action(obs), k - 1, True)
        return Decision(a, i, False)

    def _new_option_action(self, obs: Any) -> Any:
        if self._warming_up():
            sp = self.action_space
            if self.discrete:
                return int(self.rng.integers(sp.n))
            return self.rng.uniform(sp.low, sp.high).astype(np.float32)
        return self.current.learner.act(obs, deterministic=False)

    def _warming_up(self) -> bool:
        """Uniform-random actions (and no updates) for the first ``learning_starts`` transitions of the new
        option: its own (``ssoc_warmup="own"``: each option is a fresh SAC learner with a fresh replay), or the
        environment steps of its training phase (``"env"``: options 2+ then act on few random steps)."""
        done = self.own_steps if self.cfg.ssoc_warmup == "own" else self.option_steps
        return done < self.cfg.learning_starts

    def act(self, obs: Any, explore: bool = True) -> Any:
        if explore:
            d = self._cached if self._cached is not None else self._decide_training(obs)
            self._cached = None
        else:
            d = self._decide_eval(obs)
        if d.option == self._active:
            self._run_len += 1
        else:
            if explore and self._active is not None:
                self._segments.append(self._run_len)
            self._active, self._run_len = d.option, 1
        self._last = {"option": d.option, "new_option_acts": d.new_acts}
        self._last_decision = d
        return d.action

    def _decide_eval(self, obs: Any) -> Decision:
        det = self.cfg.eval_deterministic
        if self._active is not None and self._run_len < self.cfg.t_min:
            a = self.options[self._active].learner.act(obs, deterministic=det)
            return Decision(a, self._active, self._active == self.k - 1)
        a, i, _ = self.execute(obs, deterministic=det, need_flag=False)
        return Decision(a, i, i == self.k - 1)

    def act_info(self) -> dict[str, Any]:
        return dict(self._last)

    @torch.no_grad()
    def option_distributions(self, obs: Any) -> list:
        """Each option's action distribution at ``obs``: (mu, sigma) of the pre-tanh Gaussian (1-D continuous
        actions) or the action probabilities (discrete), for the policy figure and videos."""
        obs_t = self._obs(obs)
        out = []
        for opt in self.options:
            s = opt.learner._actor_features(obs_t)
            if self.discrete:
                out.append(opt.learner.actor(s)[0][0].cpu().numpy())
            else:
                mu, sigma = opt.learner.actor.distribution(s)
                out.append((float(mu[0, 0]), float(sigma[0, 0])))
        return out

    # ------------------------------------------------------------------ learning (protocol)
    def observe(self, obs, action, reward, next_obs, terminated, truncated, info) -> dict[str, float]:  # noqa: ANN001
        cfg = self.cfg
        d = self._last_decision
        self.option_steps += 1
        self.own_steps += int(d.new_acts)  # before the decision at s_{t+1}, which reads the warm-up
        self._ep_counts[d.option] += 1
        failed = bool(terminated and not info.get("success", False))
        r_beta = 1.0 if failed else 0.0

        # The decision at s_{t+1} (needed for the hand-over and as a_{t+1} in beta's TD target).
        nxt: Decision | None = None
        if not terminated:
            nxt = self._decide_training(next_obs)  # the acting option's run continues into s_{t+1} (t_min)
            if not truncated:
                self._cached = nxt
        handover = bool(d.new_acts and self.k > 1 and nxt is not None and not nxt.new_acts)
        metrics: dict[str, float] = {}
        if self._pending is not None:
            # a verified hand-over waits (handover_check): resolve it by what the frozen options did since
            paid = self._resolve_pending(returned=d.new_acts, failed=failed, ended=terminated or truncated)
            if paid is not None:
                metrics["handover_paid"] = float(paid)
        r_opt, done_opt = self._option_reward(handover, reward, terminated)
        next_a = np.zeros(self._act_dim, np.float32) if nxt is None else self._action_vec(nxt.action)
        extras = {"r_option": r_opt, "done_option": done_opt, "r_beta": r_beta}
        if cfg.beta_td_next_action == "policy":
            # whether pi_k decides at s_{t+1}: fixed by the frozen options, so it stays valid in replay
            extras["next_new_acts"] = float(nxt is not None and nxt.new_acts)
        extras.update({f"next_action_{j}": float(v) for j, v in enumerate(next_a)})
        if self.beta_buffer is not None:
            self.beta_buffer.add(obs, action, reward, next_obs, terminated, truncated, extras)
        if d.new_acts:
            if handover and cfg.handover_check > 0:
                # its reward and end are known only after handover_check steps of the frozen options
                self._pending = [(obs, action, reward, next_obs, terminated, truncated, extras), 0]
                if truncated:  # cut off right after the hand-over: not a failure, as a truncated rollout
                    paid = self._resolve_pending(returned=False, failed=False, ended=True)
                    metrics["handover_paid"] = float(bool(paid))
            else:
                self.buffer.add(obs, action, reward, next_obs, terminated, truncated, extras)
            ready = len(self.buffer) >= cfg.batch_size and (
                self.beta_buffer is None or len(self.beta_buffer) >= cfg.batch_size
            )
            if not self._warming_up() and ready:
                for _ in range(cfg.gradient_steps):
                    metrics = self._update()
                metrics["handover"] = float(handover)
        if (terminated or truncated) and not d.new_acts:
            # The episode ended under a frozen option: in tail mode the new option's last transitions of this
            # episode are still staged; they are its episode tail (Sec. V, River Raid), so commit them now.
            self.buffer.end_episode()
        if (terminated or truncated) and self._active is not None:
            self._segments.append(self._run_len)
        self._check_finished()
        if (terminated or truncated) and self.stop_reason is not None:
            if self.defer_option_end:
                self.option_end_pending = True  # the trainer checkpoints the trained option, then calls end_option
            else:
                metrics.update(self.end_option())
        return metrics

    def end_option(self) -> dict[str, float]:
        """End the option in training, whose stop rule fired at an episode's end: the refits of its end, then the
        next option (or ``finished``). Returns the scalars to log. Runs by itself at that episode's end, unless
        ``defer_option_end`` (the trainer's choice, so that it can checkpoint the trained option first)."""
        self.option_end_pending = False
        self._finish_option()
        last = self.history[-1]
        out = {"option_finished": float(last["option"])}
        for key in ("heldout_beta_accuracy", "heldout_beta_balanced_accuracy", "final_alpha", "train_seconds"):
            if isinstance(last.get(key), float | int):
                out[key] = float(last[key])
        return out

    def _option_reward(self, handover: bool, reward: float, terminated: bool) -> tuple[float, float]:
        """(r_option, done_option) of the new option's transition, eq. (plus_one_reward). A hand-over pays +1 and,
        with ``handover_terminal``, ends the option's return there. The ablation (``inter_option_reward=False``)
        gives the environment's reward only and keeps the hand-over non-terminal: the critic bootstraps its own
        value at s_{t+1}, exactly as on a step that stays with the new option (Algorithm 1's update). A terminal
        0 at the hand-over would still pay for handing over: 0 is the best return a 0/-1 task has
        (docs/design.md, "The +1 ablation")."""
        if handover and self.cfg.inter_option_reward:
            return 1.0, float(terminated or self.cfg.handover_terminal)
        return float(reward), float(terminated)

    def _resolve_pending(self, *, returned: bool, failed: bool, ended: bool) -> bool | None:
        """The new option's last hand-over (``handover_check`` > 0), one frozen step later: paid as the paper's
        +1 hand-over once the frozen options have kept control for ``handover_check`` steps without failing (or
        the episode ended in success or by its time limit meanwhile); stored as a failure (terminal, the
        environment's reward) if the episode failed under them first; stored as an ordinary step (the
        environment's reward, no end) if control came back to the new option first. Returns whether the +1 was
        paid, or None while it is still undecided."""
        (obs, action, reward, next_obs, terminated, truncated, extras), age = self._pending
        age += 1 - int(returned)  # frozen steps since the hand-over
        if not (returned or ended or age >= self.cfg.handover_check):
            self._pending[1] = age
            return None
        paid = not returned and not failed
        ex = dict(extras)
        if paid:
            ex["r_option"], ex["done_option"] = self._option_reward(True, reward, False)
        else:
            ex["r_option"], ex["done_option"] = float(reward), float(failed)
        self.buffer.add(obs, action, reward, next_obs, terminated, truncated, ex)
        self._pending = None
        return paid

    @property
    def _act_dim(self) -> int:
        return 1 if self.discrete else int(np.prod(self.action_space.shape))

    def _action_vec(self, a: Any) -> np.ndarray:
        return np.atleast_1d(np.asarray(a, dtype=np.float32)).reshape(-1)

    def _update(self) -> dict[str, float]:
        """One SAC step for the new option (its own reward and hand-over ends) and one TD step for beta."""
        cfg, opt = self.cfg, self.current
        b = batch_to_tensors(self.buffer.sample(cfg.batch_size), self.observation_space, self.device)
        ex = b["extras"]
        # beta on the critic encoder: the features of s, s' this SAC step computes (same batch), else of beta's batch
        feats: dict | None = {} if cfg.beta_encoder == "critic" else None
        m = opt.learner.update(b, reward=ex["r_option"].float(), terminal=ex["done_option"].float(), features=feats)
        m.pop("td_error", None)
        # eq. (td_update): beta(s, a) <- r_beta + gamma_beta * beta'(s', a'), on the combined policy's transitions
        if self.beta_buffer is not None:
            b = batch_to_tensors(self.beta_buffer.sample(cfg.batch_size), self.observation_space, self.device)
            ex = b["extras"]
            if feats is not None:
                feats = opt.learner.batch_features(b["obs"], b["next_obs"])
        next_a = torch.stack([ex[f"next_action_{j}"] for j in range(self._act_dim)], dim=1).float()
        if cfg.beta_td_next_action == "policy":  # the replay then holds next_new_acts (observe)
            # a_{t+1} ~ pi_k(s_{t+1}) now, as in a SAC critic target, where pi_k acts at s_{t+1}: the stored
            # action came from an older, more random pi_k, and beta would estimate that policy's failures.
            # The frozen options' stored actions are still theirs.
            with torch.no_grad():
                if feats is None:
                    fresh = opt.learner.act_tensor(b["next_obs"], deterministic=False)
                else:
                    fresh = opt.learner.act_from_features(feats["next_actor"], deterministic=False)
                fresh = fresh.float().view(len(next_a), -1)
            next_a = torch.where(ex["next_new_acts"].view(-1, 1) > 0.5, fresh, next_a)
        a = b["action"]
        if self.discrete:
            next_a = next_a[:, 0].long()
        else:
            a = opt.learner.to_unit_action(a.float())
            next_a = opt.learner.to_unit_action(next_a)
        with torch.no_grad():
            target_logits = (
                opt.beta_target(b["next_obs"], next_a)
                if feats is None
                else opt.beta_target(b["next_obs"], next_a, features=feats["next_target"])
            )
            y = ex["r_beta"].float() + cfg.gamma_beta * (1.0 - b["terminated"]) * torch.sigmoid(target_logits)
        logits = opt.beta(b["obs"], a) if feats is None else opt.beta(b["obs"], a, features=feats["obs"])
        beta_loss = F.binary_cross_entropy_with_logits(logits, y)
        opt.beta_opt.zero_grad(set_to_none=True)
        beta_loss.backward()
        opt.beta_opt.step()
        polyak_update(opt.beta, opt.beta_target, cfg.tau)
        self.option_updates += 1
        self.last_update_step = self.option_steps
        m["beta_td_loss"] = float(beta_loss.detach())
        m["beta_mean"] = float(torch.sigmoid(logits.detach()).mean())
        m["option"] = float(self.k)
        if cfg.earlier_beta_td:
            for i in range(self.k - 1):
                m.update(self._earlier_beta_td(i, b))
        return m

    def _unit(self, opt: Option, a: torch.Tensor) -> torch.Tensor:
        """An action batch as beta's input: indices (discrete) or the [-1, 1] units of the option's squashing."""
        return a.long() if self.discrete else opt.learner.to_unit_action(a.float().view(len(a), -1))

    @torch.no_grad()
    def select_actions(self, obs_t: dict, n: int) -> torch.Tensor:
        """Algorithm 2 over options 1..n (bottom-up rule, the run's action rule) for a batch of observations: the
        action of the first option i whose beta~_{1..i}(s, a_i) says continue, else option n's; in the
        environment's units. The batched form of :meth:`execute` without the oracle."""
        det, thr = self.cfg.eval_deterministic, self.cfg.beta_threshold
        out, undecided = None, None
        for j, opt in enumerate(self.options[:n]):
            a = opt.learner.act_tensor(obs_t, det)
            if out is None:
                out, undecided = a.clone(), torch.ones(len(a), dtype=torch.bool, device=a.device)
            take = undecided.clone()
            if j < n - 1:
                take &= torch.sigmoid(opt.beta(obs_t, self._unit(opt, a))) <= thr
            out[take] = a[take]
            undecided &= ~take
        return out

    def _earlier_beta_td(self, i: int, b: dict) -> dict[str, float]:
        """One TD step (eq. td_update) of the frozen beta_{1..i+1} (0-based ``i``) on the beta batch ``b`` of
        option k's training: off-policy, with a_{t+1} the one options 1..i+1 would take at s_{t+1}. With
        ``earlier_beta_anchor`` w, the step's loss is TD + w * BCE (eq. bce_loss) on a batch of its buffer D
        (rollouts of options 1..i+1 alone, whose labels option k's training does not change): balanced, or only its
        failure states (``earlier_beta_anchor_states``)."""
        cfg, opt = self.cfg, self.options[i]
        with torch.no_grad():
            next_a = self._unit(opt, self.select_actions(b["next_obs"], i + 1))
            y = b["extras"]["r_beta"].float() + cfg.gamma_beta * (1.0 - b["terminated"]) * torch.sigmoid(
                opt.beta_target(b["next_obs"], next_a)
            )
        opt.beta.requires_grad_(True)
        td = F.binary_cross_entropy_with_logits(opt.beta(b["obs"], self._unit(opt, b["action"])), y)
        loss, out = td, {f"beta_td_loss_{i + 1}": float(td.detach())}
        if opt.anchor is not None and cfg.earlier_beta_anchor > 0:
            labels = opt.anchor_labels
            only_failures = cfg.earlier_beta_anchor_states == "failures"
            failures = np.flatnonzero(labels >= cfg.beta_threshold) if only_failures else []
            if len(failures):
                idx = self.rng.choice(failures, size=cfg.batch_size)
            else:
                idx = balanced_indices(labels, cfg.batch_size, self.rng, cfg.beta_threshold)
            d = batch_to_tensors(opt.anchor.get(idx), self.observation_space, self.device)
            anchor = F.binary_cross_entropy_with_logits(opt.beta(d["obs"], self._unit(opt, d["action"])), d["reward"])
            loss = td + cfg.earlier_beta_anchor * anchor
            out[f"beta_anchor_loss_{i + 1}"] = float(anchor.detach())
        opt.beta_opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.beta_opt.step()
        opt.beta.requires_grad_(False)
        polyak_update(opt.beta, opt.beta_target, cfg.tau)
        return out

    def _anchor_buffer(self, level: int) -> tuple[ReplayBuffer | None, np.ndarray | None]:
        """Buffer D of beta_{1..level} for ``earlier_beta_anchor``: rollouts of options 1..level alone (the run's
        action rule), whole episodes, labelled as in eq. (bce_loss); the label is the stored reward. None if
        every episode is dropped (``bce_success_label="drop"`` and none failed)."""
        cfg = self.cfg
        eps = [e for e in self.rollout(cfg.bce_rollout_transitions, level)
               if not (e["truncated"] and cfg.bce_success_label == "drop")]  # fmt: skip
        if not eps:
            return None, None
        labels = np.concatenate([bce_labels(len(e["obs"]), e["failed"], cfg.gamma_beta) for e in eps]).astype(
            np.float32
        )
        seed = cfg.seed + 1000 * self.k + 10 + level
        return labelled_buffer(eps, labels, self.observation_space, self.action_space, seed), labels

    def _check_finished(self) -> None:
        if self.stop_reason is not None:
            return
        if self.option_updates > 0 and self.current.learner.alpha < self.cfg.alpha_min:
            self.stop_reason = "alpha_min"
        elif self.option_steps >= self.cfg.option_max_steps:
            self.stop_reason = "step_budget"
        elif self.k > 1 and 0 < self.cfg.option_idle_steps <= self.option_steps - self.last_update_step:
            # option_idle_steps: the earlier options have handed it too few states to start learning, or no more
            # states since its last update (its alpha then stays where it is); under the paper's stop rule alone
            # (alpha_min) it would never end. discard_untrained_options drops one without any update
            self.stop_reason = "no_updates" if self.option_updates == 0 else "idle"

    # ------------------------------------------------------------------ finishing an option
    def _finish_option(self) -> None:
        opt = self.current
        opt.stats.update(
            {
                "option": self.k,
                "stop_reason": self.stop_reason,
                "env_steps": self.option_steps,
                "updates": self.option_updates,
                "final_alpha": opt.learner.alpha,
                "train_seconds": round(time.perf_counter() - self.option_start_time + self._option_elapsed, 2),
            }
        )
        last = self.k >= self.cfg.max_options
        discard = self.option_updates == 0 and self.k > 1 and self.cfg.discard_untrained_options
        if discard:
            # ``option_max_steps`` (or ``option_idle_steps``) ended an option that never had ``learning_starts``
            # transitions of its own: its networks are their random initialisation. The earlier options hand it
            # (almost) no state, and no later option would get more (the partition beta_{1..k-1} moves only with
            # option k's updates), so the set is complete without it (under the paper's stop rule alone such an
            # option never ends).
            opt.stats["discarded"] = "no update: options 1..k-1 handed it too few states to learn on"
            self.options.pop()
        else:
            opt.freeze()
            checked = self.cfg.refit_check_episodes > 0
            if self.k > 1 and self.cfg.refit_earlier_betas and (not last or checked or self.stop_reason == "alpha_min"):
                # first, so that beta_{1..k}'s rollouts use them. After the last option, unchecked, only if it is
                # finished by the paper's rule (alpha_min): the refit moves the partition, and no later option
                # trains in it, so it must not hand states to an option that the step budget stopped half-trained.
                # With the check, a refit that does so shortens the episodes and is undone
                opt.stats["earlier_betas"] = self.refit_earlier_betas()
            if self.k > 1 or self.cfg.refit_first_beta:
                opt.stats.update(self.refit_beta())
            else:
                opt.stats["bce_refit"] = "skipped (refit_first_beta=False)"
                opt.stats.update({f"heldout_{k}": v for k, v in self.beta_accuracy().items()})
        self.history.append(dict(opt.stats))
        if discard or last:
            self.finished = True
        else:
            self._begin_option()

    def _env(self, heldout: bool = False) -> gym.Env:
        """The rollout env (the training env's settings), or with ``heldout`` the refit check's (the evaluation's
        start jitter, :func:`ssoc.config.heldout_env_kwargs`)."""
        from ssoc.envs.factory import make_env

        if heldout:
            if self._check_env is None:
                self._check_env = make_env(self.cfg.env, self.cfg.frame_stack, heldout_env_kwargs(self.cfg))
            return self._check_env
        if self._rollout_env is None:
            self._rollout_env = make_env(self.cfg.env, self.cfg.frame_stack, self.cfg.env_kwargs)
        return self._rollout_env

    def check_seeds(self, n: int) -> list[int]:
        """``n`` reset seeds for the refit check's held-out starts: below EVAL_SEED_OFFSET, so never an evaluation
        episode's seed (those are EVAL_SEED_OFFSET + ep)."""
        return [int(s) for s in self.rng.integers(EVAL_SEED_OFFSET, size=n)] if n else []

    def rollout(
        self, max_transitions: int, n: int | None = None, seeds: list[int] | None = None, *, heldout: bool = False
    ) -> list[dict]:
        """Episodes with options 1..n (default: all k; Algorithm 2, by the run's action rule
        ``eval_deterministic``, the one that evaluation uses) until ``max_transitions`` are in; with ``seeds``,
        exactly one episode from each of these reset seeds instead; ``heldout``: in the refit check's env. Every
        env step is counted in ``side_env_steps``."""
        env = self._env(heldout)
        det = self.cfg.eval_deterministic
        episodes, total = [], 0
        while (total < max_transitions) if seeds is None else (len(episodes) < len(seeds)):
            seed = int(self.rng.integers(2**31 - 1)) if seeds is None else seeds[len(episodes)]
            obs, _ = env.reset(seed=seed)
            obs_l, act_l, opt_l = [], [], []
            done, info, terminated, active, run = False, {}, False, None, 0
            while not done:
                if active is not None and run < self.cfg.t_min:
                    a = self.options[active].learner.act(obs, deterministic=det)
                    i = active
                else:
                    a, i, _ = self.execute(obs, n=n, deterministic=det, env=env, need_flag=False)
                run = run + 1 if i == active else 1
                active = i
                obs_l.append(obs)
                act_l.append(a)
                opt_l.append(i)
                obs, _, terminated, truncated, info = env.step(a)
                self.side_env_steps += 1
                done = terminated or truncated
            failed = bool(terminated and not info.get("success", False))
            episodes.append({"obs": obs_l, "actions": act_l, "options": opt_l, "failed": failed,
                             "truncated": not terminated})  # fmt: skip
            total += len(obs_l)
        return episodes

    def _dataset(self, episodes: list[dict]) -> tuple[list, np.ndarray, np.ndarray]:
        obs, acts, ys = [], [], []
        for ep in episodes:
            if ep["truncated"] and self.cfg.bce_success_label == "drop":
                continue
            obs += ep["obs"]
            acts += ep["actions"]
            ys.append(bce_labels(len(ep["obs"]), ep["failed"], self.cfg.gamma_beta))
        return self._buffer_d(obs, acts, ys)

    def _buffer_d(self, obs: list, acts: list, ys: list[np.ndarray]) -> tuple[list, np.ndarray, np.ndarray]:
        """Buffer D: the newest ``bce_rollout_transitions`` labelled transitions at most."""
        cap = self.cfg.bce_rollout_transitions
        y = np.concatenate(ys) if ys else np.zeros(0, np.float32)
        return obs[-cap:], np.asarray(acts[-cap:]), y[-cap:]

    def _stack(self, obs: list, idx: np.ndarray) -> dict:
        if isinstance(self.observation_space, gym.spaces.Dict):
            batch = {k: np.stack([obs[i][k] for i in idx]) for k in self.observation_space.spaces}
        else:
            batch = np.stack([obs[i] for i in idx])
        return obs_to_tensors(batch, self.observation_space, self.device)

    def _beta_input_action(self, acts: np.ndarray, idx: np.ndarray, opt: Option) -> torch.Tensor:
        return self._unit(opt, torch.as_tensor(acts[idx], device=self.device))

    @torch.no_grad()
    def _accuracy(self, opt: Option, obs: list, acts: np.ndarray, y: np.ndarray) -> dict[str, float]:
        if len(y) == 0:
            return termination_accuracy(np.zeros(0), y, self.cfg.beta_threshold)
        preds = []
        for s in range(0, len(y), 256):
            idx = np.arange(s, min(s + 256, len(y)))
            preds.append(torch.sigmoid(opt.beta(self._stack(obs, idx), self._beta_input_action(acts, idx, opt))))
        p = torch.cat(preds).cpu().numpy()
        return termination_accuracy(p, y, self.cfg.beta_threshold)

    def beta_accuracy(self) -> dict[str, float]:
        """Accuracy of beta~_{1..k} on fresh rollouts with options 1..k (held-out data)."""
        obs, acts, y = self._dataset(self.rollout(max(self.cfg.bce_rollout_transitions // 4, 50)))
        return self._accuracy(self.current, obs, acts, y)

    def _bce_fit(self, opt: Option, obs: list, acts: np.ndarray, y: np.ndarray) -> list[float]:
        """eq. (bce_loss) on (obs, acts, y), balanced batches, a fresh optimizer; the target net follows."""
        cfg = self.cfg
        opt.beta.requires_grad_(True).train()
        optim = make_adam(opt.beta.parameters(), lr=cfg.lr)
        losses = []
        for _ in range(cfg.bce_steps if len(y) else 0):
            idx = balanced_indices(y, cfg.bce_batch_size, self.rng, cfg.beta_threshold)
            logits = opt.beta(self._stack(obs, idx), self._beta_input_action(acts, idx, opt))
            loss = F.binary_cross_entropy_with_logits(logits, torch.as_tensor(y[idx], device=self.device))
            optim.zero_grad(set_to_none=True)
            loss.backward()
            optim.step()
            losses.append(float(loss.detach()))
        opt.beta.requires_grad_(False).eval()
        opt.beta_target.load_state_dict(opt.beta.state_dict())
        return losses

    def refit_beta(self) -> dict[str, Any]:
        """Refit beta_{1..k} by binary cross-entropy on labelled rollouts (eq. bce_loss), balanced batches."""
        cfg, opt = self.cfg, self.current
        obs, acts, y = self._dataset(self.rollout(cfg.bce_rollout_transitions))
        held = self._dataset(self.rollout(max(cfg.bce_rollout_transitions // 4, 50)))
        before = self._accuracy(opt, *held)
        losses = self._bce_fit(opt, obs, acts, y)
        after = self._accuracy(opt, *held)
        return {
            "bce_refit": "done",
            "bce_states": int(len(y)),
            "bce_positive_fraction": float((y >= cfg.beta_threshold).mean()) if len(y) else 0.0,
            "bce_final_loss": float(np.mean(losses[-20:])) if losses else float("nan"),
            "heldout_beta_accuracy_before": before["beta_accuracy"],
            "heldout_beta_accuracy": after["beta_accuracy"],
            "heldout_beta_balanced_accuracy_before": before["beta_balanced_accuracy"],
            "heldout_beta_balanced_accuracy": after["beta_balanced_accuracy"],
        }

    def _segment_dataset(self, episodes: list[dict], level: int) -> tuple[list, np.ndarray, np.ndarray]:
        """:func:`segment_labels` of beta_{1..level} over rollouts of options 1..k (at most buffer D's size)."""
        obs, acts, ys = [], [], []
        for ep in episodes:
            drop = ep["truncated"] and self.cfg.bce_success_label == "drop"
            idx, y = segment_labels(ep["options"], ep["failed"], level, self.cfg.gamma_beta, drop)
            obs += [ep["obs"][t] for t in idx]
            acts += [ep["actions"][t] for t in idx]
            ys.append(y)
        return self._buffer_d(obs, acts, ys)

    def refit_earlier_betas(self, levels: Iterable[int] | None = None) -> dict[str, Any]:
        """``refit_earlier_betas``: refit every beta_{1..i}, i < k, by BCE on the paper's data (rollouts of
        options 1..i) joined with the labels that rollouts of all k options still determine
        (:func:`segment_labels`): the states the later options bring it to. Held out: those labels on fresh
        rollouts of the k options, where beta_{1..i} is asked at execution.

        ``levels`` (default: all, 1..k-1) refits only those nested betas, lowest first. The check
        (``refit_check_episodes``) judges them together, or with ``refit_check_scope="per_level"`` each level on
        its own, in turn: level i's refit is kept or undone before level i+1's rollouts are drawn."""
        todo = self.earlier_beta_levels(levels)
        if self.cfg.refit_check_scope == "per_level" and self.cfg.refit_check_episodes > 0:
            out: dict[str, Any] = {}
            for level in todo:
                one = self._refit_levels([level])
                out[f"refit_beta_{level}"] = one[f"refit_beta_{level}"]
                out[f"check_{level}"] = one["check"]
            return out
        return self._refit_levels(todo)

    def earlier_beta_levels(self, levels: Iterable[int] | None = None) -> list[int]:
        """``levels`` (default: all, 1..k-1) sorted and without repeats; ValueError for a level outside 1..k-1."""
        todo = sorted(set(range(1, self.k) if levels is None else levels))
        if not all(1 <= level < self.k for level in todo):
            raise ValueError(f"levels must lie in 1..{self.k - 1} (the betas before option {self.k}), got {todo}")
        return todo

    def _refit_levels(self, todo: list[int]) -> dict[str, Any]:
        """One refit of the nested betas ``todo`` (valid levels, lowest first) and, with
        ``refit_check_episodes``, one paired check that keeps or undoes all of them."""
        cfg = self.cfg
        n = cfg.bce_rollout_transitions
        check_seeds = self.check_seeds(cfg.refit_check_episodes)
        if check_seeds:  # what the check compares with, and what it puts back
            before_len = self._mean_length(check_seeds)
            betas = [self.options[level - 1] for level in todo]
            saved = [copy.deepcopy((o.beta.state_dict(), o.beta_target.state_dict())) for o in betas]
        shared = self.rollout(n)
        held_eps = self.rollout(max(n // 4, 50))
        out: dict[str, Any] = {}
        for level in todo:
            opt = self.options[level - 1]
            own = self._dataset(self.rollout(n, level))
            seg = self._segment_dataset(shared, level)
            obs, acts, y = own
            if len(seg[2]):
                obs, acts, y = obs + seg[0], np.concatenate([acts, seg[1]]), np.concatenate([y, seg[2]])
            held = self._segment_dataset(held_eps, level)
            before = self._accuracy(opt, *held)
            self._bce_fit(opt, obs, acts, y)
            after = self._accuracy(opt, *held)
            out[f"refit_beta_{level}"] = {
                "states": int(len(y)),
                "from_later_options": int(len(seg[2])),
                "positive_fraction_from_later": float((seg[2] >= cfg.beta_threshold).mean()) if len(seg[2]) else 0.0,
                "heldout_states": int(len(held[2])),
                "heldout_balanced_accuracy_before": before["beta_balanced_accuracy"],
                "heldout_balanced_accuracy": after["beta_balanced_accuracy"],
            }
        if check_seeds:
            # refit_check_episodes: the refit moves the partition under options that have finished training; keep
            # it only if the k options do not get shorter on the same held-out starts (paired: same reset seeds)
            after_len = self._mean_length(check_seeds)
            kept = after_len >= before_len
            if not kept:
                for o, (b, t) in zip(betas, saved, strict=True):
                    o.beta.load_state_dict(b)
                    o.beta_target.load_state_dict(t)
            out["check"] = {"episodes": len(check_seeds), "length_before": before_len, "length_after": after_len,
                            "kept": kept}  # fmt: skip
        return out

    def _mean_length(self, seeds: list[int]) -> float:
        """Mean episode length of options 1..k from these reset seeds in the refit check's env (nan for none)."""
        eps = self.rollout(0, seeds=seeds, heldout=True)
        return float(np.mean([len(e["obs"]) for e in eps])) if eps else float("nan")

    # ------------------------------------------------------------------ logging
    def episode_info(self) -> dict[str, float]:
        info: dict[str, float] = {
            "option": float(self.k),
            "alpha": self.current.learner.alpha,
            "updates": float(self.option_updates),
        }
        counts = getattr(self, "_ep_counts", np.zeros(self.cfg.max_options))
        total = max(int(counts.sum()), 1)
        for i in range(self.cfg.max_options):
            info[f"frac_option_{i + 1}"] = float(counts[i] / total)
        segs = getattr(self, "_segments", [])
        info["mean_option_duration"] = float(np.mean(segs)) if segs else 0.0
        return info

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        return {
            "options": [
                {
                    "learner": o.learner.state_dict(),
                    "optim": {} if o.frozen else o.learner.optim_state_dict(),  # frozen: no more steps
                    "beta": o.beta.state_dict(),
                    "beta_target": o.beta_target.state_dict(),
                    # a frozen option's beta steps on only with earlier_beta_td
                    "beta_opt": {} if o.frozen and not self.cfg.earlier_beta_td else o.beta_opt.state_dict(),
                    "frozen": o.frozen,
                    "stats": json.dumps(o.stats),
                    # its buffer D is saved with the replay (buffers()); the labels and the frame ring's size here
                    **(
                        {}
                        if o.anchor is None
                        else {
                            "anchor_labels": torch.as_tensor(o.anchor_labels),
                            "anchor_frame_capacity": int(o.anchor.frame_capacity),
                        }  # fmt: skip
                    ),
                }
                for o in self.options
            ],
            "finished": self.finished,
            "option_end_pending": self.option_end_pending,
            "option_steps": self.option_steps,
            "option_updates": self.option_updates,
            "last_update_step": self.last_update_step,
            "own_steps": self.own_steps,
            "side_env_steps": self.side_env_steps,
            "side_env_steps_complete": self.side_env_steps_complete,
            "option_elapsed": time.perf_counter() - self.option_start_time + self._option_elapsed,
            "stop_reason": self.stop_reason or "",
            "history": json.dumps(self.history),
            "rng": json.dumps(self.rng.bit_generator.state),
        }

    def load_state_dict(self, sd: dict) -> None:
        self.options = []
        for o in sd["options"]:
            opt = self._make_option()
            opt.learner.load_state_dict(o["learner"])
            if o["optim"]:
                opt.learner.load_optim_state_dict(o["optim"])
            opt.beta.load_state_dict(o["beta"])
            opt.beta_target.load_state_dict(o["beta_target"])
            if o["beta_opt"]:
                opt.beta_opt.load_state_dict(o["beta_opt"])
            opt.stats = json.loads(o["stats"])
            if "anchor_labels" in o:  # empty here; the trainer fills it via buffers()
                opt.anchor_labels = o["anchor_labels"].numpy().astype(np.float32)
                frames = int(o["anchor_frame_capacity"])
                opt.anchor = ReplayBuffer(self.observation_space, self.action_space, len(opt.anchor_labels),
                                          frame_capacity=frames)  # fmt: skip
            if o["frozen"]:
                opt.freeze()
            self.options.append(opt)
        self.finished = bool(sd["finished"])
        self.option_end_pending = bool(sd.get("option_end_pending", False))  # absent before the eleventh session
        self.option_steps, self.option_updates = int(sd["option_steps"]), int(sd["option_updates"])
        # absent before the thirteenth session: count an option with updates as idle from the resume on
        self.last_update_step = int(sd.get("last_update_step", self.option_steps if self.option_updates else 0))
        self.own_steps = int(sd.get("own_steps", 0))  # absent before 2026-12-16 (those runs warm up by "env")
        # absent before 2026-12-22: the rollouts until then were not counted (env_steps_total then says so)
        self.side_env_steps = int(sd.get("side_env_steps", 0))
        self.side_env_steps_complete = bool(sd.get("side_env_steps_complete", "side_env_steps" in sd))
        self._option_elapsed = float(sd["option_elapsed"])
        self.option_start_time = time.perf_counter()
        self.stop_reason = sd["stop_reason"] or None
        self.history = json.loads(sd["history"])
        self.rng.bit_generator.state = json.loads(sd["rng"])
        self._make_buffers()  # the buffers of the option in training; the trainer restores them via buffers()

    def buffers(self) -> dict[str, ReplayBuffer]:
        out = {"replay": self.buffer}
        if self.beta_buffer is not None:
            out["beta_replay"] = self.beta_buffer
        for i, o in enumerate(self.options, start=1):
            if o.anchor is not None:
                out[f"anchor{i}"] = o.anchor
        return out

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """Every option's SAC optimizers and beta optimizer (frozen options' too: they never step again)."""
        out: dict[str, torch.optim.Optimizer] = {}
        for i, o in enumerate(self.options, start=1):
            out.update({f"option{i}.{name}": opt for name, opt in o.learner.optimizers().items()})
            out[f"option{i}.beta_opt"] = o.beta_opt
        return out

    def close(self) -> None:
        for name in ("_rollout_env", "_check_env"):
            if getattr(self, name) is not None:
                getattr(self, name).close()
                setattr(self, name, None)


FIGURE_LAYOUT_SEED = 1_000_003  # the maze of the option figures of runs on random mazes


def figure_env_kwargs(cfg: RunConfig) -> dict[str, Any]:
    """The run's env kwargs, except that a run on random mazes gets one maze for every figure episode, so that the
    option map draws each episode on the maze it drove."""
    kwargs = dict(cfg.env_kwargs)
    if kwargs.get("layout") == "random" and "layout_seeds" not in kwargs:
        kwargs["layout_seeds"] = [FIGURE_LAYOUT_SEED]
    return kwargs


def write_option_figures(
    agent: SSOCAgent, cfg: RunConfig, run_dir: str | Path, episodes: int = 8, video_steps: int = 300
) -> dict[str, str]:
    """Write the option visuals of a trained SSOC run into ``run_dir``:

    * ``options.json``: why and when each option finished, its held-out termination accuracy;
    * ``option_map.png``: positions of ``episodes`` evaluation episodes coloured by the acting option
      (environments that report ``info["position"]`` and have a ``layout``: the corridor family);
    * ``options.mp4``: an evaluation episode, the first-person view framed in the acting option's colour
      beside each option's action distribution (the active one filled).
    """
    import imageio.v2 as imageio

    from ssoc.envs.factory import make_env
    from ssoc.viz import annotate_frame, option_map, policy_panel, side_by_side

    run_dir = Path(run_dir)
    written = {"options": str(run_dir / "options.json")}
    write_json_atomic(run_dir / "options.json", agent.history)
    env = make_env(cfg.env, cfg.frame_stack, figure_env_kwargs(cfg), render_mode="rgb_array")
    prev_env = agent.bind_env(env)  # oracle selection reads this env's state
    try:
        positions, options, frames = [], [], []
        for ep in range(episodes):
            obs, info = env.reset(seed=2_000_003 + ep)
            agent.begin_episode(training=False)
            done = False
            while not done:
                action = agent.act(obs, explore=False)
                opt = agent.act_info()["option"]
                if ep == 0 and len(frames) < video_steps:
                    view = annotate_frame(env.render(), agent.act_info(), border=6)
                    panel = policy_panel(agent.option_distributions(obs), opt, height=view.shape[0])
                    frames.append(side_by_side(view, panel))
                if "position" in info:
                    positions.append(np.asarray(info["position"], float)[:2])
                    options.append(opt)
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
        if frames:
            imageio.mimsave(str(run_dir / "options.mp4"), frames, fps=cfg.video_fps, macro_block_size=1)
            written["video"] = str(run_dir / "options.mp4")
        base = env.unwrapped
        if positions and hasattr(base, "layout"):
            from ssoc.envs.corridor.topdown import draw_map

            lay = base.layout
            extent = (0.0, lay.width * lay.cell_size, 0.0, lay.height * lay.cell_size)
            title = f"{cfg.env}: acting option over {episodes} evaluation episodes ({agent.k} options)"
            option_map(draw_map(lay, scale=12), extent, np.array(positions), np.array(options),
                       str(run_dir / "option_map.png"), title)  # fmt: skip
            written["map"] = str(run_dir / "option_map.png")
    finally:
        agent.bind_env(prev_env)
        env.close()
    return written
