"""What each SSOC option adds, and how good each nested termination function is, measured against the truth.

For every trained SSOC run given:

* **option prefixes**: evaluate the run with only its first j options, j = 1..k (Algorithm 2 over 1..j; j = 1 is
  option 1 alone, a plain SAC policy), on the trainer's fixed evaluation starts, with the policy mean and with
  sampled actions: mean and std of the episode length, success rate, each option's share of steps;
* **termination quality** (``--beta-states N``, environments with simulator snapshots: the corridor family,
  Drift): roll the k options out by the run's own action rule on held-out starts until N states are collected;
  at each state s and each level i = 1..k ask option i for its action a_i by that rule and compare
  beta_{1..i}(s, a_i) with the termination oracle's failure value of options 1..i from (s, a_i)
  (``ssoc.oracle``): ROC AUC, balanced accuracy and accuracy of beta~ = [beta > threshold] against
  [oracle > threshold], and the fraction of termination states. ``--beta-rollout-options J``: the same on the
  rollouts of the first J options only (J = 1: beta_1 on option 1's own states, the distribution it learned on,
  against the states the full set brings it).

* **switches** (``--switch-episodes N``, same environments): run the k options on N held-out starts and, at every
  step, ask the oracle whether options 1..j fail from (s, a_j), j the option that acts; grouped by how control
  came to option j: a *hand-back* (a later option gave control back to j, the states the +1 reward pays for),
  a *hand-over* (from an earlier option), or *stay*. A new option that learned to steer into the false negatives
  of the earlier classifiers (states they wrongly call safe) shows as hand-backs into states that fail.

* **delegation** (``--delegation-episodes N``, same environments): at every step on which option j >= 2 acts, was
  it needed (do options 1..j-1 fail in truth from (s, a_{j-1})?) and do options 1..j fail from (s, a_j)? The
  precision of beta_{1..j-1} where it hands control up, on the states execution visits, and what a needless
  hand-up costs. Under ``--selection oracle`` (deterministic actions) every hand-up is needed.

* **coverage** (``--coverage-episodes N``, same environments, the policy mean): option 1 alone drives N held-out
  starts; at every state s of its path, would options 1..2 go on if option 2 took s (the oracle from (s, a_2),
  the continuation selecting by the run's rule)? Binned by d, the steps until option 1 fails from s: how early
  option 2 must be handed control for it to save the episode, and how many of option 1's safe states are traps
  for it (where a false alarm of beta_1 loses the episode). The counts at every d go to the JSON.

``--selection`` evaluates under another selection rule than the run's: ``bottom_up`` (the default since
2026-12-16), ``top_down`` (the rule before), or ``oracle`` (the oracle in place of every beta~).
``--refit-earlier-betas``: before measuring, refit the run's beta_{1..i}, i < k, by
``SSOCAgent.refit_earlier_betas`` (the paper's rollout labels plus the labels that rollouts of all k options still
determine); in memory only, the run is not changed. ``--refit-levels 2``: refit only beta_{1..2}.
``--oracle-levels 2`` (or ``1,2``): the oracle in place of the named nested betas only (beta_{1..2} here), the
learned classifiers elsewhere: which level's classifier costs the episode length.
``--start-jitter J``: turn every start heading by a seeded uniform draw in +-J degrees (the corridor family's
``start_heading_jitter_deg``). The paper's corridor has two fixed starts, so with the policy mean its evaluation
is at most two distinct episodes, and rounding-level differences (1e-7 in the encoder's features) can change
them; jittered starts give distinct episodes. ``--plain-paths``: the encoders' plain paths (no acting cache;
the same values up to float rounding), to show how much a number depends on such rounding.

    .venv/bin/python benchmarks/ssoc_option_prefixes.py runs/rays/ssoc/seed0 [more runs or folders of seed<N>]
        [--episodes 20] [--beta-states 2000] [--switch-episodes 10]
        [--delegation-episodes 20] [--coverage-episodes 10] [--selection config|bottom_up|top_down|oracle]
        [--oracle-levels 1,2] [--refit-earlier-betas [--refit-levels 2]] [--start-jitter 3] [--plain-paths]
        [--json out.json]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ssoc.agents.ssoc import OracleTermination
from ssoc.config import heldout_env_kwargs, with_start_jitter
from ssoc.errors import UserError, run_script
from ssoc.experiments.prefixes import prefix_rows, set_rule
from ssoc.nets import plain_paths
from ssoc.oracle import TerminationOracle, roc_auc, snapshot
from ssoc.trainer import load_agent

HELDOUT_SEED = 3_000_017  # held-out rollouts for the beta measurement: not the evaluation starts


def run_dirs(paths: list[Path]) -> list[Path]:
    """Each path is a run directory (it holds checkpoint.pt) or a sweep directory of seed* runs."""
    out = []
    for p in paths:
        found = (
            [p]
            if (p / "checkpoint.pt").is_file()
            else sorted(d for d in p.glob("seed*") if (d / "checkpoint.pt").is_file())
        )
        if not found:
            raise UserError(f"{p}: no checkpoint.pt in it or in a seed* directory under it")
        out += found
    return out


def _parse_levels(flag: str, text: str) -> list[int]:
    """1-based levels from a comma-separated list such as ``1,2``."""
    try:
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise UserError(f"{flag} {text}: integers, e.g. 1,2") from None


def oracle_at_levels(agent: Any, levels: set[int]) -> None:
    """Make ``agent`` ask the termination oracle instead of its classifier beta_{1..i} for the 1-based levels i
    in ``levels`` (the others stay learned); the oracle reads the env that evaluation binds."""
    agent.use_termination(OracleTermination(agent, levels))


@contextlib.contextmanager
def _oracle_session(agent: Any, cfg: Any, selection: str) -> Iterator[tuple[Any, TerminationOracle, Any]]:
    """The run's action rule and ``selection`` installed in ``agent``, an oracle and a held-out environment bound
    to it; on exit the agent gets its config and options back and both are closed."""
    from ssoc.envs.factory import make_env

    options = list(agent.options)
    c = set_rule(agent, cfg, cfg.eval_deterministic, selection)
    oracle = TerminationOracle.from_config(c)
    env = make_env(c.env, c.frame_stack, c.env_kwargs)
    try:
        snapshot(env)  # fails early with a clear message for envs without snapshots
        agent.bind_env(env)
        yield c, oracle, env
    finally:
        agent.options = options
        agent.bind_env(None)
        agent.set_config(cfg)
        env.close()
        oracle.close()


def beta_quality(agent: Any, cfg: Any, n_states: int, selection: str, rollout_options: int = 0) -> list[dict[str, Any]]:
    """beta_{1..i}(s, a_i) against the oracle on ``n_states`` held-out states of the rollouts of the first
    ``rollout_options`` options (0: all k; 1: option 1's own states, the distribution beta_1 was trained on)."""
    import torch

    k = rollout_options or agent.k
    probs: list[list[float]] = [[] for _ in range(k)]
    truth: list[list[float]] = [[] for _ in range(k)]
    ep = 0
    with _oracle_session(agent, cfg, selection) as (c, oracle, env):
        agent.options = agent.options[:k]  # the session gives all of them back
        det = c.eval_deterministic
        while len(truth[0]) < n_states:
            obs, _ = env.reset(seed=HELDOUT_SEED + ep)
            ep += 1
            agent.begin_episode(training=False)
            done = False
            while not done and len(truth[0]) < n_states:
                obs_t = agent._obs(obs)
                for i in range(k):
                    opt = agent.options[i]
                    with torch.no_grad():
                        a_t = opt.learner.act_tensor(obs_t, det)
                        a_unit = a_t if agent.discrete else opt.learner.to_unit_action(a_t.float())
                        p = float(torch.sigmoid(opt.beta(obs_t, a_unit))[0])
                    probs[i].append(p)
                    truth[i].append(oracle.value(agent, env, i + 1, agent.to_env_action(a_t)))
                action = agent.act(obs, explore=False)
                obs, _, terminated, truncated, _ = env.step(action)
                done = terminated or truncated
    thr = cfg.beta_threshold
    rows = []
    for i in range(k):
        p, y = np.array(probs[i]), np.array(truth[i]) > thr
        pred = p > thr
        per_class = [float((pred[y == v] == v).mean()) for v in (True, False) if (y == v).any()]
        rows.append(
            {
                "beta": f"1..{i + 1}",
                "states": int(len(y)),
                "episodes": ep,
                "termination_fraction": float(y.mean()),
                "auc": roc_auc(p, y),
                "balanced_accuracy": float(np.mean(per_class)),
                "accuracy": float((pred == y).mean()),
                "predicted_termination_fraction": float(pred.mean()),
            }
        )
    return rows


def _prefix_value(agent: Any, oracle: TerminationOracle, env: Any, options: list, n: int, action: Any) -> float:
    """oracle_{1..n}(s, action) for the state ``env`` is in, by the first n of ``options``; the agent's option list
    is as it was afterwards."""
    saved = agent.options
    agent.options = options[:n]
    try:
        return oracle.value(agent, env, n, action)
    finally:
        agent.options = saved


def _steps_to_failure(value: float, gamma_beta: float) -> int | None:
    """d from a deterministic continuation's oracle value gamma_beta^d (None: value 0, no failure within the
    oracle's horizon)."""
    return int(round(math.log(value) / math.log(gamma_beta))) if value > 0 else None


def _heldout_steps(
    agent: Any, env: Any, episodes: int, seed_base: int, failed_under: list[int] | None = None
) -> Iterator[tuple[Any, Any, int, int | None]]:
    """(obs, action, j, prev) before every step of ``episodes`` held-out episodes from seeds ``seed_base + ep``:
    the agent's action by the run's rule, the 0-based option j that chose it and the one that acted before (None at
    an episode's first step). While the caller holds a tuple, ``env`` is in the state the action is taken from, so
    the oracle can be asked about it. ``failed_under`` gets the acting option of every episode that ends in failure."""
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed_base + ep)
        agent.begin_episode(training=False)
        prev, done = None, False
        while not done:
            action = agent.act(obs, explore=False)
            j = agent.act_info()["option"]
            yield obs, action, j, prev
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            prev = j
        if failed_under is not None and terminated and not info.get("success", False):
            failed_under.append(prev)


