"""Exact 2D collision geometry: the vehicle is a circle, walls are line segments.

A move is a polyline of sub-step chords; the vehicle collides on a chord if the swept circle (a
capsule around the chord) comes closer than ``radius`` to any wall segment. The test is exact for
the chords (no sampling), so thin walls cannot be tunnelled through at any speed.

Range finders (the ``observation="rays"`` corridor envs): the exact distance along each ray of a
fan (:class:`RayFan`) to the first segment it meets, vectorised over rays and segments
(:class:`BoundRays`), against per-cell candidate walls (:class:`RayIndex`); :func:`cast_rays` is
the one-off form.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ssoc.envs.corridor.layout import Cell, Layout

__all__ = [
    "BoundRays",
    "RayFan",
    "RayIndex",
    "RaySegments",
    "WallIndex",
    "cast_rays",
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


# ---------------------------------------------------------------------------------------------- range finders


class RaySegments:
    """Segments ``(m, 4)`` (``x0, y0, x1, y1``, any orientation) prepared for ray casting.

    Each segment is kept as its line ``n . p = c`` (``n`` the unit normal), its unit direction ``u``
    and the interval ``|u . p - mid| <= half`` it covers along that line.

    Attributes:
        segments: the ``(m, 4)`` float64 array.
        horizontal: ``(m,)`` bool, True where the segment is parallel to the x axis (``y0 == y1``).
    """

    __slots__ = ("c", "half", "horizontal", "m", "mid", "n", "segments", "u")

    def __init__(self, segments: np.ndarray) -> None:
        seg = np.ascontiguousarray(np.asarray(segments, dtype=np.float64).reshape(-1, 4))
        p0, p1 = seg[:, :2], seg[:, 2:]
        length = np.hypot(p1[:, 0] - p0[:, 0], p1[:, 1] - p0[:, 1])
        safe = np.where(length > 0, length, 1.0)
        u = np.where((length > 0)[:, None], (p1 - p0) / safe[:, None], np.array([1.0, 0.0]))
        self.segments = seg
        self.m = len(seg)
        self.horizontal = seg[:, 1] == seg[:, 3]
        self.u = u
        self.n = np.stack([-u[:, 1], u[:, 0]], axis=1)
        self.c = (self.n * p0).sum(axis=1)
        self.mid = (u * (p0 + p1) / 2).sum(axis=1)
        self.half = length / 2

    def __len__(self) -> int:
        return self.m


# Tolerance (metres) at the segment end points, so that a ray through the shared corner of two wall runs
# cannot slip between them by rounding.
_END_EPS = 1e-9


class RayFan:
    """A fixed fan of rays of length ``max_range``, as angles relative to a heading.

    Args:
        offsets: ``(n,)`` ray angles in radians relative to the heading (counter-clockwise positive).
        max_range: the rays' length; longer distances are reported as ``max_range``.
    """

    def __init__(self, offsets: Sequence[float] | np.ndarray, max_range: float) -> None:
        off = np.asarray(offsets, dtype=np.float64).reshape(-1)
        if len(off) == 0:
            raise ValueError("a ray fan needs at least one ray")
        if not (math.isfinite(max_range) and max_range > 0):
            raise ValueError(f"max_range must be a positive number, got {max_range!r}")
        self.offsets = off
        self.n = len(off)
        self.max_range = float(max_range)
        self._bx = np.cos(off)
        self._by = np.sin(off)

    def directions(self, heading: float) -> np.ndarray:
        """``(n, 2)`` unit direction vectors of the rays for ``heading`` (radians)."""
        co, si = math.cos(heading), math.sin(heading)
        return np.stack([self._bx * co - self._by * si, self._bx * si + self._by * co], axis=1)

    def bind(self, segments: RaySegments) -> BoundRays:
        """This fan against fixed ``segments``: the precomputed form that :meth:`BoundRays.cast` uses."""
        return BoundRays(self, segments)

    def cast(self, x: float, y: float, heading: float, segments: RaySegments) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`BoundRays.cast` without keeping the precomputation (convenient, slower)."""
        return self.bind(segments).cast(x, y, heading)


