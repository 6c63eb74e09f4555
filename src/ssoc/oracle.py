"""Termination oracle: the ground truth that SSOC's nested termination functions are trained to predict.

beta_{1..n}(s, a) estimates whether options 1..n, executed by Algorithm 2 after action a in state s, fail soon:
its BCE labels (eq. bce_loss) are y = gamma_beta^j on a rollout whose j-th action after a (a itself: j = 0) ends
the episode in failure, and 0 when the rollout succeeds or is cut off. In an environment whose simulator state
can be saved and restored (the corridor family: ``get_state`` / ``set_state``), that label's expectation can be
computed rather than estimated:

    oracle_{1..n}(s, a) = E[ gamma_beta^J * 1(the continuation fails at its J-th action, J < H) ]

over continuations that restore s, take a, and then follow options 1..n by the agent's own selection rule for at
most H steps (``oracle_horizon``; by default the gamma_beta horizon, the smallest H with gamma_beta^H < 0.01).
With deterministic actions (the policy mean) and a deterministic simulator one continuation gives the value; with
sampled actions ``oracle_continuations`` of them are averaged. The episode's time limit is respected: a
continuation that reaches it counts as not failing, as a truncated rollout is labelled 0.

Two uses (docs/design.md, "Termination oracle"):

* measure every nested beta against the truth (``benchmarks/ssoc_option_prefixes.py``: AUC and balanced
  accuracy on held-out states);
* ``ssoc_oracle="select"``: the agent asks the oracle in place of beta~ wherever it selects an option, in
  training and evaluation, which separates "the classifier is wrong" from "the new option does not learn".
  The continuation of an oracle query itself selects options by the oracle (one level down: Algorithm 2 over
  1..n needs beta~_{1..i} only for i < n under the bottom-up rule), so the recursion is finite.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from ssoc.config import RunConfig
from ssoc.envs.wrappers import FrameStack
from ssoc.errors import UserError


class OptionExecutor(Protocol):
    """What the oracle needs of an agent: Algorithm 2 over options 1..n (``ssoc.agents.ssoc.SSOCAgent.execute``)."""

    def execute(
        self, obs: Any, n: int | None = None, deterministic: bool = True, env: gym.Env | None = None, **kw: Any
    ) -> tuple[Any, int, bool]: ...


class OracleError(UserError):
    """The environment cannot be snapshotted (only the corridor family can)."""


def gamma_horizon(gamma_beta: float, eps: float = 0.01) -> int:
    """Smallest H with gamma_beta^H < eps: beyond it a failure changes the label by less than eps."""
    if gamma_beta <= 0.0:
        return 1
    if gamma_beta >= 1.0:
        raise ValueError("gamma_beta must be below 1 for a finite oracle horizon; set oracle_horizon")
    return int(math.floor(math.log(eps) / math.log(gamma_beta))) + 1


def _wrappers(env: gym.Env) -> list[gym.Env]:
    out, e = [], env
    while isinstance(e, gym.Wrapper):
        out.append(e)
        e = e.env
    return out


def snapshot(env: gym.Env) -> dict[str, Any]:
    """Everything the rest of an episode depends on: the simulator's state, the time limit's step count and the
    frame stack's contents."""
    base = env.unwrapped
    if not hasattr(base, "get_state"):
        raise OracleError(f"the termination oracle needs an env with get_state/set_state, not {type(base).__name__}")
    snap: dict[str, Any] = {"sim": base.get_state(), "wrappers": []}
    for w in _wrappers(env):
        if isinstance(w, gym.wrappers.TimeLimit):
            snap["wrappers"].append(("time", w._elapsed_steps))
        elif isinstance(w, FrameStack):
            snap["wrappers"].append(("stack", w.get_state()))
        else:
            snap["wrappers"].append(None)
    return snap


def restore(env: gym.Env, snap: dict[str, Any]) -> None:
    """Put ``env`` (built like the env ``snap`` was taken from) into the snapshot's state."""
    env.unwrapped.set_state(snap["sim"])
    ws = _wrappers(env)
    if len(ws) != len(snap["wrappers"]):
        raise OracleError("snapshot taken from an env with a different wrapper stack")
    for w, item in zip(ws, snap["wrappers"], strict=True):
        if item is None:
            if hasattr(w, "_has_reset"):  # OrderEnforcing
                w._has_reset = True
            continue
        kind, value = item
        if kind == "time":
            w._elapsed_steps = value
        else:
            w.set_state(value)


