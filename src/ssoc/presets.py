"""Named presets: the paper's Tables I-VI per environment, plus small checks on standard Gymnasium tasks.

Each preset is a set of overrides of :class:`ssoc.config.RunConfig`'s defaults (which are Table I, the
plain corridor). ``ssoc presets`` prints them; ``--set FIELD=VALUE`` on the command line overrides them.
"""

from __future__ import annotations

from typing import Any

from ssoc.config import ConfigError, RunConfig, apply_overrides

# Table I - 3D navigation environment (the RunConfig defaults); alpha_min 0.1, gamma_beta 0.95, K 10.
_CORRIDOR: dict[str, Any] = {
    "env": "ssoc/Corridor-v0",
    "algo": "ssoc",
    "lr": 3e-4,
    "gamma": 0.99,
    "buffer_size": 10_000,
    "tau": 0.005,
    "frame_stack": 10,
    "batch_size": 16,
    "alpha_min": 0.1,
    "gamma_beta": 0.95,
    "max_options": 3,
    "refit_first_beta": False,  # "only the first policy's termination function is not updated using BCE"
}

# The corridor with range finders (ssoc/CorridorRays-v0, docs/corridor.md): Table I except what vector observations
# change. One ray frame (no frame stack: the factory stacks only images; one frame is enough to drive, see
# tests/test_corridor_rays.py), the MLP encoder (an explicit "mlp"; "auto" picks it too for a flat float Box) with
# mlp_hidden 256-256. The paper's stop rule only (alpha < alpha_min; no option step budget): on the shipped maze
# option 1 drives it whole before alpha_min, and options 2-3 then never act, so they run to the step budget
# (notebook, rays).
_CORRIDOR_RAYS: dict[str, Any] = {
    **_CORRIDOR,
    "env": "ssoc/CorridorRays-v0",
    "frame_stack": 0,
    "encoder": "mlp",
    "mlp_hidden": (256, 256),
    "steps": 100_000,
    "eval_every": 5000,
}
# The campaign's hard rays corridor (docs/campaign.md, "Calibration"): the pixel task's turns and rewards, seen
# through 3 rays of 2.5 m, driven at 4 m/s, a new random maze every episode; evaluated every 2000 steps.
_HARD_RAYS: dict[str, Any] = {"layout": "random", "n_rays": 3, "ray_range": 2.5, "vehicle": {"speed": 4.0}}
_CORRIDOR_RAYS_HARD: dict[str, Any] = {**_CORRIDOR_RAYS, "env_kwargs": _HARD_RAYS, "eval_every": 2000, "steps": 40_000}
# The composition test on rays (notebook, rays): a new random maze every episode, and alpha_min 0.5 (not the paper's
# 0.1) so that option 1 stops while it still fails at some turns, leaving work for options 2 and 3; option 1's
# beta refit by BCE too (the paper skips that on the corridor; here it decided whether the options add up).
_CORRIDOR_RAYS_RANDOM: dict[str, Any] = {
    **_CORRIDOR_RAYS,
    "env_kwargs": {"layout": "random"},
    "alpha_min": 0.5,
    "refit_first_beta": True,
    "steps": 120_000,
}
# Beyond the paper (issue 15, notebook, rays, "Where the learned betas fail"): every nested beta, option 1's too, refit
# by BCE on a buffer D of 5000 rollout transitions instead of the paper's 1000. On the rays random mazes the options
# then added up in 2 of the 4 seeds that can show it (3.6x, 5.6x), as without it; with --set bce_steps=2000 in 3.
_COMPOSING: dict[str, Any] = {"refit_first_beta": True, "bce_rollout_transitions": 5000}
# Beyond the paper (notebook, rays, "Which classifier costs the length"): the buffer D above with 2000 BCE steps, and
# the earlier nested betas keep learning the states the later options bring (earlier_beta_td, refit_earlier_betas). On
# the rays random mazes, run to completion, the options then added up in the 13 seeds that can show it. With the paired
# check of each earlier-betas refit on 10 held-out starts (refit_check_episodes): on pixels (seed 1) an unchecked refit
# after option 2 undid what options 1..2 had learned.
_EARLIER_BETAS: dict[str, Any] = {
    **_COMPOSING,
    "bce_steps": 2000,
    "earlier_beta_td": True,
    "refit_earlier_betas": True,
    "refit_check_episodes": 10,
}
# Beyond the paper (notebook, pixels, "Buffer-D anchor"): the earlier-betas recipe with earlier_beta_anchor 1: each TD
# step of an earlier beta_{1..i} also fits its buffer D (rollouts of options 1..i alone). On pixel seed 2 TD alone
# starved option 2 (beta_1 fell below the threshold on option 1's own crashes); with the anchor it did not. On the rays
# mazes it passed 12 of 14 seeds, but drove fewer mazes to the end than the recipe without it (8 seeds). Both corridor
# versions use the paper's stop rule alone (alpha_min; no option step budget), an option with no update ended after 200k
# steps of its phase. Each earlier beta's refit is checked on its own (refit_check_scope per_level): on pixel seed 1
# the refit of beta_{1..2} after option 3 lengthened the episodes and beta_1's shortened them, and the check of both
# together undid both (notebook, pixels).
_ANCHORED: dict[str, Any] = {
    **_EARLIER_BETAS,
    "earlier_beta_anchor": 1.0,
    "refit_check_scope": "per_level",
    "steps": 3_000_000,
    "option_max_steps": 3_000_000,
    "option_idle_steps": 200_000,
}
# What turns a pixel corridor preset into its range-finder version (with env set to the ...Rays-v0 id).
CORRIDOR_RAYS_OVERRIDES: dict[str, Any] = {
    k: _CORRIDOR_RAYS[k] for k in ("frame_stack", "encoder", "mlp_hidden", "eval_every")
}

