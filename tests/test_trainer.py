import csv
import json
import os
import signal

import numpy as np
import pytest
import torch

from conftest import tiny_config
from ssoc.agents.base import AgentBase
from ssoc.checkpoint import CheckpointError, load_checkpoint, save_atomic
from ssoc.cli import main as cli_main
from ssoc.config import ConfigError, RunConfig
from ssoc.envs.factory import make_env
from ssoc.errors import NonFiniteError, TrainingStopped
from ssoc.trainer import Trainer, evaluate, finite_action, first_nonfinite_tensor, guarded_metric, load_agent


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
    assert ck["step"] % cfg.log_every  # the checkpoint fell inside a window of logged means ...
    # ... which the checkpoint carries: the resumed run's train/ means are the uninterrupted run's, row for row
    assert (tmp_path / "cut" / "scalars.csv").read_text() == (tmp_path / "full" / "scalars.csv").read_text()


def test_a_checkpoint_without_the_log_window_still_resumes(tmp_path):
    """Checkpoints written before the train/ window was saved resume; only the first log row after them averages
    fewer steps."""
    cfg = tiny_config()
    t = Trainer(cfg, tmp_path / "run", progress=False)
    t.train(stop_after=170)
    t.close()
    path = tmp_path / "run" / "checkpoint.pt"
    ck = load_checkpoint(path)
    assert json.loads(ck.pop("log_window"))  # mid-window: something to lose
    save_atomic(ck, path)
    resumed = Trainer(cfg, tmp_path / "run", resume=True, progress=False)
    assert resumed.log_window == {}
    assert resumed.train()["steps"] == cfg.steps
    resumed.close()


def test_no_train_log_keeps_no_window(tmp_path):
    """log_every=0 logs no train/ means, so the checkpoint carries no window to grow with the run."""
    run(tmp_path, "run", log_every=0)
    assert load_checkpoint(tmp_path / "run" / "checkpoint.pt")["log_window"] == "{}"
    assert "train/" not in (tmp_path / "run" / "scalars.csv").read_text()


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


class PickledThing:  # a class at module level, so torch.save can pickle it
    pass


def test_bad_checkpoints(tmp_path):
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="unreadable"):
        load_checkpoint(tmp_path / "garbage.pt")
    # each refusal is one line naming its cause, without torch's advice to load with weights_only=False
    torch.save({"format": 1, "x": PickledThing()}, tmp_path / "pickled.pt")
    save_atomic({"format": 1, "x": torch.ones(1000)}, tmp_path / "whole.pt")
    (tmp_path / "cut.pt").write_bytes((tmp_path / "whole.pt").read_bytes()[:1500])
    for name, cause in (("pickled.pt", r"holds a pickled object \(.*PickledThing\)"),
                        ("cut.pt", "truncated or not a torch file")):  # fmt: skip
        with pytest.raises(CheckpointError, match=cause) as err:
            load_checkpoint(tmp_path / name)
        assert "\n" not in str(err.value) and "weights_only" not in str(err.value) and "\x1b" not in str(err.value)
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


def test_a_checkpoint_that_does_not_fit_its_config_is_one_line_error(tmp_path):
    """Weights of other shapes (config.json edited after training) give a CheckpointError (CLI exit code 2) whose
    message is one line, not torch's multi-line state_dict report."""
    run(tmp_path, "run")
    path = tmp_path / "run" / "config.json"
    info = json.loads(path.read_text())
    info["config"]["mlp_hidden"] = [24, 24]
    path.write_text(json.dumps(info))
    with pytest.raises(CheckpointError, match="does not match its config.json") as failed:
        load_agent(tmp_path / "run")
    message = str(failed.value)
    assert "\n" not in message and "\t" not in message and len(message) < 600
    assert "size mismatch" in message or "Missing key" in message or "Unexpected key" in message


def _drop_config_fields(run_dir, *names: str) -> None:  # noqa: ANN001
    """Make ``run_dir/config.json`` look like one written before the fields ``names`` existed."""
    path = run_dir / "config.json"
    info = json.loads(path.read_text())
    for name in names:
        del info["config"][name]
    path.write_text(json.dumps(info))


def test_old_config_json_resumes_with_the_behaviour_it_had(tmp_path, capsys):
    from ssoc.trainer import load_run_config

    run(tmp_path, "run", algo="ssoc", steps=60)
    assert json.loads((tmp_path / "run" / "config.json").read_text())["config"]["beta_td_next_action"] == "policy"
    _drop_config_fields(tmp_path / "run", "beta_td_next_action", "t_min")
    cfg = load_run_config(tmp_path / "run")
    assert cfg.beta_td_next_action == "stored"  # a run made before the field existed used the stored action
    assert cfg.t_min == 0  # no legacy value: today's default
    err = capsys.readouterr().err
    assert "beta_td_next_action='stored' (as when the run was made)" in err and "t_min" in err


