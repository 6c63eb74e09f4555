"""Run configuration: one flat dataclass that every preset fills in and every CLI flag can override."""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import re
import typing
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ssoc.errors import UserError
from ssoc.specs import EncoderConfig, SACConfig

ALGOS = ("sac", "sac-discrete", "ssoc", "soc", "sac-her")  # the algorithms ssoc.agents.make_agent builds


class ConfigError(UserError):
    """Bad user input in a configuration (unknown field, bad value): the CLI exits with code 2."""


@dataclass
class RunConfig:
    # what to run
    env: str = "ssoc/Corridor-v0"
    algo: str = "ssoc"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    steps: int = 100_000
    # What the budget `steps` counts: "all" = env_steps_total (the training loop's steps and the steps of an agent's
    # own rollouts: SSOC's buffer D, held-out data, anchors, refit checks), so that arms of an equal budget took
    # equally many env steps; "loop" = the training loop's steps only (runs made before 2026-12-22)
    budget_steps: Literal["all", "loop"] = "all"
    device: str = "cpu"
    threads: int = 2  # torch intra-op threads
    # observation pipeline
    frame_stack: int = 10  # K; 0 or 1 for vector observations
    # SAC (Table I unless a preset says otherwise)
    gamma: float = 0.99
    tau: float = 0.005
    lr: float = 3e-4
    batch_size: int = 16
    buffer_size: int = 10_000
    buffer_tail: int | None = None  # keep only each episode's last N transitions (River Raid: 25)
    learning_starts: int = 1000
    train_every: int = 1
    gradient_steps: int = 1
    init_alpha: float = 1.0
    target_entropy: float | None = None
    target_entropy_scale: float = 0.98
    hidden: tuple[int, ...] = (256,)
    action_embed: int = 64
    shared_encoder: bool = True
    # encoder
    encoder: str = "auto"
    conv_channels: tuple[int, ...] = (32, 64, 64)
    conv_kernels: tuple[int, ...] = (5, 3, 3)
    conv_strides: tuple[int, ...] = (2, 2, 1)
    frame_features: int = 64
    temporal_layers: int = 6
    temporal_channels: int = 64
    state_dim: int = 256
    mlp_hidden: tuple[int, ...] = (256, 256)
    extra_embed: int = 32
    # SSOC
    max_options: int = 3
    alpha_min: float = 0.1
    gamma_beta: float = 0.95
    beta_threshold: float = 0.5
    option_max_steps: int = 200_000  # stop an option at this step budget even if alpha >= alpha_min
    inter_option_reward: bool = True  # the +1 of eq. (plus_one_reward); False = the paper's ablation
    handover_terminal: bool = True  # the +1 hand-over ends the new option's return (no bootstrap)
    beta_td_on_all_steps: bool = True  # TD batches of beta_{1..k} from every transition, not only the new option's
    # a_{t+1} in beta's TD target where the new option acts at s_{t+1}: "policy" = drawn from pi_k at update time
    # (like a SAC critic target), "stored" = the action executed then (evaluates an older pi_k)
    beta_td_next_action: Literal["policy", "stored"] = "policy"
    # beta's encoder: "own" = its own, trained by its loss (the paper's separate network); "critic" = a head on the
    # option's critic encoder, read without gradients (its target on the critic's target encoder): no encoder pass
    beta_encoder: Literal["own", "critic"] = "own"
    # The frozen options' nested betas beta_{1..i}, i < k, keep their TD updates (eq. td_update, off-policy) on
    # the combined policy's transitions while option k trains, a_{t+1} picked by options 1..i: they learn the
    # states the later options bring (False: frozen with their option, the paper)
    earlier_beta_td: bool = False
    # With earlier_beta_td: each of those TD steps of beta_{1..i} also takes this weight of the BCE loss (eq.
    # bce_loss) on a balanced batch of buffer D_i, labelled rollouts of options 1..i alone drawn when option k
    # begins (their labels do not change while only option k learns), so that TD on the later options' states
    # cannot unlearn where options 1..i fail (0: no anchor)
    earlier_beta_anchor: float = 0.0
    # When option k is done (the last one: only if it ended by alpha_min), refit every beta_{1..i}, i < k, by BCE on
    # its own rollouts plus the labels that the k options' rollouts still determine (SSOCAgent.refit_earlier_betas),
    # before beta_{1..k}'s refit
    refit_earlier_betas: bool = False
    # With refit_earlier_betas: run options 1..k from this many held-out starts before and after that refit (the
    # same reset seeds), and undo the refit if the mean episode got shorter (0: always keep it)
    refit_check_episodes: int = 0
    # What that check judges: "together" (the refit of all earlier betas, kept or undone as one) or "per_level"
    # (beta_1 first, then beta_{1..2}, ...: each refit on fresh rollouts of the partition the kept ones left, and
    # each kept or undone by its own paired check; a refit of one level that shortens the episodes no longer takes
    # a good refit of another level down with it)
    refit_check_scope: Literal["together", "per_level"] = "together"
    refit_first_beta: bool = False  # the corridor paper setting does not refit option 1's beta
    # An option (k > 1) that ends by option_max_steps without a single update (it never had learning_starts
    # transitions of its own) is discarded and the run ends with options 1..k-1: its networks are untrained
    discard_untrained_options: bool = True
    # End an option k > 1 after this many steps of its phase without an update: none yet (it is then discarded) or
    # none since its last (the earlier options stopped handing it states; it is kept). 0: never; it then runs to
    # option_max_steps. For the alpha_min rule alone, where such an option would never end
    option_idle_steps: int = 0
    # What ends an option (docs/design.md, "The stop rule"): "alpha_min", the paper's (alpha_k < alpha_min), or
    # "plateau", beyond the paper: the trainer's periodic evaluations of options 1..k (eval_every) have not beaten
    # their best for stop_patience evaluations in a row, after at least stop_min_updates updates; the option is then
    # frozen with its weights at that best evaluation (ssoc.agents.ssoc.stop)
    stop_rule: Literal["alpha_min", "plateau"] = "alpha_min"
    stop_patience: int = 3
    stop_min_updates: int = 1000
    # Keep RUN_DIR/option{k}-end.pt: the checkpoint of the episode at which option k's stop rule fired, written
    # before the refits of its end (a run branched from it replays them, or tries others)
    option_end_checkpoints: bool = True
    bce_rollout_transitions: int = 1000  # buffer D of Algorithm 1 (paper: at most 1000)
    bce_steps: int = 500
    bce_batch_size: int = 64
    bce_success_label: Literal["zero", "drop"] = "zero"  # truncated rollouts: label 0, or left out ("drop")
    t_min: int = 0  # minimum steps an option runs before switching (goal tasks: 16)
    # Who acts among options 1..n (docs/design.md, "Selection rule"): "bottom_up" = the first option i (from 1) whose
    # nested beta~_{1..i}(s, a_i) says continue, else option n; the same rule picks, in training of option n+1,
    # between the frozen options and the new one (eq. (beta)). "top_down" = the rule used before 2026-12-16: option
    # n acts wherever beta~_{1..n}(s, a_n) = 1, otherwise descend from n while beta~_{1..i-1}(s, a_{i-1}) = 0.
    ssoc_selection: Literal["bottom_up", "top_down"] = "bottom_up"
    # The new option's uniform-random warm-up and first update wait for `learning_starts` of its *own* transitions
    # ("own"), or for that many environment steps of the option's training phase ("env", the rule before 2026-12-16)
    ssoc_warmup: Literal["own", "env"] = "own"
    # Termination oracle (corridor family only, ssoc.oracle): "off", or "select" = use the oracle's failure
    # probability in place of beta~ wherever options are selected (training and evaluation), to tell classifier
    # errors from skill-learning failures. Continuations: how many rollouts per query when actions are sampled.
    ssoc_oracle: Literal["off", "select"] = "off"
    oracle_continuations: int = 4
    oracle_horizon: int = 0  # steps each continuation runs; 0: the gamma_beta horizon (gamma_beta^h < 0.01)
    # Soft Option Critic baseline (algo soc; the number of options is max_options)
    soc_option_temperature: float = 0.1  # alpha_Omega of the policy over options softmax(Q_Omega / alpha_Omega)
    soc_termination_margin: float = 0.01  # xi of the termination loss beta (Q_Omega - V_Omega + xi + eta)
    # eta, Harb et al.'s deliberation cost: paid at each termination in the critic target, U = (1 - beta) Q_Omega +
    # beta (V_Omega - eta), and added to xi in the termination loss; 0: the option-critic of Bacon et al.
    soc_deliberation_cost: float = 0.0
    # Q_Omega(s, o): "learned" = a value head V(s, o) regressed on E_a[min Q - alpha log pi] (unbiased); "sampled" =
    # one sampled action per option (runs before 2026-12-16; biased: SOC switched at almost every step)
    soc_option_value: Literal["learned", "sampled"] = "learned"
    # SAC + HER + prioritized replay baseline (algo sac-her)
    her_relabel: bool = True  # False: SAC + prioritized replay only
    her_goal_key: str = "auto"  # observation entry holding the goal one-hot (auto: "instruction" or "goal"), or
    # "tail:N": a flat vector's last N entries (range-finder corridors: instruction tail:3, arrows tail:2)
    her_info_key: str = "goal_reached"  # info entry naming the goal reached (None: no goal reached)
    her_success_reward: float | None = None  # None: env_kwargs["goal_reward"], else +1
    her_wrong_goal_reward: float | None = None  # None: env_kwargs["wrong_goal_reward"], else -0.5
    her_per_alpha: float = 0.6  # priority exponent (Schaul et al. 2015)
    her_per_beta0: float = 0.4  # importance-sampling exponent, annealed to 1 over the run
    her_per_eps: float = 1e-6  # p_i = |td_i| + eps
    # evaluation, logging, checkpoints
    eval_every: int = 10_000
    eval_episodes: int = 20
    # Corridor family: evaluation (and SSOC's refit check) turns each start heading by a seeded uniform draw in
    # +-this many degrees, so that the episodes are distinct: the paper's two fixed starts give a deterministic
    # policy at most two. 0: the paper's fixed starts. An env_kwargs start_heading_jitter_deg takes precedence.
    eval_start_jitter_deg: float = 3.0
    eval_deterministic: bool = True  # policy mean; Duckietown presets sample
    checkpoint_every: int = 10_000
    # best.pt: the agent's state (no replay) at its best trainer evaluation so far, by best_metric, higher is
    # better ("return": the mean return, as SB3's EvalCallback; "length": the mean episode length, the corridor's
    # measure; "success_rate"). Ties keep the earlier one. `ssoc eval RUN --checkpoint best` evaluates it
    save_best: bool = False
    best_metric: str = "return"
    log_every: int = 1000
    video_fps: int = 8

    def encoder_config(self) -> EncoderConfig:
        return EncoderConfig(
            kind=self.encoder,
            conv_channels=self.conv_channels,
            conv_kernels=self.conv_kernels,
            conv_strides=self.conv_strides,
            frame_features=self.frame_features,
            temporal_layers=self.temporal_layers,
            temporal_channels=self.temporal_channels,
            state_dim=self.state_dim,
            mlp_hidden=self.mlp_hidden,
            extra_embed=self.extra_embed,
        )

    def sac_config(self) -> SACConfig:
        return SACConfig(
            gamma=self.gamma,
            tau=self.tau,
            lr=self.lr,
            batch_size=self.batch_size,
            init_alpha=self.init_alpha,
            target_entropy=self.target_entropy,
            target_entropy_scale=self.target_entropy_scale,
            hidden=self.hidden,
            action_embed=self.action_embed,
            shared_encoder=self.shared_encoder,
            encoder=self.encoder_config(),
        )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        return apply_overrides(cls(), d)


