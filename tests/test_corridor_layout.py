"""Corridor layouts: the text format, shipped layouts, procedural generation, task analysis."""

import numpy as np
import pytest

from ssoc.envs.corridor import Layout, LayoutError, available_layouts, generate_layout, load_layout
from ssoc.envs.corridor.tasks import TASKS, ArrowsTask, ColorTask, InstructionTask, PlainTask

SMALL = """
; a comment
#######
#S...E#
#######
"""


def test_parse_and_round_trip(tmp_path):
    lay = Layout.from_text(SMALL, name="small")
    assert (lay.height, lay.width) == (3, 7)
    assert lay.starts == [(1, 1)] and lay.ends == [(1, 5)]
    assert lay.start_heading((1, 1)) == 0.0  # facing east
    assert Layout.from_text(lay.to_text()).rows == lay.rows
    p = tmp_path / "small.txt"
    p.write_text(lay.to_text())
    assert load_layout(p).rows == lay.rows
    assert load_layout(str(p)).name == "small"
    assert load_layout(SMALL).rows == lay.rows  # grid text itself
    assert load_layout(lay) is lay


def test_coordinates():
    lay = Layout.from_text(SMALL)
    assert lay.cell_center((1, 1)) == (3.0, 3.0)
    assert lay.cell_at(3.0, 3.0) == (1, 1)
    assert lay.cell_at(0.1, 5.9) == (0, 0)
    assert lay.face_segment((1, 1), 0) == (2.0, 4.0, 4.0, 4.0)


@pytest.mark.parametrize(
    "text, msg",
    [
        ("####\n#S.#\n###", "row 2 has length"),
        ("####\n#Sx#\n####", "unknown characters"),
        ("####\n#..#\n####", "no start"),
        ("#####\n#.S.#\n#####", "exactly one open neighbour"),
        ("#####\n#S.1#\n#####", "contiguous from 0"),
    ],
)
def test_bad_layouts(text, msg):
    with pytest.raises(LayoutError, match=msg):
        Layout.from_text(text)


def test_unknown_layout_name():
    with pytest.raises(LayoutError, match="unknown layout"):
        load_layout("no-such-layout")
    with pytest.raises(LayoutError):
        load_layout(42)  # type: ignore[arg-type]


def test_shipped_layouts_suit_their_tasks():
    assert {"twisty", "color", "instruction", "arrows"} <= set(available_layouts())
    PlainTask(load_layout("twisty"))
    assert len(load_layout("twisty").starts) == 2
    ColorTask(load_layout("color"))
    assert InstructionTask(load_layout("instruction")).n_goals == 3
    assert ArrowsTask(load_layout("arrows")).n_goals == 2


def test_plain_task_needs_an_end():
    with pytest.raises(LayoutError, match="no end region"):
        PlainTask(Layout.from_text("#####\n#S..#\n#####"))


def test_color_task_rejects_non_t_junctions():
    text = """
#######
###.###
#S....#
###.###
###E###
#######
"""
    with pytest.raises(LayoutError):
        ColorTask(Layout.from_text(text))


@pytest.mark.parametrize("kind", ["plain", "color", "instruction", "arrows"])
def test_generate_is_deterministic_and_valid(kind):
    for seed in range(6):
        a = generate_layout(seed, kind)
        assert a.rows == generate_layout(seed, kind).rows
        TASKS[kind](a)  # raises if the layout does not suit the task
    assert generate_layout(0, kind).rows != generate_layout(1, kind).rows


def test_generate_options_and_errors():
    lay = generate_layout(3, "plain", size=(5, 6), length=10)
    assert lay.height <= 11 and lay.width <= 13
    with pytest.raises(LayoutError):
        generate_layout(0, "maze")
    with pytest.raises(LayoutError):
        generate_layout(-1)
    with pytest.raises(LayoutError):
        generate_layout(0, size=(2, 2))


def test_color_plan_gates_the_wrong_branch():
    task = ColorTask(load_layout("color"))
    lay = task.layout
    rng = np.random.default_rng(0)
    start = lay.starts[0]
    seen = set()
    for _ in range(20):
        plan = task.plan(start, rng)
        assert plan.junctions
        for j in plan.junctions:
            assert j.correct != j.wrong and {j.correct, j.wrong} == {(j.heading + 1) % 4, (j.heading + 3) % 4}
            assert (j.cue_side == j.correct) == (j.color == "green")
            seen.add((j.color, j.cue_side == j.correct))
            assert plan.face_styles[(*j.cell, j.heading)] == j.color
        # the end is reachable with the gates, but not through any wrong branch
        assert lay.shortest_path(start, plan.goal_cells(0), plan.gates) is not None
        for j in plan.junctions:
            if j.wrong_dead_end:
                wrong_first = j.wrong_dead_end[0]
                assert lay.shortest_path(wrong_first, plan.goal_cells(0), plan.gates, avoid=[j.cell]) is None
    assert seen == {("green", True), ("red", False)}


def test_shipped_generated_layouts_are_reproducible():
    import re

    from ssoc.envs.corridor.layout import _layout_dir

    for name in ("twisty", "color", "arrows"):
        text = (_layout_dir() / f"{name}.txt").read_text()
        m = re.search(r"generate_layout\((\d+), '(\w+)', size=\((\d+), (\d+)\), length=(\w+)\)", text)
        seed, kind, a, b, length = m.groups()
        lay = generate_layout(int(seed), kind, size=(int(a), int(b)), length=None if length == "None" else int(length))
        assert lay.rows == load_layout(name).rows


def test_arrow_seeds_whose_walks_often_get_stuck_still_get_a_layout():
    """The arrows walk gets stuck in most tries; with 500 tries about one seed in a thousand had no layout, and a
    random-maze run crashed at its reset (seen in the campaign's calibration). These seeds needed over 500."""
    for seed in (886688143, 2022298569, 816060743):
        with pytest.raises(LayoutError):
            generate_layout(seed, "arrows", max_attempts=500)
        lay = generate_layout(seed, "arrows")
        assert lay.rows == generate_layout(seed, "arrows").rows  # deterministic as any other seed
