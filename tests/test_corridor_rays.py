"""Range-finder observations of the corridor envs (``observation="rays"``) and simulator snapshots."""

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ssoc  # noqa: F401  (registers the ids)
from ssoc.envs import CORRIDOR_IDS, CORRIDOR_RAYS_IDS, MAX_EPISODE_STEPS
from ssoc.envs.corridor import generate_layout
from ssoc.envs.corridor.controller import CenterlineController
from ssoc.envs.corridor.env import CorridorColorEnv, CorridorEnv, CorridorInstructionEnv
from ssoc.envs.corridor.geometry import RayFan, RaySegments, cast_rays
from ssoc.envs.corridor.layout import HEADINGS, Layout, left_of, step

STRAIGHT = Layout.from_text("#######\n#S...E#\n#######", name="straight")  # y in [2, 4], x in [2, 12]


def _place(env, x, y, heading):
    """Move the vehicle of a reset env to a pose through a snapshot; return the observation there."""
    u = env.unwrapped
    state = u.get_state()
    state["pose"] = (x, y, heading)
    state["cell"] = u.layout.cell_at(x, y)
    u.set_state(state)
    return u.current_observation()


def _brute_force_rays(x, y, angles, segments, max_range):
    """Ray distances by a plain Python loop over every (ray, segment) pair."""
    out = []
    for a in angles:
        dx, dy = math.cos(a), math.sin(a)
        best = max_range
        for x0, y0, x1, y1 in segments:
            ex, ey = x1 - x0, y1 - y0
            den = dx * ey - dy * ex
            if den == 0:
                continue
            t = ((x0 - x) * ey - (y0 - y) * ex) / den
            s = ((x0 - x) * dy - (y0 - y) * dx) / den
            if t >= 0 and -1e-12 <= s <= 1 + 1e-12:
                best = min(best, t)
        out.append(best)
    return np.array(out)


def rays_driver(obs, angles, gain=3.0, power=2):
    """Memoryless rays-only steering: towards the mean ray angle, weighted by distance ** power."""
    d = np.asarray(obs[: len(angles)], np.float64) ** power
    phi = float((d * angles).sum() / d.sum())  # positive: more room on the left
    return np.array([np.clip(-gain * phi, -1.0, 1.0)], np.float32)  # positive action steers right


# ------------------------------------------------------------------ registration and API


def test_rays_ids_are_registered_like_the_image_ones():
    assert len(CORRIDOR_RAYS_IDS) == len(CORRIDOR_IDS)
    for env_id in CORRIDOR_RAYS_IDS:
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == MAX_EPISODE_STEPS == gym.spec("ssoc/Corridor-v0").max_episode_steps
        assert spec.kwargs["observation"] == "rays"


