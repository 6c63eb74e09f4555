"""Research extensions beyond the paper: the earlier nested betas keep learning after their option is done.

The paper freezes beta_{1..i} with option i ("we only need to modify the latest termination function"). On the
corridor that left beta_1 blind to the states the later options bring the car to (docs/notebook/). These
opt-in changes, all off in the paper presets, live in :class:`EarlierBetas`; an agent without one (``ext`` None) is
the paper's algorithm:

* ``earlier_beta_td``: while option k trains, each frozen beta_{1..i} takes a TD step (eq. td_update, off-policy)
  on the combined policy's batch, a_{t+1} picked by options 1..i;
* ``earlier_beta_anchor`` w: that step's loss is TD + w * BCE on buffer D_i (rollouts of options 1..i alone drawn
  when option k begins), so that TD cannot unlearn where options 1..i fail;
* ``refit_earlier_betas``: at option k's end, refit every beta_{1..i} by BCE on its own rollouts joined with the
  labels that rollouts of all k options still determine (:func:`ssoc.agents.ssoc.refit.segment_labels`);
* ``refit_check_episodes`` N: judge that refit on N held-out starts (paired: the same reset seeds before and after)
  and undo it if the episodes got shorter; ``refit_check_scope="per_level"`` judges each level on its own.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from typing import Any

import numpy as np
import torch.nn.functional as F

from ssoc.agents.sac import batch_to_tensors, polyak_update
from ssoc.agents.ssoc.refit import balanced_indices, bce_labels, labelled_buffer, segment_labels
from ssoc.agents.ssoc.termination import beta_td_target
from ssoc.config import RunConfig
from ssoc.replay import ReplayBuffer

FIELDS = ("earlier_beta_td", "earlier_beta_anchor", "refit_earlier_betas")


def wanted(cfg: RunConfig) -> bool:
    """Whether ``cfg`` asks for any extension (the refit check acts only with ``refit_earlier_betas``)."""
    return bool(cfg.earlier_beta_td or cfg.earlier_beta_anchor > 0 or cfg.refit_earlier_betas)


class EarlierBetas:
    """The extensions of one agent (see the module docstring)."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent  # the SSOCAgent (its options, rollouts, refit and random stream)

    @property
    def cfg(self) -> RunConfig:
        return self.agent.cfg

    # ------------------------------------------------------------------ while option k trains
    def begin_option(self) -> None:
        """Before option k is made: buffer D_i of every frozen beta_{1..i} for the anchor."""
        if self.cfg.earlier_beta_anchor > 0:
            for level, o in enumerate(self.agent.options, start=1):
                o.anchor, o.anchor_labels = self.anchor_buffer(level)

    def td_steps(self, b: dict) -> dict[str, float]:
        """One TD step of every frozen beta_{1..i} on option k's beta batch ``b`` (``earlier_beta_td``)."""
        out: dict[str, float] = {}
        if self.cfg.earlier_beta_td:
            for i in range(self.agent.k - 1):
                out.update(self.td_step(i, b))
        return out

    def td_step(self, i: int, b: dict) -> dict[str, float]:
        """One TD step (eq. td_update) of the frozen beta_{1..i+1} (0-based ``i``) on the beta batch ``b`` of
        option k's training: off-policy, with a_{t+1} the one options 1..i+1 would take at s_{t+1}. With
        ``earlier_beta_anchor`` w, the step's loss is TD + w * BCE (eq. bce_loss) on a balanced batch of its
        buffer D (rollouts of options 1..i+1 alone, whose labels option k's training does not change)."""
        agent, cfg = self.agent, self.cfg
        opt = agent.options[i]
        next_a = agent.beta_action(opt, agent.select_actions(b["next_obs"], i + 1))
        y = beta_td_target(opt.beta_target, b["next_obs"], next_a, b["extras"]["r_beta"], b["terminated"],
                           cfg.gamma_beta)  # fmt: skip
        opt.beta.requires_grad_(True)
        td = F.binary_cross_entropy_with_logits(opt.beta(b["obs"], agent.beta_action(opt, b["action"])), y)
        loss, out = td, {f"beta_td_loss_{i + 1}": float(td.detach())}
        if opt.anchor is not None and cfg.earlier_beta_anchor > 0:
            idx = balanced_indices(opt.anchor_labels, cfg.batch_size, agent.rng, cfg.beta_threshold)
            d = batch_to_tensors(opt.anchor.get(idx), agent.observation_space, agent.device)
            anchor = F.binary_cross_entropy_with_logits(opt.beta(d["obs"], agent.beta_action(opt, d["action"])),
                                                        d["reward"])  # fmt: skip
            loss = td + cfg.earlier_beta_anchor * anchor
            out[f"beta_anchor_loss_{i + 1}"] = float(anchor.detach())
        opt.beta_opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.beta_opt.step()
        opt.beta.requires_grad_(False)
        polyak_update(opt.beta, opt.beta_target, cfg.tau)
        return out

    def anchor_buffer(self, level: int) -> tuple[ReplayBuffer | None, np.ndarray | None]:
        """Buffer D of beta_{1..level} for ``earlier_beta_anchor``: rollouts of options 1..level alone (the run's
        action rule), whole episodes, labelled as in eq. (bce_loss); the label is the stored reward. None if
        every episode is dropped (``bce_success_label="drop"`` and none failed)."""
        agent, cfg = self.agent, self.cfg
        eps = [e for e in agent.rollout(cfg.bce_rollout_transitions, level)
               if not (e["truncated"] and cfg.bce_success_label == "drop")]  # fmt: skip
        if not eps:
            return None, None
        labels = np.concatenate([bce_labels(len(e["obs"]), e["failed"], cfg.gamma_beta) for e in eps]).astype(
            np.float32
        )
        seed = cfg.seed + 1000 * agent.k + 10 + level
        return labelled_buffer(eps, labels, agent.observation_space, agent.action_space, seed), labels

    # ------------------------------------------------------------------ at option k's end
    def refit_wanted(self, last: bool, stop_reason: str | None) -> bool:
        """Whether option k's end refits the earlier betas: after the last option, unchecked, only if alpha_min
        finished it (the refit moves the partition and no later option trains in it, so it must not hand states
        to an option the step budget stopped half-trained); with the check, a refit that does so is undone."""
        checked = self.cfg.refit_check_episodes > 0
        return self.agent.k > 1 and self.cfg.refit_earlier_betas and (not last or checked or stop_reason == "alpha_min")

    def refit(self, levels: Iterable[int] | None = None) -> dict[str, Any]:
        """Refit every beta_{1..i}, i < k, by BCE on the paper's data (rollouts of options 1..i) joined with the
        labels that rollouts of all k options still determine: the states the later options bring it to. Held
        out: those labels on fresh rollouts of the k options, where beta_{1..i} is asked at execution.

        ``levels`` (default: all, 1..k-1) refits only those, lowest first. The check (``refit_check_episodes``)
        judges them together, or with ``refit_check_scope="per_level"`` each level on its own, in turn: level i's
        refit is kept or undone before level i+1's rollouts are drawn."""
        todo = self.levels(levels)
        if self.cfg.refit_check_scope == "per_level" and self.cfg.refit_check_episodes > 0:
            out: dict[str, Any] = {}
            for level in todo:
                one = self._refit_levels([level])
                out[f"refit_beta_{level}"] = one[f"refit_beta_{level}"]
                out[f"check_{level}"] = one["check"]
            return out
        return self._refit_levels(todo)

    def levels(self, levels: Iterable[int] | None = None) -> list[int]:
        """``levels`` (default: all, 1..k-1) sorted and without repeats; ValueError for a level outside 1..k-1."""
        k = self.agent.k
        todo = sorted(set(range(1, k) if levels is None else levels))
        if not all(1 <= level < k for level in todo):
            raise ValueError(f"levels must lie in 1..{k - 1} (the betas before option {k}), got {todo}")
        return todo

    def _segment_dataset(self, episodes: list[dict], level: int) -> tuple[list, np.ndarray, np.ndarray]:
        """:func:`segment_labels` of beta_{1..level} over rollouts of options 1..k (at most buffer D's size)."""
        obs, acts, ys = [], [], []
        for ep in episodes:
            drop = ep["truncated"] and self.cfg.bce_success_label == "drop"
            idx, y = segment_labels(ep["options"], ep["failed"], level, self.cfg.gamma_beta, drop)
            obs += [ep["obs"][t] for t in idx]
            acts += [ep["actions"][t] for t in idx]
            ys.append(y)
        return self.agent.buffer_d(obs, acts, ys)

    def _refit_levels(self, todo: list[int]) -> dict[str, Any]:
        """One refit of the nested betas ``todo`` (valid levels, lowest first) and, with
        ``refit_check_episodes``, one paired check that keeps or undoes all of them."""
        agent, cfg = self.agent, self.cfg
        n = cfg.bce_rollout_transitions
        check_seeds = agent.check_seeds(cfg.refit_check_episodes)
        if check_seeds:  # what the check compares with, and what it puts back
            before_len = self.mean_length(check_seeds)
            betas = [agent.options[level - 1] for level in todo]
            saved = [copy.deepcopy((o.beta.state_dict(), o.beta_target.state_dict())) for o in betas]
        shared = agent.rollout(n)
        held_eps = agent.rollout(max(n // 4, 50))
        out: dict[str, Any] = {}
        for level in todo:
            opt = agent.options[level - 1]
            obs, acts, y = agent.labelled(agent.rollout(n, level))
            seg = self._segment_dataset(shared, level)
            if len(seg[2]):
                obs, acts, y = obs + seg[0], np.concatenate([acts, seg[1]]), np.concatenate([y, seg[2]])
            held = self._segment_dataset(held_eps, level)
            before = agent.accuracy(opt, *held)
            agent.bce_fit(opt, obs, acts, y)
            after = agent.accuracy(opt, *held)
            out[f"refit_beta_{level}"] = {
                "states": int(len(y)),
                "from_later_options": int(len(seg[2])),
                "positive_fraction_from_later": float((seg[2] >= cfg.beta_threshold).mean()) if len(seg[2]) else 0.0,
                "heldout_states": int(len(held[2])),
                "heldout_balanced_accuracy_before": before["beta_balanced_accuracy"],
                "heldout_balanced_accuracy": after["beta_balanced_accuracy"],
            }
        if check_seeds:
            # the refit moves the partition under options that have finished training: keep it only if the k
            # options do not get shorter on the same held-out starts (paired: same reset seeds)
            after_len = self.mean_length(check_seeds)
            kept = after_len >= before_len
            if not kept:
                for o, (b, t) in zip(betas, saved, strict=True):
                    o.beta.load_state_dict(b)
                    o.beta_target.load_state_dict(t)
            out["check"] = {"episodes": len(check_seeds), "length_before": before_len, "length_after": after_len,
                            "kept": kept}  # fmt: skip
        return out

    def mean_length(self, seeds: list[int]) -> float:
        """Mean episode length of options 1..k from these reset seeds in the refit check's env (nan for none)."""
        eps = self.agent.rollout(0, seeds=seeds, heldout=True)
        return float(np.mean([len(e["obs"]) for e in eps])) if eps else float("nan")
