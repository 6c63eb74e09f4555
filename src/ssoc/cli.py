"""The ``ssoc`` command line: train, eval, demo, presets, envs."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import NoReturn

from ssoc.errors import NonFiniteError, NothingToTrain, TrainingStopped, UserError


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's rule for bad input: one line on stderr, exit code 2 (not the usage block)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train an agent into a run directory",
        description="Train an agent. A preset holds the paper's settings for an env; flags override it. "
        "--resume RUN_DIR continues a run from its last checkpoint with its own config.json; there --set may change "
        "only the fields that are safe mid-run (lr, steps, threads, device, eval/checkpoint/log schedules, ...: "
        "`ssoc presets --fields` marks them), e.g. after a diverged run: --resume RUN_DIR --set lr=1e-4.",
    )
    p.add_argument("--env", help="environment id (see `ssoc envs`); default: the preset's")
    p.add_argument("--algo", help="ssoc | sac | sac-discrete | soc | sac-her; default: the preset's")
    p.add_argument("--preset", help="preset name (see `ssoc presets`); default: the env's own preset")
    p.add_argument("--seed", type=int, help="one seed for everything (default 0)")
    p.add_argument("--steps", type=float, help="environment steps (e.g. 2e4)")
    p.add_argument("--device", help="cpu | cuda | cuda:N (default cpu)")
    p.add_argument("--out", type=Path, help="run directory to create (default runs/<preset>-<algo>-s<seed>)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override any config field (with --resume: only the resumable ones, see `ssoc presets --fields`)",
    )
    p.add_argument(
        "--resume",
        type=Path,
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR from its last checkpoint (exactly, unless --set/--steps/--device change "
        "a resumable field)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_eval(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate a trained run", description="Evaluate the policy of a run directory.")
    p.add_argument(
        "run_dir",
        type=Path,
        help="a run directory (config.json and checkpoint.pt), or a weights file written by `ssoc export` (the "
        "results then go beside it, as FILE-eval[...].json)",
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=20,
        help="evaluation episodes, each with its fixed seed (default 20); the results replace RUN_DIR/eval.json "
        "(or the --checkpoint / --actions / --start-jitter file named below)",
    )
    p.add_argument("--video", type=Path, help="write a video (.mp4 or .gif) of the first episode")
    p.add_argument("--device", help="cpu | cuda | cuda:N (default: the run's)")
    p.add_argument(
        "--actions",
        choices=("config", "mean", "sample"),
        default="config",
        help="evaluation actions: the run's rule (eval_deterministic; default), the policy mean, or sampled; "
        "with mean or sample the results go to eval-mean.json / eval-sample.json, not eval.json",
    )
    p.add_argument(
        "--checkpoint",
        choices=("last", "best"),
        default="last",
        help="which agent: the run's last checkpoint (default) or best.pt, its best trainer evaluation (runs trained "
        "with --set save_best=true); with best the results go to eval-best[-ACTIONS].json",
    )
    p.add_argument(
        "--option-figures",
        action="store_true",
        help="SSOC runs: also write options.json, option_map.png (corridor family) and options.mp4 into RUN_DIR",
    )
    p.add_argument(
        "--prefixes",
        action="store_true",
        help="SSOC runs: also evaluate options 1..j for every j (what each option adds) and, where the env has "
        "snapshots, the options with the termination oracle selecting; prints the table, writes prefixes.json",
    )
    p.add_argument(
        "--start-jitter",
        type=float,
        default=None,
        metavar="DEG",
        help="corridor family: turn each start heading by a seeded uniform draw in +-DEG degrees (the env's "
        "start_heading_jitter_deg; 0: the paper's two fixed starts, which give a deterministic policy two "
        "distinct episodes); default: the run's eval_start_jitter_deg; the results go to "
        "eval[-ACTIONS]-jitterDEG.json",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ssoc", description="Sequential Soft Option Critic: train, evaluate and reproduce the paper.")
    parser.add_argument("--version", action="version", version=f"ssoc {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_train(sub)
    _add_eval(sub)
    p = sub.add_parser(
        "export",
        help="write a run's trained agent as a small weights-only file",
        description="Write the agent of a run directory as a weights-only file: its config and the networks it acts "
        "with (SSOC: every option's policy and nested beta), no replay and no optimizer state. `ssoc eval FILE` "
        "evaluates it without the run directory.",
    )
    p.add_argument("run_dir", type=Path, help="a run directory (config.json and checkpoint.pt)")
    p.add_argument("--out", type=Path, help="the file to write (default RUN_DIR/agent.pt)")
    p.add_argument(
        "--checkpoint", choices=("last", "best"), default="last", help="the last checkpoint (default) or best.pt"
    )
    p = sub.add_parser(
        "demo",
        help="the main job: train SSOC on the corridor with the demo preset, then evaluate",
        description="Train SSOC with three options on the rays corridor (preset 'demo': random mazes, the "
        "paper's alpha_min stop rule), evaluate it, write a 3D video with the acting option marked and the option "
        "map into the run directory. --preset demo-pixels runs the pixel corridor instead.",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs/demo"),
        help="run directory (default runs/demo); a demo run already there resumes or is evaluated again",
    )
    p.add_argument("--preset", default="demo", help="demo (default: the rays corridor) or demo-pixels")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="override a preset field")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p = sub.add_parser("presets", help="list presets and their values", description="List the presets.")
    p.add_argument("name", nargs="?", help="show one preset in full (all fields)")
    p.add_argument(
        "--fields",
        action="store_true",
        help="list every config field, its allowed values and its default (with NAME: that preset's value)",
    )
    sub.add_parser("envs", help="list the registered ssoc environment ids", description="List environment ids.")
    _add_experiment_commands(sub)
    return parser


def _add_backend_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=int, help="number of seeds, 0..N-1 (default 5; reproduce: the experiment's)")
    p.add_argument("--steps", type=float, help="environment steps per run (default: the preset's or experiment's)")
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="runs in parallel (local backend; 1 torch thread each, and with --jobs 1 every core: --set threads=1 "
        "beside other work)",
    )
    p.add_argument("--backend", choices=["local", "ray"], default="local", help="local processes (default) or Ray")
    p.add_argument("--address", help="Ray cluster address (ray backend; default: start a local instance)")
    p.add_argument("--gpus-per-run", type=float, default=0.0, help="GPU share per run (ray backend)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="override a field in every run")
    p.add_argument("--dry-run", action="store_true", help="list the runs and their state, train nothing")


def _add_experiment_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="train every (algorithm, seed) pair; resumable",
        description="Multi-seed sweep: OUT/<algo>/seed<N> per run; finished runs are skipped, interrupted ones "
        "resume, and a run there made with other settings is refused; a summary table is written at the end.",
    )
    p.add_argument("--env", required=True, help="environment id")
    p.add_argument("--algos", required=True, help="comma-separated algorithms, e.g. ssoc,sac,soc")
    p.add_argument("--preset", help="preset for every algorithm (default: the env's own)")
    p.add_argument("--out", type=Path, required=True, help="the sweep's folder: OUT/<algo>/seed<N>, OUT/summary.md")
    _add_backend_args(p)
    p = sub.add_parser(
        "plot",
        help="learning curves: mean over seeds, band +- std/2",
        description="Plot a metric of runs over environment steps (mean over seeds, band +- std/2), with a CSV "
        "of the plotted numbers beside the PNG.",
    )
    p.add_argument("runs", nargs="+", type=Path, help="run directories or folders holding them")
    p.add_argument("--metric", default="episode_length", help="episode_length | episode_return | success | eval_*")
    p.add_argument(
        "--out", type=Path, default=Path("curves.png"), help="figure (.png, .pdf or .svg; default ./curves.png)"
    )
    p.add_argument("--window", type=int, default=20, help="trailing mean over this many episodes (default 20)")
    p.add_argument("--label-by", choices=["algo", "dir"], default="algo", help="curve label: algorithm or folder")
    p = sub.add_parser(
        "reproduce",
        help="run one of the paper's experiments",
        description="Run a named experiment of the paper (see --list): its sweep, figure and summary table.",
    )
    p.add_argument("name", nargs="?", help="experiment name")
    p.add_argument("--list", action="store_true", help="list the experiments")
    p.add_argument(
        "--out", type=Path, default=Path("runs/reproduce"), help="runs go to OUT/NAME (default runs/reproduce)"
    )
    _add_backend_args(p)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ssoc")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _check_backend_args(args: argparse.Namespace) -> None:
    """The sweep's numbers, before anything is planned or written."""
    if args.seeds is not None and args.seeds < 1:
        raise UserError(f"--seeds must be >= 1, got {args.seeds}")
    if args.jobs < 1:
        raise UserError(f"--jobs must be >= 1, got {args.jobs}")
    if not (math.isfinite(args.gpus_per_run) and args.gpus_per_run >= 0):
        raise UserError(f"--gpus-per-run must be >= 0, got {args.gpus_per_run:g}")


