"""An option (its SAC learner and its nested termination function) and one step's decision of who acts."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ssoc.agents.sac import SACLearner
from ssoc.agents.ssoc.termination import TerminationNet
from ssoc.replay import ReplayBuffer


@dataclass
class Option:
    """Option k: its SAC learner and the nested termination function beta_{1..k}."""

    learner: SACLearner
    beta: TerminationNet
    beta_target: TerminationNet
    beta_opt: torch.optim.Optimizer | None  # None in an agent built for acting alone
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
    new_acts: bool  # the option being trained acts (beta~_{1..k-1} = 1, or k = 1); in evaluation: the newest acts
