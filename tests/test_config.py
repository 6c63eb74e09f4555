import pytest

from ssoc.config import (
    FIELD_RULES,
    RESUMABLE_FIELDS,
    ConfigError,
    RunConfig,
    apply_overrides,
    apply_resume_overrides,
    check_start_jitter,
    field_names,
    heldout_env_kwargs,
    parse_set_args,
    unread_fields,
    validate_config,
    with_start_jitter,
)
from ssoc.errors import UserError
from ssoc.presets import PRESETS, build_config


def test_set_strings_are_parsed_to_the_field_types():
    cfg = apply_overrides(RunConfig(), parse_set_args(["lr=1e-3", "hidden=[64, 32]", "refit_first_beta=yes",
                                                       "buffer_tail=none", "steps=2e4"]))  # fmt: skip
    assert cfg.lr == 1e-3 and tuple(cfg.hidden) == (64, 32) and cfg.refit_first_beta is True
    assert cfg.buffer_tail is None and cfg.steps == 20000 and isinstance(cfg.steps, int)


def test_choice_fields_accept_surrounding_spaces_and_reject_others():
    cfg = apply_overrides(RunConfig(), {"beta_td_next_action": " stored "})
    assert cfg.beta_td_next_action == "stored"
    with pytest.raises(ConfigError, match="expected one of"):
        apply_overrides(RunConfig(), {"beta_td_next_action": "Stored"})


# ------------------------------------------------------------------ validation (FIELD_RULES, consistency_errors)
def test_every_field_has_a_rule_and_every_default_and_preset_passes_it():
    missing = [n for n in field_names() if n not in FIELD_RULES]
    assert not missing, f"give these fields a rule in ssoc.config.FIELD_RULES: {missing}"
    assert set(FIELD_RULES) <= set(field_names())
    validate_config(RunConfig())
    for name in PRESETS:
        build_config(name)


def test_resume_overrides_take_only_resumable_fields_and_validate_them():
    assert set(RESUMABLE_FIELDS) <= set(FIELD_RULES) and all(RESUMABLE_FIELDS.values())  # each with its reason
    cfg = apply_resume_overrides(RunConfig(), {"lr": "1e-4", "gradient_steps": "2", "bce_steps": 7})
    assert (cfg.lr, cfg.gradient_steps, cfg.bce_steps) == (1e-4, 2, 7)
    for bad, message in [({"gamma": 0.9}, "cannot change gamma"), ({"eval_deterministic": False}, "cannot change"),
                         ({"lr": 0}, "bad value for lr: 0.0"), ({"nope": 1}, "unknown config field")]:  # fmt: skip
        with pytest.raises(ConfigError, match=message):
            apply_resume_overrides(RunConfig(), bad)


@pytest.mark.parametrize(
    "field, value",
    [
        ("steps", -5), ("steps", 0), ("batch_size", 0), ("buffer_size", 0), ("lr", -1), ("lr", 0), ("lr", "inf"),
        ("gamma", 1.5), ("gamma", "nan"), ("tau", 2), ("tau", -0.1), ("gamma_beta", 1.01), ("beta_threshold", -1),
        ("her_per_alpha", 2), ("her_per_beta0", -0.5), ("her_per_eps", 0), ("alpha_min", 0), ("alpha_min", 1.5),
        ("t_min", -1), ("learning_starts", -1), ("buffer_tail", 0), ("oracle_continuations", 0),
        ("oracle_horizon", -1), ("max_options", 0), ("eval_episodes", -1), ("bce_steps", 0), ("bce_batch_size", 0),
        ("bce_rollout_transitions", 0), ("init_alpha", 0), ("seed", -1), ("train_every", 0), ("gradient_steps", 0),
        ("hidden", "[64, 0]"), ("mlp_hidden", "[-1]"), ("frame_stack", -1), ("checkpoint_every", 0),
        ("soc_option_temperature", 0), ("target_entropy", "nan"), ("device", "gpu"), ("algo", "dqn"),
        ("encoder", "resnet"), ("env", " "), ("video_fps", 0), ("her_info_key", ""),
    ],
)  # fmt: skip
def test_out_of_range_values_are_refused(field, value):
    with pytest.raises(ConfigError, match=f"bad value for {field}: .*allowed: "):
        apply_overrides(RunConfig(), {field: value})


