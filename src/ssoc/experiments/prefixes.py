"""What each SSOC option adds: a trained run evaluated with only its first j options, j = 1..k (Algorithm 2 over
1..j; j = 1 is option 1 alone, a plain SAC policy), and, where the environment has simulator snapshots (the corridor
family, Drift), the same k options with the termination oracle selecting in place of the learned betas: how much
of the gap to the ground truth the classifiers cost.

``ssoc eval RUN --prefixes`` prints the table; ``make demo`` ends with it. ``benchmarks/ssoc_option_prefixes.py``
adds the oracle's measures of the termination functions themselves.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ssoc.config import RunConfig

SELECTIONS = ("config", "bottom_up", "top_down", "oracle")


def set_rule(agent: Any, cfg: RunConfig, deterministic: bool, selection: str) -> RunConfig:
    """A copy of ``cfg`` with the action rule (policy mean or sampled) and the selection rule (``config``: the
    run's; ``oracle``: the termination oracle in place of every beta~), installed in the SSOC ``agent``."""
    if selection not in SELECTIONS:
        raise ValueError(f"unknown selection {selection!r}; expected one of {SELECTIONS}")
    over: dict[str, Any] = {"eval_deterministic": deterministic}
    if selection == "oracle":
        over.update(ssoc_oracle="select", ssoc_selection="bottom_up")
    elif selection != "config":
        over.update(ssoc_selection=selection, ssoc_oracle="off")
    new = dataclasses.replace(cfg, **over)
    agent.set_config(new)  # the oracle is rebuilt for the new action rule when asked
    return new


def prefix_rows(
    agent: Any, cfg: RunConfig, episodes: int, selection: str = "config", rules: tuple[bool, ...] = (True,)
) -> list[dict[str, Any]]:
    """Evaluate options 1..j for j = 1..k under each action rule in ``rules`` (True: the policy mean) and the
    ``selection`` rule, on the trainer's evaluation starts; the agent gets its options and config back."""
    from ssoc.evaluation import evaluate

    options = list(agent.options)
    rows = []
    try:
        for deterministic in rules:
            c = set_rule(agent, cfg, deterministic, selection)
            for j in range(1, len(options) + 1):
                agent.options = options[:j]
                res = evaluate(agent, c, episodes)
                lens = [r["length"] for r in res["per_episode"]]
                counts = np.zeros(len(options))
                for r in res["per_episode"]:
                    f = r.get("option_fraction", [])
                    counts[: len(f)] += f
                rows.append({
                    "actions": "mean" if deterministic else "sampled",
                    "selection": selection,
                    "options": j,
                    "length_mean": float(np.mean(lens)),
                    "length_std": float(np.std(lens)),
                    "lengths": [int(v) for v in lens],
                    "success_rate": res.get("success_rate"),
                    "option_share": (counts / max(counts.sum(), 1)).round(3).tolist(),
                })  # fmt: skip
    finally:
        agent.options = options
        agent.set_config(cfg)
    return rows


def has_oracle(cfg: RunConfig) -> bool:
    """Whether the run's environment gives the termination oracle its snapshots (get_state / set_state)."""
    from ssoc.envs.factory import make_env
    from ssoc.oracle import OracleError, snapshot

    env = make_env(cfg.env, cfg.frame_stack, cfg.env_kwargs)
    try:
        env.reset(seed=0)
        snapshot(env)
        return True
    except OracleError:  # an env without get_state/set_state
        return False
    finally:
        env.close()


def option_table(agent: Any, cfg: RunConfig, episodes: int, oracle: bool = True) -> list[dict[str, Any]]:
    """The rows of :func:`format_table`: options 1..j with the learned betas, j = 1..k, by the run's own action
    rule; then, if ``oracle`` and the environment allows it, options 1..k with the oracle selecting."""
    det = cfg.eval_deterministic
    rows = prefix_rows(agent, cfg, episodes, "config", (det,))
    if oracle and agent.k > 1 and has_oracle(cfg):
        rows += [r for r in prefix_rows(agent, cfg, episodes, "oracle", (det,)) if r["options"] == agent.k]
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """A plain-text table: options, who selects, mean +- std episode length, success rate, each option's share."""
    out = [f"{'options':<10} {'selected by':<16} {'length':>16} {'success':>8}  share of steps"]
    for r in rows:
        name = "1" if r["options"] == 1 else f"1..{r['options']}"
        by = "the oracle" if r["selection"] == "oracle" else ("-" if r["options"] == 1 else "learned betas")
        length = f"{r['length_mean']:.1f} +- {r['length_std']:.1f}"
        succ = "-" if r["success_rate"] is None else f"{r['success_rate']:.2f}"
        share = " / ".join(f"{v:.2f}" for v in r["option_share"])
        out.append(f"{name:<10} {by:<16} {length:>16} {succ:>8}  {share}")
    return "\n".join(out)