def switch_truth(agent: Any, cfg: Any, episodes: int, selection: str) -> list[dict[str, Any]]:
    """Oracle failure fraction of the acting option set at hand-backs, hand-overs and other steps."""
    options = list(agent.options)
    truth: dict[tuple[str, int], list[bool]] = {}
    failed_under: list[int] = []  # the option acting at the end of each failed episode
    with _oracle_session(agent, cfg, selection) as (_, oracle, env):
        for _obs, action, j, prev in _heldout_steps(agent, env, episodes, HELDOUT_SEED + 500_000, failed_under):
            kind = "stay" if prev is None or j == prev else ("hand-back" if j < prev else "hand-over")
            fails = _prefix_value(agent, oracle, env, options, j + 1, action) > cfg.beta_threshold  # 0-based j
            truth.setdefault((kind, j), []).append(fails)
    ends = np.bincount(np.array(failed_under, dtype=int), minlength=len(options))
    return [
        {
            "to_option": j + 1,
            "how": kind,
            "steps": len(v),
            "oracle_fail_fraction": float(np.mean(v)),
            "episodes": episodes,
            "failures_ending_under_option": int(ends[j]),
        }
        for (kind, j), v in sorted(truth.items(), key=lambda kv: (kv[0][1], kv[0][0]))
    ]


