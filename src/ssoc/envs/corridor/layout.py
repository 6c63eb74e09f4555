"""Corridor mazes as data: a small text grid format, loading, and grid queries.

A layout is a rectangular grid of cells, each ``cell_size`` metres square. Every cell is either wall
or floor; corridors are one cell wide. Characters:

====  =====================================================================================
``#``  wall (a space is also wall; everything outside the grid is wall)
``.``  floor
``S``  floor, start candidate. The vehicle starts at the centre of one ``S`` cell, facing its only
       open neighbour (an ``S`` cell must have exactly one open neighbour).
``E``  floor, end region of the plain and colour tasks. Without any ``E`` the end region of an
       episode is every ``S`` cell except the one the episode started from ("the other end").
``0``-``9``  floor, goal region with that id (instruction and arrow tasks). The cells sharing a
       digit form one region; ids must be contiguous from 0.
====  =====================================================================================

Lines starting with ``;`` are comments; leading/trailing blank lines are ignored. All grid rows
must have the same length.

World coordinates: x grows with the column, y grows towards the top row (north), so the text reads
like a map. Cell ``(row, col)`` covers ``x in [col*s, (col+1)*s]`` and
``y in [(H-1-row)*s, (H-row)*s]``. Headings are radians counter-clockwise from +x.
"""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = [
    "CELL_SIZE",
    "DIRECTIONS",
    "Cell",
    "Layout",
    "LayoutError",
    "available_layouts",
    "load_layout",
]

CELL_SIZE = 2.0
"""Default cell size (corridor width) in metres."""

Cell = tuple[int, int]
"""A grid cell as ``(row, col)``."""

# Direction indices: 0 = north (row - 1), 1 = east (col + 1), 2 = south, 3 = west.
DIRECTIONS = ("N", "E", "S", "W")
DR = (-1, 0, 1, 0)
DC = (0, 1, 0, -1)
HEADINGS = (math.pi / 2, 0.0, -math.pi / 2, math.pi)
FLOOR_CHARS = frozenset(".SE0123456789")
WALL_CHARS = frozenset("# ")


def left_of(d: int) -> int:
    """Direction index 90 degrees counter-clockwise of ``d``."""
    return (d + 3) % 4


def right_of(d: int) -> int:
    """Direction index 90 degrees clockwise of ``d``."""
    return (d + 1) % 4


def opposite(d: int) -> int:
    """The direction index opposite ``d``."""
    return (d + 2) % 4


def step(cell: Cell, d: int) -> Cell:
    """The neighbour of ``cell`` in direction ``d``."""
    return (cell[0] + DR[d], cell[1] + DC[d])


class LayoutError(ValueError):
    """A layout text, file or name is invalid, or does not suit the requested task."""