_FIELD_TYPES = typing.get_type_hints(RunConfig)


# ---------------------------------------------------------------------------------------------------------------
# Allowed values, one rule per field of RunConfig (`ssoc presets --fields` prints them). apply_overrides (and so
# from_dict, the presets and every config.json) checks them, then the rules between fields below, before any
# environment, network or run directory exists. A field without a rule is only type-checked (tests/test_config.py
# asks every field for one). ``algos``: the algorithms that read the field; a --set of it on another algorithm
# is warned about by `ssoc train` (unread_fields), not refused, as presets share settings between algorithms.


@dataclass(frozen=True)
class Rule:
    """The allowed values of one field: ``text`` for messages, ``ok`` the test, ``algos`` who reads it."""

    text: str
    ok: Callable[[Any], bool]
    algos: tuple[str, ...] | None = None  # None: every algorithm


def _number(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool, integer: bool) -> Rule:
    if lo is not None and hi is not None:
        text = f"{'(' if lo_open else '['}{lo:g}, {hi:{'d' if integer else 'g'}}{')' if hi_open else ']'}"
    elif lo is not None:
        text = f"{'>' if lo_open else '>='} {lo:g}"
    else:
        text = "any finite number"
    if integer:
        text = f"integer {text}" if lo is not None else "integer"

    def ok(v: Any) -> bool:
        kinds = int if integer else int | float
        if isinstance(v, bool) or not isinstance(v, kinds) or (isinstance(v, float) and not math.isfinite(v)):
            return False  # an int is finite however large (math.isfinite would overflow on it)
        return not (lo is not None and (v <= lo if lo_open else v < lo)) and not (
            hi is not None and (v >= hi if hi_open else v > hi)
        )

    return Rule(text, ok)


