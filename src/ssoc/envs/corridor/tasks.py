"""Per-episode task setup on a layout: end/goal regions, colour cues and gates, arrows.

Everything here is pure grid logic (no rendering, no physics). An :class:`EpisodePlan` says where
the episode starts, which cells end it (and with which goal id), which edges are closed by gates,
and how special wall faces are styled.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ssoc.envs.corridor.layout import (
    Cell,
    Layout,
    LayoutError,
    left_of,
    opposite,
    right_of,
    step,
)

__all__ = ["ArrowsTask", "ColorTask", "EpisodePlan", "InstructionTask", "Junction", "PlainTask", "TASKS"]

Face = tuple[int, int, int]
Edge = tuple[Cell, Cell]


def _dir_between(a: Cell, b: Cell) -> int:
    for d in range(4):
        if step(a, d) == b:
            return d
    raise ValueError(f"cells {a} and {b} are not adjacent")


def _edge(a: Cell, b: Cell) -> Edge:
    return (a, b) if a <= b else (b, a)


@dataclass(frozen=True)
class Junction:
    """A decision of a colour episode: at ``cell``, reached travelling in direction ``heading``."""

    cell: Cell
    heading: int
    correct: int
    wrong: int
    color: str
    cue_side: int
    wrong_dead_end: tuple[Cell, ...]
    """The cells of the wrong branch still open before its gate (empty if it is a plain dead end)."""


@dataclass
class EpisodePlan:
    """What one episode looks like."""

    start: Cell
    heading: float
    target: int | None
    """Goal id that counts as success (the end region has id 0 in the plain/colour tasks)."""
    goal_of: dict[Cell, int]
    """Cells that end the episode when the vehicle's centre enters them, with their goal id."""
    gates: frozenset[Edge] = frozenset()
    """Closed edges, each as both ``(a, b)`` and ``(b, a)``."""
    face_styles: dict[Face, str] = field(default_factory=dict)
    junctions: list[Junction] = field(default_factory=list)

    def goal_cells(self, goal: int) -> list[Cell]:
        """Cells of goal region ``goal``."""
        return [c for c, g in self.goal_of.items() if g == goal]


class PlainTask:
    """Reach the end: ``E`` cells, or the other ``S`` cells without any ``E``."""

    name = "plain"
    n_goals = 0

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        for s in layout.starts:
            ends = layout.end_cells(s)
            if not ends:
                raise LayoutError(f"layout {layout.name!r}: no end region for start {s} (add 'E' or a second 'S')")
            if layout.shortest_path(s, ends) is None:
                raise LayoutError(f"layout {layout.name!r}: the end cannot be reached from start {s}")

    def special_faces(self) -> set[Face]:
        """Wall faces that may be styled by this task."""
        return set()

    def plan(self, start: Cell, rng: np.random.Generator, target: int | None = None) -> EpisodePlan:
        """Set up an episode from ``start``."""
        lay = self.layout
        return EpisodePlan(start, lay.start_heading(start), 0, {c: 0 for c in lay.end_cells(start)})