@pytest.mark.parametrize("env_id", ["ssoc/CorridorRays-v0", "ssoc/CorridorInstructionRays-v0"])
def test_check_env(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


def test_env_kwargs_rays_on_any_variant_equals_the_rays_id():
    for image_id, rays_id in zip(CORRIDOR_IDS, CORRIDOR_RAYS_IDS, strict=True):
        a, b = gym.make(image_id, observation="rays"), gym.make(rays_id)
        assert a.observation_space == b.observation_space
        oa, _ = a.reset(seed=4)
        ob, _ = b.reset(seed=4)
        for _ in range(5):
            assert np.array_equal(oa, ob)
            oa, *_ = a.step(np.full(1, 0.1, np.float32))
            ob, *_ = b.step(np.full(1, 0.1, np.float32))
        a.close()
        b.close()


@pytest.mark.parametrize(
    "kwargs", [dict(observation="lidar"), dict(n_rays=0), dict(n_rays=2.5), dict(ray_range=0), dict(ray_range="far")]
)
def test_bad_ray_kwargs(kwargs):
    with pytest.raises(ValueError):
        CorridorEnv(**kwargs)


# ------------------------------------------------------------------ geometry


def test_ray_angles_span_the_field_of_view_left_to_right():
    env = CorridorEnv(observation="rays", n_rays=5, fov_deg=90)
    assert np.allclose(np.degrees(env.ray_angles), [36, 18, 0, -18, -36])
    env16 = CorridorEnv(observation="rays")
    a = np.degrees(env16.ray_angles)
    assert a[0] > 0 > a[-1] and np.all(np.diff(a) < 0) and np.allclose(np.diff(a), -90 / 16)
    assert a[0] == pytest.approx(45 - 90 / 32)


def test_rays_match_hand_computed_distances():
    env = CorridorEnv(STRAIGHT, observation="rays", n_rays=5)
    env.reset(seed=0)
    obs = _place(env, 5.0, 3.0, 0.0)  # facing east, 1 m from both long walls, 7 m from the end wall
    d = obs * env.ray_range
    s36, s18 = math.sin(math.radians(36)), math.sin(math.radians(18))
    assert np.allclose(d, [1 / s36, 1 / s18, 7.0, 1 / s18, 1 / s36], atol=1e-6, rtol=0)
    assert obs.dtype == np.float32 and obs[2] == np.float32(7.0 / 8.0)  # the centre ray
    # off-centre and facing west: the centre ray sees the west wall, the left rays the south wall
    obs = _place(env, 4.5, 2.5, math.pi)
    d = obs * env.ray_range
    assert d[2] == pytest.approx(2.5, abs=1e-6)
    assert d[0] == pytest.approx(0.5 / s36, abs=1e-6)  # 216 deg: the south wall
    assert d[4] == pytest.approx(1.5 / s36, abs=1e-6)  # 144 deg: the north wall, before the west one
    # beyond ray_range: clipped at 1
    env.close()
    short = CorridorEnv(STRAIGHT, observation="rays", n_rays=5, ray_range=4.0)
    short.reset(seed=0)
    obs = _place(short, 3.0, 3.0, 0.0)
    assert obs[2] == 1.0 and obs.max() <= 1.0
    short.close()


def test_rays_agree_with_brute_force_on_random_poses():
    env = CorridorEnv(observation="rays")
    env.reset(seed=0)
    lay = env.layout
    walls = env._walls.segments  # the collision test's segments
    rng = np.random.default_rng(1)
    for _ in range(200):
        cell = lay.open_cells[rng.integers(len(lay.open_cells))]
        cx, cy = lay.cell_center(cell)
        x, y, h = cx + rng.uniform(-0.75, 0.75), cy + rng.uniform(-0.75, 0.75), rng.uniform(-math.pi, math.pi)
        obs = _place(env, x, y, h)
        ref = _brute_force_rays(x, y, h + env.ray_angles, walls, env.ray_range) / env.ray_range
        assert np.allclose(obs, ref, atol=1e-6, rtol=0)
    env.close()


def test_cast_rays_edge_cases():
    seg = np.array([[0.0, -1.0, 0.0, 1.0], [2.0, -1.0, 2.0, 1.0]])  # two vertical walls
    dist, idx = cast_rays(1.0, 0.0, [0.0, math.pi, math.pi / 2], seg, 5.0)
    assert dist.tolist() == [1.0, 1.0, 5.0] and idx.tolist() == [1, 0, -1]  # parallel ray: no hit
    # through the end point exactly, and just past it
    dist, idx = cast_rays(1.0, 0.0, [math.atan2(1.0, 1.0), math.atan2(1.001, 1.0)], seg, 5.0)
    assert dist[0] == pytest.approx(math.sqrt(2)) and idx[0] == 1 and idx[1] == -1
    # a ray along a segment's own line (0/0) and a fan with no segments
    dist, idx = cast_rays(0.0, -3.0, [math.pi / 2], seg, 5.0)
    assert dist.tolist() == [5.0] and idx.tolist() == [-1]
    d, i = RayFan([0.0, 1.0], 3.0).cast(0.0, 0.0, 0.0, RaySegments(np.zeros((0, 4))))
    assert d.tolist() == [3.0, 3.0] and i.tolist() == [-1, -1]


def test_rays_hit_the_episode_gates():
    env = CorridorColorEnv(observation="rays", n_rays=3)
    lay = env.layout
    for seed in range(20):
        env.reset(seed=seed)
        if env.plan.gates:
            break
    a, b = sorted(env.plan.gates)[0]
    d = next(d for d in range(4) if step(a, d) == b)
    obs = _place(env, *lay.cell_center(a), HEADINGS[d])
    assert obs[1] * env.ray_range == pytest.approx(lay.cell_size / 2, abs=1e-6)  # the gate, half a cell ahead
    open_env = CorridorEnv(lay, observation="rays", n_rays=3)  # the same layout without gates
    open_env.reset(seed=0)
    assert _place(open_env, *lay.cell_center(a), HEADINGS[d])[1] * env.ray_range > lay.cell_size
    env.close()
    open_env.close()


# ------------------------------------------------------------------ vector layout


def test_goal_variants_append_the_one_hot():
    env = gym.make("ssoc/CorridorInstructionRays-v0")
    assert env.observation_space.shape == (16 + 3,)
    for g in range(3):
        obs, info = env.reset(seed=0, options={"instruction": g})
        assert info["instruction"] == g and obs[16:].tolist() == np.eye(3)[g].tolist()
        obs, *_ = env.step(np.zeros(1, np.float32))
        assert obs[16:].tolist() == np.eye(3)[g].tolist()
    env.close()
    env = gym.make("ssoc/CorridorArrowsRays-v0", n_rays=8)
    obs, info = env.reset(seed=1)
    assert obs.shape == (8 + 2,) and obs[8:].tolist() == np.eye(2)[info["goal"]].tolist()
    env.close()


def test_colour_channels_mark_the_cue_faces():
    env = CorridorColorEnv(observation="rays", n_rays=5)
    assert env.observation_space.shape == (15,)
    env.reset(seed=0)
    lay = env.layout
    checked = 0
    for (r, c, d), style in env.plan.face_styles.items():
        obs = _place(env, *lay.cell_center((r, c)), HEADINGS[d])  # centre ray: the face, 1 m ahead
        assert obs[2] * env.ray_range == pytest.approx(lay.cell_size / 2, abs=1e-6)
        assert (obs[5 + 2], obs[10 + 2]) == ((1.0, 0.0) if style == "green" else (0.0, 1.0))
        checked += 1
    assert checked >= 2
    # a plain wall: no colour
    obs = _place(env, *lay.cell_center(env.plan.start), env.plan.heading + math.pi)
    assert obs[5:].sum() == 0
    env.close()


def test_colour_channels_agree_with_the_faces_hit_on_random_poses():
    env = CorridorColorEnv(observation="rays")
    lay, n = env.layout, env.n_rays
    vec = ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))  # direction d from a cell to its side d
    rng = np.random.default_rng(3)
    colored = 0
    for seed in range(6):
        env.reset(seed=seed)
        styles = env.plan.face_styles
        for _ in range(60):
            # poses in the cells next to the cue faces, so that many rays see a cue
            r, c, _d = list(styles)[rng.integers(len(styles))]
            cell = (r + rng.integers(-1, 2), c + rng.integers(-1, 2))
            if not lay.is_open(cell):
                continue
            cx, cy = lay.cell_center(cell)
            x, y, h = cx + rng.uniform(-0.7, 0.7), cy + rng.uniform(-0.7, 0.7), rng.uniform(-math.pi, math.pi)
            obs = _place(env, x, y, h)
            for i, a in enumerate(h + env.ray_angles):
                want = 0.0, 0.0
                dist = float(obs[i]) * env.ray_range
                hx, hy = x + dist * math.cos(a), y + dist * math.sin(a)
                for fr, fc, fd in lay.wall_faces:
                    x0, y0, x1, y1 = lay.face_segment((fr, fc), fd)
                    inside = min(x0, x1) - 1e-4 <= hx <= max(x0, x1) + 1e-4
                    inside &= min(y0, y1) - 1e-4 <= hy <= max(y0, y1) + 1e-4
                    facing = vec[fd][0] * math.cos(a) + vec[fd][1] * math.sin(a) > 0
                    if obs[i] < 1 and inside and facing:
                        if min(abs(hx - x0) + abs(hy - y0), abs(hx - x1) + abs(hy - y1)) < 1e-3:
                            want = None  # at a face's corner: either face
                            break
                        st = styles.get((fr, fc, fd))
                        want = (float(st == "green"), float(st == "red"))
                        break
                if want is not None:
                    assert (obs[n + i], obs[2 * n + i]) == want, (seed, i, x, y, h)
                    colored += want != (0.0, 0.0)
    assert colored > 100
    env.close()