def test_old_sac_config_json_is_not_warned_about_ssoc_only_fields(tmp_path, capsys):
    from ssoc.trainer import load_run_config

    run(tmp_path, "run", steps=60)
    _drop_config_fields(tmp_path / "run", "beta_td_next_action", "beta_td_on_all_steps")
    capsys.readouterr()
    assert load_run_config(tmp_path / "run").algo == "sac"
    assert capsys.readouterr().err == ""


def test_a_config_json_from_before_save_best_loads_without_a_warning(tmp_path, capsys):
    from ssoc.trainer import load_run_config

    run(tmp_path, "run", steps=60)
    _drop_config_fields(tmp_path / "run", "save_best", "best_metric")
    capsys.readouterr()
    cfg = load_run_config(tmp_path / "run")
    assert (cfg.save_best, cfg.best_metric) == (False, "return") and capsys.readouterr().err == ""


def test_a_config_json_with_a_retired_field_loads_without_it(tmp_path, capsys):
    """goal_terminations was set by presets and read by nothing (r_beta counts failures only): a config.json that
    holds it, either value, loads and resumes; a --set of it is an unknown field."""
    from ssoc.config import ConfigError, apply_overrides
    from ssoc.trainer import load_run_config

    run(tmp_path, "run", algo="ssoc", steps=60)
    path = tmp_path / "run" / "config.json"
    info = json.loads(path.read_text())
    info["config"]["goal_terminations"] = True
    path.write_text(json.dumps(info))
    capsys.readouterr()
    cfg = load_run_config(tmp_path / "run")
    assert not hasattr(cfg, "goal_terminations") and capsys.readouterr().err == ""
    with pytest.raises(ConfigError, match="unknown config field"):
        apply_overrides(cfg, {"goal_terminations": True})


@pytest.mark.parametrize(
    "field, kept, other", [("handover_check", 0, 14), ("earlier_beta_anchor_states", "all", "failures")]
)
def test_a_dropped_variant_loads_at_the_papers_value_and_is_refused_at_any_other(tmp_path, field, kept, other):
    """Tried and dropped variants are gone from the config: a config.json that holds the value under which the agent
    did what it does today loads without the field; any other value is refused in one line that names the last
    commit that ran it, since today's agent would resume it as something else."""
    from ssoc.errors import UserError
    from ssoc.trainer import load_run_config

    run(tmp_path, "run", algo="ssoc", steps=60)
    path = tmp_path / "run" / "config.json"
    info = json.loads(path.read_text())
    for value, ok in ((kept, True), (other, False)):
        info["config"][field] = value
        path.write_text(json.dumps(info))
        if ok:
            assert not hasattr(load_run_config(tmp_path / "run"), field)
        else:
            with pytest.raises(UserError, match=f"{field}={other!r}: .*0343d15"):
                load_run_config(tmp_path / "run")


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


class _Straight(AgentBase):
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


# ------------------------------------------------------------------ non-finite guard (issue 19)
def _optimizers(obj, depth: int = 4) -> list[torch.optim.Optimizer]:  # noqa: ANN001
    """Every optimizer reachable from an agent through attributes and lists (SSOC keeps them per option)."""
    if isinstance(obj, torch.optim.Optimizer):
        return [obj]
    if depth == 0 or isinstance(obj, torch.Tensor | np.ndarray | str | int | float):
        return []
    children = obj if isinstance(obj, list | tuple) else list(getattr(obj, "__dict__", {}).values())
    found = []
    for child in children:
        found += [o for o in _optimizers(child, depth - 1) if all(o is not f for f in found)]
    return found


@pytest.mark.parametrize("algo", ["sac", "soc", "ssoc", "sac-her"])
def test_every_agent_stops_at_its_first_non_finite_loss_and_keeps_the_last_checkpoint(tmp_path, algo):
    import test_her  # noqa: F401 - registers ssoc-test/GoalLine-v0

    kw = {"env": "ssoc-test/GoalLine-v0"} if algo == "sac-her" else {"max_options": 2} if algo != "sac" else {}
    cfg = tiny_config(algo=algo, steps=100, **kw)
    t = Trainer(cfg, tmp_path / "run", progress=False)
    t.train()
    t.close()
    ckpt = tmp_path / "run" / "checkpoint.pt"
    good = ckpt.read_bytes()
    resumed = Trainer(tiny_config(algo=algo, steps=300, **kw), tmp_path / "run", resume=True, progress=False)
    opts = _optimizers(resumed.agent)
    assert opts
    for opt in opts:  # continue with lr 1e6: the critic loss overflows at the first update
        for group in opt.param_groups:
            group["lr"] = 1e6
    with pytest.raises(
        NonFiniteError, match=r"non-finite \S+ \((nan|-?inf)\) at step 1\d\d \(last good checkpoint: step 100\)"
    ):
        resumed.train()
    resumed.close()
    assert ckpt.read_bytes() == good
    assert resumed.logger._sc_file.closed  # scalars.csv and TensorBoard flushed and closed


