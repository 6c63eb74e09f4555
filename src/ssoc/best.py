"""``save_best``: keep the agent at its best evaluation as ``RUN_DIR/best.pt`` (``ssoc eval RUN --checkpoint
best``), ranked by ``best_metric`` over the run's evaluations; a tie keeps the earlier agent, a non-finite score never
counts, and a resume settles best.pt against the checkpoint it continues from."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from ssoc.agents.base import Agent
from ssoc.checkpoint import (
    CHECKPOINT_FORMAT,
    CheckpointError,
    first_nonfinite_tensor,
    load_checkpoint,
    save_atomic,
    write_json_atomic,
)
from ssoc.config import RunConfig

BEST_CHECKPOINT = "best.pt"


METRIC_FIELDS = {"return": "return_mean", "length": "length_mean", "success_rate": "success_rate"}


def metric_field(res: dict[str, Any], metric: str) -> str:
    """The evaluation result's field that ``best_metric`` names; the mean return where the env reports no
    success (no ``success_rate`` in ``res``)."""
    key = METRIC_FIELDS[metric]
    return key if key in res else "return_mean"


class BestKeeper:
    """best.pt of one run and the record of the best kept so far (``{step, score, metric, eval_episodes}``; None:
    no best yet), which every checkpoint carries."""

    def __init__(self, cfg: RunConfig, run_dir: Path) -> None:
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.path = self.run_dir / BEST_CHECKPOINT
        self.record: dict[str, Any] | None = None
        self._warned = False

    def comparable(self, record: dict[str, Any] | None) -> bool:
        """A best kept under this run's ranking: the same best_metric over the same evaluation episodes."""
        return (
            record is not None
            and record.get("metric") == self.cfg.best_metric
            and record.get("eval_episodes") == self.cfg.eval_episodes
        )

    @property
    def score(self) -> float | None:
        """The score a new evaluation must beat to replace best.pt (None: rank afresh): the recorded best's, if
        save_best is on and the record was ranked as this run ranks."""
        rec = self.record
        return float(rec["score"]) if self.cfg.save_best and self.comparable(rec) else None

    def resume(self, step: int, option_end_pending: bool) -> None:
        """On resume: settle best.pt and the record against the checkpoint (which best_score then derives from).

        The checkpoint records the best kept when it was written. A best.pt from an evaluation after the
        checkpoint came from steps this resume discards (the run was stopped before its next checkpoint, or this
        is a branch such as an option{k}-end.pt copy; at the checkpoint's own step too when the branch reruns an
        option's end, unless it is the recorded one): it is removed, and the ranking goes on from the checkpoint's
        record, so that a resume which replays the same steps writes the same best.pt again and one whose replay
        scores lower keeps no worse agent. So does a missing or unreadable best.pt. A best.pt at or before the
        checkpoint is the run's own. A record or best.pt ranked by another best_metric or eval_episodes: rank
        afresh. With save_best off nothing is ranked, and a best.pt of the run's own steps stays."""
        cfg, rec = self.cfg, self.record
        rec = rec if self.comparable(rec) else None
        beat = f"the first evaluation that beats step {rec['step']}'s score ({rec['score']:g})" if rec else (
            "the next evaluation")  # fmt: skip
        header = None
        if self.path.is_file():
            try:
                best = load_checkpoint(self.path)
                header = {k: best.get(k) for k in ("step", "score", "metric", "eval_episodes")}
                header["step"], header["score"] = int(header["step"]), float(header["score"])
            except (CheckpointError, TypeError, ValueError) as e:
                then = f"{beat} replaces it" if cfg.save_best else "save_best is off: it stays as it is"
                print(f"warning: {self.path} is unreadable ({e}); {then}", file=sys.stderr)
                return  # the checkpoint's record stands
        if header is not None:
            recorded = rec is not None and (rec["step"], rec["score"]) == (header["step"], header["score"])
            rerun_end = option_end_pending and header["step"] == step
            if header["step"] > step or (rerun_end and not recorded):
                self.path.unlink(missing_ok=True)
                (self.run_dir / "best.json").unlink(missing_ok=True)
                then = f"{beat} writes it again" if cfg.save_best else "save_best is off: no new one is kept"
                print(f"warning: {self.path} (step {header['step']}) came from training after the checkpoint "
                      f"at step {step}, which this resume discards: removed; {then}", file=sys.stderr)  # fmt: skip
                header = None
        if not cfg.save_best:
            if header is not None:
                print(f"warning: save_best is off: {self.path} (step {header['step']}) stays as it is and is "
                      "no longer updated", file=sys.stderr)  # fmt: skip
            return
        if header is None:  # none, or removed above: the checkpoint's record stands
            return
        if not self.comparable(header):
            print(f"warning: {self.path} was ranked by {header['metric']} over {header['eval_episodes']} "
                  f"evaluation episodes, this run ranks by {cfg.best_metric} over {cfg.eval_episodes}: the next "
                  "evaluation replaces it", file=sys.stderr)  # fmt: skip
            self.record = None
            return
        self.record = header

    def score_of(self, res: dict[str, Any]) -> tuple[float, str]:
        """This evaluation's score by cfg.best_metric, and the result field it was read from."""
        key = metric_field(res, self.cfg.best_metric)
        if key != METRIC_FIELDS[self.cfg.best_metric]:  # an env that reports no info["success"]
            if not self._warned:
                print(f"warning: best_metric success_rate: {self.cfg.env} reports no success; best.pt is ranked by "
                      "the mean return instead", file=sys.stderr)  # fmt: skip
                self._warned = True
        return float(res[key]), key

    def maybe_save(self, res: dict[str, Any], step: int, agent: Agent) -> None:
        """save_best: keep the agent as best.pt (atomically, then best.json beside it) when this evaluation beats
        every earlier one of the run by cfg.best_metric; a tie keeps the earlier agent, a non-finite score never
        counts."""
        score, key = self.score_of(res)
        best = self.score
        if not math.isfinite(score) or (best is not None and not score > best):
            return
        state = agent.state_dict()
        if first_nonfinite_tensor(state) is not None:  # the next checkpoint reports it; never keep such a best
            return
        record = {"step": step, "score": score, "metric": self.cfg.best_metric,
                  "eval_episodes": self.cfg.eval_episodes}  # fmt: skip
        save_atomic({"format": CHECKPOINT_FORMAT, "algo": self.cfg.algo, **record, "agent": state}, self.path)
        write_json_atomic(self.run_dir / "best.json", {**record, "ranked_by": key, "eval": res})
        self.record = record
