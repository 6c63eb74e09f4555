"""Procedural corridor layouts from a seed.

Layouts are drawn on a coarse "macro" grid: macro cell ``(i, j)`` is grid cell ``(2i+1, 2j+1)`` and
two consecutive macro cells of a corridor are joined by opening the grid cell between them, so
corridors are one cell wide and neighbouring corridors are always separated by a full wall cell.
Corridors are made of straight runs joined by 90-degree left or right turns.

:func:`generate_layout` builds one layout per ``(seed, kind, size)``, deterministically:

- ``"plain"``: one long twisting corridor; both ends are ``S`` (start at either end, reach the other).
- ``"color"``: a twisting corridor from ``S`` to ``E`` with loops: at each loop a T-junction splits
  into two branches that join again, so the colour task can choose the correct side per episode.
- ``"instruction"``: a twisting corridor from ``S`` to a four-way junction whose left, centre and
  right branches end in goal regions 0, 1 and 2.
- ``"arrows"``: a twisting corridor to a T-junction; each side leads to a second T-junction where one
  side ends in a goal cell (ids 0 and 1) and the other is a dead end.
"""

from __future__ import annotations

import numpy as np

from ssoc.envs.corridor.layout import CELL_SIZE, DC, DR, Layout, LayoutError, left_of, right_of

__all__ = ["KINDS", "generate_layout"]

KINDS = ("plain", "color", "instruction", "arrows")

MCell = tuple[int, int]


class _Fail(Exception):
    """One generation attempt failed; try again."""


class _Canvas:
    def __init__(self, mh: int, mw: int) -> None:
        self.mh, self.mw = mh, mw
        self.grid = [["#"] * (2 * mw + 1) for _ in range(2 * mh + 1)]
        self.used: set[MCell] = set()

    def inside(self, m: MCell) -> bool:
        return 0 <= m[0] < self.mh and 0 <= m[1] < self.mw

    def free(self, m: MCell) -> bool:
        return self.inside(m) and m not in self.used

    def put(self, m: MCell, ch: str = ".") -> None:
        self.used.add(m)
        self.grid[2 * m[0] + 1][2 * m[1] + 1] = ch

    def join(self, a: MCell, b: MCell, ch: str = ".") -> None:
        self.grid[a[0] + b[0] + 1][a[1] + b[1] + 1] = ch

    def mark(self, m: MCell, ch: str) -> None:
        self.grid[2 * m[0] + 1][2 * m[1] + 1] = ch

    def mark_join(self, a: MCell, b: MCell, ch: str) -> None:
        self.join(a, b, ch)

    def text(self) -> tuple[str, ...]:
        """The grid with all-wall margins trimmed to a one-cell border."""
        rows = ["".join(r) for r in self.grid]
        used_r = [i for i, r in enumerate(rows) if r.strip("#")]
        used_c = [j for j in range(len(rows[0])) if any(r[j] != "#" for r in rows)]
        r0, r1 = used_r[0] - 1, used_r[-1] + 1
        c0, c1 = used_c[0] - 1, used_c[-1] + 1
        return tuple(r[c0 : c1 + 1] for r in rows[r0 : r1 + 1])


def _move(m: MCell, d: int, n: int = 1) -> MCell:
    return (m[0] + DR[d] * n, m[1] + DC[d] * n)


def _run(cv: _Canvas, pos: MCell, d: int, n: int) -> MCell:
    """Draw a straight run of ``n`` macro cells from ``pos`` (exclusive) in direction ``d``."""
    for _ in range(n):
        nxt = _move(pos, d)
        cv.put(nxt)
        cv.join(pos, nxt)
        pos = nxt
    return pos


def _run_ok(cv: _Canvas, pos: MCell, d: int, n: int, margin: int = 0) -> bool:
    """Whether a run (plus ``margin`` free cells beyond it) fits."""
    return all(cv.free(_move(pos, d, k)) for k in range(1, n + 1 + margin))