class ColorTask(PlainTask):
    """Plain task whose route junctions carry a green/red cue; wrong branches of loops are gated.

    At each T-junction of the route (wall ahead, branches left and right) two contiguous wall faces
    ahead are coloured: the face ahead of the junction and the one ahead of the first cell of the
    cue side. Green means "turn towards the cue side", red "turn away from it". Where both branches
    lead on to the end (a loop), the correct side is drawn per episode and the wrong branch is
    closed by a gate ``gate_depth`` cells in (a dead end) and flush where it rejoins (so the merge
    looks like a plain corner). Where only one branch leads on, that one is correct.
    """

    name = "color"

    def __init__(self, layout: Layout, gate_depth: int = 2) -> None:
        super().__init__(layout)
        self.gate_depth = gate_depth
        self._reach: dict[tuple[Cell, int, frozenset[Cell]], bool] = {}
        self._adv: dict[tuple[Cell, int, frozenset[Cell]], tuple[Cell, int]] = {}
        self._chains: dict[tuple[Cell, int], tuple[list[Cell], Cell | None]] = {}
        self._ends: dict[Cell, frozenset[Cell]] = {}
        rng = np.random.default_rng(0)
        for s in layout.starts:  # surface layout errors at construction
            for _ in range(4):
                self.plan(s, rng)

    def special_faces(self) -> set[Face]:
        lay = self.layout
        out: set[Face] = set()
        for cell in lay.open_cells:
            dirs = lay.open_dirs(cell)
            if len(dirs) != 3:
                continue
            for back in dirs:
                d = opposite(back)
                if lay.is_open(step(cell, d)):
                    continue
                out.add((*cell, d))
                for side in (left_of(d), right_of(d)):
                    sc = step(cell, side)
                    if not lay.is_open(step(sc, d)):
                        out.add((*sc, d))
        return out

    def _reaches(self, j: Cell, d: int, ends: frozenset[Cell]) -> bool:
        key = (j, d, ends)
        if key not in self._reach:
            self._reach[key] = self.layout.shortest_path(step(j, d), ends, avoid=[j]) is not None
        return self._reach[key]

    def _advance(self, cell: Cell, d: int, ends: frozenset[Cell]) -> tuple[Cell, int]:
        """Follow the corridor from ``cell`` in direction ``d`` to the next end or non-corridor cell.

        Returns that cell and the direction of travel on arrival (cached).
        """
        key = (cell, d, ends)
        got = self._adv.get(key)
        if got is None:
            lay = self.layout
            cur = step(cell, d)
            while cur not in ends:
                dirs = lay.open_dirs(cur)
                if len(dirs) != 2:
                    break
                d = dirs[0] if dirs[1] == opposite(d) else dirs[1]
                cur = step(cur, d)
            got = self._adv[key] = (cur, d)
        return got

    def _chain(self, j: Cell, d: int) -> tuple[list[Cell], Cell | None]:
        """Cells of the corridor leaving ``j`` in direction ``d`` up to the next junction (returned)."""
        key = (j, d)
        if key not in self._chains:
            self._chains[key] = self._walk_chain(j, d)
        return self._chains[key]

    def _walk_chain(self, j: Cell, d: int) -> tuple[list[Cell], Cell | None]:
        lay = self.layout
        cells = []
        prev, cur = j, step(j, d)
        while True:
            dirs = lay.open_dirs(cur)
            if len(dirs) != 2:
                return cells, (cur if len(dirs) > 2 else None)
            cells.append(cur)
            nxt = [step(cur, x) for x in dirs if step(cur, x) != prev][0]
            prev, cur = cur, nxt

    def plan(self, start: Cell, rng: np.random.Generator, target: int | None = None) -> EpisodePlan:
        lay = self.layout
        ends = self._ends.get(start)
        if ends is None:
            ends = self._ends[start] = frozenset(lay.end_cells(start))
        plan = super().plan(start, rng)
        gates: set[Edge] = set()
        cur, d = start, lay.open_dirs(start)[0]
        cur, d = self._advance(cur, d, ends)
        for _ in range(4 * len(lay.open_cells)):
            if cur in ends:
                break
            nxt = [x for x in lay.open_dirs(cur) if x != opposite(d) and _edge(cur, step(cur, x)) not in gates]
            if len(nxt) == 1:
                cur, d = self._advance(cur, nxt[0], ends)
                continue
            if not nxt:
                raise LayoutError(f"layout {lay.name!r}: the route from {start} hits a dead end at {cur}")
            if sorted(nxt) != sorted((left_of(d), right_of(d))) or lay.is_open(step(cur, d)):
                raise LayoutError(
                    f"layout {lay.name!r}: colour junction {cur} must be a T (wall ahead, branches left and right)"
                )
            sides = [left_of(d), right_of(d)]
            good = [s for s in sides if self._reaches(cur, s, ends)]
            if not good:
                raise LayoutError(f"layout {lay.name!r}: no branch of junction {cur} leads to the end")
            correct = good[int(rng.integers(len(good)))]
            wrong = sides[0] if correct == sides[1] else sides[1]
            chain, merge = self._chain(cur, wrong)
            dead: tuple[Cell, ...] = ()
            if len(good) == 2:
                if merge is None:
                    raise LayoutError(f"layout {lay.name!r}: the branches of junction {cur} do not rejoin")
                k = min(self.gate_depth, len(chain))
                nodes = [*chain, merge]
                gates.add(_edge(nodes[k - 1] if k > 0 else cur, nodes[k]))
                gates.add(_edge(chain[-1] if chain else cur, merge))
                dead = tuple(chain[:k])
            color = "green" if rng.random() < 0.5 else "red"
            cue_side = correct if color == "green" else wrong
            plan.face_styles[(*cur, d)] = color
            sc = step(cur, cue_side)
            if not lay.is_open(step(sc, d)):
                plan.face_styles[(*sc, d)] = color
            plan.junctions.append(Junction(cur, d, correct, wrong, color, cue_side, dead))
            cur, d = self._advance(cur, correct, ends)
        else:
            raise LayoutError(f"layout {lay.name!r}: the route from {start} never reaches the end")
        plan.gates = frozenset(gates | {(b, a) for a, b in gates})
        return plan


