import csv
import json
import math
import re
import subprocess
import sys

import pytest

from conftest import train_tiny_rays_ssoc
from ssoc.cli import main

TINY = ["--set", "hidden=[16]", "--set", "mlp_hidden=[16]", "--set", "learning_starts=20", "--set", "batch_size=8",
        "--set", "eval_episodes=1", "--set", "threads=1", "--no-progress"]  # fmt: skip


@pytest.mark.parametrize("cmd", [[], ["train"], ["eval"], ["demo"], ["presets"], ["envs"]])
def test_help_everywhere(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([*cmd, "--help"])
    assert e.value.code == 0
    assert "usage: ssoc" in capsys.readouterr().out


def test_unknown_env_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--env", "NoSuchEnv-v9", "--algo", "sac", "--out", str(out), *TINY]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown environment 'NoSuchEnv-v9'" in err[0]
    assert not out.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--preset", "nope"], "unknown preset 'nope'"),
        (["--preset", "pendulum", "--set", "no_such_field=1"], "unknown config field(s): no_such_field"),
        (["--preset", "pendulum", "--set", "lr=fast"], "bad value for lr"),
        (["--preset", "pendulum", "--set", "lr"], "--set expects FIELD=VALUE"),
        (["--preset", "pendulum", "--set", "bce_success_label=discounted"], "expected one of zero | drop"),
        (["--preset", "pendulum", "--algo", "sac-discrete"], "continuous actions: use --algo sac"),
        (["--preset", "pendulum", "--algo", "dqn"], "bad value for algo: 'dqn' (allowed: sac | sac-discrete"),
    ],
)
def test_bad_input_exits_2(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    assert main(["train", *args, "--out", str(out), "--steps", "50"]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_train_eval_roundtrip_and_bad_checkpoint(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--preset", "pendulum", "--steps", "60", "--out", str(out), *TINY]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[0])["steps"] == 60
    assert main(["eval", str(out), "--episodes", "2"]) == 0
    res = json.loads((out / "eval.json").read_text())
    assert res["episodes"] == 2 and len(res["per_episode"]) == 2 and "return_std" in res
    assert res["deterministic"] is True  # the pendulum preset evaluates the policy mean
    assert main(["eval", str(out), "--episodes", "2", "--actions", "sample"]) == 0
    sampled = json.loads((out / "eval-sample.json").read_text())
    assert sampled["deterministic"] is False and sampled["per_episode"] != res["per_episode"]
    assert json.loads((out / "eval.json").read_text()) == res  # the run's own evaluation is left alone
    capsys.readouterr()
    assert main(["eval", str(out), "--option-figures"]) == 2
    assert "--option-figures needs an SSOC run" in capsys.readouterr().err
    assert main(["eval", str(out), "--prefixes"]) == 2
    assert "--prefixes needs an SSOC run" in capsys.readouterr().err
    assert main(["eval", str(out), "--start-jitter", "3"]) == 2
    assert "--start-jitter needs a corridor-family env" in capsys.readouterr().err
    assert main(["train", "--resume", str(out), "--steps", "80", "--no-progress"]) == 0
    info = json.loads((out / "config.json").read_text())
    assert info["config"]["steps"] == 80  # config.json follows the new budget
    assert [(r["step"], r["steps"]) for r in info["resumes"]] == [(60, 80)]
    assert info["resumes"][0]["changed"] == {"steps": {"from": 60, "to": 80}}
    assert json.loads((out / "summary.json").read_text())["steps"] == 80
    (out / "checkpoint.pt").write_bytes(b"\x00truncated")
    capsys.readouterr()
    assert main(["eval", str(out)]) == 2
    assert "unreadable checkpoint" in capsys.readouterr().err
    assert main(["eval", str(tmp_path / "nothing")]) == 2


def test_eval_with_jittered_starts_writes_its_own_file(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--preset", "corridor-rays-sac", "--steps", "40", "--out", str(out), *TINY]) == 0
    assert main(["eval", str(out), "--episodes", "6", "--actions", "mean", "--start-jitter", "0"]) == 0
    fixed = json.loads((out / "eval-mean-jitter0.json").read_text())
    assert len({r["length"] for r in fixed["per_episode"]}) <= 2  # two fixed starts, the policy mean
    assert fixed["start_heading_jitter_deg"] == 0.0
    assert main(["eval", str(out), "--episodes", "6", "--actions", "mean", "--start-jitter", "5"]) == 0
    res = json.loads((out / "eval-mean-jitter5.json").read_text())
    assert res["start_heading_jitter_deg"] == 5.0 and len(res["per_episode"]) == 6
    assert json.loads((out / "eval-mean-jitter0.json").read_text()) == fixed
    assert main(["eval", str(out), "--episodes", "6", "--actions", "mean"]) == 0  # the run's own: 3 degrees
    assert json.loads((out / "eval-mean.json").read_text())["start_heading_jitter_deg"] == 3.0
    assert json.loads((out / "config.json").read_text())["config"]["env_kwargs"] == {}  # the run is unchanged
    capsys.readouterr()
    assert main(["eval", str(out), "--start-jitter", "50"]) == 2
    assert "--start-jitter must be in [0, 45]" in capsys.readouterr().err


def test_presets_and_envs_listing(capsys):
    assert main(["presets"]) == 0
    out = capsys.readouterr().out
    for name in ("corridor", "corridor-color", "corridor-instruction", "corridor-arrows", "pendulum"):
        assert f"{name}:" in out
    assert main(["presets", "corridor"]) == 0
    assert "alpha_min" in capsys.readouterr().out
    # a SAC preset built on an SSOC one lists only what SAC reads; its full view marks the rest
    line = next(x for x in out.splitlines() if x.startswith("corridor-rays-sac:"))
    assert "algo=sac" in line and "alpha_min" not in line and "max_options" not in line and "lr=0.0003" in line
    assert main(["presets", "corridor-rays-sac"]) == 0
    assert re.search(r"alpha_min +0.1  \(not read by sac\)", capsys.readouterr().out)
    assert main(["envs"]) == 0


def test_console_script_exit_code(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "ssoc.cli", "train", "--preset", "nope", "--out", str(tmp_path / "x")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 2 and "unknown preset" in r.stderr


def test_demo_again_resumes_with_its_own_config(tmp_path, capsys):
    out = tmp_path / "demo"
    small = ["--set", "steps=80", "--set", "learning_starts=20", "--set", "batch_size=8", "--set", "eval_episodes=1",
             "--set", "threads=1", "--set", "option_max_steps=30", "--set", "bce_rollout_transitions=40",
             "--set", "bce_steps=5"]  # fmt: skip
    assert main(["demo", "--out", str(out), "--no-progress", *small]) == 0
    # the demo ends with what each option adds: options 1..j for every j, then the oracle selecting
    printed = capsys.readouterr().out
    rows = json.loads((out / "prefixes.json").read_text())
    k = len(json.loads((out / "options.json").read_text()))
    assert [r["options"] for r in rows][:k] == list(range(1, k + 1)) and "what each option adds" in printed
    assert all(f"1..{j}" in printed for j in range(2, k + 1))
    if k > 1:  # the rays corridor has snapshots: the oracle's row closes the table
        assert rows[-1]["selection"] == "oracle" and rows[-1]["options"] == k and "the oracle" in printed
    assert main(["demo", "--out", str(out), "--no-progress"]) == 0  # not the demo preset's full budget
    info = json.loads((out / "config.json").read_text())
    assert info["config"]["steps"] == 80 and "resumes" not in info  # finished: evaluated again, nothing trained
    capsys.readouterr()
    assert main(["demo", "--out", str(out), "--no-progress", "--set", "steps=90"]) == 2
    assert "resumes with its own config.json" in capsys.readouterr().err
    assert main(["demo", "--out", str(out), "--no-progress", "--preset", "demo-pixels"]) == 2
    assert "holds a ssoc run on ssoc/CorridorRays-v0, not the demo-pixels demo" in capsys.readouterr().err
    # `ssoc eval --option-figures` writes the option visuals of any SSOC run, as the demo does
    figures = ("options.json", "option_map.png", "options.mp4")
    for name in figures:
        (out / name).unlink()
    assert main(["eval", str(out), "--episodes", "1", "--option-figures"]) == 0
    assert all((out / name).stat().st_size > 0 for name in figures)
    assert json.loads((out / "options.json").read_text())[0]["stop_reason"] in ("alpha_min", "step_budget")


# ------------------------------------------------------------------ fail fast, never checkpoint garbage (issue 19)
@pytest.mark.parametrize(
    "args, message",
    [
        (["--preset", "corridor", "--steps", "-5"], "bad value for steps: -5 (allowed: integer >= 1)"),
        (["--preset", "pendulum", "--steps", "2.5"], "--steps needs a whole number, got 2.5"),
        (["--preset", "pendulum", "--set", "batch_size=0"], "bad value for batch_size: 0 (allowed: integer >= 1)"),
        (["--preset", "pendulum", "--set", "buffer_size=0"], "bad value for buffer_size: 0 (allowed: integer >= 1)"),
        (["--preset", "pendulum", "--set", "lr=-1"], "bad value for lr: -1.0 (allowed: > 0)"),
        (["--preset", "pendulum", "--set", "gamma=1.5"], "bad value for gamma: 1.5 (allowed: [0, 1])"),
        (["--preset", "pendulum", "--set", "tau=2"], "bad value for tau: 2.0 (allowed: [0, 1])"),
        (["--preset", "pendulum", "--set", "batch_size=512", "--set", "buffer_size=100"], "larger than buffer_size"),
        (["--preset", "pendulum", "--seed", "-1"], "bad value for seed: -1"),
        (["--preset", "pendulum", "--seed", str(2**64)], "allowed: integer [0, 4294967295]"),  # not torch's overflow
        (["--preset", "pendulum", "--device", "gpu"], "bad value for device: 'gpu' (allowed: cpu | cuda | cuda:N)"),
        (["--preset", "pendulum", "--set", 'hidden=["a"]'], "expected a list of integers"),
        (["--preset", "pendulum", "--set", "hidden=[1.5]"], "bad value for hidden: [1.5]"),  # not silently 1
        (["--preset", "pendulum", "--steps", "20", "--set", "steps=10"], "steps given both as a flag and by --set"),
        (["--preset", "pendulum", "--set", "batch_size=1e400"], "bad value for batch_size: '1e400'"),
        (["--preset", "corridor-rays-sac", "--set", 'env_kwargs={"bogus": 1}'], "refuses env_kwargs {'bogus': 1}"),
        (["--preset", "corridor-rays-sac", "--set", 'env_kwargs={"layout": "nope"}'], "unknown layout 'nope'"),
        (["--preset", "corridor-rays-sac", "--set", "encoder=image", "--set", "frame_stack=4"], "set encoder=mlp"),
    ],
)
def test_bad_settings_exit_2_with_one_line_before_anything_is_written(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    assert main(["train", *args, "--out", str(out), "--no-progress"]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ssoc train: error: ") and message in err[0], err
    assert captured.out == "" and not out.exists()


def test_resume_refuses_bad_steps_and_leaves_the_run_alone(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--preset", "pendulum", "--steps", "30", "--out", str(out), *TINY]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    capsys.readouterr()
    assert main(["train", "--resume", str(out), "--steps", "-5", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad value for steps: -5" in err[0]
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    (out / "config.json").write_text((out / "config.json").read_text().replace('"tau": 0.005', '"tau": 2'))
    assert main(["train", "--resume", str(out), "--no-progress"]) == 2  # a broken config.json: one line too
    assert "config.json: bad value for tau: 2" in capsys.readouterr().err


def test_presets_fields_lists_the_allowed_values(capsys):
    assert main(["presets", "--fields"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert "[0, 1]" in lines["gamma"] and "integer >= 1" in lines["batch_size"] and "> 0" in lines["lr"]
    assert "(0, 1]" in lines["alpha_min"] and "(ssoc only)" in lines["alpha_min"]
    assert "none or integer >= 1" in lines["buffer_tail"] and "off | select" in lines["ssoc_oracle"]
    assert lines["lr"].endswith("[resume]") and lines["bce_steps"].endswith("(ssoc only)  [resume]")
    assert "[resume]" not in lines["gamma"] and "[resume]" not in lines["hidden"]
    assert main(["presets", "pendulum", "--fields"]) == 0  # that preset's values in the value column
    lines = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines()}
    assert lines["field"][1] == "pendulum" and lines["batch_size"][1] == "256" and lines["lr"][1] == "0.001"


def test_setting_another_algorithms_field_warns(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "--preset", "pendulum", "--steps", "20", "--set", "alpha_min=0.5", "--out", str(out), *TINY]
    assert main(args) == 0
    assert "warning: algo sac does not read alpha_min: no effect" in capsys.readouterr().err


def _checkpoint_step(run_dir):
    from ssoc.checkpoint import load_checkpoint

    return load_checkpoint(run_dir / "checkpoint.pt")["step"]


def test_diverging_run_stops_with_exit_3_and_writes_no_checkpoint(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "--preset", "pendulum", "--set", "lr=1000", "--set", "log_every=5", "--steps", "400"]
    assert main([*args, "--out", str(out), *TINY]) == 3
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and captured.out == "", err
    m = re.fullmatch(
        r"ssoc train: error: non-finite (\S+) \((nan|-?inf)\) at step (\d+) \(last good checkpoint: none\)", err[0]
    )
    assert m, err[0]
    step = int(m.group(3))
    assert 20 < step < 400
    assert not (out / "checkpoint.pt").exists() and not (out / "summary.json").exists()
    rows = list(csv.DictReader((out / "scalars.csv").open()))
    assert rows and all(int(r["step"]) < step for r in rows)  # what was logged before the failure stays
    assert all(math.isfinite(float(r["value"])) for r in rows)
    assert any((out / "tb").iterdir())


def test_divergence_on_resume_keeps_the_last_good_checkpoint(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--preset", "pendulum", "--steps", "60", "--out", str(out), *TINY]) == 0
    good = (out / "checkpoint.pt").read_bytes()
    capsys.readouterr()  # the resumed run continues with lr 1e6: the first update overflows
    assert main(["train", "--resume", str(out), "--steps", "200", "--set", "lr=1e6", "--no-progress"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.fullmatch(
        r"ssoc train: error: non-finite .* at step 6\d \(last good checkpoint: step 60\)", err[0]
    ), err
    assert (out / "checkpoint.pt").read_bytes() == good
    # the setting fixed: --resume continues from the good checkpoint
    assert main(["train", "--resume", str(out), "--steps", "100", "--set", "lr=1e-3", "--no-progress"]) == 0
    assert json.loads((out / "summary.json").read_text())["steps"] == 100 and _checkpoint_step(out) == 100
    resumes = json.loads((out / "config.json").read_text())["resumes"]
    assert [(r["step"], r["changed"]["lr"]) for r in resumes] == [
        (60, {"from": 1e-3, "to": 1e6}),  # the pendulum preset's lr
        (60, {"from": 1e6, "to": 1e-3}),
    ]


def _files(run_dir):
    return {str(p.relative_to(run_dir)): p.read_bytes() for p in sorted(run_dir.rglob("*")) if p.is_file()}


def test_diverged_run_resumes_with_a_fixed_lr_from_its_last_good_checkpoint(tmp_path, capsys):
    """The issue's case: `--set lr=1000` diverges (exit 3), the last good checkpoint stays, and `--resume RUN
    --set lr=1e-3` goes on from it to a finished run with finite results."""
    from ssoc.checkpoint import load_checkpoint

    out = tmp_path / "run"
    # no update before step 201, so the checkpoint at the end of the first episode (step 200) is good
    args = ["train", "--preset", "pendulum", *TINY, "--set", "lr=1000", "--set", "learning_starts=201",
            "--set", "checkpoint_every=200", "--set", "log_every=5", "--steps", "600", "--out", str(out)]  # fmt: skip
    assert main(args) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.fullmatch(
        r"ssoc train: error: non-finite \S+ \((nan|-?inf)\) at step (\d+) \(last good checkpoint: step 200\)", err[0]
    ), err
    good = load_checkpoint(out / "checkpoint.pt")
    assert good["step"] == 200 and good["agent"]["optim"]["critic_opt"]["param_groups"][0]["lr"] == 1000
    assert not (out / "summary.json").exists()

    assert main(["train", "--resume", str(out), "--set", "lr=1e-3", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out.splitlines()[0])["steps"] == 600 and "final eval" in captured.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 600 and math.isfinite(summary["final_eval"]["return_mean"])
    ck = load_checkpoint(out / "checkpoint.pt")
    assert ck["step"] == 600
    for name in ("critic_opt", "actor_opt", "alpha_opt"):
        assert [g["lr"] for g in ck["agent"]["optim"][name]["param_groups"]] == [1e-3], name
        assert ck["agent"]["optim"][name]["state"]  # the Adam moments trained on after the resume
    rows = list(csv.DictReader((out / "scalars.csv").open()))
    assert max(int(r["step"]) for r in rows) == 600 and all(math.isfinite(float(r["value"])) for r in rows)
    info = json.loads((out / "config.json").read_text())
    assert info["config"]["lr"] == 1e-3  # config.json says what the run goes on with
    assert [(r["step"], r["changed"]) for r in info["resumes"]] == [(200, {"lr": {"from": 1000.0, "to": 1e-3}})]


def test_resume_refuses_bad_or_unresumable_settings_and_leaves_the_run_alone(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--preset", "pendulum", "--steps", "30", "--out", str(out), *TINY]) == 0
    before = _files(out)
    cases = [
        (["--set", "gamma=0.9"], "cannot change gamma; only bce_steps, best_metric, checkpoint_every, device"),
        (["--set", "hidden=[16]"], "cannot change hidden;"),  # refused by field, even at the run's own value
        (["--set", "lr=1e-3", "--set", "batch_size=4"], "cannot change batch_size;"),
        (["--set", "no_such_field=1"], "unknown config field(s): no_such_field"),
        (["--set", "lr=-1"], "bad value for lr: -1.0 (allowed: > 0)"),
        (["--set", "lr=fast"], "bad value for lr: 'fast'"),
        (["--set", "eval_every=10", "--set", "eval_episodes=0"], "eval_every 10 needs eval_episodes >= 1"),
        (["--seed", "1"], "--env, --algo, --preset, --seed and --out cannot be given"),
        (["--out", str(tmp_path / "elsewhere")], "--seed and --out cannot be given"),  # not silently ignored
        (["--steps", "10"], "is at step 30: a budget of 10 steps is below it"),
    ]
    for args, message in cases:
        capsys.readouterr()
        assert main(["train", "--resume", str(out), *args, "--no-progress"]) == 2, args
        captured = capsys.readouterr()
        err = captured.err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("ssoc train: error: ") and message in err[0], err
        assert captured.out == ""
        assert _files(out) == before, args
    from ssoc.config import RESUMABLE_FIELDS

    capsys.readouterr()
    assert main(["train", "--resume", str(out), "--set", "tau=0.01", "--no-progress"]) == 2
    allowed = capsys.readouterr().err.split("; only ")[1].split(" may change")[0].split(", ")
    assert allowed == sorted(RESUMABLE_FIELDS)  # the message names every allowed field
    assert {"lr", "steps", "threads", "device", "eval_every", "eval_episodes", "checkpoint_every", "log_every",
            "video_fps"} <= set(allowed)  # fmt: skip


def test_train_into_a_run_directory_in_use_exits_2_with_one_line(tmp_path, capsys):
    from ssoc.checkpoint import RunDirLock

    out = tmp_path / "run"
    assert main(["train", "--preset", "pendulum", "--steps", "30", "--out", str(out), *TINY]) == 0
    capsys.readouterr()
    lock = RunDirLock(out).acquire()
    try:
        assert main(["train", "--resume", str(out), "--steps", "60", "--no-progress"]) == 2
    finally:
        lock.release()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is in use by another training process" in err[0], err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["sweep", "--env", "ssoc/CorridorRays-v0", "--algos", "sac", "--seeds", "0"], "--seeds must be >= 1, got 0"),
        (["sweep", "--env", "ssoc/CorridorRays-v0", "--algos", "sac", "--jobs", "0"], "--jobs must be >= 1, got 0"),
        (["reproduce", "corridor-rays-3", "--gpus-per-run", "-1"], "--gpus-per-run must be >= 0, got -1"),
        (["sweep", "--env", "NoSuch-v0", "--algos", "sac"], "unknown environment 'NoSuch-v0'"),  # at planning
        (["sweep", "--env", "ssoc/CorridorRays-v0", "--algos", "sac", "--set", "seed=7"], "--set seed: a sweep takes"),
        (["reproduce", "corridor-rays-3", "--set", "env=ssoc/Corridor-v0"], "--set env: the experiment fixes"),
        (["plot", "RUNS", "--window", "0"], "--window must be >= 1, got 0"),
        (["plot", "RUNS", "--out", "OUT/curves.txt"], "the figure needs a file type matplotlib writes"),
        (["eval", "RUNS", "--video", "OUT/v.txt"], "the video must end in .mp4 or .gif"),
    ],
)
def test_sweep_plot_and_eval_refuse_bad_numbers_and_names_before_writing(tmp_path, capsys, argv, message):
    """Refused in one line with exit 2 before any run is planned, trained or evaluated, and nothing is written."""
    out = tmp_path / "out"
    argv = [str(tmp_path) if a == "RUNS" else a.replace("OUT", str(out)) for a in argv]
    if argv[0] in ("sweep", "reproduce"):
        argv += ["--out", str(out), "--dry-run"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_version_and_the_rays_presets_of_every_task(capsys):
    from ssoc.presets import DEFAULT_PRESET_FOR_ENV, build_config

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("ssoc ")
    for task, env in (
        ("corridor-color", "ssoc/CorridorColorRays-v0"),
        ("corridor-arrows", "ssoc/CorridorArrowsRays-v0"),
    ):
        pixels, rays = build_config(task).to_dict(), build_config(DEFAULT_PRESET_FOR_ENV[env]).to_dict()
        assert rays["env"] == env and (rays["frame_stack"], rays["encoder"]) == (0, "mlp")
        assert {k for k in rays if rays[k] != pixels[k]} <= {
            "env",
            "frame_stack",
            "encoder",
            "mlp_hidden",
            "eval_every",
            "her_goal_key",  # where the goal sits in a flat vector (a pixel env's dict names it by key)
        }


def test_train_without_a_preset_for_its_env_warns(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--env", "ssoc/Drift-v0", "--algo", "sac", "--out", str(out), *TINY, "--steps", "20"]) == 0
    assert "warning: no preset for ssoc/Drift-v0: the config defaults apply" in capsys.readouterr().err


def test_resuming_a_finished_run_trains_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--preset", "pendulum", "--steps", "30", "--out", str(out), *TINY]) == 0
    before = _files(out)
    capsys.readouterr()
    assert main(["train", "--resume", str(out), "--no-progress"]) == 0
    assert f"{out} finished at step 30: nothing to train" in capsys.readouterr().out
    assert _files(out) == before  # no resume entry, no second final evaluation, no new TensorBoard file
    # a copy branched at an earlier checkpoint, or one stopped before its final evaluation, still trains
    (out / "summary.json").unlink()
    assert main(["train", "--resume", str(out), "--no-progress"]) == 0
    assert json.loads((out / "summary.json").read_text())["steps"] == 30


@pytest.mark.parametrize("argv", [["train", "--steps", "abc"], ["eval"], ["bogus"], ["plot", "x", "--window", "w"]])
def test_argument_errors_are_one_line_and_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and ": error: " in err[0] and "--help)" in err[0], err


def test_sweep_warns_about_fields_an_arm_does_not_read(tmp_path, capsys):
    argv = ["sweep", "--env", "ssoc/CorridorRays-v0", "--algos", "sac,ssoc", "--seeds", "1", "--set", "alpha_min=0.2"]
    assert main([*argv, "--out", str(tmp_path / "sw"), "--dry-run"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["warning: algo sac does not read alpha_min: no effect"]


@pytest.mark.parametrize("algo", ["ssoc", "sac"])
def test_export_is_weights_only_and_evaluates_as_the_run(tmp_path, capsys, algo):
    """`ssoc export RUN` writes the agent without replay or optimizer state; `ssoc eval FILE` gives the same
    evaluation as the run directory, and writes beside the file."""
    from ssoc.checkpoint import load_checkpoint

    if algo == "ssoc":
        run = train_tiny_rays_ssoc(tmp_path / "run")
    else:
        run = tmp_path / "run"
        assert main(["train", "--preset", "corridor-rays-sac", "--steps", "60", "--out", str(run), *TINY]) == 0
    assert main(["export", str(run), "--out", str(tmp_path / "kept" / "agent.pt")]) == 0
    path = tmp_path / "kept" / "agent.pt"
    assert path.stat().st_size < (run / "checkpoint.pt").stat().st_size / 2
    ck = load_checkpoint(path)
    assert ck["format"] == "ssoc-weights-2" and ck["algo"] == algo and "buffers" not in ck
    assert "summary" in ck and ck["config"]["seed"] == 0

    def names(tree, out=None) -> set:  # noqa: ANN001 - every key of the nested state
        out = set() if out is None else out
        if isinstance(tree, dict):
            for k, v in tree.items():
                out.add(k)
                names(v, out)
        elif isinstance(tree, list):
            for v in tree:
                names(v, out)
        return out

    # only what acting reads: no polyak targets, no beta target, no critic heads; the actor, encoder and betas
    held = names(ck["agent"])
    assert not any(n.startswith(("target_", "beta_target", "critic.")) for n in held)
    assert any(n.startswith("actor.") for n in held) and any(n.startswith("encoder.") for n in held)
    assert ("beta" in held) == (algo == "ssoc")

    def optimizer_states(tree) -> list:  # noqa: ANN001
        if isinstance(tree, dict):
            return [v for k, v in tree.items() if k in ("optim", "beta_opt") and v] + [
                x for v in tree.values() for x in optimizer_states(v)
            ]
        return [x for v in tree for x in optimizer_states(v)] if isinstance(tree, list) else []

    assert optimizer_states(ck["agent"]) == []
    assert main(["eval", str(run), "--episodes", "3"]) == 0
    assert main(["eval", str(path), "--episodes", "3"]) == 0
    from_run = json.loads((run / "eval.json").read_text())
    from_file = json.loads((tmp_path / "kept" / "agent-eval.json").read_text())
    assert from_file["per_episode"] == from_run["per_episode"]
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    capsys.readouterr()
    assert main(["eval", str(tmp_path / "junk.pt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "junk.pt" in err


def test_a_committed_export_of_the_first_format_still_evaluates(tmp_path):
    """ssoc-weights-1 files (every network, targets included) committed as campaign evidence load as before."""
    import shutil
    from pathlib import Path

    src = (
        Path(__file__).resolve().parents[1]
        / "docs/evidence/campaign/navigation_3/weights/corridor-rays-hard-sac-seed0.pt"
    )
    shutil.copy(src, tmp_path / "old.pt")
    assert main(["eval", str(tmp_path / "old.pt"), "--episodes", "1"]) == 0
    assert json.loads((tmp_path / "old-eval.json").read_text())["episodes"] == 1