def test_no_checkpoint_from_non_finite_parameters(tmp_path):
    t, _ = run(tmp_path, "run", steps=100)
    good = t.ckpt_path.read_bytes()
    with torch.no_grad():
        t.agent.learner.critic.q2.net[0].weight[0, 0] = float("nan")
    with pytest.raises(NonFiniteError, match=r"parameter learner\.critic\.q2\.net\.0\.weight at step 100"):
        t.save()
    assert t.ckpt_path.read_bytes() == good


def test_non_finite_actions_and_rewards_stop_the_run(tmp_path):
    t = Trainer(tiny_config(), tmp_path / "a", progress=False)
    act = t.agent.act
    t.agent.act = lambda obs, explore=True: act(obs, explore) * (np.nan if t.step >= 30 else 1.0)
    with pytest.raises(NonFiniteError, match=r"non-finite action at step 31 \(last good checkpoint: none\)"):
        t.train()
    t.close()
    assert not t.ckpt_path.exists()
    t = Trainer(tiny_config(), tmp_path / "b", progress=False)
    step = t.env.step
    t.env.step = lambda a: (lambda o, r, te, tr, i: (o, np.inf, te, tr, i))(*step(a))
    with pytest.raises(NonFiniteError, match=r"non-finite reward \(inf\) at step 1 "):
        t.train()
    t.close()


def test_evaluation_refuses_non_finite_actions():
    class NaNAgent(_Straight):
        def act(self, obs, explore: bool = True):  # noqa: ANN001
            return np.full(1, np.nan, np.float32)

    cfg = tiny_config()
    with pytest.raises(NonFiniteError, match="non-finite action in evaluation episode 0"):
        evaluate(NaNAgent(), cfg, 1)


def test_guard_helpers():
    assert finite_action(3) and finite_action(np.int64(2)) and finite_action(np.zeros(2, np.float32))
    assert not finite_action(np.array([0.0, np.inf])) and not finite_action(float("nan"))
    assert guarded_metric("critic_loss") and guarded_metric("alpha") and not guarded_metric("heldout_beta_accuracy")
    tree = {"a": torch.ones(2), "b": [torch.zeros(1, dtype=torch.long), {"c": torch.tensor([1.0, float("-inf")])}]}
    assert first_nonfinite_tensor(tree) == "b.1.c"
    assert first_nonfinite_tensor({"a": torch.ones(2), "s": "text", "n": 3}) is None


# ------------------------------------------------------------------ resume with another setting (issue 19)
def _resumable_kw(algo: str) -> dict:
    import test_her  # noqa: F401 - registers ssoc-test/GoalLine-v0

    if algo == "sac-her":
        return {"env": "ssoc-test/GoalLine-v0"}
    if algo == "ssoc":  # option 1 ends by its step budget after the resume, option 2 is made then
        return {"max_options": 2, "option_max_steps": 150, "bce_rollout_transitions": 40, "bce_steps": 5}
    return {"max_options": 2} if algo == "soc" else {}


@pytest.mark.parametrize("algo", ["sac", "soc", "ssoc", "sac-her"])
def test_resume_with_a_new_lr_gives_it_to_every_optimizer(tmp_path, algo):
    from dataclasses import replace

    cfg = tiny_config(algo=algo, steps=100, **_resumable_kw(algo))
    t = Trainer(cfg, tmp_path / "run", progress=False)
    t.train()
    t.close()
    assert cfg.lr == 3e-4
    resumed = Trainer(replace(cfg, steps=250, lr=1e-3), tmp_path / "run", resume=True, progress=False)
    opts = _optimizers(resumed.agent)  # found by walking the agent, not by its optimizers()
    assert opts and {id(o) for o in opts} == {id(o) for o in resumed.agent.optimizers().values()}
    assert all(g["lr"] == 1e-3 for o in opts for g in o.param_groups)
    assert any(o.state for o in opts)  # the checkpoint's Adam moments were loaded, not replaced
    changed = json.loads((tmp_path / "run" / "config.json").read_text())["resumes"][-1]["changed"]
    assert changed == {"steps": {"from": 100, "to": 250}, "lr": {"from": 3e-4, "to": 1e-3}}
    resumed.train()
    resumed.close()
    if algo == "ssoc":
        assert resumed.agent.k == 2 and not resumed.agent.finished  # option 2, made after the resume, trains
    assert all(g["lr"] == 1e-3 for o in _optimizers(resumed.agent) for g in o.param_groups)
    ck = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    saved = [g["lr"] for g in _saved_param_groups(ck["agent"])]
    assert saved and set(saved) == {1e-3}