def _with_sets(flags: dict, sets: dict) -> dict:
    """The fields given by flags (--steps, --seed, ...) and by --set together; one field given both ways is
    refused rather than one of them silently winning."""
    both = sorted(set(flags) & set(sets))
    if both:
        raise UserError(f"{', '.join(both)} given both as a flag and by --set: give it once")
    return {**flags, **sets}


def _refuse_sweep_sets(args: argparse.Namespace) -> None:
    """A sweep's env, algorithms and seeds are its own arguments: by --set they would be dropped or would win."""
    from ssoc.config import parse_set_args

    fixed = sorted({"env", "algo", "seed"} & set(parse_set_args(args.set)))
    if fixed:
        source = (
            "the experiment fixes env and algo, and seeds come from --seeds"
            if args.command == "reproduce"
            else "a sweep takes them from --env, --algos and --seeds"
        )
        raise UserError(f"--set {', '.join(fixed)}: {source}")


def _resume_hint(command: str, run_dir: object = None) -> str:
    """How to carry on after a stop: a sweep or the demo by running the same command again (it skips what is done,
    resumes what was cut and, for the demo, evaluates afterwards), a training by `ssoc train --resume`."""
    if command in ("sweep", "reproduce", "demo"):
        return f"run the same command again to resume the {'demo' if command == 'demo' else 'sweep'}"
    return f"continue with `ssoc train --resume {run_dir or 'RUN_DIR'}`"


