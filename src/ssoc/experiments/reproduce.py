"""The paper's experiments, each a named set of arms (algorithm + preset), seeds and a step budget.

``ssoc reproduce NAME`` runs the sweep into ``OUT/NAME`` (resumable), then writes the figure and the summary
table. The paper plots the mean of 5 seeds with a band of +- std/2. The paper does not state its step budgets;
the ``steps`` below are ours (see docs/results.md for what was run and on which machine).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ssoc.errors import UserError
from ssoc.experiments.sweep import Arm


@dataclass(frozen=True)
class Experiment:
    name: str
    figure: str  # the paper's figure this reproduces
    claim: str
    arms: tuple[Arm, ...]
    steps: int
    seeds: int = 5
    metric: str = "episode_length"
    extra_metrics: tuple[str, ...] = field(default_factory=tuple)


def _sac(preset: str, algo: str = "sac") -> Arm:
    return Arm(algo, algo, preset)


EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in [
        Experiment(
            "corridor-3", "Fig. navigation_3", "SSOC with 3 options survives longer than SAC and SOC on the corridor",
            (Arm("ssoc", "ssoc", "corridor"), _sac("corridor"), Arm("soc", "soc", "corridor-soc")), 300_000,
        ),
        Experiment(
            "corridor-4", "Fig. policy_4", "SSOC with 4 options beats SAC and SOC on the corridor",
            (Arm("ssoc", "ssoc", "corridor-4"), _sac("corridor-4"),
             Arm("soc", "soc", "corridor-soc", {"max_options": 4})), 400_000,
        ),
        Experiment(
            "corridor-color-3", "Fig. navigation_4", "SSOC (3 options) learns the colour cues better than SAC",
            (Arm("ssoc", "ssoc", "corridor-color"), _sac("corridor-color")), 400_000,
            extra_metrics=("success",),
        ),
        # The same comparisons on the range-finder corridors (ssoc/Corridor*Rays-v0): not in the paper, minutes per
        # run. On the instruction task the SAC + HER arm relabels the flat vector's tail (her_goal_key="tail:3").
        Experiment(
            "corridor-rays-3", "(rays) Fig. navigation_3", "As corridor-3, with range finders instead of pixels",
            (Arm("ssoc", "ssoc", "corridor-rays"), Arm("sac", "sac", "corridor-rays-sac"),
             Arm("soc", "soc", "corridor-rays-soc")), 100_000,
        ),
        Experiment(
            "corridor-rays-4", "(rays) Fig. policy_4", "As corridor-4, with range finders instead of pixels",
            (Arm("ssoc", "ssoc", "corridor-rays", {"max_options": 4}), Arm("sac", "sac", "corridor-rays-sac"),
             Arm("soc", "soc", "corridor-rays-soc", {"max_options": 4})), 130_000,
        ),
        Experiment(
            "corridor-color-rays-3", "(rays) Fig. navigation_4", "As corridor-color-3, range finders + cue colours",
            (Arm("ssoc", "ssoc", "corridor-color-rays"), _sac("corridor-color-rays")), 100_000,
            extra_metrics=("success",),
        ),
        Experiment(
            "corridor-arrows-rays", "(rays) Fig. arrow_env", "As corridor-arrows, range finders + goal one-hot",
            (Arm("ssoc", "ssoc", "corridor-arrows-rays"), _sac("corridor-arrows-rays")), 100_000,
            extra_metrics=("success", "episode_return"),
        ),
        Experiment(
            "corridor-instruction-rays", "(rays) Fig. goal_navigation_plot",
            "As corridor-instruction, range finders + instruction one-hot",
            (Arm("ssoc", "ssoc", "corridor-instruction-rays"),
             Arm("sac-her", "sac-her", "corridor-instruction-rays-her")), 100_000,
            extra_metrics=("success", "episode_return"),
        ),
        Experiment(
            "duckietown-2", "Fig. duckie_results", "SSOC (2 options) stays on the road longer than SAC",
            (Arm("ssoc", "ssoc", "duckietown"), _sac("duckietown")), 200_000,
        ),
        Experiment(
            "riverraid-2", "Fig. atari_soc", "SSOC (2 options) survives longer than discrete SAC and SOC",
            (Arm("ssoc", "ssoc", "riverraid"), _sac("riverraid", "sac-discrete"), Arm("soc", "soc", "riverraid-soc")),
            500_000,
        ),
        Experiment(
            "riverraid-3", "Fig. river_raid_3", "SSOC (3 options) survives longer than SOC with 3 options",
            (Arm("ssoc", "ssoc", "riverraid-3"), Arm("soc", "soc", "riverraid-soc", {"max_options": 3})), 500_000,
        ),
        Experiment(
            "corridor-arrows", "Fig. arrow_env", "SSOC reaches the arrow-indicated goal (no inter-option reward)",
            (Arm("ssoc", "ssoc", "corridor-arrows"), _sac("corridor-arrows")), 300_000,
            extra_metrics=("success", "episode_return"),
        ),
        Experiment(
            "corridor-instruction", "Fig. goal_navigation_plot",
            "SSOC (2 options, t_min 16, K 20) beats SAC + HER + prioritized replay on the instruction task",
            (Arm("ssoc", "ssoc", "corridor-instruction"), Arm("sac-her", "sac-her", "corridor-instruction-her")),
            300_000, extra_metrics=("success", "episode_return"),
        ),
        Experiment(
            "duckietown-arrows", "Fig. Duckie_Instr_Result", "SSOC reaches the goal among three in Duckietown",
            (Arm("ssoc", "ssoc", "duckietown-arrows"), _sac("duckietown-arrows")), 300_000,
            extra_metrics=("success", "episode_return"),
        ),
        Experiment(
            "ablation-corridor-4", "Fig. ablations", "Without the +1 reward SSOC (4 options) learns slower",
            (Arm("ssoc", "ssoc", "corridor-4"), Arm("ssoc-no-plus-one", "ssoc", "corridor-4-no-plus-one")), 400_000,
        ),
        Experiment(
            "ablation-duckietown", "Fig. Duckie_ablation", "Without the +1 inter-option reward SSOC does worse",
            (Arm("ssoc", "ssoc", "duckietown"), Arm("ssoc-no-plus-one", "ssoc", "duckietown-no-plus-one")), 200_000,
        ),
    ]
}  # fmt: skip


def get_experiment(name: str) -> Experiment:
    if name not in EXPERIMENTS:
        raise UserError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]
