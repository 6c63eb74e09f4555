"""Sequential Soft Option Critic (SSOC): the paper's Algorithm 1 (training one option at a time) and Algorithm 2
(executing trained options), with nested termination functions.

An option k is a SAC policy pi_k (its own critics and temperature, alpha starting at 1) together with the *nested*
termination function beta_{1..k}(s, a): the probability that options 1..k together fail from (s, a). Options are
trained one after the other; options 1..k-1 are frozen while option k learns. No master policy chooses among them.

Map to the paper (the pieces are in this package):

=====================================================  =========================================================
Algorithm 1, "Initialize new option, alpha <- 1"        :meth:`SSOCAgent._begin_option` (fresh SAC learner, beta)
Algorithm 1, lines "Get a_t from Omega ... beta~_t"     :meth:`SSOCAgent.choose` with ``new_option=True``
Algorithm 2 and eq. (beta): who acts among 1..n         :func:`selection.select` (one rule, scalar and batched)
t_min (the goal tasks)                                  :class:`selection.OptionRun`
eq. (plus_one_reward): +1 on handing back               :meth:`SSOCAgent._option_reward`
"Update pi_k and alpha_k ... with the SAC update"       :meth:`SSOCAgent._update` (``SACLearner.update``)
eq. (td_update): beta trained like a Q-function         :meth:`SSOCAgent._update`, :func:`termination.beta_td_target`
"while alpha_k >= alpha_min"                            :meth:`SSOCAgent._check_finished`
a stop rule by competence (beyond the paper)           :class:`stop.PlateauStop` (``stop_rule="plateau"``)
buffer D, labels gamma_beta^(T-t), eq. (bce_loss)       :class:`refit.BCERefit` (``refit_beta``)
beyond the paper (off in the paper presets)            :class:`extensions.EarlierBetas` (``ext``; None = paper)
=====================================================  =========================================================

Choices the paper leaves open (docs/design.md has the reasons):

* selection (``ssoc_selection="bottom_up"``): option i acts at the first i with beta~_{1..i}(s, a_i) = 0; the same
  loop over the frozen options decides, while option n trains, whether it acts (all say terminate), so execution
  selects as training did. ``"top_down"`` is the pseudocode of Algorithm 2 read literally. Frozen options act by the
  run's one action rule ``eval_deterministic`` in training, rollouts and evaluation;
* the new option's warm-up: ``learning_starts`` of its own transitions (uniform-random actions, no updates);
* the hand-over (+1) ends the new option's return (``handover_terminal``); the ablation
  (``inter_option_reward=False``) gives the environment's reward and bootstraps the hand-over as any other step;
* beta's TD: r_beta = 1 when the episode ends in failure at s_{t+1} (terminated without ``info["success"]``);
  a_{t+1} drawn from the current pi_k where it acts at s_{t+1} (``beta_td_next_action="policy"``), the stored
  action where a frozen option acts; batches from every transition of the combined policy
  (``beta_td_on_all_steps``): beta_{1..k} estimates the failure of options 1..k *together*. Cross-entropy against
  the soft target, a polyak target copy;
* an option also ends after ``option_max_steps`` (logged); an option k > 1 that ends so without one update is
  discarded (``discard_untrained_options``); ``option_idle_steps`` N ends one that gets no state for N steps;
* ``refit_first_beta=False`` (corridor) skips option 1's BCE refit, as the paper.

Note on the pseudocode: Algorithm 1 stores and updates "if beta~_t = 0", which would never store anything for the
first option (beta~_t starts at 1 and nothing sets it to 0 when Omega is empty). The text says the new policy is
trained in the states where the previous options terminate, i.e. where beta~_t = 1: we store and update exactly on
the steps where the new option acted.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Iterable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from ssoc.agents.base import ACTING_ONLY, AgentBase
from ssoc.agents.sac import SACLearner, batch_to_tensors, make_adam, polyak_update
from ssoc.agents.ssoc import extensions
from ssoc.agents.ssoc.checkpoint import SSOCCheckpoint
from ssoc.agents.ssoc.option import Decision, Option
from ssoc.agents.ssoc.refit import BCERefit
from ssoc.agents.ssoc.selection import OptionRun, select
from ssoc.agents.ssoc.stop import PlateauStop
from ssoc.agents.ssoc.termination import (
    LearnedTermination,
    OracleTermination,
    TerminationNet,
    TerminationTest,
    beta_td_target,
)
from ssoc.config import RunConfig
from ssoc.nets import obs_to_tensors
from ssoc.replay import ReplayBuffer


class SSOCAgent(AgentBase, BCERefit, SSOCCheckpoint):
    """SSOC behind the trainer's agent protocol. ``finished`` becomes True when the last option is done.

    ``termination`` is the test Algorithm 2 asks (:class:`~ssoc.agents.ssoc.termination.TerminationTest`): the
    learned betas, or the termination oracle with ``ssoc_oracle="select"``; :meth:`use_termination` installs
    another to evaluate the same options under it. ``ext`` holds the research extensions (None: the paper)."""

    name = "ssoc"

    def __init__(
        self, observation_space: gym.Space, action_space: gym.Space, cfg: RunConfig, *, acting: bool = False
    ) -> None:
        if cfg.max_options < 1:
            raise ValueError("max_options must be >= 1")
        self.acting = acting  # networks alone: no replay buffers, no optimizers (make_agent)
        self.observation_space, self.action_space = observation_space, action_space
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        self.set_config(cfg)
        self.device = torch.device(cfg.device)
        self.rng = np.random.default_rng(cfg.seed + 7)
        self.ext = extensions.EarlierBetas(self) if extensions.wanted(cfg) else None
        plateau = cfg.stop_rule == "plateau"  # beyond the paper: the stop rule follows the evaluations (stop.py)
        self.stop = PlateauStop(cfg.stop_patience, cfg.stop_min_updates, cfg.best_metric) if plateau else None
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
        self.own_steps = 0  # transitions of the option in training (its replay), for the warm-up
        self.history: list[dict] = []  # stats of each finished option
        self._begin_option()
        self._reset_episode_state(training=True)

    def set_config(self, cfg: RunConfig) -> RunConfig:
        """Install ``cfg`` (e.g. another ``eval_deterministic``, ``ssoc_selection`` or ``ssoc_oracle`` to evaluate
        the trained options under); rebuilds the termination test. Returns the config it replaces."""
        if cfg.ssoc_oracle == "select" and cfg.ssoc_selection != "bottom_up":
            raise ValueError(
                "ssoc_oracle='select' needs ssoc_selection='bottom_up' (the top-down rule asks the "
                "newest level first, which an oracle query would ask again without end)"
            )
        prev = getattr(self, "cfg", cfg)
        self.cfg = cfg
        self._oracle = None  # built for the current action rule when first asked
        self._install_termination()
        return prev

    def use_termination(self, test: TerminationTest | None) -> None:
        """Select by ``test`` from now on, e.g. ``OracleTermination(agent, levels={1})`` (None: the learned betas
        again). It stays across :meth:`set_config`, except that ``ssoc_oracle="select"`` puts the oracle at every
        level while it is set."""
        self._injected = test
        self._install_termination()

    def _install_termination(self) -> None:
        injected = getattr(self, "_injected", None)
        self.termination: TerminationTest = (
            OracleTermination(self) if self.cfg.ssoc_oracle == "select" else injected or LearnedTermination(self)
        )

    # ------------------------------------------------------------------ options
    @property
    def k(self) -> int:
        """Number of options, the one in training included."""
        return len(self.options)

    @property
    def current(self) -> Option:
        return self.options[-1]

    def _make_option(self) -> Option:
        learner = SACLearner(self.observation_space, self.action_space, self.cfg.sac_config(), self.device,
                             acting=self.acting)  # fmt: skip
        shared = learner.encoder if self.cfg.beta_encoder == "critic" else None
        beta = TerminationNet(self.observation_space, self.action_space, self.cfg, shared).to(self.device)
        # a polyak copy of beta; on the critic encoder, it reads the critic's target encoder
        beta_target = copy.deepcopy(beta, {id(learner.encoder): learner.target_encoder}).requires_grad_(False)
        beta_opt = None if self.acting else make_adam(beta.parameters(), lr=self.cfg.lr)
        return Option(learner, beta, beta_target, beta_opt)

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

        if self.acting:
            self.buffer = self.beta_buffer = None
            return
        self.buffer = make(0)
        self.beta_buffer = make(1) if (self.k > 1 and self.cfg.beta_td_on_all_steps) else None

    def _begin_option(self) -> None:
        if self.ext is not None:
            self.ext.begin_option()  # before the new option exists: buffers D of the frozen betas
        self.options.append(self._make_option())
        self._make_buffers()
        if self.stop is not None:
            self.stop.reset()
        self.option_steps = self.option_updates = self.own_steps = self.last_update_step = 0
        self._option_elapsed = 0.0
        self.option_start_time = time.perf_counter()
        self.stop_reason = None

    # ------------------------------------------------------------------ Algorithm 2
    def _obs(self, obs: Any) -> dict:
        return obs_to_tensors(obs, self.observation_space, self.device)

    def bind_env(self, env: gym.Env | None) -> gym.Env | None:
        """Set the environment whose current state the agent's next decisions are made in; returns the one bound
        before. Only the termination oracle reads it; the trainer binds its training env, and
        :func:`ssoc.trainer.evaluate` its evaluation env for the length of an evaluation."""
        prev, self._bound_env = self._bound_env, env
        return prev

    def beta_action(self, opt: Option, a: torch.Tensor) -> torch.Tensor:
        """An action batch as beta's input: indices (discrete) or the [-1, 1] units of the option's squashing."""
        return a.long() if self.discrete else opt.learner.to_unit_action(a.float().view(len(a), -1))

    def to_env_action(self, a: torch.Tensor) -> Any:
        """The first action of a batch in the environment's form (an int, or a numpy array)."""
        return int(a[0]) if self.discrete else a[0].cpu().numpy()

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
        """Algorithm 2 over options 1..n for one observation: (action, 0-based acting option, flag), by
        :func:`~ssoc.agents.ssoc.selection.select` (the flag: none of 1..n takes the state, bottom-up; see there).
        ``env``: the state the oracle reads (default: the bound env)."""
        opts = self.options[: (self.k if n is None else n)]
        prev = self._bound_env
        if env is not None:
            self._bound_env = env
        try:
            learners, rule = [o.learner for o in opts], self.cfg.ssoc_selection
            a, who, flag = select(learners, self._obs(obs), self.termination, deterministic=deterministic,
                                  rule=rule, need_flag=need_flag)  # fmt: skip
            return self.to_env_action(a), int(who[0]), bool(flag[0])
        finally:
            if env is not None:
                self._bound_env = prev

    @torch.no_grad()
    def select_actions(self, obs_t: dict, n: int) -> torch.Tensor:
        """Algorithm 2 over options 1..n for a batch of observation tensors, by the learned betas and the run's
        action rule: the actions, in the environment's units."""
        learners, det = [o.learner for o in self.options[:n]], self.cfg.eval_deterministic
        a, _, _ = select(learners, obs_t, LearnedTermination(self), deterministic=det, rule=self.cfg.ssoc_selection,
                         need_flag=False)  # fmt: skip
        return a

    def new_run(self) -> OptionRun:
        return OptionRun(self.cfg.t_min)

    def choose(self, obs: Any, run: OptionRun, n: int, *, new_option: bool, env: gym.Env | None = None) -> Decision:
        """Who acts at ``obs`` among options 1..n, with t_min (``run``), by the run's action rule for frozen
        options: evaluation and rollouts (``new_option=False``), or Algorithm 1's choice while option n+1 trains
        (``new_option=True``): it acts where options 1..n all hand the state up (always when n = 0)."""
        det = self.cfg.eval_deterministic
        if run.locked:
            i = run.active
            if new_option and i == n:
                return Decision(self._new_option_action(obs), i, True)
            return Decision(self.options[i].learner.act(obs, deterministic=det), i, i == self.k - 1)
        if new_option and n == 0:
            return Decision(self._new_option_action(obs), 0, True)
        a, i, handed_up = self.execute(obs, n=n, deterministic=det, env=env, need_flag=new_option)
        if new_option and handed_up:
            return Decision(self._new_option_action(obs), n, True)
        return Decision(a, i, i == self.k - 1)

    # ------------------------------------------------------------------ acting (protocol)
    def _reset_episode_state(self, training: bool) -> None:
        self._cached: Decision | None = None
        self._run = self.new_run()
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
        return self.choose(obs, self._run, self.k - 1, new_option=True)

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
            d = self.choose(obs, self._run, self.k, new_option=False)
        ended = self._run.step(d.option)
        if explore and ended is not None:
            self._segments.append(ended)
        self._last = {"option": d.option, "new_option_acts": d.new_acts}
        self._last_decision = d
        return d.action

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

    # ------------------------------------------------------------------ Algorithm 1: learning (protocol)
    def observe(self, obs, action, reward, next_obs, terminated, truncated, info) -> dict[str, float]:  # noqa: ANN001
        if self.acting:
            raise RuntimeError(f"this SSOC agent {ACTING_ONLY}")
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
        if (terminated or truncated) and self._run.active is not None:
            self._segments.append(self._run.length)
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
        y = beta_td_target(opt.beta_target, b["next_obs"], next_a, ex["r_beta"], b["terminated"], cfg.gamma_beta,
                           features=None if feats is None else feats["next_target"])  # fmt: skip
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
        if self.ext is not None:
            m.update(self.ext.td_steps(b))
        return m

    def evaluated(self, res: dict[str, Any]) -> None:
        """The trainer's periodic evaluation of options 1..k: the plateau stop rule's input."""
        if self.stop is not None and self.stop_reason is None and not self.finished:
            if self.stop.evaluated(res, self.current, self.option_updates, self.option_steps):
                self.stop_reason = "plateau"  # the option ends at this training episode's end

    def _check_finished(self) -> None:
        if self.stop_reason is not None:
            return
        by_alpha = self.stop is None  # the paper's rule: "while alpha_k >= alpha_min"
        if by_alpha and self.option_updates > 0 and self.current.learner.alpha < self.cfg.alpha_min:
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
            # option k's updates), so the set is complete without it.
            opt.stats["discarded"] = "no update: options 1..k-1 handed it too few states to learn on"
            self.options.pop()
        else:
            if self.stop is not None:  # frozen as it was at its best evaluation
                opt.stats.update(self.stop.restore(opt))
            opt.freeze()
            if self.ext is not None and self.ext.refit_wanted(last, self.stop_reason):
                opt.stats["earlier_betas"] = self.ext.refit()  # first, so that beta_{1..k}'s rollouts use them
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

    def refit_earlier_betas(self, levels: Iterable[int] | None = None) -> dict[str, Any]:
        """The ``refit_earlier_betas`` extension's refit (with its check, if configured) on demand, e.g. on a
        trained run: see :meth:`~ssoc.agents.ssoc.extensions.EarlierBetas.refit`."""
        return (self.ext or extensions.EarlierBetas(self)).refit(levels)

    def earlier_beta_levels(self, levels: Iterable[int] | None = None) -> list[int]:
        """``levels`` (default: all, 1..k-1) sorted, without repeats; ValueError for a level outside 1..k-1."""
        return (self.ext or extensions.EarlierBetas(self)).levels(levels)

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

    def close(self) -> None:
        for name in ("_rollout_env", "_check_env"):
            if getattr(self, name) is not None:
                getattr(self, name).close()
                setattr(self, name, None)