# Table III - Atari River Raid (ssoc/RiverRaid-v0): K 4, alpha_min 0.01, gamma_beta 0.95, Nature-DQN CNN.
_RIVERRAID: dict[str, Any] = {
    **_CORRIDOR,
    "env": "ssoc/RiverRaid-v0",
    "encoder": "nature",
    "frame_stack": 4,
    "alpha_min": 0.01,
    "gamma_beta": 0.95,
    "buffer_tail": 25,  # "we store only the last 25 time steps in the replay buffer"
    "refit_first_beta": True,  # only the 3D navigation setting keeps option 1's beta without the BCE refit
    # The paper's target entropy, H_bar = -dim(A) (Sec. III, after the alpha loss), is below any policy's entropy,
    # so alpha falls monotonically and every option reaches alpha_min: for a discrete policy (entropy >= 0) any
    # negative target does that; we take -1 (the action is one number). Not discrete SAC's usual
    # 0.98 * log|A|, nor the 0.2 * log|A| used before (notebook, early comparisons: with it alpha settled near 0.1,
    # above alpha_min, and SSOC's option 1 never ended).
    "target_entropy": -1.0,
}
# Table IV - Gym-Duckietown (ssoc/Duckietown-v0): buffer 10^3, K 4, the paper's encoder with a 2x2 third 2D conv
# and seven 1D convs for the 90x160 input; policy tanh * 5 (the env's steer_scale); sampled actions at eval.
_DUCKIETOWN: dict[str, Any] = {
    **_CORRIDOR,
    "env": "ssoc/Duckietown-v0",
    "encoder": "image",
    "buffer_size": 1000,
    "frame_stack": 4,
    "alpha_min": 0.01,
    "gamma_beta": 0.95,
    "conv_kernels": (5, 3, 2),
    "temporal_layers": 7,
    "max_options": 2,
    "eval_deterministic": False,
    "refit_first_beta": True,
}