def _saved_param_groups(tree) -> list[dict]:  # noqa: ANN001
    """Every optimizer param group in a saved agent state (dicts holding ``param_groups``)."""
    if isinstance(tree, dict):
        found = list(tree.get("param_groups", []))
        return found + [g for k, v in tree.items() if k != "param_groups" for g in _saved_param_groups(v)]
    if isinstance(tree, list):
        return [g for v in tree for g in _saved_param_groups(v)]
    return []


def test_trainer_refuses_to_resume_with_another_fixed_setting(tmp_path):
    from dataclasses import replace

    from ssoc.config import ConfigError

    cfg = tiny_config(steps=60)
    t = Trainer(cfg, tmp_path / "run", progress=False)
    t.train()
    t.close()
    before = {p: p.read_bytes() for p in sorted((tmp_path / "run").rglob("*")) if p.is_file()}
    with pytest.raises(ConfigError, match=r"a resumed run cannot change gamma, hidden; only bce_steps, "):
        Trainer(replace(cfg, gamma=0.9, hidden=(32,), lr=1e-3), tmp_path / "run", resume=True, progress=False)
    assert {p: p.read_bytes() for p in sorted((tmp_path / "run").rglob("*")) if p.is_file()} == before


def test_sigterm_checkpoints_at_the_episode_end_and_resumes_exactly(tmp_path):
    full, _ = run(tmp_path, "full")
    cfg = tiny_config()
    t = Trainer(cfg, tmp_path / "cut", progress=False)
    observe = t.agent.observe

    def observe_then_signal(*a, **kw):
        if t.step == 120:  # the 121st transition: SIGTERM arrives mid-episode
            os.kill(os.getpid(), signal.SIGTERM)
        return observe(*a, **kw)

    t.agent.observe = observe_then_signal
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(TrainingStopped) as stopped:
        t.train()
    assert signal.getsignal(signal.SIGTERM) is before  # the trainer's handler is gone again
    t.close()
    ck = load_checkpoint(tmp_path / "cut" / "checkpoint.pt")
    assert ck["step"] == stopped.value.step > 120  # the end of the episode the signal came in
    rows = list(csv.DictReader((tmp_path / "cut" / "episodes.csv").open()))
    assert int(rows[-1]["step"]) == ck["step"]  # that episode finished and was logged
    resumed = Trainer(cfg, tmp_path / "cut", resume=True, progress=False)
    resumed.train()
    resumed.close()
    for x, y in zip(params(full), params(resumed), strict=True):
        assert torch.equal(x, y)


def test_cli_exit_code_after_sigterm(tmp_path, monkeypatch, capsys):
    def stopped(self, stop_after=None):
        raise TrainingStopped(42, self.run_dir)

    monkeypatch.setattr(Trainer, "train", stopped)
    code = cli_main(["train", "--preset", "pendulum", "--steps", "100", "--out", str(tmp_path / "r"), "--no-progress"])
    assert code == 143
    err = capsys.readouterr().err
    assert "stopped by SIGTERM at step 42, checkpoint written;" in err
    assert f"continue with `ssoc train --resume {tmp_path / 'r'}`" in err
    code = cli_main(["demo", "--out", str(tmp_path / "d"), "--no-progress"])  # the demo resumes by itself
    assert code == 143 and capsys.readouterr().err.endswith("run the same command again to resume the demo\n")


