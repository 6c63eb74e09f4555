"""SAC + Hindsight Experience Replay + prioritized replay: the paper's baseline on the instruction task.

SAC (:class:`ssoc.agents.sac.SACLearner`) learns from a proportional prioritized replay buffer (Schaul et al.
2015, :class:`ssoc.replay.PERConfig`), and every episode is also stored relabelled with the goal it actually
reached (Andrychowicz et al. 2017).

Hindsight relabelling. The goal is a one-hot entry of a ``Dict`` observation (``"instruction"`` in
``ssoc/CorridorInstruction-v0``, ``"goal"`` in ``ssoc/CorridorArrows-v0``), or the last N entries of a flat
vector (``her_goal_key="tail:N"``: ``"tail:3"`` for ``ssoc/CorridorInstructionRays-v0``, ``"tail:2"`` for
``ssoc/CorridorArrowsRays-v0``: their range-finder vectors end in the goal one-hot); the environment reports the goal
region an episode ended in as ``info["goal_reached"]`` (an int, or None). Goals are discrete and are reached
only when an episode ends, so HER's "final" strategy is the only one that adds information: transitions are
staged per episode and, when the episode ends, committed to the replay buffer together with a relabelled
copy if it ended in a goal g other than the instructed one. The copy has

* the goal entry of s_t and s_{t+1} replaced by one-hot(g) in every transition;
* rewards recomputed for g by :meth:`GoalSpec.reward`: a transition that reached goal h gets ``success_reward``
  (+1) if h == g and ``wrong_goal_reward`` (-0.5) otherwise; the others keep their reward (0 per step, -1
  for a collision do not depend on the goal). So the relabelled final transition becomes a success;
* the same ``terminated`` / ``truncated`` flags (reaching any goal ends the episode).

Episodes that end in a collision, are truncated, or reach the instructed goal are stored once. The goal key,
the info key and the reward function are a :class:`GoalSpec` (pass a custom one to :class:`HERAgent`, or a
``reward_fn``). Note for the arrows variant: the relabelled copies keep the images, whose arrows still point
to the episode's original goal.

Prioritized replay: new transitions get the largest priority so far, priorities are set to
``|TD error| + eps`` (the mean of the twin critics' errors) after every update, and the critic loss is weighted
by the importance weights (:meth:`SACLearner.update` multiplies by ``batch["weights"]``). The importance
exponent beta grows linearly from ``her_per_beta0`` to 1 over the number of updates the run will make
(``(steps - learning_starts) / train_every * gradient_steps``).

Staged transitions are not sampleable until their episode ends. The trainer checkpoints at episode ends, so
the stage is not saved; :meth:`HERAgent.begin_episode` drops an unfinished episode (one cut by the step
budget), which keeps a resumed run identical to an uninterrupted one.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import torch

from ssoc.agents.base import ACTING_ONLY, AgentBase
from ssoc.agents.sac import SACLearner, batch_to_tensors
from ssoc.config import RunConfig
from ssoc.errors import UserError
from ssoc.replay import PERConfig, ReplayBuffer

GOAL_KEYS = ("instruction", "goal")  # tried in this order by her_goal_key="auto"


@dataclass(frozen=True)
class GoalSpec:
    """Where the goal lives and how rewards depend on it.

    Args:
        key: observation entry holding the goal as a one-hot vector; None: the observation is a flat vector whose
            last ``n_goals`` entries are that one-hot.
        n_goals: length of that vector.
        info_key: ``info`` entry naming the goal reached at this step (an int, or None).
        success_reward: reward for reaching the desired goal.
        wrong_goal_reward: reward for reaching another goal.
        reward_fn: optional ``(reward, achieved, goal) -> reward`` replacing :meth:`reward`'s rule.
    """

    key: str | None
    n_goals: int
    info_key: str = "goal_reached"
    success_reward: float = 1.0
    wrong_goal_reward: float = -0.5
    reward_fn: Callable[[float, int | None, int], float] | None = None

    def achieved(self, info: Mapping[str, Any]) -> int | None:
        g = info.get(self.info_key)
        return None if g is None else int(g)

    def goal_entry(self, obs: Any) -> np.ndarray:
        return np.asarray(obs[self.key] if self.key is not None else obs[-self.n_goals :])

    def desired(self, obs: Any) -> int:
        return int(np.argmax(self.goal_entry(obs)))

    def check(self, obs: Any) -> None:
        """Refuse an observation whose goal entry is not a one-hot of ``n_goals`` (a wrong ``tail:N``, say)."""
        g = self.goal_entry(obs)
        if g.shape != (self.n_goals,) or not np.isin(g, (0.0, 1.0)).all() or g.sum() != 1:
            where = f"entry {self.key!r}" if self.key is not None else f"last {self.n_goals} entries"
            raise UserError(f"the goal ({where} of the observation) is not a one-hot of {self.n_goals} goals: {g}")

    def with_goal(self, obs: Any, goal: np.ndarray) -> Any:
        """``obs`` with its goal entry replaced by ``goal`` (a new object; ``obs`` is left as it is)."""
        if self.key is not None:
            return {**obs, self.key: goal}
        out = np.array(obs, copy=True)
        out[-self.n_goals :] = goal
        return out

    def encode(self, goal: int) -> np.ndarray:
        v = np.zeros(self.n_goals, dtype=np.float32)
        v[goal] = 1.0
        return v

    def reward(self, reward: float, achieved: int | None, goal: int) -> float:
        """r(s, a, s'; g): the goal-independent ``reward`` unless the step reached a goal."""
        if self.reward_fn is not None:
            return float(self.reward_fn(reward, achieved, goal))
        if achieved is None:
            return float(reward)
        return self.success_reward if achieved == goal else self.wrong_goal_reward


def goal_spec_from_config(cfg: RunConfig, observation_space: gym.Space) -> GoalSpec:
    """The :class:`GoalSpec` of a run: ``her_*`` fields, rewards defaulting to the env's ``env_kwargs``."""
    tail = re.fullmatch(r"tail:(\d+)", cfg.her_goal_key)
    if tail:
        n_goals = int(tail.group(1))
        flat = isinstance(observation_space, gym.spaces.Box) and len(observation_space.shape) == 1
        if not flat or not 2 <= n_goals < observation_space.shape[0]:
            raise UserError(
                f"her_goal_key={cfg.her_goal_key} needs a flat vector observation longer than {n_goals} and at least"
                f" 2 goals; {cfg.env} gives {observation_space}"
            )
        key = None
    else:
        if not isinstance(observation_space, gym.spaces.Dict):
            hint = " (a flat vector ending in the goal one-hot: set her_goal_key=tail:N)"
            raise UserError(f"sac-her needs the goal in the observation, {cfg.env} gives {observation_space}{hint}")
        keys = GOAL_KEYS if cfg.her_goal_key == "auto" else (cfg.her_goal_key,)
        key = next((k for k in keys if k in observation_space.spaces), None)
        if key is None:
            raise UserError(f"no goal entry {' or '.join(keys)} in the observation of {cfg.env}: set her_goal_key")
        n_goals = int(np.prod(observation_space[key].shape))
    success = cfg.her_success_reward
    wrong = cfg.her_wrong_goal_reward
    return GoalSpec(
        key=key,
        n_goals=n_goals,
        info_key=cfg.her_info_key,
        success_reward=float(cfg.env_kwargs.get("goal_reward", 1.0) if success is None else success),
        wrong_goal_reward=float(cfg.env_kwargs.get("wrong_goal_reward", -0.5) if wrong is None else wrong),
    )


class Step(NamedTuple):
    """One staged transition and the goal it reached (None: none)."""

    obs: dict[str, Any]
    action: Any
    reward: float
    next_obs: dict[str, Any]
    terminated: bool
    truncated: bool
    achieved: int | None


def relabel_episode(episode: list[Step], spec: GoalSpec) -> list[Step]:
    """The episode relabelled with the goal reached at its end, or [] when it reached none or the desired one."""
    if not episode or episode[-1].achieved is None:
        return []
    goal = episode[-1].achieved
    if not 0 <= goal < spec.n_goals:
        raise UserError(f"the episode reached goal {goal}, but the goal spec has {spec.n_goals} goals")
    if goal == spec.desired(episode[0].obs):
        return []
    g = spec.encode(goal)
    return [
        st._replace(
            obs=spec.with_goal(st.obs, g),
            next_obs=spec.with_goal(st.next_obs, g),
            reward=spec.reward(st.reward, st.achieved, goal),
        )
        for st in episode
    ]


class HERAgent(AgentBase):
    """SAC from a prioritized buffer filled with whole episodes and their hindsight-relabelled copies."""

    name = "sac-her"

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        cfg: RunConfig,
        goal_spec: GoalSpec | None = None,
        *,
        acting: bool = False,
    ) -> None:
        self.cfg = cfg
        self.goal_spec = goal_spec or goal_spec_from_config(cfg, observation_space)
        self.learner = SACLearner(observation_space, action_space, cfg.sac_config(), cfg.device, acting=acting)
        self.action_space = action_space
        updates = math.ceil(max(cfg.steps - cfg.learning_starts, 1) / cfg.train_every) * cfg.gradient_steps
        self.per = PERConfig(
            alpha=cfg.her_per_alpha, beta0=cfg.her_per_beta0, beta_steps=max(updates, 1), eps=cfg.her_per_eps
        )
        self.buffer = (
            None
            if acting
            else ReplayBuffer(
                observation_space,
                action_space,
                cfg.buffer_size,
                tail=cfg.buffer_tail,
                prioritized=self.per,
                seed=cfg.seed,
            )
        )
        self.rng = np.random.default_rng(cfg.seed)
        self.steps = 0
        self.finished = False
        self.episode: list[Step] = []
        self.episodes = 0
        self.relabelled_episodes = 0
        self._last_relabelled = False

    # ------------------------------------------------------------------ acting
    def begin_episode(self, training: bool) -> None:
        self.learner.clear_frame_caches()
        if training:
            self.episode = []  # an episode cut by the step budget is never committed

    def act(self, obs: Any, explore: bool = True) -> np.ndarray | int:
        if explore and self.steps < self.cfg.learning_starts:
            sp = self.action_space
            if isinstance(sp, gym.spaces.Discrete):
                return int(self.rng.integers(sp.n))
            return self.rng.uniform(sp.low, sp.high).astype(np.float32)
        return self.learner.act(obs, deterministic=not explore and self.cfg.eval_deterministic)

    def act_info(self) -> dict[str, Any]:
        return {}

    # ------------------------------------------------------------------ learning
    def observe(self, obs, action, reward, next_obs, terminated, truncated, info) -> dict[str, float]:  # noqa: ANN001
        if self.buffer is None:
            raise RuntimeError(f"this SAC + HER agent {ACTING_ONLY}")
        achieved = self.goal_spec.achieved(info)
        self.episode.append(Step(obs, action, float(reward), next_obs, bool(terminated), bool(truncated), achieved))
        self.steps += 1
        if terminated or truncated:
            self._commit_episode()
        metrics: dict[str, float] = {}
        cfg = self.cfg
        ready = len(self.buffer) >= cfg.batch_size
        if self.steps >= cfg.learning_starts and self.steps % cfg.train_every == 0 and ready:
            for _ in range(cfg.gradient_steps):
                metrics = self._update()
        return metrics

    def _commit_episode(self) -> None:
        if self.episode:
            self.goal_spec.check(self.episode[0].obs)
        relabelled = relabel_episode(self.episode, self.goal_spec) if self.cfg.her_relabel else []
        for st in self.episode + relabelled:
            self.buffer.add(st.obs, st.action, st.reward, st.next_obs, st.terminated, st.truncated)
        self.episodes += 1
        self.relabelled_episodes += bool(relabelled)
        self._last_relabelled = bool(relabelled)
        self.episode = []

    def _update(self) -> dict[str, float]:
        beta = self.buffer.beta
        sample = self.buffer.sample(self.cfg.batch_size)
        batch = batch_to_tensors(sample, self.learner.observation_space, self.learner.device)
        metrics = self.learner.update(batch)  # the critic loss is weighted by batch["weights"]
        td = metrics.pop("td_error").cpu().numpy()
        self.buffer.update_priorities(sample.indices, td)  # p_i = |td_i| + eps
        metrics["per_beta"] = beta
        metrics["per_weight_min"] = float(sample.weights.min())
        return metrics

    def episode_info(self) -> dict[str, float]:
        return {
            "alpha": self.learner.alpha,
            "updates": float(self.learner.updates),
            "her_relabelled": float(self._last_relabelled),
            "her_relabelled_fraction": self.relabelled_episodes / self.episodes if self.episodes else 0.0,
        }

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        return {
            "learner": self.learner.state_dict(),
            "optim": self.learner.optim_state_dict(),
            "steps": self.steps,
            "episodes": self.episodes,
            "relabelled_episodes": self.relabelled_episodes,
            "last_relabelled": self._last_relabelled,
            "rng": json.dumps(self.rng.bit_generator.state),
        }

    def load_state_dict(self, sd: dict) -> None:
        self.learner.load_state_dict(sd["learner"])
        self.learner.load_optim_state_dict(sd["optim"])
        self.steps = int(sd["steps"])
        self.episodes, self.relabelled_episodes = int(sd["episodes"]), int(sd["relabelled_episodes"])
        self._last_relabelled = bool(sd["last_relabelled"])
        self.rng.bit_generator.state = json.loads(sd["rng"])
        self.episode = []

    def buffers(self) -> dict[str, ReplayBuffer]:
        return {} if self.buffer is None else {"replay": self.buffer}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return self.learner.optimizers()


__all__ = ["GOAL_KEYS", "GoalSpec", "HERAgent", "Step", "goal_spec_from_config", "relabel_episode"]
