"""Collision geometry and kinematics of the corridor environments (pure math, no rendering)."""

import math

import numpy as np
import pytest

from ssoc.envs.corridor.geometry import (
    WallIndex,
    first_collision,
    point_segment_distance,
    segment_segment_distance,
    wall_segments,
)
from ssoc.envs.corridor.kinematics import VehicleParams, arc_points
from ssoc.envs.corridor.layout import Layout

WALL = np.array([[0.0, 0.0, 0.0, 4.0]])  # a vertical wall on x = 0 from y = 0 to 4


def test_point_segment_distance():
    a, b = np.array([0.0, 0.0]), np.array([2.0, 0.0])
    assert point_segment_distance(np.array([1.0, 1.0]), a, b) == pytest.approx(1.0)
    assert point_segment_distance(np.array([3.0, 0.0]), a, b) == pytest.approx(1.0)
    assert point_segment_distance(np.array([-3.0, 4.0]), a, b) == pytest.approx(5.0)


def test_segment_segment_distance_crossing_and_apart():
    z = np.zeros(2)
    assert segment_segment_distance(z, np.array([2.0, 2.0]), np.array([0.0, 2.0]), np.array([2.0, 0.0])) == 0.0
    d = segment_segment_distance(z, np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([1.0, 1.0]))
    assert d == pytest.approx(1.0)


def test_head_on_contact_point():
    # moving left towards x = 0 from x = 1: contact when the centre reaches x = radius
    pts = np.array([[1.0, 2.0], [0.0, 2.0]])
    i, t = first_collision(pts, WALL, 0.2)
    assert i == 0
    assert 1.0 - t == pytest.approx(0.2, abs=1e-6)


def test_hit_at_an_angle():
    # 30 degrees to the wall: contact when the centre is 0.2 from the wall, i.e. x = 0.2
    ang = math.radians(180 + 30)
    start = np.array([1.0, 2.0])
    end = start + 2.0 * np.array([math.cos(ang), math.sin(ang)])
    i, t = first_collision(np.stack([start, end]), WALL, 0.2)
    x = start[0] + t * (end[0] - start[0])
    assert i == 0 and x == pytest.approx(0.2, abs=1e-6)


def test_parallel_move_close_to_wall():
    pts = np.array([[0.25, 0.5], [0.25, 3.5]])
    assert first_collision(pts, WALL, 0.2) is None
    assert first_collision(pts, WALL, 0.3) == (0, 0.0)  # already touching at the start


def test_grazing_a_corner():
    # wall end at (0, 4); pass above it: closest approach 0.19 (hit) vs 0.21 (miss) with radius 0.2
    for gap, hit in ((0.19, True), (0.21, False)):
        pts = np.array([[-1.0, 4.0 + gap], [1.0, 4.0 + gap]])
        res = first_collision(pts, WALL, 0.2)
        assert (res is not None) == hit
    # the corner contact happens before the closest approach, where the distance first reaches r
    pts = np.array([[-1.0, 4.1], [1.0, 4.1]])
    i, t = first_collision(pts, WALL, 0.2)
    x = -1.0 + 2.0 * t
    assert math.hypot(x, 0.1) == pytest.approx(0.2, abs=1e-6) and x < 0


def test_no_tunnelling_at_high_speed():
    # a single 100 m chord straight through a thin wall is caught
    pts = np.array([[-50.0, 2.0], [50.0, 2.0]])
    i, t = first_collision(pts, WALL, 0.05)
    assert i == 0 and -50.0 + 100.0 * t == pytest.approx(-0.05, abs=1e-4)


def test_first_collision_matches_brute_force():
    rng = np.random.default_rng(0)
    segs = rng.uniform(-3, 3, (12, 4))
    for _ in range(200):
        pts = np.cumsum(rng.uniform(-0.4, 0.4, (6, 2)), axis=0)
        res = first_collision(pts, segs, 0.2)
        if point_segment_distance(pts[0][None], segs[:, :2], segs[:, 2:]).min() < 0.2:
            assert res == (0, 0.0)  # already touching at the start
            continue
        dist = segment_segment_distance(pts[:-1, None], pts[1:, None], segs[None, :, :2], segs[None, :, 2:]).min(1)
        hits = np.flatnonzero(dist < 0.2)
        if len(hits) == 0:
            assert res is None
        else:
            assert res is not None and res[0] == hits[0]
            i, t = res
            e = pts[i] + t * (pts[i + 1] - pts[i])
            d_prefix = segment_segment_distance(pts[i], e, segs[:, :2], segs[:, 2:]).min()
            assert d_prefix >= 0.2 - 1e-6


def test_wall_segments_merge_runs():
    lay = Layout(("#####", "#S..#", "#####"))
    segs = wall_segments(lay)
    # north run, south run, two end walls
    assert len(segs) == 4
    lengths = sorted(np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]))
    assert lengths == pytest.approx([2.0, 2.0, 6.0, 6.0])


def test_wall_index_near_contains_close_walls():
    lay = Layout(("#######", "#S....#", "#####.#", "#####.#", "#######"))
    idx = WallIndex(lay)
    rng = np.random.default_rng(1)
    for cell in lay.open_cells:
        near = {tuple(np.round(g[:4], 6)) for g in idx.near(cell)}
        cx, cy = lay.cell_center(cell)
        for _ in range(20):
            p = np.array([cx, cy]) + rng.uniform(-1, 1, 2)
            d = point_segment_distance(p[None], idx.segments[:, :2], idx.segments[:, 2:])
            for k in np.flatnonzero(d < 1.2):
                assert tuple(np.round(idx.segments[k], 6)) in near


def test_vehicle_defaults_and_full_lock_quarter_turn():
    v = VehicleParams()
    assert v.step_length == pytest.approx(0.5)
    assert v.wheelbase == pytest.approx(math.tan(math.radians(30)))
    # full right lock: yaw rate -speed/turn_radius; a quarter turn takes pi/4 s
    assert v.yaw_rate(1.0) == pytest.approx(-2.0)
    assert v.yaw_rate(0.0) == 0.0
    pts = arc_points(0.0, 0.0, math.pi / 2, v.yaw_rate(1.0), v.speed, math.pi / 4, 8)
    assert pts[-1, 0] == pytest.approx(1.0) and pts[-1, 1] == pytest.approx(1.0)
    assert pts[-1, 2] == pytest.approx(0.0, abs=1e-12)
    # every point lies on the circle of radius 1 about (1, 0)
    assert np.hypot(pts[:, 0] - 1.0, pts[:, 1]) == pytest.approx(np.ones(9))


def test_straight_move():
    pts = arc_points(1.0, 2.0, 0.0, 0.0, 2.0, 0.25, 5)
    assert pts[-1, :2] == pytest.approx([1.5, 2.0])


@pytest.mark.parametrize("bad", [dict(speed=0), dict(max_steer_deg=95), dict(radius=-1), dict(dt=float("nan"))])
def test_vehicle_params_validation(bad):
    with pytest.raises(ValueError):
        VehicleParams(**bad)