def test_cli_interrupt_names_how_each_command_carries_on(tmp_path, monkeypatch, capsys):
    """Ctrl-C: a training names its resume, a sweep and the demo the same command again, an eval only stops."""

    def interrupted(self, stop_after=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(Trainer, "train", interrupted)
    assert cli_main(["train", "--preset", "pendulum", "--out", str(tmp_path / "r"), "--no-progress"]) == 130
    assert "the last checkpoint stands; continue with `ssoc train --resume RUN_DIR`" in capsys.readouterr().err
    sweep = ["sweep", "--env", "Pendulum-v1", "--algos", "sac", "--seeds", "1", "--out", str(tmp_path / "s")]
    assert cli_main(sweep) == 130
    assert capsys.readouterr().err.endswith("run the same command again to resume the sweep\n")

    def eval_interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("ssoc.rundir.load_agent", eval_interrupted)
    assert cli_main(["eval", str(tmp_path / "r")]) == 130
    assert capsys.readouterr().err == "ssoc eval: interrupted\n"


def test_training_stopped_survives_pickling():
    """A sweep worker's stop reaches the parent pickled: the same step, run and one-line message."""
    import pickle

    from ssoc.errors import BudgetBelowStep

    e = pickle.loads(pickle.dumps(TrainingStopped(7, "runs/r")))
    assert (e.step, e.run_dir, str(e)) == (7, "runs/r", "stopped by SIGTERM at step 7, checkpoint written")
    b = pickle.loads(pickle.dumps(BudgetBelowStep("a budget below the step", 30)))
    assert (type(b), b.step, str(b)) == (BudgetBelowStep, 30, "a budget below the step")


def test_a_run_directory_in_use_is_refused_and_left_alone(tmp_path):
    """Two processes in one run directory would overwrite each other's checkpoint and logs: while one trains
    there (holds the directory's lock), a resume or a new run into it is refused with nothing written."""
    from ssoc.checkpoint import RunDirBusy, RunDirLock

    cfg = tiny_config(steps=60)
    run = tmp_path / "run"
    t = Trainer(cfg, run, progress=False)
    t.train()
    t.close()  # releases the lock: a resume may take it
    holder = RunDirLock(run).acquire()  # stands for another live training process
    before = {p: p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}
    with pytest.raises(RunDirBusy, match=rf"{run} is in use by another training process \(pid {os.getpid()}\)"):
        Trainer(cfg, run, resume=True, progress=False)
    assert {p: p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()} == before
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    other = RunDirLock(fresh).acquire()
    with pytest.raises(RunDirBusy):
        Trainer(cfg, fresh, progress=False)
    assert not (fresh / "config.json").exists()
    holder.release()
    other.release()
    t = Trainer(tiny_config(steps=80), run, resume=True, progress=False)  # free again (and more steps to train)
    with pytest.raises(RunDirBusy):
        RunDirLock(run).acquire()  # and now this trainer holds it
    t.close()


def test_a_trainer_that_fails_to_start_frees_the_run_directory(tmp_path):
    """A resume that fails after taking the lock (an unreadable checkpoint) releases it at once, not at exit."""
    from ssoc.checkpoint import CheckpointError, RunDirLock

    cfg = tiny_config(steps=60)
    run = tmp_path / "run"
    t = Trainer(cfg, run, progress=False)
    t.train()
    t.close()
    (run / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError) as failed:
        Trainer(cfg, run, resume=True, progress=False)
    assert failed.tb is not None  # its frames keep the half-made trainer (and any lock it holds) alive
    RunDirLock(run).acquire().release()  # free


def test_the_run_directory_lock_dies_with_its_process(tmp_path):
    """A killed run leaves no stale lock: the kernel drops a flock when its holder exits."""
    import subprocess
    import sys

    from ssoc.checkpoint import RunDirLock

    code = "import os, sys; from ssoc.checkpoint import RunDirLock; RunDirLock(sys.argv[1]).acquire(); os._exit(9)"
    assert subprocess.run([sys.executable, "-c", code, str(tmp_path)]).returncode == 9
    RunDirLock(tmp_path).acquire().release()


def _eval_rows(run_dir, tag: str) -> list[tuple[int, float]]:
    rows = csv.DictReader((run_dir / "scalars.csv").open())
    return [(int(r["step"]), float(r["value"])) for r in rows if r["tag"] == tag]


def _tensors(tree) -> list[torch.Tensor]:  # noqa: ANN001
    if isinstance(tree, torch.Tensor):
        return [tree]
    if isinstance(tree, dict):
        return [x for k in sorted(tree, key=str) for x in _tensors(tree[k])]
    if isinstance(tree, list | tuple):
        return [x for v in tree for x in _tensors(v)]
    return []


def _same(a, b) -> bool:  # noqa: ANN001
    ta, tb = _tensors(a), _tensors(b)
    return len(ta) == len(tb) and all(torch.equal(x, y) for x, y in zip(ta, tb, strict=True))


class ScriptedEval:
    """Stands in for ssoc.trainer.evaluate: each call scores ``score(step, call)`` as the mean length and keeps a
    copy of the agent's state it was asked about."""

    def __init__(self, score) -> None:  # noqa: ANN001
        self.score, self.calls, self.agents = score, [], []

    def __call__(self, agent, cfg, episodes, *, env=None, **kw):  # noqa: ANN001, ANN003, ANN204, ARG002
        step = self.trainer.step
        value = float(self.score(step, len(self.calls)))
        self.calls.append((step, value))
        self.agents.append({k: v.clone() if isinstance(v, torch.Tensor) else v for k, v in _flat(agent.state_dict())})
        return {"episodes": episodes, "return_mean": 0.0, "return_std": 0.0, "length_mean": value,
                "length_std": 0.0, "per_episode": []}  # fmt: skip


def _flat(tree, prefix: str = ""):  # noqa: ANN001, ANN202
    if isinstance(tree, dict):
        for k in sorted(tree, key=str):
            yield from _flat(tree[k], f"{prefix}{k}/")
    elif isinstance(tree, list | tuple):
        for i, v in enumerate(tree):
            yield from _flat(v, f"{prefix}{i}/")
    else:
        yield prefix, tree


def _scripted_trainer(monkeypatch, run_dir, score, resume: bool = False, **kw) -> tuple[Trainer, ScriptedEval]:  # noqa: ANN001
    fake = ScriptedEval(score)
    monkeypatch.setattr("ssoc.trainer.evaluate", fake)
    t = Trainer(tiny_config(**kw), run_dir, resume=resume, progress=False)
    fake.trainer = t
    return t, fake


BEST_KW = dict(steps=400, eval_every=25, save_best=True, best_metric="length")


def test_save_best_keeps_the_agent_of_the_first_best_evaluation(tmp_path, monkeypatch):
    """Scripted scores nan (never a best), 5, 9, 7, 9 (a tie), then lower: best.pt holds the agent of the third
    evaluation, as it was then (not the last agent), and best.json names its step and score."""
    seq = [float("nan"), 5, 9, 7, 9]
    t, fake = _scripted_trainer(monkeypatch, tmp_path / "run", lambda step, i: seq[i] if i < len(seq) else -i,
                                **BEST_KW)  # fmt: skip
    t.train()
    t.close()
    assert len(fake.calls) > 6
    info = json.loads((tmp_path / "run" / "best.json").read_text())
    assert (info["step"], info["score"], info["metric"], info["ranked_by"]) == (fake.calls[2][0], 9.0, "length",
                                                                                 "length_mean")  # fmt: skip
    ck = load_checkpoint(tmp_path / "run" / "best.pt")
    assert ck["step"] == fake.calls[2][0] and ck["eval_episodes"] == 1 and "buffers" not in ck
    best = dict(_flat(ck["agent"]))
    assert best.keys() == fake.agents[2].keys()
    assert all(torch.equal(best[k], v) for k, v in fake.agents[2].items() if isinstance(v, torch.Tensor))
    last = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    assert not _same(ck["agent"], last["agent"])
    assert json.loads(last["best"]) == {"step": fake.calls[2][0], "score": 9.0, "metric": "length",
                                         "eval_episodes": 1}  # fmt: skip


def test_the_best_agent_scores_again_what_was_logged(tmp_path):
    """Without scripting: best.pt evaluated again on the same fixed-seed episodes scores the best logged length."""
    run(tmp_path, "run", seed=3, **BEST_KW)
    d = tmp_path / "run"
    best_logged = max(v for _, v in _eval_rows(d, "eval/length"))
    assert json.loads((d / "best.json").read_text())["score"] == best_logged
    cfg, agent, env = load_agent(d, checkpoint="best")
    again = evaluate(agent, cfg, cfg.eval_episodes, env=env)
    env.close()
    assert again["length_mean"] == best_logged


def test_save_best_is_off_by_default_and_needs_evaluations(tmp_path):
    run(tmp_path, "run", eval_every=100)
    assert not (tmp_path / "run" / "best.pt").exists() and not (tmp_path / "run" / "best.json").exists()
    assert json.loads(load_checkpoint(tmp_path / "run" / "checkpoint.pt")["best"]) is None
    with pytest.raises(ConfigError, match="save_best needs evaluations"):
        tiny_config(save_best=True, eval_episodes=0)


def _peak(step: int, i: int) -> float:  # noqa: ARG001
    return -abs(step - 260)


def _cut(monkeypatch, tmp_path, score=_peak):  # noqa: ANN001, ANN202
    """A run stopped at step 300 whose best.pt (an evaluation near step 260) is newer than its last checkpoint."""
    t, _ = _scripted_trainer(monkeypatch, tmp_path / "cut", score, checkpoint_every=150, **BEST_KW)
    t.train(stop_after=300)
    t.close()
    ck = load_checkpoint(tmp_path / "cut" / "checkpoint.pt")
    best = load_checkpoint(tmp_path / "cut" / "best.pt")
    assert best["step"] > ck["step"]  # what these tests are about
    return ck, best


def test_a_resume_replaces_a_best_from_discarded_steps_as_an_uninterrupted_run(tmp_path, monkeypatch, capsys):
    full, _ = _scripted_trainer(monkeypatch, tmp_path / "full", _peak, checkpoint_every=150, **BEST_KW)
    full.train()
    full.close()
    ck, _ = _cut(monkeypatch, tmp_path)
    record = json.loads(ck["best"])
    capsys.readouterr()
    resumed, _ = _scripted_trainer(monkeypatch, tmp_path / "cut", _peak, resume=True, checkpoint_every=150,
                                   **BEST_KW)  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert "came from training after the checkpoint" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "cut" / "best.pt").exists() and not (tmp_path / "cut" / "best.json").exists()
    assert resumed.best_score == record["score"] and record["step"] <= ck["step"]
    resumed.train()
    resumed.close()
    a, b = (json.loads((tmp_path / n / "best.json").read_text()) for n in ("full", "cut"))
    assert (a["step"], a["score"]) == (b["step"], b["score"])
    assert _same(*(load_checkpoint(tmp_path / n / "best.pt")["agent"] for n in ("full", "cut")))


