"""Exact 2D collision geometry: the vehicle is a circle, walls are line segments.

A move is a polyline of sub-step chords; the vehicle collides on a chord if the swept circle (a
capsule around the chord) comes closer than ``radius`` to any wall segment. The test is exact for
the chords (no sampling), so thin walls cannot be tunnelled through at any speed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ssoc.envs.corridor.layout import Cell, Layout

__all__ = [
    "WallIndex",
    "first_collision",
    "first_collision_prepared",
    "prepare_segments",
    "point_segment_distance",
    "segment_segment_distance",
    "wall_segments",
]


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to segments ``a``-``b`` (broadcast over leading axes, last axis 2)."""
    ab = b - a
    ap = p - a
    den = np.einsum("...i,...i->...", ab, ab)
    t = np.einsum("...i,...i->...", ap, ab) / np.where(den > 0, den, 1.0)
    t = np.clip(t, 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.sqrt(np.einsum("...i,...i->...", d, d))


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def segment_segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Minimum distance between segments ``p0-p1`` and ``q0-q1`` (broadcast; 0 where they cross)."""
    d1 = _cross(q1 - q0, p0 - q0)
    d2 = _cross(q1 - q0, p1 - q0)
    d3 = _cross(p1 - p0, q0 - p0)
    d4 = _cross(p1 - p0, q1 - p0)
    crossing = (d1 * d2 < 0) & (d3 * d4 < 0)
    d = np.minimum(
        np.minimum(point_segment_distance(p0, q0, q1), point_segment_distance(p1, q0, q1)),
        np.minimum(point_segment_distance(q0, p0, p1), point_segment_distance(q1, p0, p1)),
    )
    return np.where(crossing, 0.0, d)


def _capsule_entry(ax: float, ay: float, bx: float, by: float, seg: tuple, r: float) -> float | None:
    """First ``t`` in ``[0, 1]`` at which ``a + t (b - a)`` comes closer than ``r`` to segment ``seg``.

    ``seg`` is a :func:`prepare_segments` tuple ``(x0, y0, x1, y1, ux, uy, length, ...)``. The region closer
    than ``r`` to the segment is a capsule: a rectangle along it plus two end disks; the entry time
    is the earliest entry into any of the three (exact, no sampling).
    """
    x0, y0, _x1, _y1, ux, uy, ln = seg[:7]
    # chord in the segment's frame: s along the segment, q across it
    sa = (ax - x0) * ux + (ay - y0) * uy
    qa = -(ax - x0) * uy + (ay - y0) * ux
    dx, dy = bx - ax, by - ay
    ds = dx * ux + dy * uy
    dq = -dx * uy + dy * ux
    best = None
    # rectangle 0 <= s <= ln, |q| < r
    lo, hi = 0.0, 1.0
    ok = True
    if ds == 0.0:
        ok = 0.0 <= sa <= ln
    else:
        t0, t1 = (0.0 - sa) / ds, (ln - sa) / ds
        if t0 > t1:
            t0, t1 = t1, t0
        lo, hi = max(lo, t0), min(hi, t1)
    if ok:
        if dq == 0.0:
            ok = abs(qa) < r
        else:
            t0, t1 = (-r - qa) / dq, (r - qa) / dq
            if t0 > t1:
                t0, t1 = t1, t0
            lo, hi = max(lo, t0), min(hi, t1)
        if ok and lo < hi:
            best = lo
    # end disks
    a2 = ds * ds + dq * dq
    for cs in (0.0, ln):
        es, eq = sa - cs, qa
        c = es * es + eq * eq - r * r
        if c < 0.0:
            return 0.0
        if a2 == 0.0:
            continue
        b = es * ds + eq * dq
        disc = b * b - a2 * c
        if b >= 0.0 or disc <= 0.0:
            continue
        t = (-b - math.sqrt(disc)) / a2
        if t <= 1.0 and (best is None or t < best):
            best = t
    return best


def prepare_segments(segments: np.ndarray) -> tuple[tuple, ...]:
    """Segments ``(m, 4)`` as tuples ``(x0, y0, x1, y1, ux, uy, length, xmin, xmax, ymin, ymax)``."""
    out = []
    for x0, y0, x1, y1 in np.asarray(segments, dtype=np.float64).reshape(-1, 4).tolist():
        ln = math.hypot(x1 - x0, y1 - y0)
        if ln == 0.0:
            ux, uy = 1.0, 0.0
        else:
            ux, uy = (x1 - x0) / ln, (y1 - y0) / ln
        out.append((x0, y0, x1, y1, ux, uy, ln, min(x0, x1), max(x0, x1), min(y0, y1), max(y0, y1)))
    return tuple(out)


def first_collision_prepared(
    xs: Sequence[float], ys: Sequence[float], segments: tuple[tuple, ...], radius: float
) -> tuple[int, float] | None:
    """:func:`first_collision` on points given as coordinate lists and :func:`prepare_segments` output."""
    if not segments or len(xs) < 2:
        return None
    r = radius
    bx0, bx1 = min(xs) - r, max(xs) + r
    by0, by1 = min(ys) - r, max(ys) + r
    cand = [g for g in segments if g[8] > bx0 and g[7] < bx1 and g[10] > by0 and g[9] < by1]
    if not cand:
        return None
    for i in range(len(xs) - 1):
        ax, ay, bx, by = xs[i], ys[i], xs[i + 1], ys[i + 1]
        cx0, cx1 = (ax, bx) if ax <= bx else (bx, ax)
        cy0, cy1 = (ay, by) if ay <= by else (by, ay)
        best = None
        for g in cand:
            if g[8] <= cx0 - r or g[7] >= cx1 + r or g[10] <= cy0 - r or g[9] >= cy1 + r:
                continue
            t = _capsule_entry(ax, ay, bx, by, g, r)
            if t is not None and (best is None or t < best):
                best = t
        if best is not None:
            return (i, max(0.0, best - 1e-9))
    return None


def first_collision(points: np.ndarray, segments: np.ndarray, radius: float) -> tuple[int, float] | None:
    """First contact of a circle of ``radius`` moving along the polyline ``points`` with ``segments``.

    Args:
        points: ``(n+1, 2)`` positions (extra columns ignored); chord ``i`` goes from ``points[i]``
            to ``points[i+1]``.
        segments: ``(m, 4)`` walls as ``x0, y0, x1, y1``.
        radius: circle radius; contact means a distance strictly below it.

    Returns:
        ``(i, t)``: the first chord ``i`` on which the circle touches a wall and the fraction ``t``
        in ``[0, 1]`` along it where contact begins (the move up to ``t`` is contact-free); None
        without contact. Exact: the swept circle is intersected analytically with each wall.
    """
    pts = np.asarray(points, dtype=np.float64)
    return first_collision_prepared(pts[:, 0].tolist(), pts[:, 1].tolist(), prepare_segments(segments), radius)


def wall_segments(layout: Layout) -> np.ndarray:
    """All wall faces of ``layout`` merged into maximal straight runs, as an ``(m, 4)`` float array."""
    runs: list[tuple[float, float, float, float]] = []
    faces = set(layout.wall_faces)
    seen: set[tuple[int, int, int]] = set()
    for f in sorted(faces):
        if f in seen:
            continue
        r, c, d = f
        # Runs extend along the face: horizontal faces (N/S) along columns, vertical (E/W) along rows.
        dr, dc = (0, 1) if d in (0, 2) else (1, 0)
        # start of run: walk back
        rr, cc = r, c
        while (rr - dr, cc - dc, d) in faces:
            rr, cc = rr - dr, cc - dc
        x0, y0, x1, y1 = layout.face_segment((rr, cc), d)
        while (rr, cc, d) in faces:
            seen.add((rr, cc, d))
            ex = layout.face_segment((rr, cc), d)
            x1, y1 = max(x1, ex[2]), max(y1, ex[3])
            x0, y0 = min(x0, ex[0]), min(y0, ex[1])
            rr, cc = rr + dr, cc + dc
        runs.append((x0, y0, x1, y1))
    return np.asarray(runs, dtype=np.float64).reshape(-1, 4)


class WallIndex:
    """Wall segments of a layout with a per-cell lookup of the walls near each cell.

    ``near(cell)`` returns the segments within one cell of ``cell`` (its 3x3 neighbourhood), enough
    for any move shorter than ``layout.cell_size - radius`` that starts in ``cell``.
    """

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self.segments = wall_segments(layout)
        s = layout.cell_size
        h = layout.height
        seg = self.segments
        xmin = np.minimum(seg[:, 0], seg[:, 2])
        xmax = np.maximum(seg[:, 0], seg[:, 2])
        ymin = np.minimum(seg[:, 1], seg[:, 3])
        ymax = np.maximum(seg[:, 1], seg[:, 3])
        self.prepared = prepare_segments(seg)
        cells = np.array(layout.open_cells, dtype=np.float64).reshape(-1, 2)
        bx0 = ((cells[:, 1] - 1) * s)[:, None]
        bx1 = ((cells[:, 1] + 2) * s)[:, None]
        by0 = ((h - 2 - cells[:, 0]) * s)[:, None]
        by1 = ((h + 1 - cells[:, 0]) * s)[:, None]
        sel = (xmax[None] >= bx0) & (xmin[None] <= bx1) & (ymax[None] >= by0) & (ymin[None] <= by1)
        prep = self.prepared
        self._near: dict[Cell, tuple[tuple, ...]] = {
            cell: tuple(prep[k] for k in np.flatnonzero(row)) for cell, row in zip(layout.open_cells, sel, strict=True)
        }

    def near(self, cell: Cell) -> tuple[tuple, ...]:
        """Prepared segments in the 3x3 neighbourhood of ``cell`` (all of them for a cell off the floor)."""
        got = self._near.get(cell)
        return self.prepared if got is None else got
