"""A stop rule that follows competence (``stop_rule="plateau"``, beyond the paper; the paper's rule is alpha_min).

The paper ends option k when its temperature falls below alpha_min: a clock of about 8k updates (alpha_min 0.1) or
16k (0.01) whatever the option has learned, and the option is frozen where its learning curve happens to be (the
campaign's navigation_3, navigation_4 and arrow_env: docs/results.md). The plateau rule reads the trainer's
periodic evaluations of options 1..k instead: option k ends once ``stop_patience`` evaluations in a row have not
beaten the best one so far (after at least ``stop_min_updates`` updates), and it is frozen with the weights it had
at that best evaluation. The evaluation is the run's own (``eval_episodes`` fixed test episodes, its
``best_metric``); an option ended so is kept and refit as one ended by alpha_min.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from ssoc.agents.ssoc.option import Option
from ssoc.best import metric_field


def score_of(res: dict[str, Any], metric: str) -> tuple[float, float]:
    """An evaluation's score: by ``best_metric`` (return, length or success_rate; the return where the env reports
    no success), ties broken by the episode length. On the paper's 0/-1 survival tasks every failing episode returns
    -1 whatever its length, so the return alone would never see an option improve until it survives to the limit."""
    return float(res[metric_field(res, metric)]), float(res["length_mean"])


def _clone(sd: dict) -> dict:
    return {k: v.detach().clone() if torch.is_tensor(v) else v for k, v in sd.items()}


class PlateauStop:
    """The plateau rule's state for the option in training: its best evaluation, how many since, and its weights
    then (checkpointed, so that a resumed run stops and restores as an uninterrupted one)."""

    def __init__(self, patience: int, min_updates: int, metric: str) -> None:
        self.patience, self.min_updates, self.metric = patience, min_updates, metric
        self.reset()

    def reset(self) -> None:
        """A new option begins: nothing seen yet."""
        self.best: tuple[float, float] | None = None  # (score by best_metric, length)
        self.best_step = -1
        self.stale = 0
        self.weights: dict[str, dict] = {}

    def evaluated(self, res: dict[str, Any], option: Option, updates: int, step: int) -> bool:
        """Take one evaluation of options 1..k; True when option k should end (patience used up). Evaluations
        before the option's first update (its warm-up: nothing learned yet) are not counted."""
        if updates == 0:
            return False
        score = score_of(res, self.metric)
        if all(map(math.isfinite, score)) and (self.best is None or score > self.best):
            self.best, self.best_step, self.stale = score, step, 0
            self.weights = {name: _clone(getattr(option, name).state_dict())
                            for name in ("learner", "beta", "beta_target")}  # fmt: skip
            return False
        self.stale += 1
        return self.stale >= self.patience and updates >= self.min_updates

    def restore(self, option: Option) -> dict[str, Any]:
        """Put the option's weights back to its best evaluation's; returns what to record in its stats."""
        if not self.weights:
            return {"stop_restored": "none (no evaluation after an update)"}
        for name, sd in self.weights.items():
            getattr(option, name).load_state_dict(sd)
        return {
            "stop_restored_best": self.best[0],
            "stop_restored_length": self.best[1],
            "stop_best_step": self.best_step,
        }

    def state_dict(self) -> dict[str, Any]:
        best = None if self.best is None else list(self.best)
        return {"best": best, "best_step": self.best_step, "stale": self.stale, "weights": self.weights}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        self.best = None if sd["best"] is None else tuple(float(v) for v in sd["best"])
        self.best_step, self.stale = int(sd["best_step"]), int(sd["stale"])
        self.weights = dict(sd["weights"])
