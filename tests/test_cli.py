import json
import subprocess
import sys

import pytest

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
        (["--preset", "pendulum", "--algo", "dqn"], "unknown algorithm 'dqn'"),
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
    assert main(["train", "--resume", str(out), "--steps", "80", "--no-progress"]) == 0
    info = json.loads((out / "config.json").read_text())
    assert info["config"]["steps"] == 80  # config.json follows the new budget
    assert [(r["step"], r["steps"]) for r in info["resumes"]] == [(60, 80)]
    assert json.loads((out / "summary.json").read_text())["steps"] == 80
    (out / "checkpoint.pt").write_bytes(b"\x00truncated")
    capsys.readouterr()
    assert main(["eval", str(out)]) == 2
    assert "unreadable checkpoint" in capsys.readouterr().err
    assert main(["eval", str(tmp_path / "nothing")]) == 2


def test_presets_and_envs_listing(capsys):
    assert main(["presets"]) == 0
    out = capsys.readouterr().out
    for name in ("corridor", "corridor-color", "corridor-instruction", "corridor-arrows", "pendulum"):
        assert f"{name}:" in out
    assert main(["presets", "corridor"]) == 0
    assert "alpha_min" in capsys.readouterr().out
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
    assert main(["demo", "--out", str(out), "--no-progress"]) == 0  # not the demo preset's full budget
    info = json.loads((out / "config.json").read_text())
    assert info["config"]["steps"] == 80 and [r["step"] for r in info["resumes"]] == [80]
    capsys.readouterr()
    assert main(["demo", "--out", str(out), "--no-progress", "--set", "steps=90"]) == 2
    assert "resumes with its own config.json" in capsys.readouterr().err
    # `ssoc eval --option-figures` writes the option visuals of any SSOC run, as the demo does
    figures = ("options.json", "option_map.png", "options.mp4")
    for name in figures:
        (out / name).unlink()
    assert main(["eval", str(out), "--episodes", "1", "--option-figures"]) == 0
    assert all((out / name).stat().st_size > 0 for name in figures)
    assert json.loads((out / "options.json").read_text())[0]["stop_reason"] in ("alpha_min", "step_budget")
