"""The end of Algorithm 1: roll out options 1..k (Algorithm 2) into a buffer D, label each state-action pair
y_t = gamma_beta^(T-1-t) on a trajectory that fails (0 otherwise), and refit beta_{1..k} by binary cross-entropy on
balanced batches, eq. (bce_loss). Also the label rules the research extensions reuse and the held-out accuracy.

The labels: on a trajectory that fails after its action at step T-1 the failing action has y = 1, the TD
solution for a fixed policy (the paper writes gamma_beta^(T-t) with T the index of the last state); trajectories
that succeed or are truncated get 0 (``bce_success_label="drop"`` leaves truncated ones out).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from ssoc.agents.sac import make_adam
from ssoc.config import EVAL_SEED_OFFSET, heldout_env_kwargs
from ssoc.nets import obs_to_tensors
from ssoc.replay import ReplayBuffer, _is_frame_space

if TYPE_CHECKING:
    from ssoc.agents.ssoc.option import Option

KNOWN_NEGATIVE = 0.1  # segment_labels: a state counts as a known negative (label 0) once its label is below this


def bce_labels(length: int, failed: bool, gamma_beta: float) -> np.ndarray:
    """Labels y_t for the ``length`` state-action pairs of one rollout: gamma_beta^(T-1-t) when the rollout
    fails after its last action, zeros otherwise."""
    if not failed:
        return np.zeros(length, dtype=np.float32)
    t = np.arange(length)
    return (gamma_beta ** (length - 1 - t)).astype(np.float32)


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


class BCERefit:
    """SSOCAgent's rollouts (Algorithm 2 in a side environment, every step counted in ``side_env_steps``) and the
    BCE refit of beta_{1..k} at an option's end. A mixin: it reads the agent's ``cfg``, ``rng``, ``options`` and
    spaces."""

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
        """Episodes with options 1..n (default: all k; Algorithm 2 with t_min, by the run's action rule
        ``eval_deterministic``, the one that evaluation uses) until ``max_transitions`` are in; with ``seeds``,
        exactly one episode from each of these reset seeds instead; ``heldout``: in the refit check's env. Every
        env step is counted in ``side_env_steps``."""
        env = self._env(heldout)
        n = self.k if n is None else n
        episodes, total = [], 0
        while (total < max_transitions) if seeds is None else (len(episodes) < len(seeds)):
            seed = int(self.rng.integers(2**31 - 1)) if seeds is None else seeds[len(episodes)]
            obs, _ = env.reset(seed=seed)
            obs_l, act_l, opt_l = [], [], []
            done, info, terminated = False, {}, False
            run = self.new_run()
            while not done:
                d = self.choose(obs, run, n, new_option=False, env=env)
                run.step(d.option)
                obs_l.append(obs)
                act_l.append(d.action)
                opt_l.append(d.option)
                obs, _, terminated, truncated, info = env.step(d.action)
                self.side_env_steps += 1
                done = terminated or truncated
            failed = bool(terminated and not info.get("success", False))
            episodes.append({"obs": obs_l, "actions": act_l, "options": opt_l, "failed": failed,
                             "truncated": not terminated})  # fmt: skip
            total += len(obs_l)
        return episodes

    def labelled(self, episodes: list[dict]) -> tuple[list, np.ndarray, np.ndarray]:
        """Buffer D of these rollouts: (observations, actions, labels y_t), the newest
        ``bce_rollout_transitions`` at most."""
        obs, acts, ys = [], [], []
        for ep in episodes:
            if ep["truncated"] and self.cfg.bce_success_label == "drop":
                continue
            obs += ep["obs"]
            acts += ep["actions"]
            ys.append(bce_labels(len(ep["obs"]), ep["failed"], self.cfg.gamma_beta))
        return self.buffer_d(obs, acts, ys)

    def buffer_d(self, obs: list, acts: list, ys: list[np.ndarray]) -> tuple[list, np.ndarray, np.ndarray]:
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
        return self.beta_action(opt, torch.as_tensor(acts[idx], device=self.device))

    @torch.no_grad()
    def accuracy(self, opt: Option, obs: list, acts: np.ndarray, y: np.ndarray) -> dict[str, float]:
        """:func:`termination_accuracy` of ``opt``'s beta on these labelled pairs."""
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
        obs, acts, y = self.labelled(self.rollout(max(self.cfg.bce_rollout_transitions // 4, 50)))
        return self.accuracy(self.current, obs, acts, y)

    def bce_fit(self, opt: Option, obs: list, acts: np.ndarray, y: np.ndarray) -> list[float]:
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
        """Algorithm 1's last lines: refit beta_{1..k} by binary cross-entropy on labelled rollouts (eq. bce_loss),
        balanced batches; its accuracy on held-out rollouts before and after."""
        cfg, opt = self.cfg, self.current
        obs, acts, y = self.labelled(self.rollout(cfg.bce_rollout_transitions))
        held = self.labelled(self.rollout(max(cfg.bce_rollout_transitions // 4, 50)))
        before = self.accuracy(opt, *held)
        losses = self.bce_fit(opt, obs, acts, y)
        after = self.accuracy(opt, *held)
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