PRESETS: dict[str, dict[str, Any]] = {
    "corridor": {**_CORRIDOR, "steps": 300_000},
    # the paper's corridor with the larger buffer D (above); steps: room for 3 options by the alpha_min rule alone
    "corridor-d5000": {**_CORRIDOR, **_COMPOSING, "steps": 1_000_000},
    # the same with the earlier betas retrained (above), stopped by the paper's alpha_min rule alone; an option that
    # the earlier ones hand too few states to make one update in 200k steps (the rays budget) ends and is discarded
    "corridor-earlier-betas": {
        **_CORRIDOR,
        **_EARLIER_BETAS,
        "steps": 3_000_000,
        "option_max_steps": 3_000_000,
        "option_idle_steps": 200_000,
    },
    "corridor-anchored": {**_CORRIDOR, **_ANCHORED},
    "corridor-4": {**_CORRIDOR, "max_options": 4, "steps": 400_000},
    "corridor-4-no-plus-one": {**_CORRIDOR, "max_options": 4, "steps": 400_000, "inter_option_reward": False},
    # Table II - colour corridor
    "corridor-color": {
        **_CORRIDOR,
        "env": "ssoc/CorridorColor-v0",
        "alpha_min": 0.01,
        "gamma_beta": 0.9,
        "steps": 400_000,
    },
    # Instruction task: Table I except K = 20, gamma_beta = 0.95, t_min = 16, 2 options.
    "corridor-instruction": {
        **_CORRIDOR,
        "env": "ssoc/CorridorInstruction-v0",
        "frame_stack": 20,
        "gamma_beta": 0.95,
        "t_min": 16,
        "max_options": 2,
        "steps": 300_000,
    },
    # Table V - arrow-goal corridor; no +1 inter-option reward for this task (paper). t_min = 16 as the
    # instruction task, the only place the paper gives it (goal terminations, wrong goal = failure, hold everywhere).
    "corridor-arrows": {
        **_CORRIDOR,
        "env": "ssoc/CorridorArrows-v0",
        "buffer_size": 1000,
        "frame_stack": 4,
        "alpha_min": 0.01,
        "gamma_beta": 0.95,
        "t_min": 16,
        "inter_option_reward": False,
        "steps": 300_000,
    },
    # Baselines. Soft Option Critic on the corridor, Table I, as many options as the SSOC run it is compared with.
    "corridor-soc": {**_CORRIDOR, "algo": "soc", "max_options": 3, "steps": 300_000},
    "corridor-4-soc": {**_CORRIDOR, "algo": "soc", "max_options": 4, "steps": 400_000},
    # SAC + HER + prioritized replay on the instruction task: Table I except K = 20.
    "corridor-instruction-her": {
        **_CORRIDOR,
        "env": "ssoc/CorridorInstruction-v0",
        "algo": "sac-her",
        "frame_stack": 20,
        "steps": 300_000,
    },
    # Range-finder corridor (minutes per run): SSOC with 3 options, SAC, and SOC with as many options.
    "corridor-rays": {**_CORRIDOR_RAYS},
    "corridor-rays-sac": {**_CORRIDOR_RAYS, "algo": "sac"},
    "corridor-rays-soc": {**_CORRIDOR_RAYS, "algo": "soc", "max_options": 3},
    # The instruction task with range finders (the instruction one-hot ends the vector): the pixel presets'
    # task settings, SSOC with 2 options and SAC + HER + PER, for the comparison at rays cost.
    "corridor-instruction-rays": {
        **_CORRIDOR_RAYS,
        "env": "ssoc/CorridorInstructionRays-v0",
        "t_min": 16,
        "max_options": 2,
        "steps": 300_000,
        "her_goal_key": "tail:3",  # read by sac-her only: `--algo sac-her` on this env's default preset works
    },
    "corridor-instruction-rays-her": {
        **_CORRIDOR_RAYS,
        "env": "ssoc/CorridorInstructionRays-v0",
        "algo": "sac-her",
        "her_goal_key": "tail:3",
        "steps": 300_000,
    },
    "corridor-rays-random": {**_CORRIDOR_RAYS_RANDOM},
    "corridor-rays-random-sac": {**_CORRIDOR_RAYS_RANDOM, "algo": "sac"},
    "corridor-rays-random-d5000": {**_CORRIDOR_RAYS_RANDOM, **_COMPOSING},
    "corridor-rays-random-earlier-betas": {**_CORRIDOR_RAYS_RANDOM, **_EARLIER_BETAS},
    "corridor-rays-random-anchored": {
        **_CORRIDOR_RAYS_RANDOM,
        **_ANCHORED,
        "steps": 1_000_000,
        "option_max_steps": 1_000_000,
    },
    # --- The campaign's cheap proxies (docs/campaign.md) ---
    # The hard range-finder corridor: a new random maze every episode, 3 rays of 2.5 m, the car at 4 m/s (the
    # paper's 2). Calibrated so that SAC is below the maze's end at 20k steps (seed 0: 0.75 success); the shipped
    # 16 rays of 8 m are driven to the end by SAC at 5k steps, so no learning speed could show there.
    "corridor-rays-hard": {**_CORRIDOR_RAYS_HARD},
    "corridor-rays-hard-sac": {**_CORRIDOR_RAYS_HARD, "algo": "sac"},
    "corridor-rays-hard-soc": {**_CORRIDOR_RAYS_HARD, "algo": "soc", "max_options": 3},
    # our best recipe on it (as corridor-rays-random-anchored: alpha_min 0.5, every beta refit, anchored TD)
    "corridor-rays-hard-anchored": {
        **_CORRIDOR_RAYS_RANDOM,
        **_ANCHORED,
        "env_kwargs": _HARD_RAYS,
        "eval_every": 2000,
        "steps": 40_000,
    },  # fmt: skip
    "corridor-rays-hard-4": {**_CORRIDOR_RAYS_HARD, "max_options": 4},
    "corridor-rays-hard-4-no-plus-one": {**_CORRIDOR_RAYS_HARD, "max_options": 4, "inter_option_reward": False},
    "corridor-rays-hard-4-soc": {**_CORRIDOR_RAYS_HARD, "algo": "soc", "max_options": 4},
    # --- External testbeds (optional extras; see docs/envs.md) ---
    # Table III - Atari River Raid: Nature-DQN CNN, discrete SAC, only the last 25 steps of each episode kept.
    "riverraid": {**_RIVERRAID, "max_options": 2, "steps": 400_000},
    "riverraid-3": {**_RIVERRAID, "max_options": 3, "steps": 600_000},
    "riverraid-sac": {**_RIVERRAID, "algo": "sac-discrete", "steps": 400_000},
    "riverraid-soc": {**_RIVERRAID, "algo": "soc", "max_options": 2, "steps": 400_000},
    "riverraid-3-soc": {**_RIVERRAID, "algo": "soc", "max_options": 3, "steps": 600_000},
    # Table IV - Duckietown lane keeping, 2 options; actions sampled at evaluation too.
    "duckietown": {**_DUCKIETOWN, "steps": 300_000},
    "duckietown-no-plus-one": {**_DUCKIETOWN, "inter_option_reward": False, "steps": 300_000},
    "duckietown-sac": {**_DUCKIETOWN, "algo": "sac", "steps": 300_000},
    # Table VI - Duckietown with arrow signs, 3 goals: K = 6, gamma_beta = 0.97. Table VI lists only the SAC
    # settings. No +1 reward as the paper's corridor arrow task; t_min = 16 as its
    # instruction task (the only place the paper gives it); 2 options is our choice. The paper's crop (kept
    # here) cuts the arrow glyphs and leaves the signs' AprilTags (docs/envs.md); env_kwargs
    # {"crop_rows": [0, 90]} keeps the glyphs.
    "duckietown-arrows": {
        **_DUCKIETOWN,
        "env": "ssoc/DuckietownArrows-v0",
        "frame_stack": 6,
        "gamma_beta": 0.97,
        "t_min": 16,
        "inter_option_reward": False,
        "steps": 300_000,
    },
    # `make demo`: SSOC trained to completion on the rays corridor (the composition-test preset, seed 0: three
    # options end by alpha_min after ~75k steps; a few minutes on one core), evaluated in the 3D view.
    "demo": {
        **_CORRIDOR_RAYS_RANDOM,
        "steps": 100_000,
        "eval_every": 0,
        "eval_episodes": 5,
        "checkpoint_every": 10_000,
        "log_every": 1000,
        "threads": 1,  # small MLPs: a second intra-op thread only adds overhead
    },
    # The earlier demo on the pixel corridor (`ssoc demo --preset demo-pixels`): the paper's networks with K = 4
    # and small budgets, so that three options finish in minutes; it shows the machinery, not a trained driver.
    "demo-pixels": {
        **_CORRIDOR,
        "frame_stack": 4,
        "steps": 4500,
        "max_options": 3,
        "learning_starts": 200,
        "option_max_steps": 1500,
        "alpha_min": 0.3,
        "lr": 1e-3,
        "bce_rollout_transitions": 400,
        "bce_steps": 100,
        "eval_every": 0,
        "eval_episodes": 3,
        "checkpoint_every": 2000,
        "log_every": 250,
    },
    # Standard tasks to check the SAC implementation.
    "pendulum": {
        "env": "Pendulum-v1",
        "algo": "sac",
        "frame_stack": 0,
        "batch_size": 256,
        "buffer_size": 100_000,
        "learning_starts": 1000,
        "lr": 1e-3,
        "hidden": (256,),
        "mlp_hidden": (256,),
        "steps": 20_000,
        "eval_every": 5000,
        "eval_episodes": 50,
        "checkpoint_every": 10_000,
    },
    "cartpole": {
        "env": "CartPole-v1",
        "algo": "sac-discrete",
        "frame_stack": 0,
        "batch_size": 64,
        "buffer_size": 100_000,
        "learning_starts": 1000,
        "lr": 3e-4,
        "target_entropy_scale": 0.3,
        "hidden": (256,),
        "mlp_hidden": (256,),
        "steps": 50_000,
        "eval_every": 2500,
        "eval_episodes": 10,
        "checkpoint_every": 10_000,
    },
}