@pytest.mark.parametrize(
    "overrides",
    [
        {"gamma": 0, "tau": 1, "gamma_beta": 1, "beta_threshold": 0, "her_per_alpha": 1},
        {"alpha_min": 1.0, "init_alpha": 2.0},
        {"buffer_tail": "none", "learning_starts": 0, "t_min": 0, "oracle_horizon": 0, "temporal_layers": 0},
        {"eval_every": 0, "eval_episodes": 0, "log_every": 0, "threads": 0, "frame_stack": 0, "encoder": "mlp"},
        {"target_entropy": -1.5, "her_success_reward": "none", "device": "cuda:1", "hidden": "[]"},
    ],
)
def test_edge_values_are_accepted(overrides):
    apply_overrides(RunConfig(), overrides)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"batch_size": 64, "buffer_size": 32}, "batch_size (64) is larger than buffer_size (32)"),
        ({"encoder": "image", "frame_stack": 0}, "encoder 'image' needs stacked frames"),
        ({"encoder": "nature", "frame_stack": 0}, "encoder 'nature' needs stacked frames"),
        ({"conv_kernels": "[5, 3]"}, "need one length (got 3, 2, 3)"),
        ({"eval_every": 100, "eval_episodes": 0}, "eval_every 100 needs eval_episodes >= 1"),
        ({"algo": "ssoc", "alpha_min": 1.0}, "alpha_min (1) must be below init_alpha (1)"),
        ({"ssoc_oracle": "select", "gamma_beta": 1.0}, "ssoc_oracle needs gamma_beta < 1"),
    ],
)
def test_inconsistent_fields_are_refused(overrides, message):
    with pytest.raises(ConfigError) as e:
        apply_overrides(RunConfig(), overrides)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_rules_between_fields_that_do_not_apply():
    apply_overrides(RunConfig(), {"encoder": "mlp", "conv_kernels": "[5]"})  # the conv sizes are not used
    apply_overrides(RunConfig(), {"algo": "sac", "alpha_min": 1.0})  # alpha_min is SSOC's
    apply_overrides(RunConfig(), {"ssoc_oracle": "select", "gamma_beta": 1.0, "oracle_horizon": 20})


def test_every_bad_value_is_named_on_one_line_and_configs_from_anywhere_are_checked():
    with pytest.raises(ConfigError) as e:
        RunConfig.from_dict({"batch_size": 0, "lr": -1})
    msg = str(e.value)
    assert "batch_size: 0" in msg and "lr: -1.0" in msg and "\n" not in msg
    with pytest.raises(ConfigError, match="bad value for steps: '5'"):  # built directly: types are checked too
        validate_config(RunConfig(steps="5"))
    with pytest.raises(ConfigError, match="bad value for gamma"):
        build_config("pendulum", {"gamma": 1.5})


def test_unread_fields_are_those_set_away_from_the_defaults_for_other_algorithms():
    sac = apply_overrides(RunConfig(), {"algo": "sac", "alpha_min": 0.5, "t_min": 0, "her_per_alpha": 0.3})
    assert unread_fields(sac, ["alpha_min", "t_min", "her_per_alpha", "lr"]) == ["alpha_min", "her_per_alpha"]
    ssoc = apply_overrides(RunConfig(), {"train_every": 4, "max_options": 2})
    assert unread_fields(ssoc, ["train_every", "max_options"]) == ["train_every"]
    assert FIELD_RULES["alpha_min"].algos == ("ssoc",) and FIELD_RULES["lr"].algos is None


def test_with_start_jitter_copies_the_config_and_refuses_bad_input():
    """The one place that turns a run's corridor starts by +-J degrees for evaluation (``ssoc eval`` and the
    option-prefix script both use it): a copy with the other env kwargs kept, the run's own config untouched."""
    cfg = RunConfig(env="ssoc/CorridorRays-v0", env_kwargs={"start": 0})
    jittered = with_start_jitter(cfg, 3)
    assert jittered.env_kwargs == {"start": 0, "start_heading_jitter_deg": 3.0}
    assert cfg.env_kwargs == {"start": 0} and jittered is not cfg
    assert with_start_jitter(cfg, 0).env_kwargs == {"start": 0, "start_heading_jitter_deg": 0.0}  # fixed starts
    assert cfg.eval_start_jitter_deg == 3.0 and heldout_env_kwargs(cfg) == {"start": 0, "start_heading_jitter_deg": 3.0}
    own = RunConfig(env="ssoc/CorridorRays-v0", env_kwargs={"start_heading_jitter_deg": 7.0})
    assert heldout_env_kwargs(own) == {"start_heading_jitter_deg": 7.0}  # the run's env_kwargs take precedence
    assert heldout_env_kwargs(RunConfig(env="ssoc/CorridorRays-v0", eval_start_jitter_deg=0.0)) == {}
    assert heldout_env_kwargs(RunConfig(env="Pendulum-v1", algo="sac")) == {}  # no corridor, no such start
    for bad in (-1, 45.5, True, "3"):
        with pytest.raises(UserError, match=r"--start-jitter must be in \[0, 45\] degrees"):
            with_start_jitter(cfg, bad)
    assert check_start_jitter(45) == 45.0
    with pytest.raises(UserError, match="--start-jitter needs a corridor-family env; the run uses Pendulum-v1"):
        with_start_jitter(RunConfig(env="Pendulum-v1", algo="sac"), 3)


def test_importing_the_config_imports_no_torch():
    """The wire format and its typed views (ssoc.specs) load without torch or any agent (issue 39)."""
    import subprocess
    import sys

    code = "import ssoc.config, sys; print([m for m in sys.modules if m == 'torch' or m.startswith('ssoc.agents')])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"