def _int(lo: int | None = None, hi: int | None = None) -> Rule:
    return _number(lo, hi, False, False, integer=True)


def _float(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False) -> Rule:
    return _number(lo, hi, lo_open, False, integer=False)


def _ints(lo: int) -> Rule:
    each = _int(lo)
    text = f"list of {each.text.replace('integer', 'integers')}"
    return Rule(text, lambda v: isinstance(v, tuple | list) and all(map(each.ok, v)))


def _optional(rule: Rule) -> Rule:
    return Rule(f"none or {rule.text}", lambda v: v is None or rule.ok(v))


def _choice(*values: str) -> Rule:
    return Rule(" | ".join(values), lambda v: v in values)


def _literal(name: str) -> Rule:
    return _choice(*typing.get_args(_FIELD_TYPES[name]))


def _only(rule: Rule, *algos: str) -> Rule:
    return dataclasses.replace(rule, algos=algos)


_BOOL = Rule("true | false", lambda v: isinstance(v, bool))
_NAME = Rule("non-empty string", lambda v: isinstance(v, str) and v.strip() != "")
_OBJECT = Rule("JSON object", lambda v: isinstance(v, dict) and all(isinstance(k, str) for k in v))
_DEVICE = Rule("cpu | cuda | cuda:N", lambda v: isinstance(v, str) and re.fullmatch(r"cpu|cuda(:\d+)?", v) is not None)
_PROB = _float(0, 1)
_SSOC, _OPTIONS, _SOC, _HER = ("ssoc",), ("ssoc", "soc"), ("soc",), ("sac-her",)
_EVERY_STEP = tuple(a for a in ALGOS if a != "ssoc")  # SSOC updates at every step of its current option

