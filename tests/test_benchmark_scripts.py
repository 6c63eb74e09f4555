"""The benchmark scripts that read SSOC runs, on a tiny run: they run, and what they write adds up."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import tiny_config, train_tiny_rays_ssoc
from ssoc.errors import UserError, run_script
from ssoc.trainer import Trainer

ROOT = Path(__file__).resolve().parents[1]


def test_run_script_exits_like_the_cli(capsys, monkeypatch):
    """Bad input in a benchmark script is one line on stderr and exit code 2, as in the ``ssoc`` CLI, Ctrl-C one
    line and code 130; any other return is the exit code (None is 0), and other errors are not swallowed."""
    monkeypatch.setattr(sys, "argv", ["/x/some_script.py", "--flag"])

    def bad() -> int:
        raise UserError("--flag: no such thing")

    def crash() -> int:
        raise RuntimeError("a bug")

    for main, code in ((bad, 2), (lambda: None, 0), (lambda: 3, 3)):
        with pytest.raises(SystemExit) as e:
            run_script(main)
        assert e.value.code == code
    assert capsys.readouterr().err == "some_script.py: error: --flag: no such thing\n"

    def interrupted() -> int:
        raise KeyboardInterrupt

    with pytest.raises(SystemExit) as e:
        run_script(interrupted)
    assert e.value.code == 130 and capsys.readouterr().err == "some_script.py: interrupted\n"
    with pytest.raises(RuntimeError, match="a bug"):
        run_script(crash)


def test_beta_trace_reports_every_step_of_every_episode(tmp_path):
    cfg = tiny_config(algo="ssoc", max_options=2, steps=400, option_max_steps=150, learning_starts=30,
                      bce_rollout_transitions=60, bce_steps=5)  # fmt: skip
    t = Trainer(cfg, tmp_path / "run", progress=False)
    t.train()
    t.close()
    out = tmp_path / "trace.json"
    script = ROOT / "benchmarks" / "research" / "ssoc_beta_trace.py"
    res = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "run"), "--episodes", "3", "--json", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("seed ") == 3
    data = json.loads(out.read_text())
    assert data["level"] == 1 and len(data["episodes"]) == 3
    for ep in data["episodes"]:
        assert len(ep["probs"]) == ep["length"] > 0
        assert all(0.0 <= p <= 1.0 for p in ep["probs"]) and ep["max_prob"] == max(ep["probs"])
        assert ep["steps_above_threshold"] == sum(p > cfg.beta_threshold for p in ep["probs"])
    bad = subprocess.run([sys.executable, str(script), str(tmp_path / "run"), "--level", "5"],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert bad.stderr.startswith("ssoc_beta_trace.py: error: --level 5: the run has options 1..")


def test_option_prefixes_with_jittered_starts_and_plain_paths(tmp_path):
    """ssoc_option_prefixes.py on a tiny rays-corridor run: one row per prefix and action rule, the per-episode
    lengths, and the evaluation settings in the JSON. Without jitter the corridor's two fixed starts and the
    policy mean give at most two distinct episodes."""
    train_tiny_rays_ssoc(tmp_path / "run")
    script = ROOT / "benchmarks" / "ssoc_option_prefixes.py"
    for extra in (["--start-jitter", "0"], ["--start-jitter", "10", "--plain-paths"]):
        out = tmp_path / f"prefix{len(extra)}.json"
        res = subprocess.run(
            [sys.executable, str(script), str(tmp_path / "run"), "--episodes", "6", "--actions", "mean",
             "--json", str(out), *extra],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert res.returncode == 0, res.stderr
        (entry,) = json.loads(out.read_text())
        jittered = len(extra) > 2
        assert entry["start_heading_jitter_deg"] == (10.0 if jittered else 0.0) and entry["plain_paths"] == jittered
        k = len(entry["prefixes"])
        assert k >= 1 and [r["options"] for r in entry["prefixes"]] == list(range(1, k + 1))
        for r in entry["prefixes"]:
            assert len(r["lengths"]) == 6 and abs(np.mean(r["lengths"]) - r["length_mean"]) < 1e-9
            if not jittered:
                assert len(set(r["lengths"])) <= 2
    empty = subprocess.run([sys.executable, str(script), str(tmp_path / "nothing"), "--episodes", "1"],
                           capture_output=True, text=True, timeout=300)  # fmt: skip
    assert empty.returncode == 2 and "nothing: no checkpoint.pt" in empty.stderr  # not a silent empty table
    assert empty.stderr.count("\n") == 1
    for levels, msg in (("9", "has betas beta_1.."), ("a,b", "integers, e.g. 1,2")):
        bad = subprocess.run([sys.executable, str(script), str(tmp_path / "run"), "--oracle-levels", levels],
                             capture_output=True, text=True, timeout=300)  # fmt: skip
        assert bad.returncode == 2 and msg in bad.stderr and bad.stderr.count("\n") == 1, bad.stderr
    table = ROOT / "benchmarks" / "research" / "corridor_sweep_table.py"
    sweep = subprocess.run([sys.executable, str(table), str(tmp_path / "no")],
                           capture_output=True, text=True, timeout=60)  # fmt: skip
    assert sweep.returncode == 2 and sweep.stdout == "" and "no such sweep root" in sweep.stderr
    out = tmp_path / "rounding.json"
    res = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "research" / "ssoc_rounding_sensitivity.py"), str(tmp_path / "run"),
         "--episodes", "2", "--json", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    # an MLP encoder has no acting cache: both paths compute the same bits, and all four evaluations agree
    assert data["paths"]["max_abs_diff"] == {"features": 0.0, "action": 0.0, "beta": 0.0}
    assert len({tuple(r["lengths"]) for r in data["evaluations"]}) == 1 and len(data["evaluations"]) == 4


def _prefix_file(path: Path, lengths_by_set: list[list[int]], successes: list[int], jitter: float) -> Path:
    prefixes = []
    for k, (lengths, wins) in enumerate(zip(lengths_by_set, successes, strict=True), start=1):
        for actions in ("mean", "sampled"):
            prefixes.append({"actions": actions, "options": k, "lengths": lengths,
                             "length_mean": float(np.mean(lengths)),
                             "success_rate": (wins if actions == "mean" else 0) / len(lengths)})  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([{"run": "r", "start_heading_jitter_deg": jitter, "prefixes": prefixes}]))
    return path


def _sac_run(run: Path, steps: int, target: int, wins: int, wins_jitter: int, trainer_rates: list[float]) -> Path:
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"seed": 7, "config": {"steps": target}}))
    (run / "summary.json").write_text(json.dumps({"steps": steps}))
    for name, w, jit in (("eval-mean.json", wins, 0.0), ("eval-mean-jitter3.json", wins_jitter, 3.0)):
        per = [{"length": 400 if i < w else 20, "success": i < w} for i in range(4)]
        (run / name).write_text(json.dumps({"episodes": 4, "length_mean": float(np.mean([e["length"] for e in per])),
                                            "per_episode": per, "start_heading_jitter_deg": jit}))  # fmt: skip
    rows = ["step,tag,value"] + [f"{1000 * i},eval/success_rate,{r}" for i, r in enumerate(trainer_rates)]
    (run / "scalars.csv").write_text("\n".join(rows) + "\n")
    return run


def test_equal_steps_table_counts_seeds_reaching_the_end(tmp_path):
    """Hand-made files: SSOC's full set reaches the end from 2/4 fixed and 1/4 jittered starts, SAC from 1/4 and 3/4.
    With the default rule (at least half the starts) SSOC counts by fixed starts only, SAC by jittered only."""
    script = ROOT / "benchmarks" / "research" / "equal_steps_table.py"
    fixed = _prefix_file(tmp_path / "s" / "fixed.json", [[10, 12, 9, 11], [400, 20, 400, 30]], [0, 2], 0.0)
    (tmp_path / "s" / "summary.json").write_text(json.dumps({"steps": 5000}))
    jit = _prefix_file(tmp_path / "s" / "jit.json", [[10, 12, 9, 11], [400, 20, 25, 30]], [0, 1], 3.0)
    sac = _sac_run(tmp_path / "sac", 5000, 5000, 1, 3, [0.0, 1.0, 0.4, 1.0])
    res = subprocess.run([sys.executable, str(script), "--row", str(fixed), str(jit), str(sac)],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "| 7 | 5000 / 5000 | 2 | 212.5 (2/4) | 118.8 (1/4) | 115.0 (1/4) | 305.0 (3/4) | 2 of 4 |" in res.stdout
    assert "fixed starts: SSOC 1, SAC 0" in res.stdout and "jittered starts: SSOC 0, SAC 1" in res.stdout
    assert "not met" in res.stdout
    short = _sac_run(tmp_path / "short", 4000, 5000, 1, 3, [0.0])
    bad = subprocess.run([sys.executable, str(script), "--row", str(fixed), str(jit), str(short)],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert bad.returncode == 2 and "has not reached its 5000 steps" in bad.stderr and bad.stderr.count("\n") == 1
    swapped = subprocess.run([sys.executable, str(script), "--row", str(jit), str(fixed), str(sac)],
                             capture_output=True, text=True, timeout=60)  # fmt: skip
    assert swapped.returncode == 2 and swapped.stderr.startswith("equal_steps_table.py: error: expected fixed starts")


def test_delegation_under_oracle_selection_is_always_needed(tmp_path):
    """``--delegation-episodes``: with the oracle selecting (deterministic actions), option 2 acts only where
    options 1..1 fail in truth from option 1's action, so every hand-up it counts is needed; the learned betas
    give the same table's counts without that guarantee, and the counts partition the steps."""
    cfg = tiny_config(algo="ssoc", max_options=2, steps=400, option_max_steps=150, learning_starts=30,
                      bce_rollout_transitions=60, bce_steps=5, t_min=1)  # fmt: skip
    t = Trainer(cfg, tmp_path / "run", progress=False)
    t.train()
    t.close()
    script = ROOT / "benchmarks" / "ssoc_option_prefixes.py"
    for selection in ("oracle", "config"):
        out = tmp_path / f"{selection}.json"
        res = subprocess.run(
            [sys.executable, str(script), str(tmp_path / "run"), "--episodes", "1", "--actions", "mean",
             "--selection", selection, "--delegation-episodes", "3", "--switch-episodes", "3",
             "--coverage-episodes", "2", "--json", str(out)],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert res.returncode == 0, res.stderr
        (entry,) = json.loads(out.read_text())
        rows = entry["delegation"]
        assert [r["to_option"] for r in rows] in ([], [2])
        for r in rows:
            assert 0 <= r["needed_then_fail"] <= r["needed"] <= r["steps"]
            assert 0 <= r["unneeded_then_fail"] <= r["steps"] - r["needed"]
            assert abs(r["needed_fraction"] - r["needed"] / r["steps"]) < 1e-12
            assert 1 <= len(r["handup_oracle_values"]) <= r["steps"]
            for v, d in zip(r["handup_oracle_values"], r["handup_steps_to_failure"], strict=True):
                assert (d is None) == (v == 0) and (d is None or abs(0.95**d - v) < 1e-9)  # gamma_beta 0.95
        if selection == "oracle":
            assert rows, "option 2 never acted on Drift: the test needs a run whose option 1 fails"
            assert rows[0]["needed"] == rows[0]["steps"]
            assert all(v > 0.5 for v in rows[0]["handup_oracle_values"])
        # the switch table (3 episodes, 2 options): control only comes up to option 2 and back to option 1; in each
        # episode the hand-overs and hand-backs alternate, so their counts differ by at most one per episode; and at
        # most one failure per episode is counted (under the option acting at the end)
        switches = entry["switches"]
        by = {(r["to_option"], r["how"]): r for r in switches}
        assert set(by) <= {(1, "stay"), (1, "hand-back"), (2, "stay"), (2, "hand-over")}
        ups, downs = (by[key]["steps"] if key in by else 0 for key in ((2, "hand-over"), (1, "hand-back")))
        assert abs(ups - downs) <= 3 and all(0.0 <= r["oracle_fail_fraction"] <= 1.0 for r in switches)
        ends = {r["to_option"]: r["failures_ending_under_option"] for r in switches}
        assert sum(ends.values()) <= 3 and all(r["episodes"] == 3 for r in switches)
        if selection == "oracle":
            # option 1 acts only where the oracle says options 1..1 survive from its (deterministic) action
            assert all(r["oracle_fail_fraction"] == 0.0 for r in switches if r["to_option"] == 1)
            assert sum(r["steps"] for r in switches if r["to_option"] == 2) > 0
        # the coverage table: the d-bins and the needed / not-needed rows count the same states of option 1's path,
        # and at gamma_beta 0.95 and threshold 0.5 "needed" is exactly d <= 13 (0.95^13 = 0.513, 0.95^14 = 0.488)
        cov = {r["steps_to_option1_failure"]: r for r in entry["coverage"]}
        bins = [cov[key] for key in ("0-5", "6-13", "14-30", ">=31", "none within the horizon") if key in cov]
        halves = [cov[key] for key in ("needed", "not needed") if key in cov]
        assert sum(r["states"] for r in bins) == sum(r["states"] for r in halves) > 0

        def survivors(rows):
            return sum(round(r["states"] * r["options12_survive_fraction"]) for r in rows)

        near = [cov[key] for key in ("0-5", "6-13") if key in cov]
        assert sum(r["states"] for r in near) == (cov["needed"]["states"] if "needed" in cov else 0)
        assert survivors(near) == (survivors([cov["needed"]]) if "needed" in cov else 0)
        # the per-d counts add up to the bins they fall in
        per_d = entry["coverage_by_d"]
        assert sum(r["states"] for r in per_d if r["d"] <= 13) == sum(r["states"] for r in near)
        assert sum(r["options12_survive"] for r in per_d if r["d"] <= 13) == survivors(near)
        if "14-30" in cov:
            assert sum(r["states"] for r in per_d if 14 <= r["d"] <= 30) == cov["14-30"]["states"]


def test_rate_and_rounding_scripts_refuse_bad_input_with_code_2(tmp_path):
    """bench_training_rate.py and ssoc_rounding_sensitivity.py: an unknown preset or field, a folder that is no run
    and a run of another algorithm are one line on stderr and exit code 2, before any training or evaluation."""
    sac = tmp_path / "sac"
    t = Trainer(tiny_config(steps=60), sac, progress=False)
    t.train()
    t.close()
    rate = ROOT / "benchmarks" / "bench_training_rate.py"
    rounding = ROOT / "benchmarks" / "research" / "ssoc_rounding_sensitivity.py"
    cases = [
        ([str(rate), "--preset", "no-such-preset"], "unknown preset 'no-such-preset'"),
        ([str(rate), "--preset", "corridor-rays", "--set", "bogus=1"], "unknown config field(s): bogus"),
        ([str(rounding), str(tmp_path / "missing")], "is not a run directory"),
        ([str(rounding), str(sac)], "is not an SSOC run (sac)"),
    ]
    for argv, message in cases:
        res = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=120)
        assert res.returncode == 2, (argv, res.stderr)
        assert res.stderr.count("\n") == 1 and message in res.stderr, res.stderr


