"""The campaign's verdict rule (ssoc.experiments.verdict) against hand computations, and on tiny real runs."""

import json

import pytest

from ssoc.experiments.sweep import Arm, execute, plan_sweep
from ssoc.experiments.verdict import SeedResult, compare, figure_verdict, judge


def seeds(finals, areas, ceiling=False) -> list[SeedResult]:
    return [
        SeedResult(f"seed{i}", f, a, None, None, 20, 1000, ceiling)
        for i, (f, a) in enumerate(zip(finals, areas, strict=True))
    ]


def test_compare_by_the_larger_seed_spread():
    # subject finals 10, 12 (mean 11, std 1); comparator 7, 7 (mean 7, std 0): 4 > 1, ahead
    # areas 5, 9 (mean 7, std 2) against 6, 6 (mean 6, std 0): 1 <= 2, level
    pair = compare(seeds([10, 12], [5, 9]), seeds([7, 7], [6, 6]))
    assert pair["final"] == {"subject_mean": 11.0, "comparator_mean": 7.0, "difference": 4.0, "spread": 1.0,
                             "status": "ahead"}  # fmt: skip
    assert pair["area"]["difference"] == 1.0 and pair["area"]["spread"] == 2.0 and pair["area"]["status"] == "level"
    assert compare(seeds([1, 1], [1, 1]), seeds([3, 3], [3, 3]))["final"]["status"] == "behind"
    assert not pair["at_ceiling"]


@pytest.mark.parametrize(
    "pairs, verdict",
    [
        ([("ahead", "ahead", False), ("ahead", "ahead", False)], "supported"),
        ([("ahead", "ahead", False), ("ahead", "level", False)], "mixed"),
        ([("level", "level", False), ("behind", "level", False)], "not supported"),
        ([("level", "level", True), ("level", "level", True)], "cannot discriminate"),
        ([("level", "ahead", True)], "supported"),  # at the ceiling the area (learning speed) decides
        ([("level", "behind", True)], "not supported"),
        ([("level", "level", True), ("ahead", "ahead", False)], "mixed"),
    ],
)
def test_figure_verdict(pairs, verdict):
    made = {
        f"c{i}": {"final": {"status": f}, "area": {"status": a}, "at_ceiling": c} for i, (f, a, c) in enumerate(pairs)
    }
    assert figure_verdict(made) == verdict


TINY = {"env": "ssoc/Drift-v0", "frame_stack": 0, "steps": 200, "batch_size": 8, "buffer_size": 300,
        "learning_starts": 30, "hidden": [16], "mlp_hidden": [16], "action_embed": 8, "eval_every": 100,
        "eval_episodes": 3, "checkpoint_every": 100, "log_every": 50, "threads": 1}  # fmt: skip


def test_judge_on_tiny_runs(tmp_path):
    arms = [Arm("a", "sac", None, TINY), Arm("b", "sac", None, {**TINY, "lr": 1e-5})]
    execute(plan_sweep(arms, [0, 1], tmp_path), "local", jobs=1)
    res = judge({"a": tmp_path / "a", "b": tmp_path / "b"}, "a", ["b"], "eval_length", 200, 100, min_seeds=2)
    assert res["verdict"] in ("supported", "mixed", "not supported", "cannot discriminate")
    assert len(res["arms"]["a"]) == len(res["arms"]["b"]) == 2
    for arm in ("a", "b"):
        for r in res["arms"][arm]:
            summary = json.loads((tmp_path / arm / r["seed_dir"] / "summary.json").read_text())
            assert r["final"] == summary["final_eval"]["length_mean"] and r["episodes"] == 3
            assert r["env_steps_total"] == summary["env_steps_total"] >= 200
    assert judge({"a": tmp_path / "a", "b": tmp_path / "b"}, "a", ["b"], "eval_length", 200, 100)["verdict"] == (
        "pending"  # 2 of the 3 seeds required
    )
    json.dumps(res)  # the whole result is JSON (docs/evidence keeps it)


def test_a_campaign_figure_end_to_end(tmp_path, monkeypatch, capsys):
    """`ssoc reproduce LABEL` on a tiny campaign figure: the arms' runs under OUT/runs/<preset> (shared between
    figures), seed 0 of every arm first, then the curve PNG named by the label, verdict.json and verdict.md."""
    from ssoc import presets
    from ssoc.cli import main
    from ssoc.experiments import reproduce

    monkeypatch.setitem(presets.PRESETS, "tiny-a", {**TINY, "algo": "sac"})
    monkeypatch.setitem(presets.PRESETS, "tiny-b", {**TINY, "algo": "sac", "lr": 1e-5})
    arms = (Arm("a", "sac", "tiny-a"), Arm("b", "sac", "tiny-b"))
    exp = reproduce.Experiment("tiny_fig", "Fig. tiny", "a beats b", arms, 200, seeds=2, metric="eval_length",
                               label="tiny_fig")  # fmt: skip
    monkeypatch.setitem(reproduce.EXPERIMENTS, "tiny_fig", exp)
    assert main(["reproduce", "tiny_fig", "--out", str(tmp_path), "--dry-run"]) == 0
    planned = [line.split()[0:3] for line in capsys.readouterr().out.splitlines() if " seed " in line]
    assert planned == [["a", "seed", "0:"], ["b", "seed", "0:"], ["a", "seed", "1:"], ["b", "seed", "1:"]]
    assert main(["reproduce", "tiny_fig", "--out", str(tmp_path)]) == 0
    fig = tmp_path / "figures" / "tiny_fig"
    assert (fig / "tiny_fig.png").is_file() and (tmp_path / "runs" / "tiny-a" / "seed1" / "summary.json").is_file()
    verdict = json.loads((fig / "verdict.json").read_text())
    assert verdict["verdict"] == "pending" and verdict["label"] == "tiny_fig"  # 2 seeds, 3 required
    assert "verdict: **pending**" in (fig / "verdict.md").read_text()
    curves = (fig / "tiny_fig.csv").read_text()
    assert "\na," in curves and "\nb," in curves  # the curves carry the arms' labels, not the preset folders
