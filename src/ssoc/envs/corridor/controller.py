"""A scripted driver that follows the corridor centre line, computed from the layout (not pixels).

It proves the mazes are drivable and the rewards right: obeying the episode's cue/instruction it
reaches the goal; with ``obey=False`` it takes a wrong branch (a dead end, or another goal).

Example::

    env = gymnasium.make("ssoc/CorridorInstruction-v0")
    obs, info = env.reset(seed=0)
    driver = CenterlineController(env)
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(driver.act())
        done = terminated or truncated
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from ssoc.envs.corridor.layout import Cell, Layout

__all__ = ["CenterlineController", "centerline"]


def centerline(cells: list[Cell], layout: Layout, extend: float = 6.0, spacing: float = 0.05) -> np.ndarray:
    """Dense ``(n, 2)`` polyline through the centres of ``cells``, corners rounded to quarter circles.

    Each corner becomes a quarter circle of radius half a cell about the inner corner (the full-lock
    path of the default vehicle); the line is extended ``extend`` metres straight past the last cell.
    """
    centres = np.array([layout.cell_center(c) for c in cells], float)
    half = layout.cell_size / 2
    pts: list[np.ndarray] = [centres[0][None]]
    for i in range(1, len(cells)):
        a, b = centres[i - 1], centres[i]
        if i < len(cells) - 1 and not np.allclose(b - a, centres[i + 1] - b):
            m_in, m_out = (a + b) / 2, (b + centres[i + 1]) / 2
            pts.append(_line(pts[-1][-1], m_in, spacing))
            pivot = m_in + m_out - b
            a0 = math.atan2(*(m_in - pivot)[::-1])
            a1 = math.atan2(*(m_out - pivot)[::-1])
            da = math.remainder(a1 - a0, 2 * math.pi)
            n = max(2, int(abs(da) * half / spacing))
            ang = a0 + da * np.linspace(0, 1, n + 1)[1:]
            pts.append(pivot + half * np.stack([np.cos(ang), np.sin(ang)], 1))
        else:
            pts.append(_line(pts[-1][-1], b, spacing))
    if len(cells) >= 2:
        d = centres[-1] - centres[-2]
        d = d / np.linalg.norm(d)
    else:
        h = layout.start_heading(cells[0]) if cells[0] in layout.starts else 0.0
        d = np.array([math.cos(h), math.sin(h)])
    pts.append(_line(pts[-1][-1], centres[-1] + extend * d, spacing))
    return np.concatenate(pts)


def _line(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    n = max(1, int(np.linalg.norm(b - a) / spacing))
    return a + (b - a) * np.linspace(0, 1, n + 1)[1:, None]


class CenterlineController:
    """Pure-pursuit driver along the centre line of the episode's route.

    Args:
        env: a corridor env (wrappers are looked through).
        obey: follow the cue/instruction/arrows (True) or deliberately go wrong (False): the colour
            task turns into the wrong branch at the first junction, goal tasks drive to another goal.
        goal: drive to this goal id instead (goal tasks; overrides ``obey``).
        lookahead: pure-pursuit look-ahead distance in metres.

    Call :meth:`reset` after each ``env.reset()`` (``act`` does it itself when it sees a new episode).
    """

    def __init__(self, env: gym.Env, *, obey: bool = True, goal: int | None = None, lookahead: float = 1.0) -> None:
        self.env = env.unwrapped
        self.obey = obey
        self.goal = goal
        self.lookahead = float(lookahead)
        self._plan = None
        self.path: list[Cell] = []
        self.line = np.zeros((0, 2))

    def route(self) -> list[Cell]:
        """The cells this controller will drive through in the current episode."""
        env = self.env
        plan, lay = env.plan, env.layout
        if plan is None:
            raise RuntimeError("reset the environment first")
        if env.task_name in ("instruction", "arrows") or self.goal is not None:
            n = max(1, env.task.n_goals)
            goal = self.goal if self.goal is not None else (plan.target if self.obey else (plan.target + 1) % n)
            others = [c for c, g in plan.goal_of.items() if g != goal]
            path = lay.shortest_path(plan.start, plan.goal_cells(goal), plan.gates, avoid=others)
        elif env.task_name == "color" and not self.obey:
            j = plan.junctions[0]
            head = lay.shortest_path(plan.start, [j.cell], plan.gates)
            tail = list(j.wrong_dead_end) or env.task._chain(j.cell, j.wrong)[0]  # noqa: SLF001
            path = None if head is None else head + tail
        else:
            path = lay.shortest_path(plan.start, plan.goal_cells(plan.target), plan.gates)
        if path is None:
            raise RuntimeError("no route to the requested target in this episode")
        return path

    def reset(self) -> None:
        """Recompute the route for the env's current episode."""
        self._plan = self.env.plan
        self.path = self.route()
        self.line = centerline(self.path, self.env.layout)
        self._idx = 0

    def act(self, obs: object = None, info: object = None) -> np.ndarray:
        """The action for the env's current state (``obs``/``info`` are ignored)."""
        env = self.env
        if env.plan is not self._plan:
            self.reset()
        x, y, h = env.pose
        line = self.line
        lo = self._idx
        hi = min(len(line), lo + 200)
        d2 = ((line[lo:hi] - (x, y)) ** 2).sum(1)
        self._idx = lo + int(np.argmin(d2))
        spacing = np.linalg.norm(line[1] - line[0]) if len(line) > 1 else 0.05
        k = min(len(line) - 1, self._idx + max(1, int(round(self.lookahead / spacing))))
        tx, ty = line[k]
        alpha = math.remainder(math.atan2(ty - y, tx - x) - h, 2 * math.pi)
        ld = max(1e-6, math.hypot(tx - x, ty - y))
        kappa = 2 * math.sin(alpha) / ld
        veh = env.vehicle
        delta = math.atan(kappa * veh.wheelbase)
        a = -delta / math.radians(veh.max_steer_deg)
        return np.array([min(1.0, max(-1.0, a))], np.float32)