def time_left(env: gym.Env) -> int | None:
    """Steps until the time limit truncates the episode (None: no limit)."""
    for w in _wrappers(env):
        if isinstance(w, gym.wrappers.TimeLimit):
            return int(w._max_episode_steps - w._elapsed_steps)
    return None


class TerminationOracle:
    """Failure values of a frozen SSOC option set from saved simulator states (see the module docstring).

    The oracle owns a scratch copy of the environment; a query snapshots the source env, runs the
    continuations in the scratch env and leaves the source env as it was."""

    def __init__(
        self,
        env_id: str,
        frame_stack: int,
        env_kwargs: dict[str, Any],
        gamma_beta: float,
        *,
        horizon: int = 0,
        continuations: int = 4,
        deterministic: bool = True,
    ) -> None:
        from ssoc.envs.factory import make_env

        if continuations < 1:
            raise ValueError(f"continuations must be >= 1, got {continuations}")
        self.gamma_beta = float(gamma_beta)
        self.horizon = int(horizon) if horizon > 0 else gamma_horizon(self.gamma_beta)
        self.continuations = 1 if deterministic else int(continuations)
        self.deterministic = bool(deterministic)
        self.env = make_env(env_id, frame_stack, env_kwargs)
        if not hasattr(self.env.unwrapped, "get_state"):
            self.env.close()
            raise OracleError(f"the termination oracle needs the corridor family (get_state/set_state), not {env_id}")
        self.env.reset(seed=0)

    @classmethod
    def from_config(cls, cfg: RunConfig) -> TerminationOracle:
        return cls(
            cfg.env,
            cfg.frame_stack,
            cfg.env_kwargs,
            cfg.gamma_beta,
            horizon=cfg.oracle_horizon,
            continuations=cfg.oracle_continuations,
            deterministic=cfg.eval_deterministic,
        )

    def decision_horizon(self, threshold: float) -> int:
        """Steps a deterministic continuation needs to decide [value > threshold]: a failure at the j-th action
        gives gamma_beta^j, above the threshold iff j < log(threshold) / log(gamma_beta)."""
        if not 0.0 < threshold < 1.0 or self.gamma_beta <= 0.0:
            return self.horizon
        return min(self.horizon, int(math.floor(math.log(threshold) / math.log(self.gamma_beta))) + 1)

    def value(
        self, agent: OptionExecutor, source: gym.Env, n: int, action: Any, *, threshold: float | None = None
    ) -> float:
        """oracle_{1..n}(s, a) for the state s that ``source`` is in now, options 1..n of ``agent``.

        ``threshold``: the caller only needs [value > threshold] (oracle selection); with deterministic actions
        the continuations then stop after :meth:`decision_horizon` steps, which decides it exactly (the value
        returned is then 0 where the failure lies beyond that horizon)."""
        snap = snapshot(source)
        total = 0.0
        g = self.gamma_beta
        horizon = self.horizon
        if threshold is not None and self.deterministic:
            horizon = self.decision_horizon(threshold)
        for _ in range(self.continuations):
            restore(self.env, snap)
            left = time_left(self.env)
            limit = horizon if left is None else min(horizon, left)
            a, j = action, 0
            while True:
                obs, _, terminated, truncated, info = self.env.step(a)
                if terminated:
                    if not info.get("success", False):
                        total += g**j
                    break
                j += 1
                if truncated or j >= limit:
                    break
                a, _, _ = agent.execute(obs, n=n, deterministic=self.deterministic, env=self.env, need_flag=False)
        if source is self.env:  # a nested query (oracle selection inside a continuation): put the state back
            restore(self.env, snap)
        return total / self.continuations

    def close(self) -> None:
        self.env.close()


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve of ``scores`` for binary ``labels`` (ties count one half); NaN if one class is
    missing. The Mann-Whitney U statistic over average ranks."""
    scores, labels = np.asarray(scores, float), np.asarray(labels, bool)
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(len(scores))
    sorted_scores = scores[order]
    i = 0
    while i < len(scores):  # average ranks over ties
        j = i
        while j + 1 < len(scores) and sorted_scores[j + 1] == sorted_scores[i]:
            j += 1
        ranks[order[i : j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))
