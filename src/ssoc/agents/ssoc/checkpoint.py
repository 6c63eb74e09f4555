"""SSOCAgent's checkpoint: every option's networks, optimizers and statistics, the option phase's counters and the
agent's random stream (the replay buffers travel through ``buffers()``, written by the trainer). A mixin of
:class:`ssoc.agents.ssoc.agent.SSOCAgent`; a resumed run continues bit for bit."""

from __future__ import annotations

import json
import time
from typing import TYPE_CHECKING

import numpy as np
import torch

from ssoc.replay import ReplayBuffer

if TYPE_CHECKING:
    from ssoc.agents.ssoc.option import Option


class SSOCCheckpoint:
    def state_dict(self) -> dict:
        return {
            "options": [self._option_state(o) for o in self.options],
            "finished": self.finished,
            "option_end_pending": self.option_end_pending,
            "option_steps": self.option_steps,
            "option_updates": self.option_updates,
            "last_update_step": self.last_update_step,
            "own_steps": self.own_steps,
            "side_env_steps": self.side_env_steps,
            "side_env_steps_complete": self.side_env_steps_complete,
            "option_elapsed": time.perf_counter() - self.option_start_time + self._option_elapsed,
            "stop_reason": self.stop_reason or "",
            "history": json.dumps(self.history),
            "rng": json.dumps(self.rng.bit_generator.state),
            "stop": {} if self.stop is None else self.stop.state_dict(),  # stop_rule="plateau"
        }

    def _option_state(self, o: Option) -> dict:
        out = {
            "learner": o.learner.state_dict(),
            "optim": {} if o.frozen else o.learner.optim_state_dict(),  # frozen: no more steps
            "beta": o.beta.state_dict(),
            "beta_target": o.beta_target.state_dict(),
            # a frozen option's beta steps on only with earlier_beta_td
            "beta_opt": {}
            if o.beta_opt is None or (o.frozen and not self.cfg.earlier_beta_td)
            else o.beta_opt.state_dict(),
            "frozen": o.frozen,
            "stats": json.dumps(o.stats),
        }
        if o.anchor is not None:  # its buffer D is saved with the replay (buffers()); its labels and ring size here
            out["anchor_labels"] = torch.as_tensor(o.anchor_labels)
            out["anchor_frame_capacity"] = int(o.anchor.frame_capacity)
        return out

    def load_state_dict(self, sd: dict) -> None:
        self.options = []
        for o in sd["options"]:
            opt = self._make_option()
            opt.learner.load_state_dict(o["learner"])
            if o["optim"]:
                opt.learner.load_optim_state_dict(o["optim"])
            opt.beta.load_state_dict(o["beta"])
            opt.beta_target.load_state_dict(o["beta_target"])
            if o["beta_opt"] and opt.beta_opt is not None:  # an acting agent has none
                opt.beta_opt.load_state_dict(o["beta_opt"])
            opt.stats = json.loads(o["stats"])
            if "anchor_labels" in o and not self.acting:  # empty here; the trainer fills it via buffers()
                opt.anchor_labels = o["anchor_labels"].numpy().astype(np.float32)
                frames = int(o["anchor_frame_capacity"])
                opt.anchor = ReplayBuffer(self.observation_space, self.action_space, len(opt.anchor_labels),
                                          frame_capacity=frames)  # fmt: skip
            if o["frozen"]:
                opt.freeze()
            self.options.append(opt)
        self.finished = bool(sd["finished"])
        self.option_end_pending = bool(sd.get("option_end_pending", False))  # absent in the oldest checkpoints
        self.option_steps, self.option_updates = int(sd["option_steps"]), int(sd["option_updates"])
        # absent in older checkpoints: count an option with updates as idle from the resume on
        self.last_update_step = int(sd.get("last_update_step", self.option_steps if self.option_updates else 0))
        self.own_steps = int(sd.get("own_steps", 0))  # absent in older checkpoints (those runs warm up by "env")
        # absent in older checkpoints: their rollouts were not counted (env_steps_total then says so)
        self.side_env_steps = int(sd.get("side_env_steps", 0))
        self.side_env_steps_complete = bool(sd.get("side_env_steps_complete", "side_env_steps" in sd))
        self._option_elapsed = float(sd["option_elapsed"])
        self.option_start_time = time.perf_counter()
        self.stop_reason = sd["stop_reason"] or None
        self.history = json.loads(sd["history"])
        self.rng.bit_generator.state = json.loads(sd["rng"])
        if self.stop is not None and sd.get("stop"):
            self.stop.load_state_dict(sd["stop"])
        self._make_buffers()  # the buffers of the option in training; the trainer restores them via buffers()

    def buffers(self) -> dict[str, ReplayBuffer]:
        out = {} if self.buffer is None else {"replay": self.buffer}  # None: built for acting
        if self.beta_buffer is not None:
            out["beta_replay"] = self.beta_buffer
        for i, o in enumerate(self.options, start=1):
            if o.anchor is not None:
                out[f"anchor{i}"] = o.anchor
        return out

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """Every option's SAC optimizers and beta optimizer (frozen options' too: they never step again)."""
        out: dict[str, torch.optim.Optimizer] = {}
        for i, o in enumerate(self.options, start=1):
            out.update({f"option{i}.{name}": opt for name, opt in o.learner.optimizers().items()})
            if o.beta_opt is not None:
                out[f"option{i}.beta_opt"] = o.beta_opt
        return out
