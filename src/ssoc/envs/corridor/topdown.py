"""Top-down map images of a layout, drawn with numpy only (for plots, videos and debugging)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ssoc.envs.corridor.layout import Layout, step
from ssoc.envs.corridor.tasks import EpisodePlan

__all__ = ["GOAL_COLORS", "draw_map"]

WALL = (55, 55, 60)
FLOOR = (236, 236, 232)
START = (70, 110, 230)
PATH = (255, 140, 0)
VEHICLE = (200, 30, 30)
GATE = (20, 20, 20)
ARROW = (40, 60, 200)
STYLE_COLORS = {"green": (20, 190, 40), "red": (220, 30, 30)}
GOAL_COLORS = ((60, 170, 255), (240, 80, 80), (250, 200, 40), (150, 90, 220), (40, 200, 160))


def _blend(c: Sequence[int], a: float) -> tuple[int, ...]:
    return tuple(int(round(a * x + (1 - a) * f)) for x, f in zip(c, FLOOR, strict=True))


class _Canvas:
    def __init__(self, layout: Layout, scale: int) -> None:
        self.lay, self.k = layout, scale
        self.img = np.empty((layout.height * scale, layout.width * scale, 3), np.uint8)

    def px(self, x: float, y: float) -> tuple[float, float]:
        s = self.lay.cell_size
        return ((self.lay.height * s - y) / s * self.k, x / s * self.k)

    def cell(self, r: int, c: int, color: Sequence[int], inset: int = 0) -> None:
        k = self.k
        self.img[r * k + inset : (r + 1) * k - inset, c * k + inset : (c + 1) * k - inset] = color

    def disk(self, row: float, col: float, rad: float, color: Sequence[int]) -> None:
        h, w = self.img.shape[:2]
        r0, r1 = max(0, int(row - rad - 1)), min(h, int(row + rad + 2))
        c0, c1 = max(0, int(col - rad - 1)), min(w, int(col + rad + 2))
        if r0 >= r1 or c0 >= c1:
            return
        rr, cc = np.mgrid[r0:r1, c0:c1]
        m = (rr + 0.5 - row) ** 2 + (cc + 0.5 - col) ** 2 <= rad * rad
        self.img[r0:r1, c0:c1][m] = color

    def polyline(self, pts: np.ndarray, color: Sequence[int], width: float) -> None:
        """Draw a polyline given in pixel coordinates ``(row, col)``."""
        if len(pts) == 0:
            return
        pts = np.asarray(pts, float)
        if len(pts) == 1:
            self.disk(pts[0, 0], pts[0, 1], width / 2, color)
            return
        seg = np.diff(pts, axis=0)
        n = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) * 2).astype(int))
        samples = [np.linspace(pts[i], pts[i + 1], n[i] + 1) for i in range(len(seg))]
        s = np.concatenate(samples)
        h, w = self.img.shape[:2]
        rad = max(0.5, width / 2)
        off = [
            (dr, dc)
            for dr in range(-int(rad), int(rad) + 1)
            for dc in range(-int(rad), int(rad) + 1)
            if dr * dr + dc * dc <= rad * rad + 1e-9
        ]
        base_r = np.floor(s[:, 0]).astype(int)
        base_c = np.floor(s[:, 1]).astype(int)
        for dr, dc in off:
            r = np.clip(base_r + dr, 0, h - 1)
            c = np.clip(base_c + dc, 0, w - 1)
            self.img[r, c] = color


def draw_map(
    layout: Layout,
    *,
    scale: int = 12,
    plan: EpisodePlan | None = None,
    trajectory: np.ndarray | Sequence[tuple[float, float]] | None = None,
    pose: tuple[float, float, float] | None = None,
    radius: float = 0.2,
) -> np.ndarray:
    """Top-down RGB image of ``layout``: ``(H*scale, W*scale, 3)`` uint8, north up.

    Args:
        layout: the maze.
        scale: pixels per cell.
        plan: the episode (goals, with the target goal solid and others faded; gates; cue and arrow faces).
        trajectory: ``(n, 2)`` world positions, drawn as an orange line.
        pose: ``(x, y, heading)`` of the vehicle, drawn as a red disk with a heading tick.
        radius: vehicle radius in metres.
    """
    if not isinstance(scale, int | np.integer) or scale < 2:
        raise ValueError(f"scale must be an integer >= 2, got {scale!r}")
    cv = _Canvas(layout, int(scale))
    cv.img[...] = WALL
    for r, c in layout.open_cells:
        cv.cell(r, c, FLOOR)
    k = cv.k
    if plan is not None:
        for cell, g in plan.goal_of.items():
            col = GOAL_COLORS[g % len(GOAL_COLORS)] if layout.n_goals else (90, 200, 90)
            cv.cell(*cell, col if plan.target in (None, g) else _blend(col, 0.35), inset=max(1, k // 8))
        cv.cell(*plan.start, START, inset=max(1, k // 4))
        t = max(2, k // 5)
        for (r, c, d), style in plan.face_styles.items():
            color = STYLE_COLORS.get(style, ARROW)
            x0, y0, x1, y1 = layout.face_segment((r, c), d)
            a, b = cv.px(x0, y0), cv.px(x1, y1)
            # move the bar inside the cell
            inward = {0: (1, 0), 1: (0, -1), 2: (-1, 0), 3: (0, 1)}[d]
            sh = (inward[0] * t / 2, inward[1] * t / 2)
            line = np.array([[a[0] + sh[0], a[1] + sh[1]], [b[0] + sh[0], b[1] + sh[1]]])
            cv.polyline(line, color, t)
            if style.startswith("arrow"):
                mid = line.mean(axis=0)
                cv.disk(mid[0] + inward[0] * t, mid[1] + inward[1] * t, t * 0.8, color)
        seen = set()
        for a, b in plan.gates:
            if (b, a) in seen:
                continue
            seen.add((a, b))
            d = next(d for d in range(4) if step(a, d) == b)
            x0, y0, x1, y1 = layout.face_segment(a, d)
            cv.polyline(np.array([cv.px(x0, y0), cv.px(x1, y1)]), GATE, max(2, k // 4))
    else:
        for s in layout.starts:
            cv.cell(*s, START, inset=max(1, k // 4))
        for cell in layout.ends:
            cv.cell(*cell, (90, 200, 90), inset=max(1, k // 8))
        for g, cells in layout.goals.items():
            for cell in cells:
                cv.cell(*cell, GOAL_COLORS[g % len(GOAL_COLORS)], inset=max(1, k // 8))
    if trajectory is not None and len(trajectory):
        tr = np.asarray(trajectory, float)[:, :2]
        cv.polyline(np.array([cv.px(x, y) for x, y in tr]), PATH, max(1.0, k / 6))
    if pose is not None:
        x, y, h = pose
        row, col = cv.px(x, y)
        rad = max(2.0, radius / layout.cell_size * k)
        cv.disk(row, col, rad, VEHICLE)
        tip = cv.px(x + 2.5 * radius * math.cos(h), y + 2.5 * radius * math.sin(h))
        cv.polyline(np.array([[row, col], tip]), VEHICLE, max(1.0, rad / 2))
    return cv.img