FIELD_RULES: dict[str, Rule] = {
    "env": _NAME,
    "algo": _choice(*ALGOS),
    "env_kwargs": _OBJECT,
    "seed": _int(0, 2**32 - 1),  # numpy's and the envs' seeding take at most 32 bits
    "steps": _int(1),
    "budget_steps": _literal("budget_steps"),
    "device": _DEVICE,
    "threads": _int(0),  # 0: torch's default
    "frame_stack": _int(0),
    "gamma": _PROB,
    "tau": _PROB,
    "lr": _float(0, lo_open=True),
    "batch_size": _int(1),
    "buffer_size": _int(1),
    "buffer_tail": _optional(_int(1)),
    "learning_starts": _int(0),
    "train_every": _only(_int(1), *_EVERY_STEP),
    "gradient_steps": _int(1),
    "init_alpha": _float(0, lo_open=True),
    "target_entropy": _optional(_float()),
    "target_entropy_scale": _PROB,
    "hidden": _ints(1),
    "action_embed": _int(1),
    "shared_encoder": _BOOL,
    "encoder": _choice("auto", "image", "nature", "mlp"),
    "conv_channels": _ints(1),
    "conv_kernels": _ints(1),
    "conv_strides": _ints(1),
    "frame_features": _int(1),
    "temporal_layers": _int(0),
    "temporal_channels": _int(1),
    "state_dim": _int(1),
    "mlp_hidden": _ints(1),
    "extra_embed": _int(1),
    "max_options": _only(_int(1), *_OPTIONS),
    "alpha_min": _only(_number(0, 1, True, False, integer=False), *_SSOC),
    "gamma_beta": _only(_PROB, *_SSOC),
    "beta_threshold": _only(_PROB, *_SSOC),
    "option_max_steps": _only(_int(1), *_SSOC),
    "inter_option_reward": _only(_BOOL, *_SSOC),
    "handover_terminal": _only(_BOOL, *_SSOC),
    "beta_td_on_all_steps": _only(_BOOL, *_SSOC),
    "beta_td_next_action": _only(_literal("beta_td_next_action"), *_SSOC),
    "beta_encoder": _only(_literal("beta_encoder"), *_SSOC),
    "earlier_beta_td": _only(_BOOL, *_SSOC),
    "earlier_beta_anchor": _only(_float(0), *_SSOC),
    "refit_earlier_betas": _only(_BOOL, *_SSOC),
    "discard_untrained_options": _only(_BOOL, *_SSOC),
    "option_idle_steps": _only(_int(0), *_SSOC),
    "stop_rule": _only(_literal("stop_rule"), *_SSOC),
    "stop_patience": _only(_int(1), *_SSOC),
    "stop_min_updates": _only(_int(0), *_SSOC),
    "option_end_checkpoints": _only(_BOOL, *_SSOC),
    "refit_check_episodes": _only(_int(0), *_SSOC),
    "refit_check_scope": _only(_literal("refit_check_scope"), *_SSOC),
    "refit_first_beta": _only(_BOOL, *_SSOC),
    "bce_rollout_transitions": _only(_int(1), *_SSOC),
    "bce_steps": _only(_int(1), *_SSOC),
    "bce_batch_size": _only(_int(1), *_SSOC),
    "bce_success_label": _only(_literal("bce_success_label"), *_SSOC),
    "t_min": _only(_int(0), *_SSOC),
    "ssoc_selection": _only(_literal("ssoc_selection"), *_SSOC),
    "ssoc_warmup": _only(_literal("ssoc_warmup"), *_SSOC),
    "ssoc_oracle": _only(_literal("ssoc_oracle"), *_SSOC),
    "oracle_continuations": _only(_int(1), *_SSOC),
    "oracle_horizon": _only(_int(0), *_SSOC),  # 0: the gamma_beta horizon
    "soc_option_temperature": _only(_float(0, lo_open=True), *_SOC),
    "soc_termination_margin": _only(_float(0), *_SOC),
    "soc_deliberation_cost": _only(_float(0), *_SOC),
    "soc_option_value": _only(_literal("soc_option_value"), *_SOC),
    "her_relabel": _only(_BOOL, *_HER),
    "her_goal_key": _only(_NAME, *_HER),
    "her_info_key": _only(_NAME, *_HER),
    "her_success_reward": _only(_optional(_float()), *_HER),
    "her_wrong_goal_reward": _only(_optional(_float()), *_HER),
    "her_per_alpha": _only(_PROB, *_HER),
    "her_per_beta0": _only(_PROB, *_HER),
    "her_per_eps": _only(_float(0, lo_open=True), *_HER),
    "eval_every": _int(0),  # 0: no periodic evaluation
    "eval_episodes": _int(0),  # 0: no final evaluation either (needs eval_every 0)
    "eval_deterministic": _BOOL,
    "eval_start_jitter_deg": _float(0, 45),  # the corridor's MAX_START_HEADING_JITTER_DEG
    "checkpoint_every": _int(1),  # a final checkpoint is always written
    "save_best": _BOOL,
    "best_metric": _choice("return", "length", "success_rate"),
    "log_every": _int(0),  # 0: no train/ scalars
    "video_fps": _int(1),
}


