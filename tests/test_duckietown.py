"""ssoc/Duckietown-v0, ssoc/DuckietownArrows-v0 and their state versions on the real simulator (.venv-duckietown).

`make test` runs this file with ``.venv-duckietown/bin/python``; in the main venv (numpy 2, no simulator)
everything but the missing-extra check is skipped.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ssoc  # noqa: F401  (registers the ids)
from ssoc.envs.external import MissingExtraError
from ssoc.envs.wrappers import rgb_to_gray

try:
    from ssoc.envs.duckietown import import_simulator

    import_simulator()
    HAVE_SIM = True
except MissingExtraError:
    HAVE_SIM = False

needs_sim = pytest.mark.skipif(not HAVE_SIM, reason="gym-duckietown not installed (make duckietown)")
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")  # numpy 1.23 warnings inside the simulator
TS = 0.585  # tile size of the shipped maps, metres


@pytest.mark.skipif(HAVE_SIM, reason="the simulator is installed here")
def test_missing_simulator_gives_install_hint():
    with pytest.raises(MissingExtraError, match="make duckietown"):
        gym.make("ssoc/Duckietown-v0")


@pytest.fixture(scope="module")
def lane_env():
    env = gym.make("ssoc/Duckietown-v0", render_mode="rgb_array")
    yield env
    env.close()


@pytest.fixture(scope="module")
def arrows_env():
    env = gym.make("ssoc/DuckietownArrows-v0", render_mode="rgb_array")
    yield env
    env.close()


@needs_sim
def test_spaces_and_observation(lane_env):
    env = lane_env
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert env.observation_space == gym.spaces.Box(0, 255, (90, 160, 1), np.uint8)
    assert env.spec.max_episode_steps == 1500
    assert env.unwrapped.map_name == "zigzag_dists"
    obs, info = env.reset(seed=0)
    assert obs.shape == (90, 160, 1) and obs.dtype == np.uint8
    rgb = env.render()
    assert rgb.shape == (120, 160, 3) and rgb.dtype == np.uint8
    assert np.array_equal(obs, rgb_to_gray(rgb[30:]))  # gray, top 30 rows (sky) dropped
    obs, *_ = env.step(np.array([0.2], np.float32))
    assert np.array_equal(obs, rgb_to_gray(env.render()[30:]))


def spy_sim_steps(env, monkeypatch) -> list:  # noqa: ANN001
    """Record every action the Duckietown env passes to its simulator (the returned list fills as it steps)."""
    sent = []
    real_step = env.sim.step

    def spy(action):
        sent.append(np.array(action, dtype=float))
        return real_step(action)

    monkeypatch.setattr(env.sim, "step", spy)
    return sent


@needs_sim
def test_action_mapping(lane_env, monkeypatch):
    env = lane_env.unwrapped
    sent = spy_sim_steps(env, monkeypatch)
    env.reset(seed=1)
    for a in (0.3, -1.0, 1.0, 2.5, -7.0):
        env.step(np.array([a], np.float32))
    expect = [(0.35, 5 * 0.3), (0.35, -5.0), (0.35, 5.0), (0.35, 5.0), (0.35, -5.0)]
    np.testing.assert_allclose(np.array(sent), np.array(expect), rtol=1e-6)


@needs_sim
def test_reward_minus_one_exactly_when_leaving_the_road(lane_env):
    """Drive straight from a random start (zigzag_dists is mostly curves): 0 while the simulator's pose is valid,
    -1 and terminated on the first step whose pose is invalid (the simulator's own check)."""
    env = lane_env
    sim = env.unwrapped.sim
    for seed in (2, 3):
        env.reset(seed=seed)
        rewards = []
        for _ in range(400):
            assert sim._valid_pose(sim.cur_pos, sim.cur_angle)
            obs, r, terminated, truncated, info = env.step(np.array([0.0], np.float32))
            rewards.append(r)
            if terminated or truncated:
                break
        assert terminated and not truncated
        assert info["offroad"] and "invalid pose" in info["msg"]
        assert not sim._valid_pose(sim.cur_pos, sim.cur_angle)
        assert rewards[-1] == -1.0 and all(r == 0.0 for r in rewards[:-1])
        assert len(rewards) < 400


@needs_sim
def test_start_pose_option_and_straight_driving(lane_env):
    # zigzag_dists: tile (1, 3) is straight/S; drive south in the right lane (x = 1.3 tiles) for 100 steps
    env = lane_env
    obs, info = env.reset(seed=0, options={"start_pose": (1.3 * TS, 3.1 * TS, -np.pi / 2)})
    np.testing.assert_allclose(info["position"], (1.3 * TS, 3.1 * TS), atol=1e-9)
    assert info["tile"] == (1, 3)
    for _ in range(100):
        obs, r, terminated, truncated, info = env.step(np.array([0.0], np.float32))
        assert r == 0.0 and not terminated
    # 100 steps at ~8 mm/step
    assert 0.6 < info["position"][1] - 3.1 * TS < 1.0


@needs_sim
def test_seeding_is_reproducible(lane_env):
    env = lane_env

    def roll(seed):
        obs, info = env.reset(seed=seed)
        out = [obs]
        for k in range(15):
            obs, *_ = env.step(np.array([np.sin(k / 3)], np.float32))
            out.append(obs)
        return np.stack(out), info["position"]

    a, pa = roll(5)
    b, pb = roll(6)
    c, pc = roll(5)
    assert np.array_equal(a, c) and np.array_equal(pa, pc)
    assert not np.array_equal(pa, pb)


@needs_sim
def test_check_env(lane_env, arrows_env):
    from gymnasium.utils.env_checker import check_env

    check_env(lane_env.unwrapped, skip_render_check=True)
    check_env(arrows_env.unwrapped, skip_render_check=True)


@needs_sim
def test_check_env_state(state_env, arrows_state_env):
    from gymnasium.utils.env_checker import check_env

    check_env(state_env.unwrapped, skip_render_check=True)
    check_env(arrows_state_env.unwrapped, skip_render_check=True)


@needs_sim
def test_arrows_spaces_and_signs(arrows_env):
    env = arrows_env
    u = env.unwrapped
    assert env.observation_space == gym.spaces.Dict(
        {"image": gym.spaces.Box(0, 255, (90, 160, 1), np.uint8), "goal": gym.spaces.Box(0.0, 1.0, (3,), np.float32)}
    )
    shown = {}
    for goal in range(3):
        obs, info = env.reset(seed=goal, options={"goal": goal})
        assert info["goal"] == goal and obs["goal"].tolist() == [float(k == goal) for k in range(3)]
        assert obs["image"].shape == (90, 160, 1)
        assert info["tile"] == (2, 3)  # the start tile, heading east
        shown[goal] = sorted(key for key, obj in u._signs.items() if obj.visible)
        assert all(obj.kind.startswith("sign_oneway_") for obj in u._signs.values())
    assert shown == {
        0: [("T31", "left"), ("T33", "left")],
        1: [("T31", "right"), ("T33", "left")],
        2: [("T33", "right"), ("T35", "right")],
    }
    # the signs are rendered: goal 0 and goal 2 show different signs at the first T, so the images differ
    a, _ = env.reset(seed=9, options={"goal": 0})
    b, _ = env.reset(seed=9, options={"goal": 2})
    assert np.array_equal(a["goal"], [1, 0, 0]) and not np.array_equal(a["image"], b["image"])
    c, _ = env.reset(seed=9, options={"goal": 1})  # same first sign as goal 0; the second is far out of view
    assert np.array_equal(a["image"], c["image"])


@needs_sim
@pytest.mark.parametrize("goal", [0, 1, 2])
def test_arrows_goal_rewards(arrows_env, goal):
    """Start inside each goal window (driving along its lane): +1 for the episode's goal, -0.5 for another."""
    env = arrows_env
    windows = {0: (2.5 * TS, 1.3 * TS, np.pi), 1: (4.5 * TS, 1.7 * TS, 0.0), 2: (2.5 * TS, 5.3 * TS, np.pi)}
    for target in range(3):
        env.reset(seed=0, options={"goal": target, "start_pose": windows[goal]})
        _, r, terminated, truncated, info = env.step(np.array([0.0], np.float32))
        assert terminated and not truncated and info["goal_reached"] == goal
        assert r == (1.0 if goal == target else -0.5) and info["success"] == (goal == target)


@needs_sim
def test_arrows_offroad_and_driving_reward(arrows_env):
    env = arrows_env
    env.reset(seed=4, options={"goal": 1})
    rewards = []
    for _ in range(300):
        obs, r, terminated, truncated, info = env.step(np.array([-1.0], np.float32))  # hard right: off the road
        rewards.append(r)
        if terminated or truncated:
            break
    assert terminated and info["offroad"] and not info["success"]
    assert rewards[-1] == -1.0 and all(r == 0.0 for r in rewards[:-1])


@needs_sim
def test_arrows_seeding(arrows_env):
    """A seed fixes the drawn goal, the start jitter and so the images; goals are drawn uniformly over seeds."""
    env = arrows_env

    def start(seed):
        obs, info = env.reset(seed=seed)
        return info["goal"], tuple(info["position"]), info["heading"], obs["image"]

    a, b = start(11), start(11)
    assert a[:3] == b[:3] and np.array_equal(a[3], b[3])
    starts = [start(s) for s in range(12)]
    assert len({s[1] for s in starts}) == 12  # jittered start positions
    assert {s[0] for s in starts} == {0, 1, 2}  # seeds 0-11 draw all three goals


# The arrow task's routes as tiles with the direction of travel into and out of each (x, z): east, north, ...
_E, _N, _W, _S = (1, 0), (0, -1), (-1, 0), (0, 1)
ARROW_ROUTES = {
    0: [((2, 3), _E, _E), ((3, 3), _E, _N), ((3, 2), _N, _N), ((3, 1), _N, _W), ((2, 1), _W, _W)],  # left, left
    1: [((2, 3), _E, _E), ((3, 3), _E, _N), ((3, 2), _N, _N), ((3, 1), _N, _E), ((4, 1), _E, _E)],  # left, right
    2: [((2, 3), _E, _E), ((3, 3), _E, _S), ((3, 4), _S, _S), ((3, 5), _S, _W), ((2, 5), _W, _W)],  # right, right
}


def _route_waypoints(sim, route, n=20):
    """Points along the right-lane centre of a route: in each tile, the simulator's lane curve (cubic Bezier)
    that enters and leaves in the route's directions; then one tile straight on past the last."""

    def unit(v):
        return v / np.linalg.norm(v)

    pts = []
    for (i, j), d_in, d_out in route:
        curves = sim._get_tile(i, j)["curves"][:, :, [0, 2]]  # (curve, control point, (x, z))
        c = max(curves, key=lambda c: unit(c[1] - c[0]) @ d_in + unit(c[3] - c[2]) @ d_out)
        t = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
        pts.append((1 - t) ** 3 * c[0] + 3 * t * (1 - t) ** 2 * c[1] + 3 * t**2 * (1 - t) * c[2] + t**3 * c[3])
    pts.append(c[3] + np.outer(np.linspace(0.0, TS, n), route[-1][2]))
    return np.concatenate(pts)


def _drive_route(env, route, lookahead=0.15):
    """Pure pursuit on the route's lane centre until the episode ends; returns (rewards, last info, tiles)."""
    sim = env.unwrapped.sim
    wps = _route_waypoints(sim, route)
    k, rewards, tiles = 0, [], []
    while True:
        pos = np.array((sim.cur_pos[0], sim.cur_pos[2]))
        k += int(np.argmin(np.linalg.norm(wps[k : k + 40] - pos, axis=1)))  # progress along the route
        target = next((p for p in wps[k:] if np.linalg.norm(p - pos) >= lookahead), wps[-1])
        dx, dz = target - pos
        alpha = np.angle(np.exp(1j * (np.arctan2(-dz, dx) - sim.cur_angle)))  # > 0: target to the left
        # curvature 2 sin(alpha) / lookahead at ~0.24 m/s; action 1 turns at ~2.2 rad/s
        steer = np.clip(0.24 * 2 * np.sin(alpha) / lookahead / 2.2, -1.0, 1.0)
        _, r, terminated, truncated, info = env.step(np.array([steer], np.float32))
        rewards.append(r)
        if not tiles or tiles[-1] != info["tile"]:
            tiles.append(info["tile"])
        if terminated or truncated:
            return rewards, info, tiles


@needs_sim
@pytest.mark.parametrize(("route", "goal"), [(0, 0), (1, 1), (2, 2), (1, 0)])
def test_arrows_routes_reach_their_goals(arrows_env, route, goal, record_property):
    """A scripted driver following goal ``route``'s turns (ROUTES / the docstring) through the tiles of its
    path reaches that goal's window within the time limit, never off the road: +1 when it is the episode's
    goal, -0.5 when the episode asks for another (route 1 with goal 0)."""
    env = arrows_env
    env.reset(seed=0, options={"goal": goal})
    rewards, info, tiles = _drive_route(env, ARROW_ROUTES[route])
    record_property("steps", len(rewards))
    assert tiles == [tile for tile, _, _ in ARROW_ROUTES[route]]
    assert not info["offroad"] and info["goal_reached"] == route and info["goal"] == goal
    assert info["success"] == (route == goal)
    assert rewards[-1] == (1.0 if route == goal else -0.5) and all(r == 0.0 for r in rewards[:-1])
    assert len(rewards) < 500  # ended by the goal window, not truncated by the time limit


def test_non_finite_actions_are_refused_before_the_simulator_sees_them():
    from ssoc.envs.duckietown import DuckietownEnv

    env = DuckietownEnv.__new__(DuckietownEnv)  # no simulator: the check comes before any use of it
    env._done = False
    for bad in (np.array([np.nan]), np.array([np.inf], np.float32), [-np.inf], float("nan")):
        with pytest.raises(ValueError, match="action must be finite"):
            env.step(bad)
    with pytest.raises(ValueError, match=r"action must be an array of shape \(1,\)"):
        env.step([])


@needs_sim
def test_non_finite_action_never_reaches_the_simulator(lane_env, monkeypatch):
    env = lane_env.unwrapped
    sent = spy_sim_steps(env, monkeypatch)
    lane_env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be finite"):
        lane_env.step(np.array([np.nan], np.float32))
    assert sent == []
    lane_env.step(np.array([0.0], np.float32))  # the episode goes on
    assert len(sent) == 1


# ---------------------------------------------------------------- state observations (no rendering)
@pytest.fixture(scope="module")
def state_env():
    env = gym.make("ssoc/DuckietownState-v0", render_mode="rgb_array")
    yield env
    env.close()


@pytest.fixture(scope="module")
def arrows_state_env():
    env = gym.make("ssoc/DuckietownArrowsState-v0")
    yield env
    env.close()


@pytest.fixture
def count_renders(monkeypatch):
    """Count the simulator's camera renders (``Simulator._render_img``, the OpenGL work behind ``render_obs``)."""
    import gym_duckietown.simulator as simulator

    calls = []
    real = simulator.Simulator._render_img

    def counting(self, *args, **kwargs):
        calls.append(1)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(simulator.Simulator, "_render_img", counting)
    return calls


def test_state_ids_are_registered_with_the_image_ids_limits():
    for state_id, image_id in (
        ("ssoc/DuckietownState-v0", "ssoc/Duckietown-v0"),
        ("ssoc/DuckietownArrowsState-v0", "ssoc/DuckietownArrows-v0"),
    ):
        spec, image = gym.spec(state_id), gym.spec(image_id)
        assert spec.entry_point == image.entry_point and spec.kwargs == {"observation": "state"}
        assert spec.max_episode_steps == image.max_episode_steps


def test_unknown_observation_is_refused_before_the_simulator_starts():
    from ssoc.envs.duckietown import DuckietownArrowsEnv, DuckietownEnv

    for cls in (DuckietownEnv, DuckietownArrowsEnv):
        with pytest.raises(ValueError, match="observation must be one of"):
            cls(observation="rays")


@needs_sim
def test_state_spaces_and_observation(state_env, arrows_state_env):
    from ssoc.envs.duckietown import STATE_FEATURES

    assert len(STATE_FEATURES) == 10
    env = state_env
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert env.observation_space == gym.spaces.Box(-2.0, 2.0, (10,), np.float32)
    assert env.spec.max_episode_steps == 1500 and env.unwrapped.map_name == "zigzag_dists"
    obs, info = env.reset(seed=0)
    assert obs.shape == (10,) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    for k in range(20):
        obs, *_ = env.step(np.array([np.sin(k / 4)], np.float32))
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    sim = env.unwrapped.sim
    lane = sim.get_lane_pos2(sim.cur_pos, sim.cur_angle)
    np.testing.assert_allclose(obs[:3], [lane.dist / 0.3, np.sin(lane.angle_rad), lane.dot_dir], atol=1e-6)
    assert 0.5 < obs[3] < 1.0  # speed / 0.25 m/s: ~0.24 m/s once under way

    u = arrows_state_env.unwrapped
    assert arrows_state_env.spec.max_episode_steps == 500 and u.map_name == "udem1"
    space = arrows_state_env.observation_space
    assert space.shape == (13,) and space.dtype == np.float32
    np.testing.assert_array_equal(space.low, [-2.0] * 10 + [0.0] * 3)
    np.testing.assert_array_equal(space.high, [2.0] * 10 + [1.0] * 3)


@needs_sim
def test_state_steps_render_nothing(state_env, arrows_state_env, lane_env, count_renders):
    for env in (state_env, arrows_state_env):
        env.reset(seed=3)
        for _ in range(10):
            env.step(np.array([0.1], np.float32))
    assert count_renders == []
    assert type(state_env.unwrapped.sim).render_obs(state_env.unwrapped.sim) is None
    lane_env.reset(seed=3)  # the image version renders at reset and at every step: the counter works
    lane_env.step(np.array([0.1], np.float32))
    assert len(count_renders) == 2


@needs_sim
def test_state_render_on_demand_matches_the_image_version(state_env, lane_env, count_renders):
    actions = [np.array([np.sin(k / 5)], np.float32) for k in range(12)]
    for env in (state_env, lane_env):
        env.reset(seed=7)
        for a in actions:
            env.step(a)
    n = len(count_renders)
    rgb = state_env.render()  # the camera image, rendered only now
    assert len(count_renders) == n + 1
    assert rgb.shape == (120, 160, 3) and rgb.dtype == np.uint8
    assert np.array_equal(rgb, lane_env.render())
    assert np.array_equal(state_env.unwrapped.lane_state(), lane_env.unwrapped.lane_state())  # either observation


def _roll(env, seed, actions, options=None):
    """(position, heading, reward, terminated, truncated, offroad) at every step until the episode ends."""
    obs, info = env.reset(seed=seed, options=options)
    out = [(tuple(info["position"]), info["heading"], 0.0, False, False, False)]
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        out.append((tuple(info["position"]), info["heading"], r, terminated, truncated, info["offroad"]))
        if terminated or truncated:
            break
    return out


@needs_sim
def test_state_trajectory_equals_image_trajectory(state_env, lane_env, arrows_state_env, arrows_env):
    """Same seed, same actions: the same poses, rewards and terminations as the image version (to the bit)."""
    rng = np.random.default_rng(0)
    actions = [np.array([a], np.float32) for a in rng.uniform(-1, 1, 200)]
    ended = 0
    for seed in (0, 1, 4):  # 89, 64 and 28 steps, each ended by leaving the road
        a, b = _roll(state_env, seed, actions), _roll(lane_env, seed, actions)
        assert a == b
        ended += a[-1][3] and a[-1][2] == -1.0
    assert ended == 3
    steer = [np.array([0.15 * np.sin(k / 10)], np.float32) for k in range(100)]
    a = _roll(arrows_state_env, 5, steer, {"goal": 2})
    assert a == _roll(arrows_env, 5, steer, {"goal": 2})


@needs_sim
def test_state_seeding_is_reproducible(state_env):
    def roll(seed):
        obs, _ = state_env.reset(seed=seed)
        out = [obs]
        for k in range(15):
            obs, *_ = state_env.step(np.array([np.sin(k / 3)], np.float32))
            out.append(obs)
        return np.stack(out)

    a, b, c = roll(5), roll(6), roll(5)
    assert np.array_equal(a, c) and not np.array_equal(a, b)


@needs_sim
def test_lane_distance_and_angle_signs_when_steering(state_env):
    """From the lane centre on a straight (heading south on zigzag_dists' tile (1, 3)): steering left (+) moves the
    robot left of the lane centre, which the simulator's get_lane_pos2 counts negative (angle too); right, positive.
    The yaw rate is positive turning left; the lane ahead is straight (heading changes 0, no intersection)."""
    start = (1.3 * TS, 3.1 * TS, -np.pi / 2)
    obs, _ = state_env.reset(seed=0, options={"start_pose": start})
    assert abs(obs[0]) < 0.01 and abs(obs[1]) < 1e-3 and obs[2] > 0.999
    np.testing.assert_array_equal(obs[[3, 4]], [0.0, 0.0])  # at rest
    np.testing.assert_allclose(obs[5:], 0.0, atol=1e-3)
    drives = {}
    for steer, sign in ((0.3, -1.0), (-0.3, 1.0)):
        obs, _ = state_env.reset(seed=0, options={"start_pose": start})
        states = []
        for _ in range(40):
            obs, r, terminated, _, _ = state_env.step(np.array([steer], np.float32))
            assert not terminated
            states.append(obs)
        drives[steer] = states = np.stack(states)
        assert sign * obs[0] > 0.2 and sign * obs[1] > 0.5  # ~8 cm off the centre, turned ~35 degrees away
        assert -sign * obs[4] > 0.2  # yaw rate / 2.5 rad/s: > 0 when turning left (0.3 -> 0.66 rad/s)
        dists = states[12:, 0]
        assert np.all(np.sign(dists) == sign) and np.all(sign * np.diff(dists) > 0)
    np.testing.assert_allclose(drives[0.3][:, [0, 1, 4]], -drives[-0.3][:, [0, 1, 4]], atol=2e-3)  # mirror images


def _follow_lane(obs):
    """A linear state-feedback lane follower (signs of STATE_FEATURES; gains picked by hand)."""
    return float(np.clip(1.0 * obs[0] + 2.0 * obs[1] + 1.5 * obs[5] - 0.5 * obs[4], -1.0, 1.0))


@needs_sim
def test_state_suffices_to_drive_and_the_lane_ahead_predicts_the_turns(state_env):
    """The lane follower above keeps zigzag_dists' road for 600 steps (9 tiles, S-bends) on the state alone, and
    the lane's heading change sampled 0.15 m ahead (h_1) matches the robot's own heading change over its next
    0.15 m (~18 steps at 8.2 mm/step): left curves > 0, right curves < 0."""
    obs, info = state_env.reset(seed=0, options={"start_pose": (1.3 * TS, 6.1 * TS, -np.pi / 2)})
    headings, h1, tiles = [], [], set()
    for _ in range(600):
        obs, r, terminated, truncated, info = state_env.step(np.array([_follow_lane(obs)], np.float32))
        assert r == 0.0 and not terminated
        headings.append(info["heading"])
        h1.append(obs[5] * np.pi / 2)
        tiles.add(info["tile"])
    assert len(tiles) >= 8
    turned = np.angle(np.exp(1j * (np.array(headings[18:]) - headings[:-18])))
    h1 = np.array(h1[:-18])
    assert h1.max() > 0.5 and h1.min() < -0.5  # both left and right curves on the way
    assert np.corrcoef(h1, turned)[0, 1] > 0.9
    assert np.median(np.abs(h1 - turned)) < 0.1


@needs_sim
def test_arrows_state_ends_with_the_goal_one_hot_and_nothing_else_tells_the_goal(arrows_state_env):
    """The vector's last 3 entries are the goal one-hot; the first 10 (the lane state) are the same for every goal
    along the same drive, so only the one-hot tells the way. intersection_ahead rises to 1 at the first T."""
    env = arrows_state_env
    drives = {}
    for goal in range(3):
        obs, info = env.reset(seed=2, options={"goal": goal})
        assert obs[-3:].tolist() == [float(k == goal) for k in range(3)]
        states = [obs[:10]]
        for _ in range(70):  # along the start lane into the first T-intersection (3, 3)
            obs, r, terminated, _, info = env.step(np.array([_follow_lane(obs)], np.float32))
            assert not terminated and obs[-3:].tolist() == [float(k == goal) for k in range(3)]
            states.append(obs[:10])
        drives[goal] = np.stack(states)
        assert info["tile"] == (3, 3)
    assert np.array_equal(drives[0], drives[1]) and np.array_equal(drives[0], drives[2])
    near = drives[0][:, 9]
    assert near[0] < near.max() and near[-1] == 1.0 and np.all(np.diff(near) >= 0)
    np.testing.assert_array_equal(drives[0][-1, 5:9], 0.0)  # inside the T the lane-ahead samples go straight on


@needs_sim
def test_arrows_state_reaches_every_goal_with_state_and_goal_only(arrows_state_env):
    """A scripted driver that reads only the state vector: the lane follower, and inside each T-intersection
    (intersection_ahead == 1) a constant turn chosen by the goal one-hot and the count of T's passed."""
    env = arrows_state_env
    turns = {0: (0.3, 0.3), 1: (0.3, -0.7), 2: (-0.7, -0.7)}  # left ~0.6 rad/s, right ~1.5 rad/s
    for goal in range(3):
        obs, _ = env.reset(seed=goal)
        g = int(np.argmax(obs[-3:]))
        passed, inside = -1, False
        while True:
            if obs[9] >= 1.0:
                passed += not inside
                inside = True
                a = turns[g][min(passed, 1)]
            else:
                inside = False
                a = _follow_lane(obs)
            obs, r, terminated, truncated, info = env.step(np.array([a], np.float32))
            if terminated or truncated:
                break
        assert info["success"] and info["goal_reached"] == g and r == 1.0 and not truncated