def test_same_run_check_tells_a_rerun_from_another_seed(tmp_path):
    """Two runs of one config and seed agree row for row (wall time aside), also against a folder of copied CSVs
    and when one run is shorter; another seed differs (exit 1); a folder without logs is bad input (exit 2)."""
    for name, seed, steps in (("a", 0, 240), ("b", 0, 160), ("c", 1, 240)):
        t = Trainer(tiny_config(steps=steps, seed=seed), tmp_path / name, progress=False)
        t.train()
        t.close()
    copy = tmp_path / "copied"
    copy.mkdir()
    for f in ("episodes.csv", "scalars.csv"):
        (copy / f).write_bytes((tmp_path / "a" / f).read_bytes())
    script = ROOT / "benchmarks" / "same_run_check.py"

    def check(a: str, b: str) -> tuple[subprocess.CompletedProcess, dict]:
        out = tmp_path / f"{a}-{b}.json"
        res = subprocess.run([sys.executable, str(script), str(tmp_path / a), str(tmp_path / b), "--json", str(out)],
                             capture_output=True, text=True, timeout=120)  # fmt: skip
        return res, json.loads(out.read_text()) if out.exists() else {}

    res, out = check("a", "b")
    assert res.returncode == 0 and out["same"] and out["up_to_step"] <= 160, res.stdout
    assert out["episodes"]["rows_agreeing"] > 5 and out["scalars"]["rows_agreeing"] > 5
    res, out = check("copied", "a")
    assert res.returncode == 0 and out["same"] and out["up_to_step"] > 160
    res, out = check("a", "c")
    assert res.returncode == 1 and "NOT the same run" in res.stdout and not out["same"]
    assert out["episodes"]["first_difference"] is not None
    edited = tmp_path / "edited"  # one value changed, as a resume's short first window changes its means
    edited.mkdir()
    (edited / "episodes.csv").write_bytes((copy / "episodes.csv").read_bytes())
    lines = (copy / "scalars.csv").read_text().splitlines()
    step, tag, _ = lines[3].split(",")
    lines[3] = f"{step},{tag},12345"
    (edited / "scalars.csv").write_text("\n".join(lines) + "\n")
    res, out = check("copied", "edited")
    assert res.returncode == 1 and out["episodes"]["first_difference"] is None
    assert out["scalars"]["rows_differing"] == 1 and out["scalars"]["steps_differing"] == [int(step)]
    assert out["scalars"]["rows_agreeing"] > 5
    value = (copy / "scalars.csv").read_text().splitlines()[3].split(",")[2]
    assert f"the first: step {step}, {tag}: value {value} vs 12345" in res.stdout, res.stdout
    n_rows = out["scalars"]["rows_agreeing"] + 1
    # a row missing in the middle is one difference, the rows after it still line up; a half-written last line
    # (a live run's) is not read
    del lines[3]
    (edited / "scalars.csv").write_text("\n".join(lines) + "\n" + lines[-1][:-2])
    res, out = check("copied", "edited")
    assert res.returncode == 1 and out["scalars"]["rows_differing"] == 1
    assert out["scalars"]["rows_agreeing"] == n_rows - 1
    assert f"the first: step {step}, {tag}: only in a" in res.stdout, res.stdout
    (edited / "scalars.csv").write_text("step,tag,value\nnot-a-step,x,1\n")
    res, _ = check("copied", "edited")
    assert res.returncode == 2 and "not a run log" in res.stderr and res.stderr.count("\n") == 1
    res, _ = check("a", "missing")
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "no episodes.csv" in res.stderr