def _walk(
    rng: np.random.Generator,
    cv: _Canvas,
    pos: MCell,
    d: int,
    n_cells: int,
    run: tuple[int, int],
    first_straight: int = 0,
) -> tuple[MCell, int]:
    """A self-avoiding twisting walk of about ``n_cells`` macro cells; returns the end and heading.

    The walk starts with a straight run of ``first_straight`` cells (if > 0) in direction ``d``, then
    alternates random left/right turns with straight runs of ``run`` lengths, ending after a turn-free
    run. Raises _Fail when stuck.
    """
    done = 0
    if first_straight:
        if not _run_ok(cv, pos, d, first_straight):
            raise _Fail
        pos = _run(cv, pos, d, first_straight)
        done += first_straight
    while done < n_cells:
        options = []
        for turn in (left_of, right_of):
            nd = turn(d)
            for n in range(run[0], run[1] + 1):
                if _run_ok(cv, pos, nd, n):
                    options.append((nd, n))
        if not options:
            raise _Fail
        nd, n = options[int(rng.integers(len(options)))]
        n = min(n, max(run[0], n_cells - done))
        pos = _run(cv, pos, nd, n)
        d = nd
        done += n
    return pos, d


def _loop_ok(cv: _Canvas, j: MCell, d: int, a: int, b: int) -> bool:
    for lat in range(-a, a + 1):
        for fwd in range(0, b + 1):
            if (lat, fwd) == (0, 0):
                continue
            m = _move(_move(j, left_of(d), lat), d, fwd) if lat >= 0 else _move(_move(j, right_of(d), -lat), d, fwd)
            if not cv.free(m):
                return False
    return cv.free(_move(j, d, b + 1))


def _loop(cv: _Canvas, j: MCell, d: int, a: int, b: int) -> MCell:
    """Draw a rectangular loop: from T-junction ``j`` both sides go out ``a``, ahead ``b``, and back in."""
    for side in (left_of(d), right_of(d)):
        p = _run(cv, j, side, a)
        p = _run(cv, p, d, b)
        back = (side + 2) % 4
        for _ in range(a - 1):
            p = _run(cv, p, back, 1)
        m = _move(p, back)
        if m not in cv.used:
            cv.put(m)
        cv.join(p, m)
    # the enclosed interior can never be reached: mark it used so later runs avoid it.
    for lat in range(-a + 1, a):
        for fwd in range(1, b):
            side, k = (left_of(d), lat) if lat >= 0 else (right_of(d), -lat)
            cv.used.add(_move(_move(j, side, k), d, fwd))
    return _move(j, d, b)


def _size(kind: str, size: tuple[int, int] | None) -> tuple[int, int]:
    if size is None:
        return {"plain": (8, 12), "color": (9, 12), "instruction": (7, 9), "arrows": (8, 10)}[kind]
    if len(size) != 2 or min(size) < 4:
        raise LayoutError(f"size must be (macro_rows, macro_cols) with both >= 4, got {size!r}")
    return (int(size[0]), int(size[1]))


def generate_layout(
    seed: int,
    kind: str = "plain",
    size: tuple[int, int] | None = None,
    length: int | None = None,
    cell_size: float = CELL_SIZE,
    max_attempts: int = 20_000,
) -> Layout:
    """Generate a layout deterministically from ``seed``.

    Args:
        seed: any non-negative integer; the same arguments always give the same layout.
        kind: ``"plain"``, ``"color"``, ``"instruction"`` or ``"arrows"`` (see the module docstring).
        size: macro grid size ``(rows, cols)``; the grid is ``(2*rows+1, 2*cols+1)`` cells.
        length: approximate length of the main corridor in macro cells (two grid cells each).
        cell_size: corridor width in metres.
        max_attempts: random walks that get stuck are retried up to this many times (the arrows walk gets stuck
            in ~99 % of tries; 500 left about one seed in a thousand without a layout).
    """
    if kind not in KINDS:
        raise LayoutError(f"unknown layout kind {kind!r}; expected one of {KINDS}")
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise LayoutError(f"seed must be a non-negative integer, got {seed!r}")
    mh, mw = _size(kind, size)
    rng = np.random.default_rng([int(seed), KINDS.index(kind), mh, mw])
    builder = {"plain": _plain, "color": _color, "instruction": _instruction, "arrows": _arrows}[kind]
    for _ in range(max_attempts):
        cv = _Canvas(mh, mw)
        try:
            builder(rng, cv, length)
        except _Fail:
            continue
        return Layout(cv.text(), name=f"random-{kind}-{seed}", cell_size=cell_size)
    raise LayoutError(f"could not generate a {kind!r} layout of size {size} in {max_attempts} attempts")