# The colour and arrow tasks with range finders: their pixel presets with the rays corridor's vector settings.
# The arrow task's goal one-hot ends the vector: sac-her reads it by her_goal_key (SSOC ignores the field).
for _task, _env, _goal in (
    ("corridor-color", "ssoc/CorridorColorRays-v0", {}),
    ("corridor-arrows", "ssoc/CorridorArrowsRays-v0", {"her_goal_key": "tail:2"}),
):
    PRESETS[f"{_task}-rays"] = {**PRESETS[_task], **CORRIDOR_RAYS_OVERRIDES, "env": _env, **_goal}

# The colour and arrow tasks with range finders on a new random maze of their kind every episode (campaign figures
# navigation_4 and arrow_env), and their SAC arms; the budget and evaluation grid as calibrated (docs/campaign.md).
for _task in ("corridor-color-rays", "corridor-arrows-rays"):
    _random = {**PRESETS[_task], "env_kwargs": {"layout": "random"}, "steps": 30_000, "eval_every": 2000}
    PRESETS[f"{_task}-random"] = _random
    PRESETS[f"{_task}-random-sac"] = {**_random, "algo": "sac"}

# Duckietown on the lane-state vector (ssoc/Duckietown*State-v0, docs/envs.md): Tables IV / VI with an MLP on one
# state and no frame stack (the image encoder's kernels and 1D layers do not apply). The campaign's cheap Duckietown.
_DT_STATE: dict[str, Any] = {
    **{k: v for k, v in _DUCKIETOWN.items() if k not in ("conv_kernels", "temporal_layers")},
    "encoder": "mlp",
    "frame_stack": 0,
    "mlp_hidden": (256, 256),
    "eval_every": 5000,
    "steps": 40_000,
}  # fmt: skip  (the budget and evaluation grid as calibrated: docs/campaign.md)
PRESETS["duckietown-state"] = {**_DT_STATE, "env": "ssoc/DuckietownState-v0"}
PRESETS["duckietown-state-no-plus-one"] = {**PRESETS["duckietown-state"], "inter_option_reward": False}
PRESETS["duckietown-state-sac"] = {**PRESETS["duckietown-state"], "algo": "sac"}
PRESETS["duckietown-arrows-state"] = {
    **_DT_STATE, "env": "ssoc/DuckietownArrowsState-v0", "gamma_beta": 0.97, "t_min": 16,
    "inter_option_reward": False, "her_goal_key": "tail:3",
}  # fmt: skip
PRESETS["duckietown-arrows-state-sac"] = {**PRESETS["duckietown-arrows-state"], "algo": "sac"}