def test_after_a_resume_only_a_score_above_the_checkpoints_best_writes_best_pt(tmp_path, monkeypatch):
    """Replayed evaluations that score lower than before (another device, say) do not make a worse agent the best:
    the ranking goes on from the best the checkpoint recorded."""
    ck, _ = _cut(monkeypatch, tmp_path)
    record = json.loads(ck["best"])
    resumed, fake = _scripted_trainer(monkeypatch, tmp_path / "cut", lambda s, i: _peak(s, i) - 1000, resume=True,
                                      checkpoint_every=150, **BEST_KW)  # fmt: skip
    resumed.train()
    resumed.close()
    assert fake.calls and not (tmp_path / "cut" / "best.pt").exists()
    # a later resume finds no best.pt: it still ranks from the checkpoint's record, so a lower score writes none
    lower, _ = _scripted_trainer(monkeypatch, tmp_path / "cut", lambda s, i: record["score"] - 1, resume=True,
                                 checkpoint_every=150, **{**BEST_KW, "steps": 450})  # fmt: skip
    assert lower.best_score == record["score"]
    lower.train()
    lower.close()
    assert not (tmp_path / "cut" / "best.pt").exists()
    higher, _ = _scripted_trainer(monkeypatch, tmp_path / "cut", lambda s, i: record["score"] + 1, resume=True,
                                  checkpoint_every=150, **{**BEST_KW, "steps": 500})  # fmt: skip
    higher.train()
    higher.close()
    assert json.loads((tmp_path / "cut" / "best.json").read_text())["score"] == record["score"] + 1