def _corner_start(rng: np.random.Generator, cv: _Canvas) -> tuple[MCell, int]:
    corners = [((0, 0), (1, 2)), ((0, cv.mw - 1), (3, 2)), ((cv.mh - 1, 0), (1, 0)), ((cv.mh - 1, cv.mw - 1), (3, 0))]
    m, dirs = corners[int(rng.integers(4))]
    return m, dirs[int(rng.integers(2))]


def _plain(rng: np.random.Generator, cv: _Canvas, length: int | None) -> None:
    n = length or int(0.45 * cv.mh * cv.mw)
    start, d = _corner_start(rng, cv)
    cv.put(start, "S")
    end, _ = _walk(rng, cv, start, d, n, run=(2, 5), first_straight=int(rng.integers(2, 5)))
    cv.mark(end, "S")


def _color(rng: np.random.Generator, cv: _Canvas, length: int | None) -> None:
    n = length or int(0.4 * cv.mh * cv.mw)
    start, d = _corner_start(rng, cv)
    cv.put(start, "S")
    pos = _run(cv, start, d, 2) if _run_ok(cv, start, d, 2) else None
    if pos is None:
        raise _Fail
    done, loops = 2, 0
    while done < n:
        a, b = int(rng.integers(1, 3)), int(rng.integers(1, 3))
        if loops < 1 + done // 8 and _loop_ok(cv, pos, d, a, b):
            pos = _loop(cv, pos, d, a, b)
            pos = _run(cv, pos, d, 1)
            loops += 1
            done += 2 * a + b + 1
            continue
        pos, d = _walk(rng, cv, pos, d, 3, run=(2, 4))
        done += 3
    if loops < 2:
        raise _Fail
    cv.mark(pos, "E")


def _instruction(rng: np.random.Generator, cv: _Canvas, length: int | None) -> None:
    n = length or int(0.25 * cv.mh * cv.mw)
    start = (cv.mh - 1, int(rng.integers(cv.mw // 3, cv.mw - cv.mw // 3)))
    cv.put(start, "S")
    j, d = _walk(rng, cv, start, 0, n, run=(2, 3), first_straight=2)
    branches = [left_of(d), d, right_of(d)]
    ends = []
    for bd in branches:
        if not _run_ok(cv, j, bd, 2, margin=1):
            raise _Fail
        p = _run(cv, j, bd, 2)
        ends.append((p, bd))
    for gid, (p, bd) in enumerate(ends):
        turn = (left_of, right_of)[int(rng.integers(2))](bd)
        if rng.random() < 0.6 and _run_ok(cv, p, turn, 2, margin=1):
            p = _run(cv, p, turn, 2)
            bd = turn
        prev = _move(p, (bd + 2) % 4)
        cv.mark(p, str(gid))
        cv.mark_join(prev, p, str(gid))


def _arrows(rng: np.random.Generator, cv: _Canvas, length: int | None) -> None:
    n = length or int(0.2 * cv.mh * cv.mw)
    start = (cv.mh - 1, int(rng.integers(cv.mw // 3, cv.mw - cv.mw // 3)))
    cv.put(start, "S")
    j, d = _walk(rng, cv, start, 0, n, run=(2, 3), first_straight=2)
    goal_ids = [0, 1] if rng.random() < 0.5 else [1, 0]
    for side, gid in zip((left_of(d), right_of(d)), goal_ids, strict=True):
        if not _run_ok(cv, j, side, 2):
            raise _Fail
        p = _run(cv, j, side, 2)
        p, bd = _walk(rng, cv, p, side, 2, run=(2, 3))
        sides = [left_of(bd), right_of(bd)]
        if rng.random() < 0.5:
            sides.reverse()
        for k, sd in enumerate(sides):
            L = 2 if k == 0 else int(rng.integers(1, 3))
            if not _run_ok(cv, p, sd, L):
                raise _Fail
            q = _run(cv, p, sd, L)
            if k == 0:
                cv.mark(q, str(gid))
