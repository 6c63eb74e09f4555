"""Who acts: Algorithm 2's selection among options 1..n, written once for one state and for a batch, and t_min.

:func:`select` is the rule; the agent's execution, its training (Algorithm 1's choice between the frozen options and
the new one), its rollouts and the earlier betas' TD targets all call it. :class:`OptionRun` is the t_min rule: the
option that acts keeps control for at least ``t_min`` steps (the paper's goal tasks: 16).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from ssoc.agents.ssoc.termination import TerminationTest

RULES = ("bottom_up", "top_down")


def nested_selection(beta_terminate: list[bool], rule: str = "bottom_up") -> tuple[int, bool]:
    """Algorithm 2's choice given beta~_{1..i}(s, a_i) for i = 1..n (True = terminate), each evaluated at
    option i's own proposed action. Returns the 0-based index of the option that acts and the flag of
    :func:`select` (see there for both rules). The rule on plain booleans, for reading and for tests."""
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


@torch.no_grad()
def select(
    learners: Sequence[Any],
    obs_t: dict,
    terminates: TerminationTest,
    *,
    deterministic: bool,
    rule: str = "bottom_up",
    need_flag: bool = True,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Algorithm 2 over options 1..n (``learners``: their SAC learners) for a batch of observations.

    Returns (actions in the environment's units, 0-based acting option, flag), one row per observation.

    * ``"bottom_up"`` (default): option i acts at the first i = 1..n with beta~_{1..i}(s, a_i) = 0 ("options 1..i go
      on from here"); where every nested classifier says terminate, option n acts and the flag is True. By eq.
      (beta) option i acts only where beta~_{1..i-1} = 1, and the flag is exactly the condition under which a new
      option n+1 acts while it trains (Algorithm 1), so execution with n options selects as the training of each
      option did. ``need_flag=False``: the caller ignores the flag, so beta~_{1..n} itself is not asked (it never
      changes who acts).
    * ``"top_down"`` (the pseudocode read literally): option n acts wherever beta~_{1..n}(s, a_n) = 1, otherwise
      control descends while beta~_{1..i-1}(s, a_{i-1}) = 0; the flag is beta~_{1..n}(s, a_n).

    Options are asked lazily, in the rule's order, and no further once every row is decided: for one state this
    is exactly Algorithm 2's loop (the same actions drawn, the same tests asked, in the same order).
    """
    n = len(learners)
    if n == 0:
        raise ValueError("no options to choose from")
    if rule == "bottom_up":
        undecided = None
        for i, learner in enumerate(learners):
            a = learner.act_tensor(obs_t, deterministic)
            if undecided is None:
                out = a.clone()
                who = torch.zeros(len(a), dtype=torch.long, device=a.device)
                undecided = torch.ones(len(a), dtype=torch.bool, device=a.device)
            if i == n - 1 and not need_flag:
                go = undecided
            else:
                go = undecided & ~terminates(obs_t, i, a)
            out[go], who[go] = a[go], i
            undecided = undecided & ~go
            if not bool(undecided.any()):
                break
        out[undecided], who[undecided] = a[undecided], n - 1  # every nested classifier said terminate
        return out, who, undecided
    if rule != "top_down":
        raise ValueError(f"unknown selection rule {rule!r}")
    a = learners[n - 1].act_tensor(obs_t, deterministic)
    top = terminates(obs_t, n - 1, a)
    out = a.clone()
    who = torch.full((len(a),), n - 1, dtype=torch.long, device=a.device)
    descending = ~top
    for i in range(n - 1, 0, -1):
        if not bool(descending.any()):
            break
        a_prev = learners[i - 1].act_tensor(obs_t, deterministic)
        descending = descending & ~terminates(obs_t, i - 1, a_prev)
        out[descending], who[descending] = a_prev[descending], i - 1
    return out, who, top


class OptionRun:
    """The option acting now and how long it has (t_min: it keeps control for at least ``t_min`` steps)."""

    def __init__(self, t_min: int) -> None:
        self.t_min = t_min
        self.active: int | None = None
        self.length = 0

    @property
    def locked(self) -> bool:
        """The acting option must go on (its run is shorter than t_min)."""
        return self.active is not None and self.length < self.t_min

    def step(self, option: int) -> int | None:
        """``option`` acts at this step; returns the length of the run it ends (None: it continues, or none ran)."""
        if option == self.active:
            self.length += 1
            return None
        ended = self.length if self.active is not None else None
        self.active, self.length = option, 1
        return ended
