"""Exact 2D collision geometry: the vehicle is a circle, walls are line segments.

A move is a polyline of sub-step chords; the vehicle collides on a chord if the swept circle (a
capsule around the chord) comes closer than ``radius`` to any wall segment. The test is exact for
the chords (no sampling), so thin walls cannot be tunnelled through at any speed.
"""

from __future__ import annotations

import numpy as np

from ssoc.envs.corridor.layout import Cell, Layout

__all__ = [
    "WallIndex",
    "first_collision",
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


def first_collision(points: np.ndarray, segments: np.ndarray, radius: float) -> tuple[int, float] | None:
    """First contact of a circle of ``radius`` moving along the polyline ``points`` with ``segments``.

    Args:
        points: ``(n+1, 2)`` positions; chord ``i`` goes from ``points[i]`` to ``points[i+1]``.
        segments: ``(m, 4)`` walls as ``x0, y0, x1, y1``.
        radius: circle radius; contact means a distance strictly below it.

    Returns:
        ``(i, t)``: the first chord ``i`` that collides, and the largest fraction ``t`` in ``[0, 1)``
        such that moving along it up to ``t`` is still contact-free (bisection, to 1e-6 of the chord);
        None without contact.
    """
    if len(segments) == 0 or len(points) < 2:
        return None
    pts = points[:, :2]
    q0 = segments[None, :, 0:2]
    q1 = segments[None, :, 2:4]
    # Cheap bound first: every point of a chord is within half its length of an endpoint.
    half = 0.5 * np.sqrt(((pts[1:] - pts[:-1]) ** 2).sum(axis=1)).max()
    dp = point_segment_distance(pts[:, None, :], q0, q1)
    if dp.min() >= radius + half:
        return None
    p0 = pts[:-1, None, :]
    p1 = pts[1:, None, :]
    dist = segment_segment_distance(p0, p1, q0, q1).min(axis=1)
    hits = np.flatnonzero(dist < radius)
    if len(hits) == 0:
        return None
    i = int(hits[0])
    a, b = pts[i], pts[i + 1]
    if point_segment_distance(a[None, None, :], q0, q1).min() < radius:
        return (i, 0.0)
    lo, hi = 0.0, 1.0  # the chord prefix up to lo is free, up to hi touches
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        e = a + mid * (b - a)
        if segment_segment_distance(a[None, None, :], e[None, None, :], q0, q1).min() < radius:
            hi = mid
        else:
            lo = mid
    return (i, lo)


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
        h, w = layout.height, layout.width
        seg = self.segments
        xmin = np.minimum(seg[:, 0], seg[:, 2])
        xmax = np.maximum(seg[:, 0], seg[:, 2])
        ymin = np.minimum(seg[:, 1], seg[:, 3])
        ymax = np.maximum(seg[:, 1], seg[:, 3])
        self._near: dict[Cell, np.ndarray] = {}
        for r, c in layout.open_cells:
            bx0, bx1 = (c - 1) * s, (c + 2) * s
            by0, by1 = (h - 2 - r) * s, (h + 1 - r) * s
            sel = (xmax >= bx0) & (xmin <= bx1) & (ymax >= by0) & (ymin <= by1)
            self._near[(r, c)] = np.ascontiguousarray(seg[sel])
        self._w = w

    def near(self, cell: Cell) -> np.ndarray:
        """Segments in the 3x3 neighbourhood of ``cell`` (all segments for a cell off the floor)."""
        got = self._near.get(cell)
        return self.segments if got is None else got
