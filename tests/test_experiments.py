import csv
import json

import numpy as np
import pytest

from ssoc.errors import UserError
from ssoc.experiments.plot import mean_and_band, on_grid, plot_runs, trailing_mean
from ssoc.experiments.reproduce import EXPERIMENTS
from ssoc.experiments.sweep import Arm, execute, plan_sweep, run_state, summarize

TINY = {
    "env": "ssoc/Drift-v0",
    "frame_stack": 0,
    "steps": 120,
    "batch_size": 8,
    "buffer_size": 300,
    "learning_starts": 30,
    "hidden": [16],
    "mlp_hidden": [16],
    "action_embed": 8,
    "eval_every": 0,
    "eval_episodes": 1,
    "checkpoint_every": 40,
    "log_every": 40,
}


def arms():
    return [Arm("sac", "sac", None, TINY), Arm("sac-small-lr", "sac", None, {**TINY, "lr": 1e-4})]


def test_band_is_half_std_against_hand_example():
    curves = np.array([[1.0, 2.0, np.nan], [3.0, 6.0, 5.0]])
    mean, lo, hi, n = mean_and_band(curves)
    np.testing.assert_allclose(mean, [2.0, 4.0, 5.0])
    np.testing.assert_allclose(hi - mean, [0.5, 1.0, 0.0])  # std of (1, 3) = 1, of (2, 6) = 2, of (5,) = 0
    np.testing.assert_allclose(mean - lo, [0.5, 1.0, 0.0])
    np.testing.assert_array_equal(n, [2, 2, 1])


def test_smoothing_and_grid():
    np.testing.assert_allclose(trailing_mean(np.array([1.0, 2, 3, 4]), 2), [1, 1.5, 2.5, 3.5])
    out = on_grid(np.array([10.0, 20.0]), np.array([1.0, 2.0]), np.array([5.0, 10.0, 15.0, 25.0]))
    np.testing.assert_allclose(out, [np.nan, 1.0, 1.0, 2.0])


def test_sweep_schedules_skips_and_resumes(tmp_path):
    specs = plan_sweep(arms(), [0, 1], tmp_path)
    assert [(s.label, s.seed) for s in specs] == [("sac", 0), ("sac", 1), ("sac-small-lr", 0), ("sac-small-lr", 1)]
    assert all(run_state(s.run_dir) == "new" for s in specs)
    first = execute(specs[:1], "local", jobs=1)
    assert first[0]["state"] == "trained" and run_state(specs[0].run_dir) == "done"
    # an interrupted run: a checkpoint without summary.json
    from ssoc.presets import build_config
    from ssoc.trainer import Trainer

    cfg = build_config(None, {**TINY, "algo": "sac", "seed": 1})
    t = Trainer(cfg, specs[1].run_dir, progress=False)
    t.train(stop_after=90)
    t.close()
    assert run_state(specs[1].run_dir) == "partial"
    results = execute(specs, "local", jobs=2)
    assert [r["state"] for r in results] == ["skipped", "resumed", "trained", "trained"]
    assert all(r["steps"] == 120 for r in results)
    rows = summarize(specs, tmp_path)
    assert {r["arm"] for r in rows} == {"sac", "sac-small-lr"} and all(r["seeds"] == 2 for r in rows)
    assert (tmp_path / "summary.md").read_text().startswith("| arm |")
    # a finished run asked for more steps continues from its checkpoint
    longer = plan_sweep(arms()[:1], [0], tmp_path, {"steps": 160})
    assert run_state(longer[0].run_dir, 160) == "partial"
    assert execute(longer, "local")[0]["state"] == "resumed"
    assert json.loads((longer[0].run_dir / "summary.json").read_text())["steps"] == 160
    # a run in place made with other settings is refused, not skipped or resumed as if it were this sweep's
    with pytest.raises(UserError, match=r"sac/seed0 holds a run with other settings: gamma 0.99 \(asked 0.5\)"):
        plan_sweep(arms()[:1], [0], tmp_path, {"gamma": 0.5})
    with pytest.raises(UserError, match=r"lr 0.0003 \(asked 0.001\)"):
        plan_sweep(arms()[:1], [0], tmp_path, {"lr": 1e-3})  # resumable, but it changes what is learned
    # plots over the sweep: one curve per arm, CSV beside the PNG
    res = plot_runs([tmp_path], "episode_length", tmp_path / "len.png", window=3, label_by="dir", points=20)
    assert set(res) == {"sac", "sac-small-lr"}
    assert (tmp_path / "len.png").stat().st_size > 1000
    rows = list(csv.DictReader((tmp_path / "len.csv").open()))
    assert 40 <= len(rows) <= 42 and {"label", "step", "mean", "lower", "upper", "seeds"} <= rows[0].keys()