def delegation_truth(agent: Any, cfg: Any, episodes: int, selection: str) -> list[dict[str, Any]]:
    """At every step on which option j >= 2 acts (N held-out starts): was it needed, i.e. do options 1..j-1 fail
    in truth from (s, a_{j-1}), a_{j-1} option j-1's action by the run's rule, and do options 1..j fail from
    (s, a_j)? The four counts per j: whether the nested beta_{1..j-1} handed up only where it had to, and what an
    unneeded hand-up cost."""
    options = list(agent.options)
    counts: dict[int, np.ndarray] = {}  # j (0-based) -> [[needed?][options 1..j+1 fail?]]
    at_handup: dict[int, list[float]] = {}  # j -> oracle value of options 1..j at each step control came up to j
    with _oracle_session(agent, cfg, selection) as (c, oracle, env):
        for obs, action, j, prev in _heldout_steps(agent, env, episodes, HELDOUT_SEED + 600_000):
            if j < 1:
                continue
            lower = options[j - 1].learner.act(obs, deterministic=c.eval_deterministic)
            v_lower = _prefix_value(agent, oracle, env, options, j, lower)
            fails = _prefix_value(agent, oracle, env, options, j + 1, action) > c.beta_threshold
            counts.setdefault(j, np.zeros((2, 2), dtype=int))[int(v_lower > c.beta_threshold), int(fails)] += 1
            if prev is None or prev < j:
                at_handup.setdefault(j, []).append(v_lower)
    rows = []
    for j, m in sorted(counts.items()):
        values = at_handup.get(j, [])
        rows.append(
            {
                "to_option": j + 1,
                "steps": int(m.sum()),
                "episodes": episodes,
                "needed": int(m[1].sum()),
                "needed_fraction": float(m[1].sum() / m.sum()),
                "needed_then_fail": int(m[1, 1]),
                "unneeded_then_fail": int(m[0, 1]),
                # deterministic actions: value = gamma_beta^d, d the steps until options 1..j-1 fail (value 0, d None:
                # no failure within the oracle's horizon); oracle selection hands up once d is within the threshold's
                "handup_oracle_values": values,
                "handup_steps_to_failure": [_steps_to_failure(v, c.gamma_beta) for v in values]
                if c.eval_deterministic
                else None,
            }
        )
    return rows