@dataclass(frozen=True, eq=True)
class Layout:
    """An immutable corridor maze.

    Args:
        rows: the grid, one string per row (see the module docstring for the characters).
        name: a label used in messages and plots.
        cell_size: side of a cell in metres (the corridor width).
    """

    rows: tuple[str, ...]
    name: str = "layout"
    cell_size: float = CELL_SIZE

    def __post_init__(self) -> None:
        rows = tuple(self.rows)
        object.__setattr__(self, "rows", rows)
        if not rows:
            raise LayoutError(f"layout {self.name!r} is empty")
        width = len(rows[0])
        for i, row in enumerate(rows):
            if len(row) != width:
                raise LayoutError(
                    f"layout {self.name!r}: row {i} has length {len(row)}, expected {width} (rows must be equal)"
                )
            bad = set(row) - FLOOR_CHARS - WALL_CHARS
            if bad:
                raise LayoutError(f"layout {self.name!r}: row {i} has unknown characters {sorted(bad)}")
        if not (self.cell_size > 0 and math.isfinite(self.cell_size)):
            raise LayoutError(f"cell_size must be a positive number, got {self.cell_size!r}")
        if not self.starts:
            raise LayoutError(f"layout {self.name!r} has no start cell 'S'")
        for s in self.starts:
            dirs = self.open_dirs(s)
            if len(dirs) != 1:
                raise LayoutError(
                    f"layout {self.name!r}: start cell {s} must have exactly one open neighbour, has {len(dirs)}"
                )
        ids = sorted(self.goals)
        if ids != list(range(len(ids))):
            raise LayoutError(f"layout {self.name!r}: goal ids must be contiguous from 0, got {ids}")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_text(cls, text: str, name: str = "layout", cell_size: float = CELL_SIZE) -> Layout:
        """Parse the text grid format (comments with ``;``, surrounding blank lines ignored)."""
        lines = [ln.rstrip("\r\n") for ln in text.splitlines()]
        lines = [ln for ln in lines if not ln.lstrip().startswith(";")]
        while lines and not lines[0].strip():
            lines.pop(0)
        while lines and not lines[-1].strip():
            lines.pop()
        return cls(tuple(lines), name=name, cell_size=cell_size)

    @classmethod
    def from_file(cls, path: str | os.PathLike[str], cell_size: float = CELL_SIZE) -> Layout:
        """Read a layout text file."""
        p = Path(path)
        return cls.from_text(p.read_text(encoding="utf-8"), name=p.stem, cell_size=cell_size)

    def to_text(self) -> str:
        """The layout in the text grid format (round-trips through :meth:`from_text`)."""
        return "\n".join(self.rows) + "\n"

    # ------------------------------------------------------------------ grid
    @property
    def height(self) -> int:
        """Number of rows."""
        return len(self.rows)

    @property
    def width(self) -> int:
        """Number of columns."""
        return len(self.rows[0])

    @cached_property
    def chars(self) -> np.ndarray:
        """The grid as a ``(H, W)`` array of single characters."""
        return np.array([list(r) for r in self.rows], dtype="<U1")

    @cached_property
    def open(self) -> np.ndarray:
        """``(H, W)`` bool array, True on floor cells."""
        return np.isin(self.chars, list(FLOOR_CHARS))

    def is_open(self, cell: Cell) -> bool:
        """True if ``cell`` is inside the grid and floor."""
        r, c = cell
        return 0 <= r < self.height and 0 <= c < self.width and self.rows[r][c] in FLOOR_CHARS

    @cached_property
    def _dirs(self) -> dict[Cell, list[int]]:
        return {c: [d for d in range(4) if self.is_open(step(c, d))] for c in self.open_cells}

    def open_dirs(self, cell: Cell) -> list[int]:
        """Directions (0=N, 1=E, 2=S, 3=W) towards open neighbours of ``cell`` (do not modify)."""
        got = self._dirs.get(cell)
        if got is None:
            return [d for d in range(4) if self.is_open(step(cell, d))]
        return got

    def cells_of(self, ch: str) -> list[Cell]:
        """All cells holding character ``ch``, in reading order."""
        return [(r, c) for r, row in enumerate(self.rows) for c, x in enumerate(row) if x == ch]

    @cached_property
    def open_cells(self) -> list[Cell]:
        """All floor cells in reading order."""
        return [(r, c) for r, row in enumerate(self.rows) for c, x in enumerate(row) if x in FLOOR_CHARS]

    @cached_property
    def starts(self) -> list[Cell]:
        """The ``S`` cells in reading order."""
        return self.cells_of("S")

    @cached_property
    def ends(self) -> list[Cell]:
        """The ``E`` cells in reading order."""
        return self.cells_of("E")

    @cached_property
    def goals(self) -> dict[int, list[Cell]]:
        """Goal regions: id -> cells (digits in the grid)."""
        out: dict[int, list[Cell]] = {}
        for r, row in enumerate(self.rows):
            for c, x in enumerate(row):
                if x.isdigit():
                    out.setdefault(int(x), []).append((r, c))
        return dict(sorted(out.items()))

    @property
    def n_goals(self) -> int:
        """Number of goal regions (digits)."""
        return len(self.goals)

    def end_cells(self, start: Cell) -> list[Cell]:
        """End region of the plain/colour tasks for an episode starting at ``start``."""
        if self.ends:
            return list(self.ends)
        return [s for s in self.starts if s != start]

    def start_heading(self, start: Cell) -> float:
        """Heading (radians) of the vehicle at ``start``: towards the only open neighbour."""
        return HEADINGS[self.open_dirs(start)[0]]

    # ------------------------------------------------------------------ coordinates
    def cell_center(self, cell: Cell) -> tuple[float, float]:
        """World coordinates of the centre of ``cell``."""
        s = self.cell_size
        return ((cell[1] + 0.5) * s, (self.height - cell[0] - 0.5) * s)

    def cell_at(self, x: float, y: float) -> Cell:
        """The cell containing world point ``(x, y)`` (may lie outside the grid)."""
        s = self.cell_size
        return (self.height - 1 - math.floor(y / s), math.floor(x / s))

    @property
    def extent(self) -> tuple[float, float]:
        """World size ``(width, height)`` in metres."""
        return (self.width * self.cell_size, self.height * self.cell_size)

    # ------------------------------------------------------------------ faces
    def face_segment(self, cell: Cell, d: int) -> tuple[float, float, float, float]:
        """World segment ``(x0, y0, x1, y1)`` of side ``d`` of ``cell``."""
        s = self.cell_size
        x0, x1 = cell[1] * s, (cell[1] + 1) * s
        y0, y1 = (self.height - 1 - cell[0]) * s, (self.height - cell[0]) * s
        if d == 0:
            return (x0, y1, x1, y1)
        if d == 1:
            return (x1, y0, x1, y1)
        if d == 2:
            return (x0, y0, x1, y0)
        return (x0, y0, x0, y1)

    @cached_property
    def wall_faces(self) -> list[tuple[int, int, int]]:
        """Every wall face ``(row, col, d)``: side ``d`` of a floor cell whose neighbour there is wall."""
        return [(r, c, d) for (r, c) in self.open_cells for d in range(4) if not self.is_open(step((r, c), d))]

    # ------------------------------------------------------------------ graph
    def neighbours(self, cell: Cell, blocked: frozenset[tuple[Cell, Cell]] | set = frozenset()) -> Iterator[Cell]:
        """Open neighbours of ``cell``, skipping edges listed in ``blocked`` (pairs, both orders)."""
        for d in range(4):
            n = step(cell, d)
            if self.is_open(n) and (cell, n) not in blocked:
                yield n

    def shortest_path(
        self,
        start: Cell,
        targets: Iterable[Cell],
        blocked: frozenset[tuple[Cell, Cell]] | set = frozenset(),
        avoid: Iterable[Cell] = (),
    ) -> list[Cell] | None:
        """Breadth-first shortest path of cells from ``start`` to the nearest of ``targets``.

        ``blocked`` edges are impassable; ``avoid`` cells are never entered. Returns None if unreachable.
        """
        targets = set(targets)
        avoid = set(avoid)
        prev: dict[Cell, Cell | None] = {start: None}
        queue = deque([start])
        while queue:
            cur = queue.popleft()
            if cur in targets:
                path = [cur]
                while prev[path[-1]] is not None:
                    path.append(prev[path[-1]])  # type: ignore[arg-type]
                return path[::-1]
            for n in self.neighbours(cur, blocked):
                if n not in prev and n not in avoid:
                    prev[n] = cur
                    queue.append(n)
        return None