def test_plot_ends_each_curve_where_its_longest_run_ends(tmp_path):
    for label, last, value in (("short", 100, 1.0), ("long", 200, 2.0)):
        for seed, end in ((0, last), (1, last // 2)):
            run = tmp_path / label / f"seed{seed}"
            run.mkdir(parents=True)
            (run / "config.json").write_text("{}")
            (run / "scalars.csv").write_text(f"step,tag,value\n0,eval/length,{value}\n{end},eval/length,{value}\n")
    res = plot_runs([tmp_path], "eval_length", tmp_path / "e.png", label_by="dir", points=21)
    grid = res["short"]["step"]
    assert np.all(np.isnan(res["short"]["mean"][grid > 100])) and np.all(res["short"]["mean"][grid <= 100] == 1.0)
    assert np.all(res["short"]["seeds"][grid <= 100] == 2)  # seed 1 (ends at 50) is carried to the curve's end
    assert np.all(res["long"]["mean"] == 2.0)
    assert 100 in grid and np.isfinite(res["short"]["mean"][grid == 100]).all()  # its last point is drawn


def test_plan_rejects_bad_input_before_writing(tmp_path):
    with pytest.raises(ValueError, match="unknown config field"):
        plan_sweep([Arm("x", "sac", None, {"nope": 1})], [0], tmp_path / "out")
    with pytest.raises(ValueError, match="unique"):
        plan_sweep([Arm("a", "sac"), Arm("a", "ssoc")], [0], tmp_path / "out")
    assert not (tmp_path / "out").exists()


PAPER_LABELS = {"navigation_3", "navigation_4", "duckie_results", "policy_4", "atari_soc", "river_raid_3", "arrow_env",
                "Duckie_ablation", "goal_navigation_plot", "ablations", "Duckie_Instr_Result"}  # fmt: skip


def test_every_paper_experiment_is_defined():
    paper = {name for name, e in EXPERIMENTS.items() if e.label is None and not name.startswith("suite-")}
    assert paper == {
        "corridor-3", "corridor-4", "corridor-color-3", "duckietown-2", "riverraid-2", "riverraid-3",
        "corridor-arrows", "corridor-instruction", "duckietown-arrows", "ablation-corridor-4", "ablation-duckietown",
        "corridor-rays-3", "corridor-rays-4", "corridor-color-rays-3", "corridor-arrows-rays",
        "corridor-instruction-rays",
    }  # fmt: skip
    for name in paper:
        e = EXPERIMENTS[name]
        assert len(e.arms) >= 2 and e.seeds == 5 and e.steps > 0


def test_the_survival_suite_runs_the_defaults_of_an_env_without_a_preset():
    """issue 40: each suite task's arms are SAC, SSOC and SSOC with the plateau rule, none with a preset (the
    defaults every field has), 3 seeds, with a stated budget reason; their folders are what suite_table.py reads."""
    suite = {name: e for name, e in EXPERIMENTS.items() if name.startswith("suite-")}
    assert set(suite) == {"suite-cartpole", "suite-hopper", "suite-walker2d", "suite-riverraid-ram"}
    for e in suite.values():
        assert [a.label for a in e.arms] == ["sac", "ssoc", "ssoc-plateau"] and e.seeds == 3 and e.budget_reason
        assert all(a.preset is None for a in e.arms)
        envs = {a.overrides["env"] for a in e.arms}
        assert len(envs) == 1 and [a.overrides.get("stop_rule") for a in e.arms] == [None, None, "plateau"]


def test_campaign_figures_are_named_by_the_papers_labels():
    """The campaign (docs/campaign.md): each experiment with a label is named by one of the paper's 11 figure
    labels, and every label has one, on a cheap observation, with a stated budget reason and a verdict measure the
    runs log."""
    from ssoc.experiments.plot import EVAL_METRICS

    campaign = {name: e for name, e in EXPERIMENTS.items() if e.label is not None}
    assert all(name == e.label for name, e in campaign.items()) and set(campaign) == PAPER_LABELS
    for e in campaign.values():
        assert e.observation != "pixels" and e.budget_reason and e.verdict_metric in EVAL_METRICS
        assert e.subject.startswith("ssoc") and e.comparators
        labels = [a.label for a in e.arms]
        assert set(e.variants) <= set(labels[1:]) and not set(e.variants) & set(e.comparators)


def test_ray_backend_round_trip(tmp_path):
    pytest.importorskip("ray")
    specs = plan_sweep([Arm("sac", "sac", None, {**TINY, "steps": 60, "learning_starts": 20})], [0, 1], tmp_path)
    results = execute(specs, "ray", gpus_per_run=0)
    assert [r["state"] for r in results] == ["trained", "trained"]
    for s in specs:
        assert json.loads((s.run_dir / "summary.json").read_text())["steps"] == 60


def test_sweep_checks_runs_in_place_by_what_their_algorithm_reads(tmp_path):
    """A run in the sweep's folder counts as the sweep's if every field its algorithm reads agrees; a folder that
    never reached a checkpoint starts afresh; one interrupted beyond a smaller budget is finalised where it stands."""
    from ssoc.presets import build_config
    from ssoc.trainer import Trainer

    specs = plan_sweep(arms()[:1], [0], tmp_path)
    run = specs[0].run_dir
    t = Trainer(build_config(None, {**TINY, "algo": "sac", "seed": 0}), run, progress=False)
    t.train(stop_after=90)  # checkpoints at episode ends after 40 and 80 steps
    t.close()
    assert plan_sweep(arms()[:1], [0], tmp_path, {"alpha_min": 0.5})  # an SSOC field: not another SAC run
    with pytest.raises(UserError, match="gamma"):
        plan_sweep(arms()[:1], [0], tmp_path, {"gamma": 0.5})
    from ssoc.checkpoint import load_checkpoint

    reached = load_checkpoint(run / "checkpoint.pt")["step"]
    assert reached > 40
    (result,) = execute(plan_sweep(arms()[:1], [0], tmp_path, {"steps": reached - 10}), "local")
    assert result["state"] == "resumed" and result["steps"] == reached  # not refused: those steps already stand
    fresh = tmp_path / "sac" / "seed1"
    fresh.mkdir(parents=True)
    (fresh / "config.json").write_text('{"config": {"gamma": 0.5}}')  # a run that failed before any checkpoint
    assert len(plan_sweep(arms()[:1], [1], tmp_path)) == 1


def test_a_sweep_may_turn_save_best_on_for_a_run_it_resumes(tmp_path):
    """save_best and best_metric change nothing learned or reported: a run in place made without them is the
    sweep's, and a sweep that asks for them gives them to the run it resumes; so does its thread count (a run
    started with every core resumes with one beside other work)."""
    from ssoc.presets import build_config
    from ssoc.trainer import Trainer

    run = plan_sweep(arms()[:1], [0], tmp_path)[0].run_dir
    cfg = build_config(None, {**TINY, "algo": "sac", "seed": 0, "eval_every": 30, "threads": 2})
    t = Trainer(cfg, run, progress=False)
    t.train(stop_after=90)
    t.close()
    arm = [Arm("sac", "sac", None, {**TINY, "eval_every": 30})]
    specs = plan_sweep(arm, [0], tmp_path, {"save_best": True, "best_metric": "length", "threads": 1})
    (result,) = execute(specs, "local")
    assert result["state"] == "resumed" and result["steps"] == 120
    info = json.loads((run / "best.json").read_text())
    assert info["metric"] == "length" and info["step"] > 40
    stored = json.loads((run / "config.json").read_text())
    assert stored["config"]["save_best"] is True and stored["resumes"][-1]["changed"]["save_best"]["to"] is True
    assert stored["config"]["threads"] == 1 and stored["resumes"][-1]["changed"]["threads"] == {"from": 2, "to": 1}