def _warn_unread(specs_by_algo: dict, preset: str | None, overrides: dict) -> None:
    """As `ssoc train` does: a --set field that an arm's algorithm does not read has no effect there."""
    from ssoc.config import unread_fields
    from ssoc.presets import build_config

    for algo, spec in specs_by_algo.items():
        unread = unread_fields(build_config(preset, {**spec.overrides, "algo": algo}), overrides)
        if unread:
            print(f"warning: algo {algo} does not read {', '.join(unread)}: no effect", file=sys.stderr)


def _warn_without_preset(preset: str | None, env: str | None) -> None:
    """A registered env without a preset of its own trains with the config's defaults: say so (an unknown env
    is refused later, in one line)."""
    import gymnasium as gym

    import ssoc  # noqa: F401 - registers the ssoc/ ids

    if preset is None and env in gym.registry:
        print(f"warning: no preset for {env}: the config defaults apply (the paper's Table I, pixel corridor); "
              "--preset picks another", file=sys.stderr)  # fmt: skip


def _steps(value: float) -> int:
    """``--steps`` (parsed as a float, for ``2e4``) as an integer; its range is the config's rule."""
    if not (math.isfinite(value) and value.is_integer()):
        raise UserError(f"--steps needs a whole number, got {value:g}")
    return int(value)