class BoundRays:
    """A :class:`RayFan` bound to a fixed set of segments (see :meth:`cast`).

    Every quantity a cast needs (per ray and segment: the normal and the direction components of the
    ray; per segment: the origin's signed distance to the line and its position along it) is linear
    in ``(cos h, sin h, x, y, 1)``, so one vector-matrix product with a precomputed ``(5, 4 n m)``
    matrix gives them all, into a buffer with fixed contiguous ``(n, m)`` views.
    """

    def __init__(self, fan: RayFan, segments: RaySegments) -> None:
        self.fan = fan
        self.segments = segments
        n, m = fan.n, segments.m
        self.n, self.m = n, m
        bx, by = fan._bx[:, None], fan._by[:, None]
        nx, ny = segments.n[:, 0], segments.n[:, 1]
        ux, uy = segments.u[:, 0], segments.u[:, 1]
        nm = n * m
        # blocks of n * m columns (ray-major): -n . d_i, u . d_i, n . o - c, mid - u . o (the last two repeated
        # for every ray, so that no step of the cast broadcasts)
        pp = np.zeros((5, 4, n, m))
        pp[0, 0] = -(nx * bx + ny * by)  # ray i's direction d_i = (bx co - by si, bx si + by co)
        pp[1, 0] = nx * by - ny * bx
        pp[0, 1] = ux * bx + uy * by
        pp[1, 1] = uy * bx - ux * by
        pp[2, 2], pp[3, 2], pp[4, 2] = nx, ny, -segments.c
        pp[2, 3], pp[3, 3], pp[4, 3] = -ux, -uy, segments.mid
        self._pp = pp.reshape(5, 4 * nm)
        self._buf = np.empty(4 * nm)
        self._den, self._ud, self._v0, self._v1 = (self._buf[k * nm : (k + 1) * nm].reshape(n, m) for k in range(4))
        self._half = np.ascontiguousarray(np.broadcast_to(segments.half + _END_EPS, (n, m)))
        self._rows = np.arange(n)
        self._inf = np.full(n, fan.max_range)
        self._none = np.full(n, -1, np.int64)

    def cast(self, x: float, y: float, heading: float) -> tuple[np.ndarray, np.ndarray]:
        """Distance from ``(x, y)`` along each ray of the fan (turned by ``heading``) to the first segment it meets.

        Exact ray-segment intersection, vectorised over all ``(ray, segment)`` pairs (numpy, no Python
        loop): ray ``o + t d`` meets a segment where ``n . (o + t d) = c`` with ``t >= 0`` and the point
        inside the segment (end points included, to 1e-9 m); a ray parallel to a segment never meets it.

        Returns:
            ``(dist, index)``: ``(n,)`` float64 distances in ``[0, max_range]`` and ``(n,)`` int64 row
            indices into the segments of the segment hit first, ``-1`` where none is closer than
            ``max_range`` (those rays get ``dist == max_range``). Fresh arrays.
        """
        return self._cast(x, y, heading, False)  # type: ignore[return-value]

    def cast_with_position(self, x: float, y: float, heading: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`cast` plus, per ray, where the hit lies on its segment: the distance from the segment's
        first end point ``(x0, y0)`` (0 for rays that hit nothing)."""
        return self._cast(x, y, heading, True)  # type: ignore[return-value]

    def _cast(self, x: float, y: float, heading: float, position: bool) -> tuple[np.ndarray, ...]:
        n = self.n
        if self.m == 0:
            out = (self._inf.copy(), self._none.copy())
            return (*out, np.zeros(n)) if position else out
        np.dot(np.array((math.cos(heading), math.sin(heading), x, y, 1.0)), self._pp, out=self._buf)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = self._v0 / self._den  # (n . o - c) / (-n . d) = (c - n . o) / (n . d)
            # position of the hit along the segment from its middle: u . (o + t d) - mid = t (u . d) - (mid - u . o)
            along = t * self._ud - self._v1
        # inside the segment, ahead of the origin; NaN (0/0, a ray along the segment's line) fails both tests
        ok = (np.abs(along) <= self._half) & (t >= 0.0)
        t = np.where(ok, t, np.inf)
        idx = t.argmin(axis=1)
        best = t[self._rows, idx]
        far = best >= self.fan.max_range
        pos = along[self._rows, idx] + self.segments.half[idx] if position else None
        if far.any():
            best[far] = self.fan.max_range
            idx[far] = -1
            if pos is not None:
                pos[far] = 0.0
        return (best, idx) if pos is None else (best, idx, pos)


def cast_rays(
    x: float, y: float, angles: Sequence[float] | np.ndarray, segments: np.ndarray, max_range: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distances from ``(x, y)`` along rays at absolute ``angles`` (radians) to ``(m, 4)`` ``segments``.

    See :meth:`BoundRays.cast` for the result; this one-off form prepares everything on each call.
    """
    return RayFan(angles, max_range).cast(x, y, 0.0, RaySegments(segments))


class RayIndex:
    """A :class:`RayFan` bound, per cell, to the wall segments its rays can hit from that cell.

    ``near(cell)`` keeps the walls that a ray of at most ``fan.max_range`` from a point of ``cell``
    can hit first: those within ``max_range`` of the cell (Euclidean distance between the cell's
    square and the segment) whose floor side faces the cell (a ray that starts on the floor meets a
    wall face from its floor side first). Extra segments (gates: two-sided) are added to every cell.

    Args:
        layout: the maze.
        walls: ``(m, 4)`` wall segments as :func:`wall_segments` returns them (each a straight run of
            wall faces on the same side of their cells).
        fan: the rays.
        extra: ``(k, 4)`` segments added to every cell's set, never culled (the episode's gates).
    """

    def __init__(self, layout: Layout, walls: np.ndarray, fan: RayFan, extra: np.ndarray | None = None) -> None:
        self.layout = layout
        self.fan = fan
        self.walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
        self.extra = np.zeros((0, 4)) if extra is None else np.asarray(extra, dtype=np.float64).reshape(-1, 4)
        self._floor_side = self._floor_sides()
        self._walls_near: dict[Cell, np.ndarray] = {}  # shared with with_extra() copies
        self._cache: dict[Cell, BoundRays] = {}
        self._faces: dict[Cell, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def with_extra(self, extra: np.ndarray) -> RayIndex:
        """The same walls and fan with other extra segments (shares the per-cell wall culling)."""
        new = RayIndex.__new__(RayIndex)
        new.layout, new.fan, new.walls = self.layout, self.fan, self.walls
        new.extra = np.asarray(extra, dtype=np.float64).reshape(-1, 4)
        new._floor_side, new._walls_near = self._floor_side, self._walls_near
        new._cache, new._faces = {}, {}
        return new

    def _floor_sides(self) -> np.ndarray:
        """``(m, 2)``: unit normal from each wall towards its floor side (zero where both or neither side is floor)."""
        lay = self.layout
        s = lay.cell_size
        out = np.zeros((len(self.walls), 2))
        for i, (x0, y0, x1, y1) in enumerate(self.walls.tolist()):
            ln = math.hypot(x1 - x0, y1 - y0)
            if ln == 0.0:
                continue
            ux, uy = (x1 - x0) / ln, (y1 - y0) / ln
            h = min(s, ln) / 2
            px, py = x0 + ux * h, y0 + uy * h  # middle of the run's first face
            nx, ny = -uy, ux
            a = lay.is_open(lay.cell_at(px + nx * s / 2, py + ny * s / 2))
            b = lay.is_open(lay.cell_at(px - nx * s / 2, py - ny * s / 2))
            if a != b:
                out[i] = (nx, ny) if a else (-nx, -ny)
        return out

    def near(self, cell: Cell) -> BoundRays:
        """The fan bound to the candidate segments for rays from ``cell`` (every segment for a cell off the floor)."""
        got = self._cache.get(cell)
        if got is None:
            got = self._cache[cell] = self.fan.bind(RaySegments(self.candidates(cell)))
        return got

    @property
    def no_face(self) -> int:
        """The face key of "no wall face": ``layout.height * layout.width * 4``."""
        return self.layout.height * self.layout.width * 4

    def face_keys(self, cell: Cell) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Which wall face a ray from ``cell`` hits, as a lookup table over :meth:`near`'s segments.

        Returns ``(first, last, keys)``: the face hit at position ``pos`` (from the segment's first end
        point, :meth:`BoundRays.cast_with_position`) of candidate segment ``j`` has the key
        ``keys[min(first[j] + max(0, floor(pos / cell_size)), last[j])]``, where a face ``(row, col, d)``
        has the key ``(row * width + col) * 4 + d`` and extra segments (gates) have :attr:`no_face`.
        ``first`` and ``last`` have one more entry, at index ``-1``, for rays that hit nothing.
        """
        got = self._faces.get(cell)
        if got is None:
            got = self._faces[cell] = self._face_table(cell)
        return got

    def _face_table(self, cell: Cell) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        lay = self.layout
        s = lay.cell_size
        segs = self.near(cell).segments.segments
        n_walls = len(segs) - len(self.extra)
        sides = {tuple(k): v for k, v in zip(self.walls.tolist(), self._floor_side.tolist(), strict=True)}
        first, last, keys = [], [], []
        for j, (x0, y0, x1, y1) in enumerate(segs.tolist()):
            first.append(len(keys))
            fs = sides.get((x0, y0, x1, y1)) if j < n_walls else None
            ln = math.hypot(x1 - x0, y1 - y0)
            if fs is None or fs == [0.0, 0.0] or ln == 0.0:
                keys.append(self.no_face)
            else:
                ux, uy = (x1 - x0) / ln, (y1 - y0) / ln
                d = {(0.0, -1.0): 0, (-1.0, 0.0): 1, (0.0, 1.0): 2, (1.0, 0.0): 3}[(fs[0], fs[1])]
                for k in range(max(1, round(ln / s))):
                    px = x0 + ux * (k + 0.5) * s + fs[0] * s / 2
                    py = y0 + uy * (k + 0.5) * s + fs[1] * s / 2
                    r, c = lay.cell_at(px, py)
                    keys.append((r * lay.width + c) * 4 + d)
            last.append(len(keys) - 1)
        first.append(len(keys))  # index -1: no hit
        last.append(len(keys))
        keys.append(self.no_face)
        return np.array(first, np.int64), np.array(last, np.int64), np.array(keys, np.int64)

    def candidates(self, cell: Cell) -> np.ndarray:
        """``(k, 4)``: the segments rays from ``cell`` may hit first (the culled walls, then every extra segment)."""
        walls = self._walls_near.get(cell)
        if walls is None:
            walls = self._walls_near[cell] = self._cull(cell)
        return np.concatenate([walls, self.extra])

    def _cull(self, cell: Cell) -> np.ndarray:
        lay = self.layout
        w, fs = self.walls, self._floor_side
        if not lay.is_open(cell):
            return w
        s = lay.cell_size
        r, c = cell
        bx0, bx1 = c * s, (c + 1) * s
        by0, by1 = (lay.height - 1 - r) * s, (lay.height - r) * s
        xmin, xmax = np.minimum(w[:, 0], w[:, 2]), np.maximum(w[:, 0], w[:, 2])
        ymin, ymax = np.minimum(w[:, 1], w[:, 3]), np.maximum(w[:, 1], w[:, 3])
        gx = np.maximum(0.0, np.maximum(xmin - bx1, bx0 - xmax))
        gy = np.maximum(0.0, np.maximum(ymin - by1, by0 - ymax))
        close = gx * gx + gy * gy <= self.fan.max_range**2
        # floor side towards the cell: some corner of the cell's square strictly on that side
        corners = np.array([[bx0, by0], [bx1, by0], [bx0, by1], [bx1, by1]])
        side = (corners[None, :, 0] - w[:, None, 0]) * fs[:, None, 0]
        side += (corners[None, :, 1] - w[:, None, 1]) * fs[:, None, 1]
        facing = (side > 0).any(axis=1) | ~fs.any(axis=1)
        return w[close & facing]
