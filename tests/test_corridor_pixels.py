"""What the camera sees: wall shading, colour cues, arrows, heading changes."""

import math

import gymnasium as gym
import numpy as np
import pytest

import ssoc  # noqa: F401
from ssoc.envs.corridor.controller import CenterlineController
from ssoc.envs.corridor.layout import Layout, left_of
from ssoc.envs.corridor.render import CorridorRenderer

ROOM = Layout.from_text(
    """
#######
#.....#
#.....#
#.....#
###S###
#######
"""
)


@pytest.fixture
def room():
    r = CorridorRenderer(ROOM)
    yield r
    r.close()


def _look(r, heading):
    x, y = ROOM.cell_center((2, 3))
    r.set_pose(x, y, heading)
    return r.render_gray()[..., 0]


def test_walls_of_each_orientation_have_distinct_gray_levels(room):
    # the centre pixel shows the wall in front: facing south, west, north and east in turn
    levels = [int(_look(room, h)[18, 32]) for h in (math.pi / 2, 0.0, -math.pi / 2, math.pi)]
    img = _look(room, 0.0)
    floor, ceiling = int(img[35, 32]), int(img[0, 32])
    values = sorted(levels + [floor, ceiling])
    assert min(np.diff(values)) >= 20, (levels, floor, ceiling)


def test_gray_equals_luma_of_rgb(room):
    x, y = ROOM.cell_center((2, 2))
    room.set_pose(x, y, 0.7)
    rgb = room.render().astype(np.int64)
    gray = room.render_gray()[..., 0].astype(np.int64)
    luma = (rgb[..., 0] * 299 + rgb[..., 1] * 587 + rgb[..., 2] * 114 + 500) // 1000
    assert np.array_equal(gray, luma)
    assert np.array_equal(rgb[..., 0], rgb[..., 1])  # an achromatic scene


def test_image_changes_with_heading(room):
    imgs = [_look(room, h) for h in np.linspace(0, 2 * math.pi, 9)[:-1]]
    for i in range(len(imgs)):
        for j in range(i + 1, len(imgs)):
            assert not np.array_equal(imgs[i], imgs[j])
    assert np.array_equal(_look(room, 0.3), _look(room, 0.3 + 2 * math.pi))


def _drive_until_near(env, cell, cells_before):
    """Follow the route until the vehicle is ``cells_before`` cells from ``cell``; return the observation."""
    u = env.unwrapped
    driver = CenterlineController(env)
    cx, cy = u.layout.cell_center(cell)
    obs = None
    for _ in range(2000):
        x, y, _ = u.pose
        if math.hypot(x - cx, y - cy) <= cells_before * u.layout.cell_size:
            return obs
        obs, _, term, trunc, _ = env.step(driver.act())
        assert not (term or trunc)
    raise AssertionError("never got near the cell")


def test_colour_cue_is_visible_before_the_junction():
    env = gym.make("ssoc/CorridorColor-v0")
    seen = set()
    for seed in range(8):
        env.reset(seed=seed)
        j = env.unwrapped.plan.junctions[0]
        img = _drive_until_near(env, j.cell, 2.5).astype(int)
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        green = (g > r + 80) & (g > b + 80)
        red = (r > g + 80) & (r > b + 80)
        mask = green if j.color == "green" else red
        other = red if j.color == "green" else green
        assert mask.sum() >= 40 and other.sum() == 0, (seed, mask.sum(), other.sum())
        # the coloured blocks lean towards the cue side of the view
        cols = np.nonzero(mask)[1]
        on_left = cols.mean() < img.shape[1] / 2
        assert on_left == (j.cue_side == left_of(j.heading)), seed
        seen.add((j.color, on_left))
    assert len(seen) >= 3
    env.close()


def _dark_columns(img):
    band = img[12:24, :, 0]  # rows at wall height, below the ceiling and above the floor
    return (band < 60).sum(axis=0)


def test_arrows_are_visible_and_point_the_way():
    env = gym.make("ssoc/CorridorArrows-v0")
    heads = {}
    for goal in (0, 1):
        obs, _ = env.reset(seed=0, options={"goal": goal})
        u = env.unwrapped
        driver = CenterlineController(env)
        driver.reset()
        lay = u.layout
        junction = next(c for c in driver.path[1:] if len(lay.open_dirs(c)) >= 3)
        style = next(s for f, s in u.plan.face_styles.items() if f[:2] == junction)
        img = _drive_until_near(env, junction, 2.0)["image"]
        dark = _dark_columns(img)
        assert dark.sum() >= 15, dark.sum()
        cols = np.flatnonzero(dark)
        mid = 0.5 * (cols.min() + cols.max())
        # the arrow head (tallest dark columns) is on the side the arrow points to
        head_col = float(np.mean(np.flatnonzero(dark == dark.max())))
        heads[goal] = (style, head_col > mid)
        assert (head_col > mid) == (style == "arrow_right"), (goal, style)
    assert heads[0][0] != heads[1][0]  # the two goals are reached by turning different ways first
    env.close()


def test_goal_marker_is_visible_on_arrival():
    env = gym.make("ssoc/CorridorArrows-v0")
    obs, _ = env.reset(seed=1)
    u = env.unwrapped
    goal_cell = u.plan.goal_cells(u.plan.target)[0]
    img = _drive_until_near(env, goal_cell, 1.2)["image"]
    assert _dark_columns(img).sum() >= 15
    env.close()