def test_the_checkpoint_records_a_best_found_by_the_final_evaluation(tmp_path, monkeypatch):
    t, fake = _scripted_trainer(monkeypatch, tmp_path / "run", lambda s, i: i, **BEST_KW)  # the last one is best
    t.train()
    t.close()
    best = json.loads((tmp_path / "run" / "best.json").read_text())
    assert best["step"] == 400 and best["score"] == len(fake.calls) - 1
    ck = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    assert json.loads(ck["best"]) == {k: best[k] for k in ("step", "score", "metric", "eval_episodes")}


def test_an_unreadable_best_pt_is_replaced_by_an_evaluation_that_beats_the_record(tmp_path, monkeypatch, capsys):
    t, _ = _scripted_trainer(monkeypatch, tmp_path / "run", lambda s, i: 100 - i, **BEST_KW)
    t.train()
    t.close()
    (tmp_path / "run" / "best.pt").write_bytes(b"not a checkpoint")
    capsys.readouterr()
    again, _ = _scripted_trainer(monkeypatch, tmp_path / "run", lambda s, i: 50, resume=True,
                                 **{**BEST_KW, "steps": 450})  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is unreadable (" in err[0] and "beats step" in err[0] and "score (100)" in err[0]
    assert again.best_score == 100
    again.train()
    again.close()
    assert (tmp_path / "run" / "best.pt").read_bytes() == b"not a checkpoint"  # 50 beats nothing


def test_a_resume_with_another_ranking_starts_afresh_and_with_save_best_off_leaves_it(tmp_path, monkeypatch, capsys):
    t, _ = _scripted_trainer(monkeypatch, tmp_path / "run", lambda s, i: 100 - i, **BEST_KW)
    t.train()
    t.close()
    first = (tmp_path / "run" / "best.pt").read_bytes()
    capsys.readouterr()
    off, fake = _scripted_trainer(monkeypatch, tmp_path / "run", lambda s, i: 1000, resume=True,
                                  **{**BEST_KW, "steps": 450, "save_best": False})  # fmt: skip
    assert "save_best is off" in capsys.readouterr().err
    off.train()
    off.close()
    assert fake.calls and (tmp_path / "run" / "best.pt").read_bytes() == first
    again, _ = _scripted_trainer(monkeypatch, tmp_path / "run", lambda s, i: -1000, resume=True,
                                 **{**BEST_KW, "steps": 500, "best_metric": "return"})  # fmt: skip
    assert again.best_score is None  # ranked by another metric: the next evaluation replaces it, whatever it scores
    again.train()
    again.close()
    info = json.loads((tmp_path / "run" / "best.json").read_text())
    assert info["metric"] == "return" and info["step"] > 450


def test_best_metric_success_rate_falls_back_to_the_return_with_a_warning(tmp_path, capsys):
    t = Trainer(tiny_config(save_best=True, best_metric="success_rate"), tmp_path / "run", progress=False)
    try:
        assert t.best.score_of({"return_mean": -2.0, "length_mean": 7.0, "success_rate": 0.5}) == (0.5, "success_rate")
        assert t.best.score_of({"return_mean": -2.0, "length_mean": 7.0}) == (-2.0, "return_mean")
        assert t.best.score_of({"return_mean": -3.0, "length_mean": 7.0}) == (-3.0, "return_mean")
        err = capsys.readouterr().err.strip().splitlines()
        assert (
            len(err) == 1 and err[0].startswith("warning: best_metric success_rate") and "reports no success" in err[0]
        )
    finally:
        t.close()


def test_eval_of_the_best_checkpoint_from_the_cli(tmp_path, capsys):
    run(tmp_path, "plain", eval_every=100)
    assert cli_main(["eval", str(tmp_path / "plain"), "--checkpoint", "best", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "has no best.pt" in err and "save_best=true" in err and len(err.splitlines()) == 1
    run(tmp_path, "run", eval_every=100, save_best=True)
    d = tmp_path / "run"
    assert cli_main(["eval", str(d), "--checkpoint", "best", "--episodes", "2", "--actions", "mean"]) == 0
    assert json.loads((d / "eval-best-mean.json").read_text())["episodes"] == 2
    assert not (d / "eval-mean.json").exists()
    assert cli_main(["eval", str(d), "--checkpoint", "best", "--option-figures"]) == 2
    assert "drop --checkpoint best" in capsys.readouterr().err


def test_a_branch_that_reruns_an_options_end_drops_a_best_pt_made_after_that_end(tmp_path, monkeypatch, capsys):
    """An option{k}-end.pt branch resumes at the step where the option's end (its refits) is still to run. A best.pt
    of that same step that its checkpoint does not record was evaluated after the end the branch reruns: removed."""
    from ssoc.agents.sac import SACAgent
    from ssoc.checkpoint import save_atomic

    t, _ = _scripted_trainer(monkeypatch, tmp_path / "run", lambda s, i: i, **BEST_KW)  # the final eval is best
    t.train()
    t.close()
    ck = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    best = json.loads(ck["best"])
    assert best["step"] == ck["step"] == 400
    # the checkpoint as an option's end would have left it: written before the final evaluation's best
    earlier = json.loads((tmp_path / "run" / "best.json").read_text())
    save_atomic({**ck, "best": json.dumps({**best, "step": 380, "score": earlier["score"] - 1})},
                tmp_path / "run" / "checkpoint.pt")  # fmt: skip
    monkeypatch.setattr(SACAgent, "option_end_pending", True, raising=False)
    capsys.readouterr()
    branch, _ = _scripted_trainer(monkeypatch, tmp_path / "run", lambda s, i: 0, resume=True,
                                  **{**BEST_KW, "steps": 450})  # fmt: skip
    branch.close()
    assert "came from training after the checkpoint at step 400" in capsys.readouterr().err
    assert not (tmp_path / "run" / "best.pt").exists() and branch.best_score == earlier["score"] - 1


def test_a_run_records_the_commit_of_the_code_its_process_loaded(tmp_path, monkeypatch):
    """git_commit is asked once per process (ssoc.runinfo.loaded_commit): a run trained after the checkout moved on
    records the commit its modules came from, not the checkout's new one."""
    from ssoc import runinfo

    monkeypatch.setattr(runinfo, "_LOADED", {})
    monkeypatch.setattr(runinfo, "git_commit", lambda path=None: "aaaa")
    run(tmp_path, "first")
    monkeypatch.setattr(runinfo, "git_commit", lambda path=None: "bbbb")  # a commit made meanwhile
    run(tmp_path, "second")
    for name in ("first", "second"):
        assert json.loads((tmp_path / name / "config.json").read_text())["git_commit"] == "aaaa"


def test_a_one_job_sweep_imports_every_training_module_before_its_first_run():
    """ssoc.agents.import_all, which a one-job sweep calls first: every module a later run would import on demand is
    loaded, so an edit of the tree during the sweep cannot reach a run half-way (in a fresh interpreter)."""
    import subprocess
    import sys

    code = (
        "import sys, ssoc.agents as a\n"
        "names = ('ssoc.agents.ssoc', 'ssoc.agents.soc', 'ssoc.agents.her', 'ssoc.agents.sac', 'ssoc.oracle')\n"
        "before = [n for n in names if n in sys.modules]\n"
        "a.import_all()\n"
        "print(before, [n for n in names if n not in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[] []"  # none loaded by importing the package, all by import_all