def test_colour_cue_shows_on_the_cue_side_before_the_junction():
    env = gym.make("ssoc/CorridorColorRays-v0")
    n = env.unwrapped.n_rays
    seen = set()
    for seed in range(8):
        obs, _ = env.reset(seed=seed)
        u = env.unwrapped
        j = u.plan.junctions[0]
        driver = CenterlineController(env)
        cx, cy = u.layout.cell_center(j.cell)
        while math.hypot(u.pose[0] - cx, u.pose[1] - cy) > 2.5 * u.layout.cell_size:
            obs, _, term, trunc, _ = env.step(driver.act())
            assert not (term or trunc)
        mine = obs[n : 2 * n] if j.color == "green" else obs[2 * n : 3 * n]
        other = obs[2 * n : 3 * n] if j.color == "green" else obs[n : 2 * n]
        assert mine.sum() >= 2 and other.sum() == 0
        on_left = np.flatnonzero(mine).mean() < (n - 1) / 2
        assert on_left == (j.cue_side == left_of(j.heading)), seed
        seen.add((j.color, on_left))
    assert len(seen) >= 3
    env.close()


# ------------------------------------------------------------------ no rendering


def test_no_panda3d_in_rays_mode_until_render():
    code = (
        "import sys, numpy as np, gymnasium as gym, ssoc\n"
        "env = gym.make('ssoc/CorridorColorRays-v0', render_mode='rgb_array')\n"
        "for seed in range(3):\n"
        "    env.reset(seed=seed)\n"
        "    for _ in range(20):\n"
        "        _, _, term, trunc, _ = env.step(env.action_space.sample())\n"
        "        if term or trunc: break\n"
        "env.unwrapped.top_down()\n"
        "assert env.unwrapped._renderer is None\n"
        "assert not any(m.startswith('panda3d') for m in sys.modules), 'panda3d imported'\n"
        "frame = env.render()\n"
        "assert frame.shape == (240, 426, 3) and 'panda3d.core' in sys.modules\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_render_in_rays_mode_shows_the_current_state():
    kw = dict(render_mode="rgb_array", render_size=(60, 100))
    rays, image = CorridorColorEnv(observation="rays", **kw), CorridorColorEnv(**kw)
    rays.reset(seed=3)
    image.reset(seed=3)
    assert rays._renderer is None
    driver = CenterlineController(image)
    for k in range(40):
        if k in (0, 5, 39):
            assert np.array_equal(rays.render(), image.render())
        a = driver.act()
        rays.step(a)
        image.step(a)
    rays.reset(seed=5)  # a new plan (cues, gates): the lazily made renderer follows
    image.reset(seed=5)
    assert np.array_equal(rays.render(), image.render())
    rays.close()
    image.close()


# ------------------------------------------------------------------ snapshots


def _trace(env, actions):
    """Step through ``actions`` (resetting after each episode end); everything the env returned."""
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            obs, info = env.reset()
            out.append((obs, info))
    return out


def _same(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("env_id", ["ssoc/CorridorRays-v0", "ssoc/CorridorColorRays-v0", "ssoc/CorridorArrowsRays-v0"])
def test_snapshot_round_trip_is_bit_identical(env_id):
    env = gym.make(env_id).unwrapped
    env.reset(seed=7)
    rng = np.random.default_rng(0)
    for _ in range(3):
        env.step(rng.uniform(-0.3, 0.3, 1).astype(np.float32))
    state = env.get_state()
    obs0 = env.current_observation()
    actions = [rng.uniform(-1, 1, 1).astype(np.float32) for _ in range(80)]  # several episodes and resets
    ref = _trace(env, actions)
    assert sum(len(x) == 2 for x in ref) >= 2  # crossed resets: the RNG state was restored too
    env.set_state(state)
    assert _same(env.current_observation(), obs0)
    assert _same(_trace(env, actions), ref)
    # restore again (the snapshot is not consumed) and into a fresh env that was never reset
    env.set_state(state)
    assert _same(_trace(env, actions[:20]), _trace_prefix(ref, 20))
    fresh = gym.make(env_id).unwrapped
    fresh.set_state(state)
    assert _same(fresh.current_observation(), obs0)
    assert _same(_trace(fresh, actions), ref)
    env.close()
    fresh.close()


def _trace_prefix(ref, n_actions):
    """The prefix of a trace produced by its first ``n_actions`` actions."""
    out, k = [], 0
    for item in ref:
        if len(item) == 5:
            if k == n_actions:
                break
            k += 1
        out.append(item)
    return out


def test_snapshot_round_trip_image_mode():
    env = CorridorInstructionEnv()
    env.reset(seed=2)
    env.step(np.full(1, 0.1, np.float32))
    state = env.get_state()
    first = env.current_observation()
    actions = [np.full(1, a, np.float32) for a in (0.0, 0.4, -0.2, 0.0, 0.3)]
    ref = _trace(env, actions)
    env.set_state(state)
    assert _same(env.current_observation(), first)
    assert _same(_trace(env, actions), ref)
    env.close()


def test_snapshot_done_state_and_terminal_step():
    env = CorridorEnv(STRAIGHT, observation="rays")
    env.reset(seed=0)
    for _ in range(30):
        _, _, term, _, info = env.step(np.zeros(1, np.float32))
        if term:
            break
    assert info["success"]  # drove straight to the end
    done = env.get_state()
    assert done["done"]
    env.reset(seed=1)
    env.set_state(done)
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step(np.zeros(1, np.float32))
    env.reset()  # the restored RNG draws the next episode as the original would have
    env.close()


def test_snapshot_random_layouts_switch_back():
    kw = dict(observation="rays", layout="random", layout_seeds=[3, 4, 5, 6])
    env = CorridorEnv(**kw)
    env.reset(seed=0)
    seed0 = env.layout_seed
    state = env.get_state()
    ref = _trace(env, [np.zeros(1, np.float32)] * 3)
    while env.layout_seed == seed0:
        env.reset()
    env.set_state(state)
    assert env.layout_seed == seed0
    assert _same(_trace(env, [np.zeros(1, np.float32)] * 3), ref)
    other = CorridorEnv(**kw, layout_cache=0)  # never saw that layout: takes it from the snapshot
    other.set_state(state)
    assert _same(_trace(other, [np.zeros(1, np.float32)] * 3), ref)
    # what cannot be restored
    with pytest.raises(ValueError, match="fixed layout"):
        CorridorEnv(observation="rays").set_state(state)
    with pytest.raises(ValueError, match="layout_kwargs"):
        CorridorEnv(observation="rays", layout="random", layout_kwargs={"size": (6, 8)}).set_state(state)
    fixed = CorridorEnv(observation="rays")
    fixed.reset(seed=0)
    with pytest.raises(ValueError, match="different layout"):
        CorridorEnv(STRAIGHT, observation="rays").set_state(fixed.get_state())
    with pytest.raises(ValueError, match="task"):
        CorridorColorEnv(observation="rays").set_state(fixed.get_state())
    with pytest.raises(ValueError, match="snapshot"):
        fixed.set_state({"pose": (0, 0, 0)})
    for e in (env, other, fixed):
        e.close()


# ------------------------------------------------------------------ one ray frame is enough to drive


@pytest.mark.parametrize("start", [0, 1])
def test_rays_only_reactive_driver_completes_the_twisty_maze(start):
    """A memoryless controller on the current ray frame alone (K = 1) drives the default maze end to end."""
    env = gym.make("ssoc/CorridorRays-v0")
    angles = env.unwrapped.ray_angles
    obs, info = env.reset(seed=0, options={"start": start})
    assert env.unwrapped.layout.name == "twisty"
    for _ in range(MAX_EPISODE_STEPS):
        obs, reward, term, trunc, info = env.step(rays_driver(obs, angles))
        if term or trunc:
            break
    assert info["success"] and not info["collision"] and reward == 0.0
    assert 380 <= info["step"] <= 440  # the scripted centre-line driver needs 424
    env.close()


def test_rays_only_reactive_driver_completes_random_layouts():
    for seed in range(6):
        env = CorridorEnv(generate_layout(seed, "plain"), observation="rays")
        for start in range(len(env.layout.starts)):
            obs, _ = env.reset(seed=0, options={"start": start})
            for _ in range(MAX_EPISODE_STEPS):
                obs, _, term, _, info = env.step(rays_driver(obs, env.ray_angles))
                if term:
                    break
            assert info["success"], (seed, start, info["step"])
        env.close()


# ------------------------------------------------------------------ presets


def test_rays_presets_and_a_tiny_training_run(tmp_path):
    from conftest import train_tiny_rays_ssoc
    from ssoc.presets import DEFAULT_PRESET_FOR_ENV, build_config

    for name, algo in [("corridor-rays", "ssoc"), ("corridor-rays-sac", "sac"), ("corridor-rays-soc", "soc")]:
        cfg = build_config(name)
        assert (cfg.env, cfg.algo, cfg.frame_stack, cfg.encoder) == ("ssoc/CorridorRays-v0", algo, 0, "mlp")
        assert cfg.max_options == 3 and cfg.eval_every == 5000
        assert cfg.option_max_steps >= cfg.steps  # the paper's stop rule alone (alpha < alpha_min)
        assert (cfg.lr, cfg.batch_size, cfg.buffer_size, cfg.alpha_min) == (3e-4, 16, 10_000, 0.1)  # Table I
    composition = build_config("corridor-rays-random")
    assert composition.env_kwargs == {"layout": "random"} and composition.alpha_min == 0.5
    assert composition.refit_first_beta and build_config("corridor-rays-random-sac").algo == "sac"
    assert DEFAULT_PRESET_FOR_ENV["ssoc/CorridorRays-v0"] == "corridor-rays"
    # the larger buffer D: the same settings but every beta refit on 5000 rollout transitions
    for base, d5000 in [("corridor-rays-random", "corridor-rays-random-d5000"), ("corridor", "corridor-d5000")]:
        a, b = build_config(base).to_dict(), build_config(d5000).to_dict()
        changed = {k for k in a if a[k] != b[k]}
        assert changed <= {"refit_first_beta", "bce_rollout_transitions", "steps"}
        assert b["refit_first_beta"] and b["bce_rollout_transitions"] == 5000
    # the earlier betas retrained: the d5000 settings plus 2000 BCE steps and the two earlier-beta choices
    for base, new in [
        ("corridor-rays-random-d5000", "corridor-rays-random-earlier-betas"),
        ("corridor-d5000", "corridor-earlier-betas"),
    ]:
        a, b = build_config(base).to_dict(), build_config(new).to_dict()
        changed = {k for k in a if a[k] != b[k]}
        allowed = {"bce_steps", "earlier_beta_td", "refit_earlier_betas", "steps", "option_max_steps"}
        assert changed <= allowed | {"option_idle_steps", "refit_check_episodes"}
        assert b["earlier_beta_td"] and b["refit_earlier_betas"] and b["bce_steps"] == 2000
        assert b["refit_check_episodes"] == 10
        # the alpha_min rule alone (no step budget), with an idle option ended after the rays' budget
        pixels = not new.startswith("corridor-rays")
        assert not pixels or (b["option_max_steps"] >= b["steps"] and b["option_idle_steps"] == 200_000)
    # the recipe with the buffer-D anchor: the earlier-betas settings plus the anchor and the alpha_min rule alone
    for base, new in [
        ("corridor-rays-random-earlier-betas", "corridor-rays-random-anchored"),
        ("corridor-earlier-betas", "corridor-anchored"),
    ]:
        a, b = build_config(base).to_dict(), build_config(new).to_dict()
        changed = {k for k in a if a[k] != b[k]}
        assert changed <= {"earlier_beta_anchor", "steps", "option_max_steps", "option_idle_steps", "refit_check_scope"}
        assert b["earlier_beta_anchor"] == 1.0 and b["earlier_beta_td"] and b["refit_check_scope"] == "per_level"
        assert b["option_max_steps"] >= b["steps"] and b["option_idle_steps"] == 200_000
    assert (train_tiny_rays_ssoc(tmp_path / "run") / "summary.json").is_file()


def test_start_heading_jitter_turns_the_start_within_its_bound():
    """start_heading_jitter_deg: each reset turns the start heading by a seeded uniform draw within +-J degrees
    and moves nothing else; J = 0 (the paper's fixed starts) draws nothing, so its episodes are those of before."""
    plain = gym.make("ssoc/CorridorRays-v0", start=0).unwrapped
    jittered = gym.make("ssoc/CorridorRays-v0", start=0, start_heading_jitter_deg=5.0).unwrapped
    plain.reset(seed=3)
    x0, y0, h0 = plain.pose
    turns = []
    for seed in range(20):
        jittered.reset(seed=seed)
        x, y, h = jittered.pose
        assert (x, y) == (x0, y0)
        turns.append(math.degrees(math.remainder(h - h0, 2 * math.pi)))
        assert -math.pi <= h <= math.pi
    assert max(abs(t) for t in turns) <= 5.0 and len({round(t, 9) for t in turns}) == 20
    jittered.reset(seed=7)
    again = jittered.pose
    jittered.reset(seed=7)
    assert jittered.pose == again  # seeded
    env = gym.make("ssoc/CorridorRays-v0").unwrapped
    for seed in range(5):  # J = 0: the reset draws the start cell and nothing more
        env.reset(seed=seed)
        ref = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
        ref.integers(len(env.layout.starts))
        assert env.np_random.bit_generator.state == ref.bit_generator.state
        jittered.reset(seed=seed)  # its start is fixed (start=0): one draw, the turn
        ref = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
        ref.uniform(-1.0, 1.0)
        assert jittered.np_random.bit_generator.state == ref.bit_generator.state
    for bad in (-1.0, 46.0, True, "3"):
        with pytest.raises(ValueError, match="start_heading_jitter_deg must be a number in"):
            gym.make("ssoc/CorridorRays-v0", start_heading_jitter_deg=bad)


def test_vehicle_from_a_json_dict_drives_faster():
    """env_kwargs come from JSON: ``vehicle`` may be a dict of VehicleParams fields; a bad field is a ValueError."""
    fast = gym.make("ssoc/CorridorRays-v0", vehicle={"speed": 4.0})
    slow = gym.make("ssoc/CorridorRays-v0")
    for env in (fast, slow):
        env.reset(seed=0)
        env.step(np.zeros(1, np.float32))
    assert fast.unwrapped.vehicle.speed == 4.0
    assert fast.unwrapped._distance == pytest.approx(2 * slow.unwrapped._distance)
    with pytest.raises(ValueError, match="vehicle"):
        gym.make("ssoc/CorridorRays-v0", vehicle={"sped": 4.0})
