"""The benchmark scripts that read SSOC runs, on a tiny run: they run, and what they write adds up."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from conftest import tiny_config, train_tiny_rays_ssoc
from ssoc.trainer import Trainer

ROOT = Path(__file__).resolve().parents[1]


def test_beta_trace_reports_every_step_of_every_episode(tmp_path):
    cfg = tiny_config(algo="ssoc", max_options=2, steps=400, option_max_steps=150, learning_starts=30,
                      bce_rollout_transitions=60, bce_steps=5)  # fmt: skip
    t = Trainer(cfg, tmp_path / "run", progress=False)
    t.train()
    t.close()
    out = tmp_path / "trace.json"
    script = ROOT / "benchmarks" / "ssoc_beta_trace.py"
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
    assert bad.returncode != 0 and "--level 5" in bad.stderr


def test_option_prefixes_with_jittered_starts_and_plain_paths(tmp_path):
    """ssoc_option_prefixes.py on a tiny rays-corridor run: one row per prefix and action rule, the per-episode
    lengths, and the evaluation settings in the JSON. Without jitter the corridor's two fixed starts and the
    policy mean give at most two distinct episodes."""
    train_tiny_rays_ssoc(tmp_path / "run")
    script = ROOT / "benchmarks" / "ssoc_option_prefixes.py"
    for extra in ([], ["--start-jitter", "10", "--plain-paths"]):
        out = tmp_path / f"prefix{len(extra)}.json"
        res = subprocess.run(
            [sys.executable, str(script), str(tmp_path / "run"), "--episodes", "6", "--actions", "mean",
             "--json", str(out), *extra],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert res.returncode == 0, res.stderr
        (entry,) = json.loads(out.read_text())
        assert entry["start_heading_jitter_deg"] == (10.0 if extra else 0.0) and entry["plain_paths"] == bool(extra)
        k = len(entry["prefixes"])
        assert k >= 1 and [r["options"] for r in entry["prefixes"]] == list(range(1, k + 1))
        for r in entry["prefixes"]:
            assert len(r["lengths"]) == 6 and abs(np.mean(r["lengths"]) - r["length_mean"]) < 1e-9
            if not extra:
                assert len(set(r["lengths"])) <= 2
    out = tmp_path / "rounding.json"
    res = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "ssoc_rounding_sensitivity.py"), str(tmp_path / "run"),
         "--episodes", "2", "--json", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    # an MLP encoder has no acting cache: both paths compute the same bits, and all four evaluations agree
    assert data["paths"]["max_abs_diff"] == {"features": 0.0, "action": 0.0, "beta": 0.0}
    assert len({tuple(r["lengths"]) for r in data["evaluations"]}) == 1 and len(data["evaluations"]) == 4
