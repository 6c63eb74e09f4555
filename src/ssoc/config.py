"""Run configuration: one flat dataclass that every preset fills in and every CLI flag can override."""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

from ssoc.agents.sac import SACConfig
from ssoc.errors import UserError
from ssoc.nets import EncoderConfig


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
    refit_first_beta: bool = False  # the corridor paper setting does not refit option 1's beta
    bce_rollout_transitions: int = 1000  # buffer D of Algorithm 1 (paper: at most 1000)
    bce_steps: int = 500
    bce_batch_size: int = 64
    bce_success_label: Literal["zero", "drop"] = "zero"  # truncated rollouts: label 0, or left out ("drop")
    t_min: int = 0  # minimum steps an option runs before switching (goal tasks: 16)
    goal_terminations: bool = False  # wrong-goal = termination, correct goal = non-termination for beta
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
    soc_termination_margin: float = 0.01  # xi of the termination loss beta (Q_Omega - V_Omega + xi)
    # SAC + HER + prioritized replay baseline (algo sac-her)
    her_relabel: bool = True  # False: SAC + prioritized replay only
    her_goal_key: str = "auto"  # observation entry holding the goal one-hot; auto: "instruction" or "goal"
    her_info_key: str = "goal_reached"  # info entry naming the goal reached (None: no goal reached)
    her_success_reward: float | None = None  # None: env_kwargs["goal_reward"], else +1
    her_wrong_goal_reward: float | None = None  # None: env_kwargs["wrong_goal_reward"], else -0.5
    her_per_alpha: float = 0.6  # priority exponent (Schaul et al. 2015)
    her_per_beta0: float = 0.4  # importance-sampling exponent, annealed to 1 over the run
    her_per_eps: float = 1e-6  # p_i = |td_i| + eps
    # evaluation, logging, checkpoints
    eval_every: int = 10_000
    eval_episodes: int = 5
    eval_deterministic: bool = True  # policy mean; Duckietown presets sample
    checkpoint_every: int = 10_000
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

# Fields added after runs existed, with the behaviour those older runs had: a config.json that lacks the field
# resumes with this value rather than today's default (see ssoc.trainer.load_run_config). All of them concern
# SSOC's termination learning, so other algorithms' runs are not warned about them.
LEGACY_VALUES: dict[str, Any] = {
    "beta_td_on_all_steps": False,
    "beta_td_next_action": "stored",
    "ssoc_selection": "top_down",
    "ssoc_warmup": "env",
}


def field_names() -> list[str]:
    return [f.name for f in dataclasses.fields(RunConfig)]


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
                f = float(s)
                if f != int(f):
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
        if not isinstance(value, list | tuple):
            raise ConfigError(f"bad value for {name}: {value!r} (expected a list)")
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
        if isinstance(value, bool) or not float(value).is_integer():
            raise ConfigError(f"bad value for {name}: {value!r} (expected an integer)")
        return int(value)
    if base is float:
        return float(value)
    return value


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp).replace("typing.", ""))


def apply_overrides(cfg: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """A copy of ``cfg`` with ``overrides`` applied; unknown fields raise :class:`ConfigError`."""
    known = set(field_names())
    unknown = [k for k in overrides if k not in known]
    if unknown:
        raise ConfigError(f"unknown config field(s): {', '.join(sorted(unknown))} (see `ssoc presets --fields`)")
    return dataclasses.replace(cfg, **{k: _coerce(k, v) for k, v in overrides.items()})


def parse_set_args(items: list[str]) -> dict[str, str]:
    """``["lr=1e-3", "hidden=[64,64]"]`` -> ``{"lr": "1e-3", "hidden": "[64,64]"}``."""
    out: dict[str, str] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects FIELD=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v
    return out