def _layout_dir() -> Path:
    return Path(str(resources.files("ssoc.envs.corridor") / "layouts"))


def available_layouts() -> list[str]:
    """Names of the layouts shipped with the package."""
    return sorted(p.stem for p in _layout_dir().glob("*.txt"))


def load_layout(spec: str | os.PathLike[str] | Layout, cell_size: float = CELL_SIZE) -> Layout:
    """Resolve ``spec`` to a :class:`Layout`.

    ``spec`` may be a Layout (returned as is), the name of a shipped layout (see
    :func:`available_layouts`), a path to a text file, or the grid text itself (a string with newlines).
    """
    if isinstance(spec, Layout):
        return spec
    if not isinstance(spec, str | os.PathLike):
        raise LayoutError(f"layout must be a name, a path, grid text or a Layout, got {type(spec).__name__}")
    s = os.fspath(spec)
    if "\n" in s:
        return Layout.from_text(s, cell_size=cell_size)
    shipped = _layout_dir() / f"{s}.txt"
    if shipped.is_file():
        return Layout.from_file(shipped, cell_size=cell_size)
    p = Path(s)
    if p.is_file():
        return Layout.from_file(p, cell_size=cell_size)
    raise LayoutError(
        f"unknown layout {s!r}: not a shipped layout ({', '.join(available_layouts())}) nor an existing file"
    )