class InstructionTask(PlainTask):
    """Several goal regions; the episode's instruction (one-hot) names the one to reach."""

    name = "instruction"

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        if layout.n_goals < 2:
            raise LayoutError(f"layout {layout.name!r} needs at least two goal regions (digits), has {layout.n_goals}")
        self.n_goals = layout.n_goals
        for s in layout.starts:
            for g, cells in layout.goals.items():
                others = [c for h, cs in layout.goals.items() if h != g for c in cs]
                if layout.shortest_path(s, cells, avoid=others) is None:
                    raise LayoutError(
                        f"layout {layout.name!r}: goal {g} cannot be reached from {s} avoiding other goals"
                    )

    def plan(self, start: Cell, rng: np.random.Generator, target: int | None = None) -> EpisodePlan:
        lay = self.layout
        if target is None:
            target = int(rng.integers(self.n_goals))
        goal_of = {c: g for g, cells in lay.goals.items() for c in cells}
        return EpisodePlan(start, lay.start_heading(start), target, goal_of)


class ArrowsTask(InstructionTask):
    """Goal task with arrows on the walls at each intersection of the path to the episode's goal.

    Turns get a left/right arrow on the wall ahead of the junction; going straight through a
    junction gets forward-pointing arrows on the side walls of the cell before it; a downward arrow
    on the wall ahead of (or beside) the goal cell marks the goal.
    """

    name = "arrows"

    def __init__(self, layout: Layout) -> None:
        super().__init__(layout)
        self._styles = {(s, g): self._arrows(s, g) for s in layout.starts for g in layout.goals}

    @staticmethod
    def _arrow_for(face_dir: int, world_dir: int) -> str:
        if world_dir == right_of(face_dir):
            return "arrow_right"
        if world_dir == left_of(face_dir):
            return "arrow_left"
        raise ValueError("arrow direction parallel to the face normal")

    def _arrows(self, start: Cell, goal: int) -> dict[Face, str]:
        lay = self.layout
        others = [c for h, cs in lay.goals.items() if h != goal for c in cs]
        path = lay.shortest_path(start, lay.goals[goal], avoid=others)
        assert path is not None
        styles: dict[Face, str] = {}
        for i in range(1, len(path) - 1):
            cell = path[i]
            if len(lay.open_dirs(cell)) < 3:
                continue
            d_in = _dir_between(path[i - 1], cell)
            d_out = _dir_between(cell, path[i + 1])
            if d_out == d_in:
                prev = path[i - 1]
                placed = False
                for fd in (left_of(d_in), right_of(d_in)):
                    if not lay.is_open(step(prev, fd)):
                        styles[(*prev, fd)] = self._arrow_for(fd, d_in)
                        placed = True
                if not placed:
                    raise LayoutError(f"layout {lay.name!r}: no side wall before junction {cell} for a straight arrow")
            else:
                if lay.is_open(step(cell, d_in)):
                    raise LayoutError(
                        f"layout {lay.name!r}: the path to goal {goal} turns at {cell} with no wall ahead for the arrow"
                    )
                styles[(*cell, d_in)] = self._arrow_for(d_in, d_out)
        g = path[-1]
        d_in = _dir_between(path[-2], g)
        if not lay.is_open(step(g, d_in)):
            styles[(*g, d_in)] = "arrow_down"
        else:
            for fd in (left_of(d_in), right_of(d_in)):
                if not lay.is_open(step(g, fd)):
                    styles[(*g, fd)] = "arrow_down"
        return styles

    def special_faces(self) -> set[Face]:
        return {f for st in self._styles.values() for f in st}

    def plan(self, start: Cell, rng: np.random.Generator, target: int | None = None) -> EpisodePlan:
        plan = super().plan(start, rng, target)
        plan.face_styles = dict(self._styles[(start, plan.target)])
        return plan


TASKS = {"plain": PlainTask, "color": ColorTask, "instruction": InstructionTask, "arrows": ArrowsTask}
