import pytest

from ssoc.config import ConfigError, RunConfig, apply_overrides, parse_set_args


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