COVERAGE_BINS = ((0, 5), (6, 13), (14, 30), (31, None))  # d, steps until option 1 fails (None: no upper end)


def _coverage_key(d: int | None) -> str:
    """The coverage row a state with d steps to option 1's failure falls in (None: no failure within the horizon)."""
    if d is None:
        return "none within the horizon"
    lo, hi = next((lo, hi) for lo, hi in COVERAGE_BINS if hi is None or d <= hi)
    return f"{lo}-{hi}" if hi is not None else f">={lo}"


def coverage_truth(
    agent: Any, cfg: Any, episodes: int, selection: str
) -> tuple[list[dict[str, Any]], list[dict[str, int]]]:
    """Option 2's coverage along option 1's own path: option 1 alone drives N held-out episodes, and at every state
    s the oracle is asked whether option 1 fails from (s, a_1) and whether options 1..2 fail if option 2 takes s,
    from (s, a_2) (the continuation selects by the run's rule). Binned by d, the steps until option 1 fails
    (deterministic actions: the oracle's value is gamma_beta^d), it says from how early option 2 can be handed
    control and still drive on; a hand-up by beta_1 at any d is survivable only where this is high. Returns the
    rows by bins of d (and needed / not needed at the run's threshold) and the counts at every single d."""
    if agent.k < 2:
        return [], []
    if not cfg.eval_deterministic:
        raise UserError("--coverage-episodes needs the policy mean (eval_deterministic): d is read off the value")
    options = list(agent.options)
    survive: dict[str, list[bool]] = {}  # row -> whether options 1..2 go on, per state
    by_d: dict[int, list[bool]] = {}
    with _oracle_session(agent, cfg, selection) as (c, oracle, env):
        agent.options = options[:1]  # option 1 alone drives; the session gives all of them back
        for obs, action, _j, _prev in _heldout_steps(agent, env, episodes, HELDOUT_SEED + 700_000):
            v1 = _prefix_value(agent, oracle, env, options, 1, action)
            a2 = options[1].learner.act(obs, deterministic=True)
            ok = _prefix_value(agent, oracle, env, options, 2, a2) <= c.beta_threshold
            d = _steps_to_failure(v1, c.gamma_beta)
            for key in (_coverage_key(d), "needed" if v1 > c.beta_threshold else "not needed"):
                survive.setdefault(key, []).append(ok)
            if d is not None:
                by_d.setdefault(d, []).append(ok)
    order = [_coverage_key(lo) for lo, _ in COVERAGE_BINS] + [_coverage_key(None), "needed", "not needed"]
    bins = [
        {
            "steps_to_option1_failure": key,
            "states": len(survive[key]),
            "options12_survive_fraction": float(np.mean(survive[key])),
            "episodes": episodes,
        }
        for key in order
        if key in survive
    ]
    per_d = [{"d": d, "states": len(v), "options12_survive": int(sum(v))} for d, v in sorted(by_d.items())]
    return bins, per_d


def _handup_cell(steps: list[int | None] | None) -> str:
    if steps is None:
        return "- (sampled actions)"
    known = [d for d in steps if d is not None]
    med = f"{float(np.median(known)):.1f}" if known else "-"
    return f"{med}; {len(steps) - len(known)} with no failure in the horizon"


