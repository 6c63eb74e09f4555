"""The paper's experiments, each a named set of arms (algorithm + preset), seeds and a step budget.

``ssoc reproduce NAME`` runs the sweep into ``OUT/NAME`` (resumable), then writes the figure and the summary
table. The paper plots the mean of 5 seeds with a band of +- std/2. The paper does not state its step budgets;
the ``steps`` below are ours (see docs/results.md for what was run and on which machine).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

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
    # The campaign (docs/campaign.md): the paper's figure label, the observation, the measure the verdict reads
    # (ssoc.experiments.verdict; the first arm is the subject, the others its comparators) and why this budget
    label: str | None = None
    observation: str = "pixels"
    verdict_metric: str = "eval_length"
    budget_reason: str = ""
    # other SSOC arms (our recipes beyond the paper): judged against the comparators beside the subject, not
    # comparators themselves (the claim is about SSOC against the baselines)
    variants: tuple[str, ...] = ()

    @property
    def subject(self) -> str:
        return self.arms[0].label

    @property
    def comparators(self) -> list[str]:
        return [a.label for a in self.arms[1:] if a.label not in self.variants]


def _sac(preset: str, algo: str = "sac") -> Arm:
    return Arm(algo, algo, preset)


# The campaign: every figure of the paper on observations this machine can afford (docs/campaign.md). Each is named
# by its figure label; the verdict rule is ssoc.experiments.verdict's, written down before the runs.
_HARD = "hard rays: random mazes, 3 rays of 2.5 m, 4 m/s"
_HARD_BUDGET = (
    "SAC is below the maze's end at 20k steps (seed 0: 0.75 success), near it by 40k: the curves' areas can show "
    "learning speed"
)
_RAM_BUDGET = (
    "discrete SAC on RAM showed no trend in 30k steps (seed 0: evaluations 90-258 steps, random play 130-250), so "
    "30k decides nothing; 100k is a first guess that the first SAC seed checks (far below the 27k-step time limit)"
)
_DT_OBS = "Duckietown lane state (pose, speed, turn rate, curvature ahead; no rendering)"
_COLOUR_BUDGET = (
    "SAC seed 0 (calibration, 30k steps, 20 random colour mazes every 2k): success 0.05-0.45 from 4k to 30k with no "
    "trend, so the arms are below the ceiling at 30k"
)
_ARROW_BUDGET = (
    "SAC seed 0 (calibration, 30k steps, 20 random arrow mazes every 2k): from 6k on it drives to the goals (~160 "
    "steps) but reaches the arrow's goal in 0.1-0.35 of the episodes to 30k (0.2 at 30k), below a coin's 0.5"
)
_DT_BUDGET = (
    "SAC seed 0 (calibration, 50k steps): evaluations at random steering's ~67 steps to 20k, then 249-273 at 26k-30k, "
    "1278 at 35k and 41k, 299 at 46k (the limit is 1500): learning starts after 20k and is below the ceiling at 40k"
)
_DT_INSTR_BUDGET = (
    "SAC seed 0 (calibration, 60k steps, 20 starts every 5k): success 0 to 20k, 0.35, 0.35, 0.25 at 25k-36k, 0 at 41k, "
    "0.35 at 46k, 0 at 51k, 0.25 at 56k, 0 at 60k (a third is what driving to one goal gives): below the ceiling "
    "and unstable; 40k as the lane-state figures"
)
_INSTRUCTION_BUDGET = (
    "on this maze at 100k steps no final policy of 5 seeds per arm followed the instruction (results.md): both "
    "arms are below the ceiling"
)
CAMPAIGN: list[Experiment] = [
    Experiment(
        "navigation_3",
        "Fig. navigation_3",
        "SSOC with 3 options survives longer than SAC and SOC on the corridor",
        (
            Arm("ssoc", "ssoc", "corridor-rays-hard"),
            Arm("ssoc-anchored", "ssoc", "corridor-rays-hard-anchored"),
            Arm("sac", "sac", "corridor-rays-hard-sac"),
            Arm("soc", "soc", "corridor-rays-hard-soc"),
        ),
        40_000,
        metric="eval_length",
        label="navigation_3",
        observation=_HARD,
        budget_reason=_HARD_BUDGET,
        variants=("ssoc-anchored",),
    ),
    Experiment(
        "policy_4",
        "Fig. policy_4",
        "SSOC with 4 options beats SAC and SOC on the corridor",
        (
            Arm("ssoc", "ssoc", "corridor-rays-hard-4"),
            Arm("sac", "sac", "corridor-rays-hard-sac"),
            Arm("soc", "soc", "corridor-rays-hard-4-soc"),
        ),
        40_000,
        metric="eval_length",
        label="policy_4",
        observation=_HARD,
        budget_reason=_HARD_BUDGET,
    ),
    Experiment(
        "ablations",
        "Fig. ablations",
        "Without the +1 reward SSOC (4 options) learns slower on the corridor",
        (
            Arm("ssoc", "ssoc", "corridor-rays-hard-4"),
            Arm("ssoc-no-plus-one", "ssoc", "corridor-rays-hard-4-no-plus-one"),
        ),
        40_000,
        metric="eval_length",
        label="ablations",
        observation=_HARD,
        budget_reason=_HARD_BUDGET,
    ),
    Experiment(
        "atari_soc",
        "Fig. atari_soc",
        "SSOC (2 options) survives longer than discrete SAC and SOC in River Raid",
        (
            Arm("ssoc", "ssoc", "riverraid-ram"),
            Arm("sac", "sac-discrete", "riverraid-ram-sac"),
            Arm("soc", "soc", "riverraid-ram-soc"),
        ),
        100_000,
        metric="eval_length",
        label="atari_soc",
        observation="River Raid RAM (128 bytes)",
        budget_reason=_RAM_BUDGET,
    ),
    Experiment(
        "river_raid_3",
        "Fig. river_raid_3",
        "SSOC (3 options) survives longer than SOC with 3 options in River Raid",
        (Arm("ssoc", "ssoc", "riverraid-ram-3"), Arm("soc", "soc", "riverraid-ram-3-soc")),
        100_000,
        metric="eval_length",
        label="river_raid_3",
        observation="River Raid RAM (128 bytes)",
        budget_reason=_RAM_BUDGET,
    ),
    Experiment(
        "navigation_4",
        "Fig. navigation_4",
        "SSOC (3 options) learns the colour cues better than SAC",
        (
            Arm("ssoc", "ssoc", "corridor-color-rays-random"),
            Arm("sac", "sac", "corridor-color-rays-random-sac"),
        ),
        30_000,
        metric="eval_length",
        extra_metrics=("eval_success_rate",),
        label="navigation_4",
        observation="colour rays: 16 rays of 8 m with the cue colours, random colour mazes",
        budget_reason=_COLOUR_BUDGET,
    ),
    Experiment(
        "arrow_env",
        "Fig. arrow_env",
        "SSOC reaches the arrow-indicated goal (no inter-option reward) better than SAC",
        (Arm("ssoc", "ssoc", "corridor-arrows-rays-random"), Arm("sac", "sac", "corridor-arrows-rays-random-sac")),
        30_000,
        metric="eval_return",
        extra_metrics=("eval_success_rate",),
        label="arrow_env",
        observation="arrow rays: 16 rays of 8 m + the goal one-hot, random arrow mazes",
        verdict_metric="eval_return",
        budget_reason=_ARROW_BUDGET,
    ),
    Experiment(
        "goal_navigation_plot",
        "Fig. goal_navigation_plot",
        "SSOC (2 options, t_min 16) beats SAC + HER + prioritized replay on the instruction task",
        (Arm("ssoc", "ssoc", "corridor-instruction-rays"), Arm("sac-her", "sac-her", "corridor-instruction-rays-her")),
        100_000,
        metric="eval_return",
        extra_metrics=("eval_success_rate",),
        label="goal_navigation_plot",
        observation="instruction rays: 16 rays of 8 m + the instruction one-hot, the shipped maze (starts jittered)",
        verdict_metric="eval_return",
        budget_reason=_INSTRUCTION_BUDGET,
    ),
    Experiment(
        "duckie_results",
        "Fig. duckie_results",
        "SSOC (2 options) stays on the road longer than SAC in Duckietown",
        (Arm("ssoc", "ssoc", "duckietown-state"), Arm("sac", "sac", "duckietown-state-sac")),
        40_000,
        metric="eval_length",
        label="duckie_results",
        observation=_DT_OBS,
        budget_reason=_DT_BUDGET,
    ),
    Experiment(
        "Duckie_ablation",
        "Fig. Duckie_ablation",
        "Without the +1 inter-option reward SSOC does worse in Duckietown",
        (
            Arm("ssoc", "ssoc", "duckietown-state"),
            Arm("ssoc-no-plus-one", "ssoc", "duckietown-state-no-plus-one"),
        ),
        40_000,
        metric="eval_length",
        label="Duckie_ablation",
        observation=_DT_OBS,
        budget_reason=_DT_BUDGET,
    ),
    Experiment(
        "Duckie_Instr_Result",
        "Fig. Duckie_Instr_Result",
        "SSOC reaches the instructed goal among three in Duckietown",
        (Arm("ssoc", "ssoc", "duckietown-arrows-state"), Arm("sac", "sac", "duckietown-arrows-state-sac")),
        40_000,
        metric="eval_return",
        extra_metrics=("eval_success_rate",),
        label="Duckie_Instr_Result",
        observation=_DT_OBS + " + the goal one-hot",
        verdict_metric="eval_return",
        budget_reason=_DT_INSTR_BUDGET,
    ),
]

# The survival suite (issue 40): tasks no preset was tuned on, each arm with the defaults of an environment
# without a preset (``ssoc train --env ID --algo A``), evaluated every 5000 steps; SSOC with the paper's stop rule and
# with the plateau rule. ``benchmarks/suite_table.py`` makes the table; the bar is SSOC >= 0.9x SAC's final length.
_SUITE_CLAIM = "SSOC with the defaults of an environment without a preset lasts >= 0.9x as long as SAC"


def _suite(name: str, env_id: str, algo: str, steps: int, reason: str) -> Experiment:
    common = {"env": env_id, "eval_every": 5000}
    arms = (Arm("sac", algo, None, common), Arm("ssoc", "ssoc", None, common),
            Arm("ssoc-plateau", "ssoc", None, {**common, "stop_rule": "plateau"}))  # fmt: skip
    return Experiment(f"suite-{name}", f"(suite) {env_id}", _SUITE_CLAIM, arms, steps, seeds=3, metric="eval_length",
                      observation="the task's own vector", budget_reason=reason)  # fmt: skip


SUITE: list[Experiment] = [
    _suite("cartpole", "ssoc/SurvivalCartPole-v0", "sac-discrete", 15_000,
           "SAC seed 0 (calibration, 50k, the defaults): 157, 374, 344 at 5k-15k, 482 at 20k and 470-495 after (the "
           "limit is 500): below the ceiling to 15k"),
    _suite("hopper", "ssoc/SurvivalHopper-v0", "sac", 30_000,
           "SAC seed 0 (calibration, 50k, the defaults): 236, 147, 362, 443, 177 at 5k-26k, then 1000 (the limit) at "
           "32k, 37k, 48k and 50k with 37 at 42k: below the ceiling to 30k"),
    _suite("walker2d", "ssoc/SurvivalWalker2d-v0", "sac", 40_000,
           "SAC seed 0 (calibration, 50k, the defaults): 76, 45, 157, 75, 367, 287, 368, 391, 68, 232 at 5k-50k (the "
           "limit is 1000): below the ceiling throughout, rising to 40k"),
    _suite("riverraid-ram", "ssoc/RiverRaidRAM-v0", "sac-discrete", 100_000,
           "as atari_soc: discrete SAC on RAM showed no trend in 30k; 100k is far below the 27k-step limit"),
]  # fmt: skip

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
    + CAMPAIGN
    + SUITE
}  # fmt: skip


def campaign_arm_dir(out: Path, arm: Arm) -> Path:
    """Where a campaign arm's seeds live: ``OUT/runs/<preset>[+overrides]``, shared by every figure that has the
    same arm (navigation_3's and policy_4's SAC are one set of runs)."""
    name = arm.preset or arm.algo
    if arm.overrides:
        name += "+" + ",".join(f"{k}={v}" for k, v in sorted(arm.overrides.items()))
    return Path(out) / "runs" / name


def write_verdict(exp: Experiment, campaign_out: Path, out: Path) -> dict:
    """Judge a campaign figure by the rule of :mod:`ssoc.experiments.verdict` and write ``OUT/verdict.json`` and
    ``OUT/verdict.md`` (the final-evaluation table: mean, std, per-seed successes, and the verdict)."""
    import numpy as np

    from ssoc.checkpoint import write_json_atomic
    from ssoc.experiments.verdict import judge
    from ssoc.presets import build_config

    every = build_config(exp.arms[0].preset).eval_every
    dirs = {a.label: campaign_arm_dir(campaign_out, a) for a in exp.arms}
    res = judge(dirs, exp.subject, exp.comparators, exp.verdict_metric, exp.steps, every)
    res.update(label=exp.label, claim=exp.claim, observation=exp.observation, budget_reason=exp.budget_reason)
    if exp.variants:  # each recipe arm against the same comparators; and the reading with every other arm compared
        res["variants"] = {}
        for v in exp.variants:
            vr = judge(dirs, v, exp.comparators, exp.verdict_metric, exp.steps, every)
            res["variants"][v] = {k: vr[k] for k in ("verdict", "pairs", "pending") if k in vr}
        others = [a.label for a in exp.arms[1:]]
        res["verdict_against_every_other_arm"] = judge(dirs, exp.subject, others, exp.verdict_metric, exp.steps, every)[
            "verdict"
        ]
    write_json_atomic(Path(out) / "verdict.json", res)
    lines = [f"{exp.label}: {exp.claim}", "", f"observation: {exp.observation}; budget {exp.steps} steps "
             f"(env_steps_total): {exp.budget_reason}", "",
             "| arm | seeds | final (mean +- std) | area (mean +- std) | successes per seed | env steps (mean) |",
             "|---|---:|---:|---:|---|---:|"]  # fmt: skip
    for arm, rows in res["arms"].items():
        if not rows:
            lines.append(f"| {arm} | 0 | - | - | - | - |")
            continue
        fin, area = np.array([r["final"] for r in rows]), np.array([r["area"] for r in rows])
        succ = " ".join("-" if r["successes"] is None else f"{r['successes']}/{r['episodes']}" for r in rows)
        steps = np.mean([r["env_steps_total"] for r in rows])
        lines.append(f"| {arm} | {len(rows)} | {fin.mean():.1f} +- {fin.std():.1f} | {area.mean():.1f} +- "
                     f"{area.std():.1f} | {succ} | {steps:.0f} |")  # fmt: skip
    lines += ["", f"verdict: **{res['verdict']}**"]
    for c, pair in res.get("pairs", {}).items():
        parts = [
            f"{m} {pair[m]['status']} ({pair[m]['difference']:+.1f}, spread {pair[m]['spread']:.1f})"
            for m in ("final", "area")
        ]
        lines.append(f"- against {c}: {', '.join(parts)}{', at the ceiling' if pair['at_ceiling'] else ''}")
    for arm, why in res.get("pending", {}).items():
        lines.append(f"- {arm}: {why}")
    for v, vr in res.get("variants", {}).items():
        lines += ["", f"{v} (a recipe beyond the paper) against the same comparators: **{vr['verdict']}**"]
        for c, pair in vr.get("pairs", {}).items():
            parts = [f"{m} {pair[m]['status']} ({pair[m]['difference']:+.1f})" for m in ("final", "area")]
            lines.append(f"- against {c}: {', '.join(parts)}")
    if "verdict_against_every_other_arm" in res:
        lines += [
            "",
            f"{exp.subject} against every other arm, {', '.join(exp.variants)} included (the rule as first "
            f"committed, which counted the recipe arms as comparators): {res['verdict_against_every_other_arm']}",
        ]
    (Path(out) / "verdict.md").write_text("\n".join(lines) + "\n")
    return res


def get_experiment(name: str) -> Experiment:
    if name not in EXPERIMENTS:
        raise UserError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]
