"""The scripted centre-line driver proves every variant is solvable and its rewards right."""

import gymnasium as gym
import numpy as np
import pytest

import ssoc  # noqa: F401
from ssoc.envs.corridor.controller import CenterlineController, centerline
from ssoc.envs.corridor.layout import load_layout


def _drive(env, driver):
    total, done, info = 0.0, False, {}
    while not done:
        _, r, term, trunc, info = env.step(driver.act())
        total += r
        done = term or trunc
    return total, term, trunc, info


@pytest.mark.parametrize(
    "env_id, reward",
    [
        ("ssoc/Corridor-v0", 0.0),
        ("ssoc/CorridorColor-v0", 0.0),
        ("ssoc/CorridorInstruction-v0", 1.0),
        ("ssoc/CorridorArrows-v0", 1.0),
    ],
)
def test_obeying_reaches_the_goal(env_id, reward):
    env = gym.make(env_id)
    targets = set()
    for seed in range(6):
        _, info0 = env.reset(seed=seed)
        total, term, trunc, info = _drive(env, CenterlineController(env))
        assert term and not trunc and info["success"] and not info["collision"], (seed, info)
        assert total == reward and info["goal_reached"] == env.unwrapped.plan.target
        plan = env.unwrapped.plan
        targets.add((tuple(info0["position"]), plan.target, tuple(j.correct for j in plan.junctions)))
    assert len(targets) >= 2  # several starts / instructions / goals / correct turns were exercised
    env.close()


def test_disobeying_the_colour_cue_crashes_in_the_dead_end():
    env = gym.make("ssoc/CorridorColor-v0")
    for seed in range(6):
        env.reset(seed=seed)
        plan = env.unwrapped.plan
        total, term, _, info = _drive(env, CenterlineController(env, obey=False))
        assert term and info["collision"] and not info["success"] and total == -1.0
        j = plan.junctions[0]
        # the crash is in the wrong branch, just past the first junction
        assert env.unwrapped.layout.cell_at(*info["position"]) in j.wrong_dead_end
    env.close()


@pytest.mark.parametrize("env_id", ["ssoc/CorridorInstruction-v0", "ssoc/CorridorArrows-v0"])
def test_wrong_goal_gives_minus_half(env_id):
    env = gym.make(env_id)
    n = env.unwrapped.task.n_goals
    for target in range(n):
        for goal in range(n):
            env.reset(seed=0, options={"goal": target})
            total, term, _, info = _drive(env, CenterlineController(env, goal=goal))
            assert term and not info["collision"] and info["goal_reached"] == goal
            assert info["success"] == (goal == target)
            assert total == (1.0 if goal == target else -0.5)
    env.close()


def test_route_keeps_clear_of_walls():
    env = gym.make("ssoc/Corridor-v0")
    env.reset(seed=0)
    driver = CenterlineController(env)
    driver.reset()
    u = env.unwrapped
    from ssoc.envs.corridor.geometry import point_segment_distance

    segs = u._walls.segments
    min_clear = np.inf
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(driver.act())
        done = term or trunc
        x, y, _ = u.pose
        min_clear = min(min_clear, point_segment_distance(np.array([[x, y]]), segs[:, :2], segs[:, 2:]).min())
    assert min_clear > 0.45  # radius 0.2: at least 0.25 m of margin everywhere
    env.close()


def test_centerline_rounds_corners():
    lay = load_layout("twisty")
    path = lay.shortest_path(lay.starts[0], [lay.starts[1]])
    line = centerline(path, lay)
    step = np.linalg.norm(np.diff(line, axis=0), axis=1)
    assert step.max() < 0.06  # dense and continuous