# The fields `ssoc train --resume RUN --set FIELD=VALUE` may change, and why each is safe mid-run: none changes a
# network shape, the replay layout or the environment, nor a value the checkpoint holds (lr aside: the trainer
# sets it on every optimizer after loading). Every other field is refused on resume (exit 2): the checkpoint
# would not load, or the run would go on as another experiment (gamma, tau, batch_size, learning_starts change
# the learning problem; eval_deterministic also picks the frozen options' actions in SSOC's training). A change is
# validated by FIELD_RULES and consistency_errors like a new run's value, and recorded in config.json's
# ``resumes`` list.
RESUMABLE_FIELDS: dict[str, str] = {
    "steps": "the loop's budget (sac-her re-plans its PER beta schedule from the beta reached)",
    "device": "the checkpoint is loaded onto the new device; no shape changes",
    "threads": "torch's intra-op threads: speed (and the last bits of float sums)",
    "lr": "every optimizer's step size, set after its saved moments are loaded (ssoc.agents.base.set_learning_rate)"
    "; SSOC's later options and beta refits read it when made",
    "gradient_steps": "updates per environment step, read at each step (sac-her re-plans its PER schedule)",
    "bce_steps": "SSOC's refit of beta at an option's end: a fresh optimizer and fresh rollouts each time",
    "eval_every": "the trainer's evaluation schedule",
    "eval_episodes": "how many evaluation episodes, each with its fixed seed (save_best then ranks afresh)",
    "eval_start_jitter_deg": "the corridor evaluation's start headings (save_best then ranks afresh)",
    "checkpoint_every": "when checkpoints are written (always at episode boundaries)",
    "save_best": "whether best.pt is kept beside the checkpoint; no effect on learning",
    "best_metric": "what best.pt ranks evaluations by (a change starts the ranking afresh at the next evaluation)",
    "log_every": "how often train/ scalars are written",
    "video_fps": "frame rate of the videos written",
    "discard_untrained_options": "SSOC: read only when an option ends without an update",
    "refit_check_episodes": "SSOC: read only when an option ends (the refit of the earlier betas)",
    "refit_check_scope": "SSOC: read only when an option ends (what the refit check of the earlier betas judges)",
    "option_idle_steps": "SSOC: read at each step, ends an option after this many steps without an update",
    "option_end_checkpoints": "SSOC: whether a checkpoint copy is kept when an option ends; no effect on learning",
}