@pytest.mark.parametrize("folder", ["benchmarks", "benchmarks/research"])
def test_every_benchmark_script_imports(folder):
    """Each benchmarks/*.py and benchmarks/research/*.py loads (its imports resolve against today's package: a
    moved name breaks it here, not when someone next runs it). Scripts for the peer libraries (SB3, SBX) are left
    out: they run in their own venvs."""
    code = """
import importlib.util, pathlib, sys
sys.path.insert(0, sys.argv[1])  # as when a script runs: its folder first (scripts import their siblings)
bad = []
for path in sorted(pathlib.Path(sys.argv[1]).glob("*.py")):
    text = path.read_text()
    if "stable_baselines3" in text or "sbx" in text:
        continue
    spec = importlib.util.spec_from_file_location(path.stem, path)
    try:
        spec.loader.exec_module(importlib.util.module_from_spec(spec))
    except Exception as e:  # noqa: BLE001
        bad.append(f"{path.name}: {type(e).__name__}: {e}")
print("\\n".join(bad))
"""
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / folder)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "", out.stdout


def test_suite_table_reads_each_arms_final_lengths(tmp_path):
    """benchmarks/suite_table.py: per task the arms' mean final length over their finished seeds, each SSOC's ratio
    to SAC; a folder without runs is one line and exit code 2."""
    lengths = {"sac": [100.0, 300.0], "ssoc": [90.0, 270.0, 60.0], "ssoc-plateau": [200.0]}
    for arm, xs in lengths.items():
        for seed, x in enumerate(xs):
            d = tmp_path / "suite-hopper" / arm / f"seed{seed}"
            d.mkdir(parents=True)
            (d / "summary.json").write_text(json.dumps({"final_eval": {"length_mean": x}}))
    (tmp_path / "suite-hopper" / "ssoc" / "seed9").mkdir()  # unfinished: no summary
    script = ROOT / "benchmarks" / "suite_table.py"
    argv = [sys.executable, str(script), str(tmp_path / "suite-hopper"), "--json", str(tmp_path / "t.json")]
    res = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "| hopper | 200.0 | 140.0 (0.70x) | 200.0 (1.00x) | 2 / 3 / 1 |" in res.stdout
    row = json.loads((tmp_path / "t.json").read_text())[0]
    assert row["ssoc"]["per_seed"] == [90.0, 270.0, 60.0] and row["ssoc-plateau"]["vs_sac"] == 1.0
    (tmp_path / "empty").mkdir()
    bad = subprocess.run([sys.executable, str(script), str(tmp_path / "empty")], capture_output=True, text=True)
    assert bad.returncode == 2 and "no finished run" in bad.stderr and bad.stderr.count("\n") == 1