def _print_table(header: str, rule: str, rows: Iterable[str]) -> None:
    """A markdown table, each row flushed as it is computed (the rows are lazy: evaluations can be slow)."""
    print(header)
    print(rule)
    for row in rows:
        print(row, flush=True)


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "-"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="+", type=Path, help="SSOC run directories, or folders holding seed<N> runs")
    ap.add_argument("--episodes", type=int, default=0, help="evaluation episodes per prefix (0: the run's own)")
    ap.add_argument("--beta-states", type=int, default=0, help="held-out states for the oracle comparison (0: skip)")
    ap.add_argument(
        "--switch-episodes", type=int, default=0, help="held-out episodes for the oracle at switches (0: skip)"
    )
    ap.add_argument(
        "--delegation-episodes",
        type=int,
        default=0,
        help="held-out episodes for the oracle at every step of options 2+: was the hand-up needed (0: skip)",
    )
    ap.add_argument(
        "--coverage-episodes",
        type=int,
        default=0,
        help="held-out episodes of option 1 alone: at each state, would options 1..2 drive on if option 2 took it "
        "(0: skip)",
    )
    ap.add_argument(
        "--beta-rollout-options",
        type=int,
        default=0,
        help="measure the betas on rollouts of only the first J options (0: all; 1: beta_1 on option 1's own states)",
    )
    ap.add_argument(
        "--options",
        type=int,
        default=0,
        help="use only the run's first J options (0: all), e.g. J = 2 on a run whose option 3 is still training",
    )
    ap.add_argument("--selection", choices=["config", "bottom_up", "top_down", "oracle"], default="config")
    ap.add_argument(
        "--oracle-levels",
        default="",
        help="comma-separated 1-based levels i whose beta_{1..i} the oracle replaces (the others stay learned)",
    )
    ap.add_argument(
        "--refit-earlier-betas",
        action="store_true",
        help="refit beta_{1..i}, i < k, on the k options' rollouts before measuring (in memory; the run is unchanged)",
    )
    ap.add_argument(
        "--refit-levels",
        help="with --refit-earlier-betas: refit only these nested betas, e.g. 2 for beta_{1..2} (default: all)",
    )
    ap.add_argument("--json", type=Path, help="also write every number to this JSON file")
    ap.add_argument(
        "--start-jitter",
        type=float,
        default=None,
        help="corridor family: turn each start heading by a seeded uniform draw in +-this many degrees (0: the "
        "paper's fixed starts; default: the run's eval_start_jitter_deg)",
    )
    ap.add_argument("--plain-paths", action="store_true", help="encoders' plain paths (no acting cache)")
    ap.add_argument("--threshold", type=float, help="evaluate with this beta_threshold instead of the run's")
    ap.add_argument(
        "--actions",
        choices=["both", "mean", "sampled"],
        default="both",
        help="action rules to evaluate the prefixes with (oracle selection with sampled actions averages "
        "continuations at every level and is slow)",
    )
    args = ap.parse_args()
    if args.refit_levels and not args.refit_earlier_betas:
        ap.error("--refit-levels needs --refit-earlier-betas")
    paths = plain_paths() if args.plain_paths else contextlib.nullcontext()
    with paths:
        measure(args)


