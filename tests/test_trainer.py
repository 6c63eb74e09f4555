import csv
import json

import numpy as np
import pytest
import torch

from conftest import tiny_config
from ssoc.checkpoint import CheckpointError, load_checkpoint, save_atomic
from ssoc.config import RunConfig
from ssoc.envs.factory import make_env
from ssoc.trainer import Trainer, evaluate, load_agent


def params(trainer: Trainer) -> list[torch.Tensor]:
    return [p.detach().clone() for p in trainer.agent.learner.parameters()]


def run(tmp_path, name, **kw):
    cfg = tiny_config(**kw)
    t = Trainer(cfg, tmp_path / name, progress=False)
    summary = t.train()
    t.close()
    return t, summary


def test_end_to_end_run_directory(tmp_path):
    t, summary = run(tmp_path, "run")
    d = tmp_path / "run"
    info = json.loads((d / "config.json").read_text())
    assert info["seed"] == 0 and info["config"]["algo"] == "sac"
    assert {"torch", "gymnasium", "numpy", "python"} <= info["versions"].keys()
    assert "git_commit" in info and "command" in info
    rows = list(csv.DictReader((d / "episodes.csv").open()))
    assert rows and int(rows[-1]["step"]) <= 300 and {"return", "length", "alpha"} <= rows[0].keys()
    tags = {r["tag"] for r in csv.DictReader((d / "scalars.csv").open())}
    assert {"train/critic_loss", "train/alpha", "train/entropy", "eval/return"} <= tags
    assert summary["steps"] == 300 and "final_eval" in summary
    assert any((d / "tb").iterdir())
    ck = load_checkpoint(d / "checkpoint.pt")
    assert ck["step"] == 300 and "replay" in ck["buffers"]


def test_same_seed_same_result(tmp_path):
    a, _ = run(tmp_path, "a", seed=3)
    b, _ = run(tmp_path, "b", seed=3)
    c, _ = run(tmp_path, "c", seed=4)
    for x, y in zip(params(a), params(b), strict=True):
        assert torch.equal(x, y)
    assert any(not torch.equal(x, y) for x, y in zip(params(a), params(c), strict=True))


def test_resume_is_exact(tmp_path):
    full, _ = run(tmp_path, "full")
    cfg = tiny_config()
    t = Trainer(cfg, tmp_path / "cut", progress=False)
    assert t.train(stop_after=170) == {"interrupted_at": 170}
    t.close()
    ck = load_checkpoint(tmp_path / "cut" / "checkpoint.pt")
    assert 100 <= ck["step"] < 170  # the last episode-boundary checkpoint before the interruption
    resumed = Trainer(cfg, tmp_path / "cut", resume=True, progress=False)
    assert resumed.step == ck["step"]
    resumed.train()
    resumed.close()
    for x, y in zip(params(full), params(resumed), strict=True):
        assert torch.equal(x, y)
    steps = [int(r["step"]) for r in csv.DictReader((tmp_path / "cut" / "episodes.csv").open())]
    full_steps = [int(r["step"]) for r in csv.DictReader((tmp_path / "full" / "episodes.csv").open())]
    assert steps == full_steps  # rows past the checkpoint were dropped, then written again once


def test_existing_run_dir_is_refused(tmp_path):
    run(tmp_path, "run")
    with pytest.raises(ValueError, match="already holds a run"):
        Trainer(tiny_config(), tmp_path / "run", progress=False)


def test_atomic_save_leaves_old_file_on_failure(tmp_path):
    path = tmp_path / "ck.pt"
    save_atomic({"format": 1, "x": torch.ones(2)}, path)

    class Unpicklable:
        def __reduce__(self):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        save_atomic({"format": 1, "x": Unpicklable()}, path)
    assert torch.equal(load_checkpoint(path)["x"], torch.ones(2))
    assert [p.name for p in tmp_path.iterdir()] == ["ck.pt"]  # no temp file left behind


def test_bad_checkpoints(tmp_path):
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="unreadable"):
        load_checkpoint(tmp_path / "garbage.pt")
    torch.save({"a": torch.ones(1)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not an ssoc checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


def test_load_agent_for_eval(tmp_path):
    run(tmp_path, "run")
    cfg, agent, env = load_agent(tmp_path / "run")
    obs, _ = env.reset(seed=0)
    a = agent.act(obs, explore=False)
    assert env.action_space.contains(a)
    env.close()


def test_old_config_json_resumes_with_the_behaviour_it_had(tmp_path, capsys):
    from ssoc.trainer import load_run_config

    run(tmp_path, "run", algo="ssoc", steps=60)
    path = tmp_path / "run" / "config.json"
    info = json.loads(path.read_text())
    assert info["config"]["beta_td_next_action"] == "policy"  # today's default
    del info["config"]["beta_td_next_action"], info["config"]["t_min"]
    path.write_text(json.dumps(info))
    cfg = load_run_config(tmp_path / "run")
    assert cfg.beta_td_next_action == "stored"  # a run made before the field existed used the stored action
    assert cfg.t_min == 0  # no legacy value: today's default
    err = capsys.readouterr().err
    assert "beta_td_next_action='stored' (as when the run was made)" in err and "t_min" in err


def test_old_sac_config_json_is_not_warned_about_ssoc_only_fields(tmp_path, capsys):
    from ssoc.trainer import load_run_config

    run(tmp_path, "run", steps=60)
    path = tmp_path / "run" / "config.json"
    info = json.loads(path.read_text())
    del info["config"]["beta_td_next_action"], info["config"]["beta_td_on_all_steps"]
    path.write_text(json.dumps(info))
    capsys.readouterr()
    assert load_run_config(tmp_path / "run").algo == "sac"
    assert capsys.readouterr().err == ""


def test_resume_counts_the_eval_schedule_from_the_final_eval(tmp_path):
    cfg = tiny_config(eval_every=120)
    t = Trainer(cfg, tmp_path / "run", progress=False)
    t.train()
    t.close()
    resumed = Trainer(tiny_config(eval_every=120, steps=400), tmp_path / "run", resume=True, progress=False)
    resumed.train()
    resumed.close()
    rows = csv.DictReader((tmp_path / "run" / "scalars.csv").open())
    evals = sorted({int(r["step"]) for r in rows if r["tag"] == "eval/length"})
    assert evals[-1] == 400 and 300 in evals
    assert [s for s in evals if 300 < s < 400] == []  # 300 + eval_every lies past the budget: no extra eval


class _Straight:
    """Drives straight ahead: enough for evaluate's bookkeeping."""

    def begin_episode(self, training: bool) -> None:
        pass

    def act(self, obs, explore: bool = True):  # noqa: ANN001
        return np.zeros(1, np.float32)

    def act_info(self) -> dict:
        return {}


def test_goal_tasks_are_evaluated_on_every_goal_in_turn():
    cfg = RunConfig.from_dict({"env": "ssoc/CorridorInstruction-v0", "frame_stack": 2})
    env = make_env(cfg.env, cfg.frame_stack, cfg.env_kwargs)
    seen = []
    original_reset = env.reset

    def reset(**kw):
        obs, info = original_reset(**kw)
        seen.append(int(info["instruction"]))
        return obs, info

    env.reset = reset
    res = evaluate(_Straight(), cfg, 7, env=env)
    env.close()
    assert [r["goal"] for r in res["per_episode"]] == [0, 1, 2, 0, 1, 2, 0] == seen