def _backend_overrides(args: argparse.Namespace) -> dict:
    from ssoc.config import parse_set_args

    flags = {} if args.steps is None else {"steps": _steps(args.steps)}
    return _with_sets(flags, parse_set_args(args.set))


def _run_sweep(specs: list, args: argparse.Namespace, out: Path) -> list:
    from ssoc.experiments.sweep import execute, format_table, run_state, summarize

    for s in specs:
        print(f"{s.label:>18s} seed {s.seed}: {run_state(s.run_dir, s.overrides.get('steps')):8s} {s.run_dir}")
    if args.dry_run:
        return []
    execute(specs, args.backend, args.jobs, args.address, args.gpus_per_run)
    rows = summarize(specs, out)
    print(format_table(rows))
    return rows


def cmd_sweep(args: argparse.Namespace) -> int:
    from ssoc.experiments.sweep import Arm, plan_sweep
    from ssoc.presets import DEFAULT_PRESET_FOR_ENV

    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    if not algos:
        raise UserError("--algos needs at least one algorithm")
    _check_backend_args(args)
    _refuse_sweep_sets(args)
    preset = args.preset or DEFAULT_PRESET_FOR_ENV.get(args.env)
    _warn_without_preset(preset, args.env)
    arms = [Arm(a, a, preset, {"env": args.env}) for a in algos]
    overrides = _backend_overrides(args)
    specs = plan_sweep(arms, list(range(args.seeds or 5)), args.out, overrides)
    _warn_unread({s.algo: s for s in specs}, preset, overrides)
    _run_sweep(specs, args, args.out)
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    import numpy as np

    from ssoc.experiments.plot import plot_runs

    if args.window < 1:
        raise UserError(f"--window must be >= 1, got {args.window}")
    from matplotlib.figure import Figure

    formats = Figure().canvas.get_supported_filetypes()
    if args.out.suffix.lower().lstrip(".") not in formats:
        raise UserError(f"--out {args.out}: the figure needs a file type matplotlib writes ({', '.join(formats)})")
    res = plot_runs(args.runs, args.metric, args.out, args.window, args.label_by)
    for label, d in res.items():
        j = int(np.flatnonzero(~np.isnan(d["mean"]))[-1])  # the curve's end (shorter arms end early)
        print(
            f"{label}: final {args.metric} {d['mean'][j]:.4g} (band {d['lower'][j]:.4g}..{d['upper'][j]:.4g}) "
            f"at step {d['step'][j]:.0f}"
        )
    print(f"wrote {args.out} and {args.out.with_suffix('.csv')}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from ssoc.experiments.plot import plot_runs
    from ssoc.experiments.reproduce import EXPERIMENTS, campaign_arm_dir, get_experiment, write_verdict
    from ssoc.experiments.sweep import plan_sweep

    if args.list or not args.name:
        for e in EXPERIMENTS.values():
            arms = ", ".join(
                f"{a.label}[{a.preset}" + "".join(f" {k}={v}" for k, v in a.overrides.items()) + "]" for a in e.arms
            )
            print(f"{e.name:22s} {e.figure:26s} {e.seeds} seeds x {e.steps} steps: {arms}")
            print(f"{'':22s} claim: {e.claim}")
        return 0
    exp = get_experiment(args.name)
    _check_backend_args(args)
    _refuse_sweep_sets(args)
    seeds = list(range(args.seeds or exp.seeds))
    ov = {"steps": exp.steps, **_backend_overrides(args)}
    if exp.label is None:
        out = args.out / exp.name
        specs = plan_sweep(list(exp.arms), seeds, out, ov)
    else:  # the campaign: runs shared between figures, seed 0 of every arm first (docs/campaign.md)
        out = args.out / "figures" / exp.label
        specs = plan_sweep(list(exp.arms), seeds, args.out, ov, arm_dir=lambda a: campaign_arm_dir(args.out, a))
        specs.sort(key=lambda s: s.seed)
    _run_sweep(specs, args, out)
    if args.dry_run:
        return 0
    dirs = [campaign_arm_dir(args.out, a) for a in exp.arms] if exp.label else [out]
    rename = {d.name: a.label for d, a in zip(dirs, exp.arms, strict=True)} if exp.label else None
    for metric in (exp.metric, *exp.extra_metrics):
        name = f"{exp.label}.png" if exp.label and metric == exp.metric else f"{metric}.png"
        plot_runs(dirs, metric, out / name, label_by="dir", title=f"{exp.name}: {exp.claim}", rename=rename)
    if exp.label is not None:
        write_verdict(exp, args.out, out)
    print(f"figures and summary in {out}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from ssoc.config import apply_resume_overrides, parse_set_args, unread_fields
    from ssoc.presets import DEFAULT_PRESET_FOR_ENV, build_config
    from ssoc.rundir import load_run_config
    from ssoc.trainer import Trainer

    # The config is built and validated (ssoc.config.FIELD_RULES) before the Trainer makes an env or a run dir.
    if args.resume is not None:
        if args.env or args.algo or args.preset or args.seed is not None or args.out is not None:
            raise UserError(
                "--resume continues the run in its own folder with its own config.json: --env, --algo, --preset, "
                "--seed and --out cannot be given (--set changes the resumable fields, see `ssoc presets --fields`)"
            )
        cfg = load_run_config(args.resume)
        changes: dict = {} if args.steps is None else {"steps": _steps(args.steps)}
        if args.device:
            changes["device"] = args.device
        changes = _with_sets(changes, parse_set_args(args.set))
        cfg = apply_resume_overrides(cfg, changes)  # a field outside RESUMABLE_FIELDS: ConfigError, nothing written
        try:
            trainer = Trainer(cfg, args.resume, resume=True, progress=not args.no_progress)
        except NothingToTrain as e:
            print(e)
            return 0
        out = args.resume
    else:
        preset = args.preset or DEFAULT_PRESET_FOR_ENV.get(args.env or "ssoc/Corridor-v0")
        _warn_without_preset(preset, args.env)
        overrides: dict = {}
        for key in ("env", "algo", "seed", "device"):
            if getattr(args, key) is not None:
                overrides[key] = getattr(args, key)
        if args.steps is not None:
            overrides["steps"] = _steps(args.steps)
        overrides = _with_sets(overrides, parse_set_args(args.set))
        cfg = build_config(preset, overrides)
        unread = unread_fields(cfg, overrides)
        if unread:
            print(f"warning: algo {cfg.algo} does not read {', '.join(unread)}: no effect", file=sys.stderr)
        out = args.out or Path("runs") / f"{preset or 'custom'}-{cfg.algo}-s{cfg.seed}"
        trainer = Trainer(cfg, out, progress=not args.no_progress)
    try:
        summary = trainer.train()
    finally:
        trainer.close()
    print(json.dumps({"run_dir": str(out), **{k: v for k, v in summary.items() if k != "final_eval"}}))
    if "final_eval" in summary:
        ev = summary["final_eval"]
        print(
            f"final eval: return {ev['return_mean']:.3f} +- {ev['return_std']:.3f}, "
            f"length {ev['length_mean']:.1f}" + (f", success {ev['success_rate']:.2f}" if "success_rate" in ev else "")
        )
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from ssoc.checkpoint import write_json_atomic
    from ssoc.config import check_start_jitter, heldout_env_kwargs, with_start_jitter
    from ssoc.evaluation import evaluate
    from ssoc.rundir import load_agent

    if args.episodes < 1:
        raise UserError("--episodes must be >= 1")
    if args.video is not None and args.video.suffix.lower() not in (".mp4", ".gif"):
        raise UserError(f"--video {args.video}: the video must end in .mp4 or .gif")
    if args.start_jitter is not None:  # before loading anything: the env would refuse it only in evaluate()
        check_start_jitter(args.start_jitter)
    export = args.run_dir.is_file()
    if export and (args.option_figures or args.checkpoint == "best"):
        raise UserError(
            f"{args.run_dir} is a weights file: --option-figures and --checkpoint best need a run directory"
        )
    if args.option_figures and args.checkpoint == "best":  # they would replace the run's options.json
        raise UserError("--option-figures draws the run's last checkpoint (its options.json): drop --checkpoint best")
    deterministic = {"config": None, "mean": True, "sample": False}[args.actions]
    cfg, agent, env = load_agent(
        args.run_dir, args.device, eval_deterministic=deterministic, checkpoint=args.checkpoint, acting=True
    )
    env.close()
    for flag, wanted in (("--option-figures", args.option_figures), ("--prefixes", args.prefixes)):
        if wanted and cfg.algo != "ssoc":
            raise UserError(f"{flag} needs an SSOC run; {args.run_dir} holds {cfg.algo!r}")
    name = "eval-best" if args.checkpoint == "best" else "eval"
    if args.actions != "config":
        name += f"-{args.actions}"
    if args.start_jitter is not None:
        jittered = with_start_jitter(cfg, args.start_jitter)
        if getattr(agent, "cfg", None) is cfg:  # agents that hold the run's config (SSOC, HER) see the same starts
            agent.cfg = jittered
        cfg = jittered
        name += f"-jitter{args.start_jitter:g}"
    res = {**evaluate(agent, cfg, args.episodes, video=args.video), "deterministic": cfg.eval_deterministic}
    res["start_heading_jitter_deg"] = heldout_env_kwargs(cfg).get("start_heading_jitter_deg", 0.0)
    name += ".json"
    where = args.run_dir.parent / f"{args.run_dir.stem}-{name}" if export else Path(args.run_dir) / name
    write_json_atomic(where, res)
    msg = f"return {res['return_mean']:.3f} +- {res['return_std']:.3f}, length {res['length_mean']:.1f}"
    if "success_rate" in res:
        msg += f", success rate {res['success_rate']:.2f}"
    print(f"{args.run_dir}: {args.episodes} episodes: {msg}")
    if args.option_figures:
        from ssoc.agents.ssoc import write_option_figures

        written = write_option_figures(agent, cfg, args.run_dir)
        print("option figures: " + ", ".join(written.values()))
    if args.prefixes:
        _print_option_table(agent, cfg, args.episodes, where.parent / where.name.replace("eval", "prefixes", 1))
    return 0


def _print_option_table(agent: object, cfg: object, episodes: int, path: Path) -> None:
    """What each option adds (ssoc.experiments.prefixes): printed, and written to ``path``."""
    from ssoc.checkpoint import write_json_atomic
    from ssoc.experiments.prefixes import format_table, option_table

    rows = option_table(agent, cfg, episodes)
    write_json_atomic(path, rows)
    print(f"what each option adds ({episodes} evaluation episodes each; {path}):\n{format_table(rows)}")


def cmd_export(args: argparse.Namespace) -> int:
    from ssoc.rundir import export_weights

    path = export_weights(args.run_dir, args.out, checkpoint=args.checkpoint)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB): `ssoc eval {path}` evaluates it")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from ssoc.checkpoint import write_json_atomic
    from ssoc.config import parse_set_args
    from ssoc.evaluation import evaluate
    from ssoc.presets import build_config
    from ssoc.rundir import load_agent, load_run_config
    from ssoc.trainer import Trainer

    resume = (args.out / "checkpoint.pt").exists()
    if resume:  # an existing demo run continues with its own config.json, as `ssoc train --resume` does
        if args.set:
            raise UserError(f"{args.out} holds a demo run, which resumes with its own config.json: --set needs "
                            "another --out")  # fmt: skip
        cfg = load_run_config(args.out)
        wanted = build_config(args.preset)
        if (cfg.env, cfg.algo) != (wanted.env, wanted.algo):  # not a run of this demo (--set may change the rest)
            raise UserError(f"{args.out} holds a {cfg.algo} run on {cfg.env}, not the {args.preset} demo "
                            f"({wanted.algo} on {wanted.env}): give another --out")  # fmt: skip
    else:
        cfg = build_config(args.preset, parse_set_args(args.set))
    try:
        trainer = Trainer(cfg, args.out, resume=resume, progress=not args.no_progress)
    except NothingToTrain:  # a finished demo run: evaluated again below
        trainer = None
    if trainer is not None:
        try:
            trainer.train()
        finally:
            trainer.close()
    cfg, agent, env = load_agent(args.out, acting=True)
    env.close()
    res = evaluate(agent, cfg, max(cfg.eval_episodes, 1), video=args.out / "eval.mp4")
    write_json_atomic(args.out / "eval.json", res)
    if cfg.algo == "ssoc":
        from ssoc.agents.ssoc import write_option_figures

        write_option_figures(agent, cfg, args.out)
    print(
        f"demo run in {args.out}: eval return {res['return_mean']:.3f}, length {res['length_mean']:.1f}; "
        f"video {args.out / 'eval.mp4'}"
    )
    if cfg.algo == "ssoc":
        _print_option_table(agent, cfg, max(cfg.eval_episodes, 1), args.out / "prefixes.json")
    return 0


def cmd_presets(args: argparse.Namespace) -> int:
    from ssoc.config import FIELD_RULES, RESUMABLE_FIELDS, RunConfig, field_names, reads
    from ssoc.presets import PRESETS, build_config

    if args.fields:  # with a NAME, that preset's values in place of the defaults
        d = (build_config(args.name) if args.name else RunConfig()).to_dict()
        print(f"{'field':28s} {args.name or 'default':18s} allowed")
        for k in field_names():
            rule = FIELD_RULES.get(k)
            allowed = "" if rule is None else rule.text + (f"  ({', '.join(rule.algos)} only)" if rule.algos else "")
            resumable = "  [resume]" if k in RESUMABLE_FIELDS else ""
            print(f"{k:28s} {d[k]!r:18s} {allowed}{resumable}".rstrip())
        print("[resume]: may also change when a run is resumed: ssoc train --resume RUN_DIR --set FIELD=VALUE")
        return 0

    if args.name:
        cfg = build_config(args.name)
        for k, v in cfg.to_dict().items():
            print(f"{k:28s} {v!r}" + ("" if reads(cfg.algo, k) else f"  (not read by {cfg.algo})"))
        return 0
    default_algo = RunConfig().algo
    for name, values in PRESETS.items():  # each preset's own values, less those its algorithm does not read
        algo = values.get("algo", default_algo)
        print(f"{name}: " + ", ".join(f"{k}={v}" for k, v in values.items() if reads(algo, k)))
    return 0


def cmd_envs(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import ssoc  # noqa: F401

    for k in sorted(gym.registry):
        if k.startswith("ssoc/"):
            print(k)
    return 0


COMMANDS = {
    "train": cmd_train,
    "eval": cmd_eval,
    "export": cmd_export,
    "demo": cmd_demo,
    "presets": cmd_presets,
    "envs": cmd_envs,
    "sweep": cmd_sweep,
    "plot": cmd_plot,
    "reproduce": cmd_reproduce,
}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except UserError as e:
        print(f"ssoc {args.command}: error: {e}", file=sys.stderr)
        return 2
    except NonFiniteError as e:  # the run's last checkpoint is the last good state
        print(f"ssoc {args.command}: error: {e}", file=sys.stderr)
        return 3
    except TrainingStopped as e:
        print(f"ssoc {args.command}: {e}; {_resume_hint(args.command, e.run_dir)}", file=sys.stderr)
        return 143
    except BrokenPipeError:  # `ssoc presets | head`: the reader has gone; end quietly, as a SIGPIPE'd tool would
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except KeyboardInterrupt:
        trains = args.command in ("train", "sweep", "reproduce", "demo")
        how = f": the last checkpoint stands; {_resume_hint(args.command)}" if trains else ""
        print(f"ssoc {args.command}: interrupted{how}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
