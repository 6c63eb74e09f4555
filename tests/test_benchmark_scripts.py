"""The benchmark scripts that read SSOC runs, on a tiny run: they run, and what they write adds up."""

import json
import subprocess
import sys
from pathlib import Path

from conftest import tiny_config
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