# Beyond the paper (issue 40): navigation_3's setting with the stop rule that follows the evaluations
# (ssoc.agents.ssoc.stop): not measured yet; the paper presets keep alpha_min.
PRESETS["corridor-rays-hard-plateau"] = {**PRESETS["corridor-rays-hard"], "stop_rule": "plateau"}

# River Raid on the console's RAM (ssoc/RiverRaidRAM-v0): Table III with an MLP on the 128 bytes instead of the
# Nature CNN on 4 stacked screens; the same actions, crash reward and tail storage. The campaign's cheap River Raid.
for _name in ("riverraid", "riverraid-3", "riverraid-sac", "riverraid-soc", "riverraid-3-soc"):
    PRESETS[_name.replace("riverraid", "riverraid-ram", 1)] = {
        **PRESETS[_name], "env": "ssoc/RiverRaidRAM-v0", "encoder": "mlp", "frame_stack": 0,
        "mlp_hidden": (256, 256), "eval_every": 10_000,
    }  # fmt: skip

DEFAULT_PRESET_FOR_ENV = {
    "ssoc/Corridor-v0": "corridor",
    "ssoc/CorridorColor-v0": "corridor-color",
    "ssoc/CorridorInstruction-v0": "corridor-instruction",
    "ssoc/CorridorArrows-v0": "corridor-arrows",
    "ssoc/CorridorRays-v0": "corridor-rays",
    "ssoc/CorridorInstructionRays-v0": "corridor-instruction-rays",
    "ssoc/CorridorColorRays-v0": "corridor-color-rays",
    "ssoc/CorridorArrowsRays-v0": "corridor-arrows-rays",
    "ssoc/RiverRaid-v0": "riverraid",
    "ssoc/RiverRaidRAM-v0": "riverraid-ram",
    "ssoc/Duckietown-v0": "duckietown",
    "ssoc/DuckietownArrows-v0": "duckietown-arrows",
    "ssoc/DuckietownState-v0": "duckietown-state",
    "ssoc/DuckietownArrowsState-v0": "duckietown-arrows-state",
    "Pendulum-v1": "pendulum",
    "CartPole-v1": "cartpole",
}


def get_preset(name: str) -> dict[str, Any]:
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; known: {', '.join(sorted(PRESETS))}")
    return dict(PRESETS[name])


def build_config(preset: str | None, overrides: dict[str, Any] | None = None) -> RunConfig:
    """RunConfig from a preset name (or the defaults) with field overrides applied on top."""
    cfg = RunConfig()
    if preset is not None:
        cfg = apply_overrides(cfg, get_preset(preset))
    return apply_overrides(cfg, overrides or {})