def measure(args: argparse.Namespace) -> None:
    out = []
    for run in run_dirs(args.paths):
        cfg, agent, env = load_agent(run)
        env.close()
        if cfg.algo != "ssoc":
            raise UserError(f"{run} is not an SSOC run ({cfg.algo})")
        if args.threshold is not None:
            cfg = dataclasses.replace(cfg, beta_threshold=args.threshold)
            agent.set_config(cfg)
        if args.start_jitter is not None:
            cfg = with_start_jitter(cfg, args.start_jitter)
            agent.set_config(cfg)
        episodes = args.episodes or max(cfg.eval_episodes, 1)
        if args.options:
            if not 1 <= args.options <= agent.k:
                raise UserError(f"--options {args.options}: {run} has {agent.k} options")
            agent.options = agent.options[: args.options]
        sel = args.selection
        if sel == "config":
            sel = f"config ({cfg.ssoc_selection}, oracle {cfg.ssoc_oracle})"
        if args.refit_earlier_betas:
            import torch

            torch.manual_seed(cfg.seed)
            levels = None
            if args.refit_levels:
                levels = _parse_levels("--refit-levels", args.refit_levels)
                try:
                    levels = agent.earlier_beta_levels(levels)
                except ValueError as e:
                    raise UserError(f"--refit-levels {args.refit_levels}: {run}: {e}") from None
            refit = agent.refit_earlier_betas(levels)  # its own errors are not the user's input: left to surface
            sel += ", earlier betas refit" + (f" (levels {levels})" if levels else "")
        if args.oracle_levels:
            if args.selection == "oracle":
                raise UserError("--oracle-levels mixes the oracle with learned betas: not with --selection oracle")
            levels = set(_parse_levels("--oracle-levels", args.oracle_levels))
            if not levels <= set(range(1, agent.k + 1)):
                raise UserError(f"--oracle-levels {args.oracle_levels}: {run} has betas beta_1..{agent.k}")
            oracle_at_levels(agent, levels)
            sel += f", oracle at levels {sorted(levels)}"
        entry: dict[str, Any] = {"run": str(run), "selection": sel, "episodes": episodes}
        if args.options:
            entry["options_used"] = args.options
        if args.refit_earlier_betas:
            entry["refit_earlier_betas"] = refit
        entry["beta_threshold"] = cfg.beta_threshold
        entry["start_heading_jitter_deg"] = heldout_env_kwargs(cfg).get("start_heading_jitter_deg", 0.0)
        entry["plain_paths"] = args.plain_paths
        rules = {"both": (True, False), "mean": (True,), "sampled": (False,)}[args.actions]
        entry["prefixes"] = prefix_rows(agent, cfg, episodes, args.selection, rules)
        print(f"\n{run}  selection: {sel}  ({episodes} evaluation episodes)")
        _print_table(
            "| actions | options | eval length | success | share of steps per option |",
            "|---|---:|---|---:|---|",
            (
                f"| {r['actions']} | 1..{r['options']} | {r['length_mean']:.1f} +- {r['length_std']:.1f} | "
                f"{_fmt(r['success_rate'])} | {' / '.join(f'{s:.2f}' for s in r['option_share'])} |"
                for r in entry["prefixes"]
            ),
        )
        if args.beta_states:
            entry["beta"] = beta_quality(agent, cfg, args.beta_states, args.selection, args.beta_rollout_options)
            entry["beta_rollout_options"] = args.beta_rollout_options or agent.k
            _print_table(
                "| nested beta | states | termination fraction (oracle) | predicted | AUC | balanced acc. | acc. |",
                "|---|---:|---:|---:|---:|---:|---:|",
                (
                    f"| {r['beta']} | {r['states']} | {r['termination_fraction']:.3f} | "
                    f"{r['predicted_termination_fraction']:.3f} | {_fmt(r['auc'])} | "
                    f"{r['balanced_accuracy']:.3f} | {r['accuracy']:.3f} |"
                    for r in entry["beta"]
                ),
            )
        if args.switch_episodes:
            entry["switches"] = switch_truth(agent, cfg, args.switch_episodes, args.selection)
            _print_table(
                "| control comes to option | how | steps | oracle: options 1..j fail | failures ending under it |",
                "|---:|---|---:|---:|---:|",
                (
                    f"| {r['to_option']} | {r['how']} | {r['steps']} | {r['oracle_fail_fraction']:.3f} | "
                    f"{r['failures_ending_under_option']} |"
                    for r in entry["switches"]
                ),
            )
        if args.delegation_episodes:
            entry["delegation"] = delegation_truth(agent, cfg, args.delegation_episodes, args.selection)
            _print_table(
                "| option j acts | steps | needed (options 1..j-1 fail in truth) | needed, then 1..j fail | "
                "unneeded, then 1..j fail | hand-ups | steps to failure of 1..j-1 at hand-ups (median; none) |",
                "|---:|---:|---:|---:|---:|---:|---|",
                (
                    f"| {r['to_option']} | {r['steps']} | {r['needed']} ({r['needed_fraction']:.3f}) | "
                    f"{r['needed_then_fail']} | {r['unneeded_then_fail']} | {len(r['handup_oracle_values'])} | "
                    f"{_handup_cell(r['handup_steps_to_failure'])} |"
                    for r in entry["delegation"]
                ),
            )
        if args.coverage_episodes:
            entry["coverage"], entry["coverage_by_d"] = coverage_truth(
                agent, cfg, args.coverage_episodes, args.selection
            )
            _print_table(
                "| option 1 fails in d steps | states on option 1's path | options 1..2 go on if option 2 takes it |",
                "|---|---:|---:|",
                (
                    f"| {r['steps_to_option1_failure']} | {r['states']} | {r['options12_survive_fraction']:.3f} |"
                    for r in entry["coverage"]
                ),
            )
        out.append(entry)
        agent.close()
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    run_script(main)