def resume_changes(stored: RunConfig, cfg: RunConfig) -> dict[str, tuple[Any, Any]]:
    """The fields ``cfg`` changes from a run's ``stored`` config, as ``{name: (old, new)}``; a change to a field
    outside :data:`RESUMABLE_FIELDS` raises :class:`ConfigError` (one line, naming the allowed fields)."""
    changed = {
        name: (getattr(stored, name), getattr(cfg, name))
        for name in field_names()
        if getattr(stored, name) != getattr(cfg, name)
    }
    _refuse_unresumable(changed)
    return changed


def _refuse_unresumable(names: Iterable[str]) -> None:
    bad = sorted(n for n in names if n not in RESUMABLE_FIELDS)
    if bad:
        raise ConfigError(
            f"a resumed run cannot change {', '.join(bad)}; only {', '.join(sorted(RESUMABLE_FIELDS))} may change "
            "(a new run, with another --out, can change anything)"
        )


def apply_resume_overrides(cfg: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """Like :func:`apply_overrides` for a run being resumed: the fields must be known and in
    :data:`RESUMABLE_FIELDS` (whatever their values), and the new values pass the same validation."""
    known = set(field_names())
    _refuse_unresumable(k for k in overrides if k in known)  # an unknown field: apply_overrides's message
    return apply_overrides(cfg, overrides)


def consistency_errors(c: RunConfig) -> list[str]:
    """The rules between fields (each field already valid on its own): what is wrong, if anything."""
    errors = []
    if c.batch_size > c.buffer_size:
        errors.append(f"batch_size ({c.batch_size}) is larger than buffer_size ({c.buffer_size}): no batch to draw")
    if c.encoder in ("image", "nature") and c.frame_stack < 1:
        errors.append(f"encoder {c.encoder!r} needs stacked frames: frame_stack >= 1 (got {c.frame_stack})")
    lengths = (len(c.conv_channels), len(c.conv_kernels), len(c.conv_strides))
    if c.encoder in ("auto", "image") and len(set(lengths)) > 1:
        errors.append("conv_channels, conv_kernels and conv_strides need one length (got {}, {}, {})".format(*lengths))
    if c.eval_every > 0 and c.eval_episodes < 1:
        errors.append(f"eval_every {c.eval_every} needs eval_episodes >= 1 (eval_every 0: no periodic evaluation)")
    if c.save_best and c.eval_episodes < 1:
        errors.append("save_best needs evaluations: eval_episodes >= 1 (best.pt is the agent at its best one)")
    if c.algo == "ssoc" and c.alpha_min >= c.init_alpha:
        errors.append(
            f"alpha_min ({c.alpha_min:g}) must be below init_alpha ({c.init_alpha:g}): every option would end at its "
            "first update"
        )
    if c.algo == "ssoc" and c.ssoc_oracle != "off" and c.oracle_horizon == 0 and c.gamma_beta >= 1:
        errors.append("ssoc_oracle needs gamma_beta < 1 (its default horizon) or oracle_horizon >= 1")
    if c.algo == "ssoc" and c.stop_rule == "plateau" and not (c.eval_every > 0 and c.eval_episodes > 0):
        errors.append("stop_rule=plateau reads the periodic evaluations: it needs eval_every > 0 and eval_episodes > 0")
    if c.algo == "ssoc" and c.option_idle_steps > 0 and not c.discard_untrained_options:
        errors.append("option_idle_steps needs discard_untrained_options: it would keep an untrained option")
    if c.algo == "ssoc" and c.earlier_beta_anchor > 0 and not c.earlier_beta_td:
        errors.append("earlier_beta_anchor needs earlier_beta_td: it weighs a term of those TD steps")
    return errors


def validate_config(cfg: RunConfig) -> RunConfig:
    """Check every field against :data:`FIELD_RULES`, then :func:`consistency_errors`; raises :class:`ConfigError`
    naming every bad value (one line). Returns ``cfg``."""
    errors = [
        f"bad value for {name}: {getattr(cfg, name)!r} (allowed: {rule.text})"
        for name, rule in FIELD_RULES.items()
        if hasattr(cfg, name) and not rule.ok(getattr(cfg, name))
    ]
    if not errors:  # the rules between fields assume each field is valid on its own
        errors = consistency_errors(cfg)
    if errors:
        raise ConfigError("; ".join(errors))
    return cfg


def check_start_jitter(degrees: float) -> float:
    """``degrees`` as a start-heading jitter bound, or a one-line UserError (checkable before a run is loaded)."""
    from ssoc.envs.corridor.env import MAX_START_HEADING_JITTER_DEG as top

    if isinstance(degrees, bool) or not isinstance(degrees, int | float) or not 0 <= degrees <= top:
        raise UserError(f"--start-jitter must be in [0, {top:g}] degrees, got {degrees}")
    return float(degrees)


def with_start_jitter(cfg: RunConfig, degrees: float) -> RunConfig:
    """A copy of ``cfg`` whose corridor starts turn by a seeded draw in +-``degrees`` (``start_heading_jitter_deg``).

    For evaluating a trained run on distinct episodes (``degrees == 0``: the paper's fixed starts). Refuses envs
    outside the corridor family, which have no such start."""
    degrees = check_start_jitter(degrees)
    if not is_corridor(cfg.env):
        raise UserError(f"--start-jitter needs a corridor-family env; the run uses {cfg.env}")
    return dataclasses.replace(cfg, env_kwargs={**(cfg.env_kwargs or {}), "start_heading_jitter_deg": degrees})


# Evaluation episode ep is reset with seed EVAL_SEED_OFFSET + ep (ssoc.trainer.evaluate); SSOC's refit check draws
# its held-out starts from seeds below it, so the two never share an episode.
EVAL_SEED_OFFSET = 1_000_003


def is_corridor(env_id: str) -> bool:
    """The corridor family (``ssoc/Corridor*``): the envs with a ``start_heading_jitter_deg``."""
    return env_id.startswith("ssoc/Corridor")


def heldout_env_kwargs(cfg: RunConfig) -> dict[str, Any]:
    """The env_kwargs of held-out episodes (evaluation, SSOC's refit check): the run's, with the corridor's start
    headings jittered by ``eval_start_jitter_deg`` unless env_kwargs sets ``start_heading_jitter_deg`` itself."""
    kwargs = dict(cfg.env_kwargs or {})
    if is_corridor(cfg.env) and cfg.eval_start_jitter_deg > 0:
        kwargs.setdefault("start_heading_jitter_deg", cfg.eval_start_jitter_deg)
    return kwargs


def reads(algo: str, name: str) -> bool:
    """Whether algorithm ``algo`` reads config field ``name`` (a rule's ``algos`` names the only ones that do)."""
    rule = FIELD_RULES.get(name)
    return rule is None or not rule.algos or algo in rule.algos


def unread_fields(cfg: RunConfig, names: Iterable[str]) -> list[str]:
    """The fields among ``names`` that ``cfg.algo`` does not read and that differ from their defaults."""
    default = RunConfig()
    return [n for n in names if not reads(cfg.algo, n) and getattr(cfg, n) != getattr(default, n)]


# Fields added after runs existed, with the behaviour those older runs had: a config.json that lacks the field
# resumes with this value rather than today's default (see ssoc.trainer.load_run_config). They concern SSOC's
# termination learning, SOC's option values and the evaluation's starts; the trainer warns only SSOC runs about them.
LEGACY_VALUES: dict[str, Any] = {
    "beta_td_on_all_steps": False,
    "beta_td_next_action": "stored",
    "ssoc_selection": "top_down",
    "ssoc_warmup": "env",
    "soc_option_value": "sampled",
    "discard_untrained_options": False,
    "eval_start_jitter_deg": 0.0,  # evaluations on the paper's fixed starts
    "budget_steps": "loop",  # the budget counted the loop's steps only
}


# Fields added later whose defaults are exactly what a run that predates them did (save_best off: no best.pt), so
# a config.json without them is not warned about (load_run_config).
SILENT_NEW_FIELDS: frozenset[str] = frozenset({"save_best", "best_metric"})


# Fields removed since runs were made: name -> (the value under which the agent today does what the field did,
# why it went). A config.json holding that value loads without the field (load_run_config drops it); any other
# value is refused with a one-line error naming the last commit that ran it, as today's agent cannot.
RETIRED_FIELDS: dict[str, tuple[Any, str]] = {
    # Read by nothing: SSOC's r_beta has always been 1 only at a failure end (terminated without info["success"]),
    # so a wrong goal counts as a termination and the correct goal as a non-termination on every task, the goal
    # rule of the paper's goal-based tasks (docs/design.md, "Failure, success and r_beta"). Every value meant that.
    "goal_terminations": (None, "r_beta counts failures only, on every task"),
    # Tried and dropped (docs/results.md, "Tried and dropped"): the verified hand-over did not help once buffer D
    # was large; anchoring only buffer D's failure states did no better than the whole buffer.
    "handover_check": (0, "the verified hand-over was dropped; ssoc up to commit 0343d15 runs it"),
    "earlier_beta_anchor_states": ("all", "anchoring on failure states only was dropped; ssoc up to 0343d15 runs it"),
}


def retired_value_ok(name: str, value: Any) -> bool:
    """Whether a stored value of the retired field ``name`` means what today's agent does (None: any value)."""
    keep = RETIRED_FIELDS[name][0]
    return keep is None or value == keep


def field_names() -> list[str]:
    return [f.name for f in dataclasses.fields(RunConfig)]


def is_whole_number(v: Any) -> bool:
    """An integer of any kind (Python, numpy), or a float with no fractional part (2e4); not a bool."""
    if isinstance(v, bool | np.bool_):
        return False
    if isinstance(v, numbers.Integral):
        return True
    return isinstance(v, numbers.Real) and math.isfinite(v) and float(v).is_integer()


def _coerce(name: str, value: Any) -> Any:
    """Turn a preset/CLI value into the field's type; strings are parsed (``1e4``, ``true``, ``[5,3,2]``)."""
    tp = _FIELD_TYPES[name]
    args = typing.get_args(tp)
    if typing.get_origin(tp) is Literal:
        value = value.strip() if isinstance(value, str) else value
        if value not in args:
            raise ConfigError(f"bad value for {name}: {value!r} (expected one of {' | '.join(map(str, args))})")
        return value
    optional = type(None) in args
    base = next((a for a in args if a is not type(None)), tp) if args and optional else tp
    if isinstance(value, str):
        s = value.strip()
        if optional and s.lower() in ("none", "null"):
            return None
        origin = typing.get_origin(base)
        try:
            if base is bool:
                if s.lower() in ("1", "true", "yes", "on"):
                    return True
                if s.lower() in ("0", "false", "no", "off"):
                    return False
                raise ValueError(s)
            if base is int:
                try:
                    return int(s)  # exact, however large
                except ValueError:
                    f = float(s)  # 2e4
                if not f.is_integer():  # 2.5, inf, nan (and 1e400, which float() reads as inf)
                    raise ValueError(s)
                return int(f)
            if base is float:
                return float(s)
            if origin is tuple or origin is dict:
                value = json.loads(s)
            elif base is str:
                return s
        except ValueError as e:
            raise ConfigError(f"bad value for {name}: {value!r} (expected {_type_name(tp)})") from e
    if value is None:
        if optional:
            return None
        raise ConfigError(f"{name} cannot be None")
    origin = typing.get_origin(base)
    if origin is tuple:
        if not isinstance(value, list | tuple) or not all(is_whole_number(v) for v in value):
            raise ConfigError(f"bad value for {name}: {value!r} (expected a list of integers)")
        return tuple(int(v) for v in value)
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"bad value for {name}: {value!r} (expected a JSON object)")
        return dict(value)
    if base is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"bad value for {name}: {value!r} (expected true/false)")
        return value
    if base is int:
        if not is_whole_number(value):
            raise ConfigError(f"bad value for {name}: {value!r} (expected an integer)")
        return int(value)
    if base is float:
        return float(value)
    return value


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp).replace("typing.", ""))


def apply_overrides(cfg: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """A copy of ``cfg`` with ``overrides`` applied and validated (:func:`validate_config`); unknown fields and
    bad values raise :class:`ConfigError`."""
    known = set(field_names())
    unknown = [k for k in overrides if k not in known]
    if unknown:
        raise ConfigError(f"unknown config field(s): {', '.join(sorted(unknown))} (see `ssoc presets --fields`)")
    return validate_config(dataclasses.replace(cfg, **{k: _coerce(k, v) for k, v in overrides.items()}))


def parse_set_args(items: list[str]) -> dict[str, str]:
    """``["lr=1e-3", "hidden=[64,64]"]`` -> ``{"lr": "1e-3", "hidden": "[64,64]"}``."""
    out: dict[str, str] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects FIELD=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v
    return out
