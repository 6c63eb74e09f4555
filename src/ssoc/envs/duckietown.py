"""Gym-Duckietown as the paper uses it: ``ssoc/Duckietown-v0`` (stay on the road) and ``ssoc/DuckietownArrows-v0``.

The simulator is the real one, PyPI ``duckietown-gym-daffy`` (6.1.34), rendering headless through EGL + Mesa.
It pins an old numpy (``numpy==1.23.5``, ``pyglet==1.5.31``, ``opencv-python<4.11``), so it is installed in a
separate virtualenv, ``.venv-duckietown`` (``make duckietown``; see ``docs/envs.md``). Its licence ("Duckietown
Software Terms of Use") forbids commercial use: ``ssoc`` never vendors its code, maps or assets, it only calls
the installed package. This module never imports torch or the agents.

``ssoc/Duckietown-v0`` (:class:`DuckietownEnv`):

- **Map**: ``zigzag_dists``, a closed loop of 14 curve and 12 straight tiles, several curves back to back
  (S-bends with no straight tile between: the paper's "multiple immediate turns"), with buses and trucks beside
  the road as distractors. Each episode starts at a random pose in a random drivable tile (the simulator's own
  sampler: within +-60 degrees of the lane direction). Domain randomisation is off by default (``domain_rand=False``;
  the paper does not mention it), so a seed fixes the episode.
- **Action**: ``Box(-1, 1, (1,))``, the steering value (the policy's tanh output). It is scaled by
  ``steer_scale`` = 5 (as the paper) and sent, with a constant forward ``speed`` = 0.35, as the simulator's
  ``DuckietownEnv`` action ``(velocity, steering)``, which turns them into the two wheel duty cycles
  ``(v -+ 0.5 * steering * wheel_distance) / wheel_radius / k``. Measured: ``speed`` 0.35 drives at about
  0.24 m/s (8 mm per step at 30 steps/s); steering 5 turns at about 2.2 rad/s, 1 at 0.44 rad/s, so +-5 covers
  the sharpest curve (about 1.3 rad/s needed) with margin.
- **Reward**: ``-1`` when the robot leaves the road, i.e. when the simulator reports an invalid pose (its
  ``step`` returns done with reward -1000 and ``info['Simulator']['msg']`` "... invalid pose": the centre, a
  wheel or the front point is off the drivable tiles, or the robot hits an object), and the episode ends there
  (``terminated``); ``0`` on every other step. The simulator's own shaped reward is discarded. The time limit
  (1500 steps, 50 s of driving) truncates.
- **Observation**: the 160x120 RGB camera image, converted to gray (BT.601, :func:`ssoc.envs.wrappers.rgb_to_gray`)
  and cropped to rows 30..119: row 30 lies at the horizon, so the top 30 rows show the sky and the parts of
  objects higher than the camera (0.108 m: houses, trees, the upper half of signs), while the road lies in the
  rows kept, leaving ``(90, 160, 1)`` ``uint8``. ``render()`` (``render_mode="rgb_array"``) returns the RGB image.

``ssoc/DuckietownArrows-v0`` (:class:`DuckietownArrowsEnv`): see its docstring.

``ssoc/DuckietownState-v0`` and ``ssoc/DuckietownArrowsState-v0`` (``observation="state"`` on either class): the
same simulator, actions, rewards, terminations, time limits and seeding, observing a small ``float32`` vector of
the robot's lane-relative state instead of the camera image (:data:`STATE_FEATURES`). The simulator is then a
subclass whose ``render_obs`` returns ``None``, so neither ``reset`` nor ``step`` renders anything: the simulator's
own ``step`` still runs its physics (``update_physics``), pose check (``_valid_pose``) and done signal; only its
camera image and its shaped reward (which the env discards) are skipped. ``render()`` renders the camera image on
demand. The state versions step ~3-5x as fast as the image versions (``docs/envs.md``).

Speed: about 150-200 steps/s on one core (``PYGLET_DEBUG_GL=0`` is set before pyglet is imported; it turns off
pyglet's per-call GL error checks). Keep one simulator per process: they share one OpenGL context.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ssoc.envs.external import DUCKIETOWN_INSTALL, MissingExtraError
from ssoc.envs.wrappers import rgb_to_gray

__all__ = ["STATE_FEATURES", "DuckietownArrowsEnv", "DuckietownEnv", "import_simulator"]

CAMERA_WIDTH, CAMERA_HEIGHT = 160, 120
CROP_TOP = 30  # rows 0..29 are sky / horizon
REWARD_INVALID_POSE = -1000  # gym_duckietown.simulator.REWARD_INVALID_POSE
OBSERVATIONS = ("image", "state")
INTERSECTIONS = ("3way", "4way")  # tile kinds where the lane-ahead samples stop following a lane

# The state observation (observation="state"): index -> meaning, each scaled to roughly [-1, 1].
LANE_DIST_SCALE = 0.3  # metres: a straight tile spans -0.41..+0.18 m around the right lane's centre (right > 0)
SPEED_SCALE = 0.25  # m/s: speed 0.35 settles at 0.245 m/s
YAW_RATE_SCALE = 2.5  # rad/s: steering +-5 settles at +-2.23 rad/s
HEADING_SCALE = math.pi / 2  # a quarter turn of the lane ahead reads 1
LOOKAHEAD_STEP = 0.15  # metres between the lane samples ahead
LOOKAHEAD_N = 4  # samples at 0.15, 0.30, 0.45, 0.60 m ahead (~2.5 s of driving)
LOOKAHEAD_SCAN_N = 3  # the path ahead is checked for intersections every 0.05 m
STATE_FEATURES: tuple[str, ...] = (
    "lane_dist",  # get_lane_pos2's signed distance from the lane centre (> 0: right of it) / LANE_DIST_SCALE
    "lane_angle_sin",  # sin of its angle_rad, the heading relative to the lane direction (> 0: pointing right)
    "lane_angle_cos",  # its cosine (get_lane_pos2's dot_dir)
    "speed",  # forward velocity (the dynamics' state) / SPEED_SCALE
    "yaw_rate",  # angular velocity (> 0: turning left) / YAW_RATE_SCALE
    *(f"lane_heading_ahead_{k}" for k in range(1, LOOKAHEAD_N + 1)),  # lane heading change k * 0.15 m ahead
    "intersection_ahead",  # 1 - (distance to the first intersection tile ahead) / 0.65 m; 1 inside, 0 none
)
INTERSECTION_RANGE = LOOKAHEAD_N * LOOKAHEAD_STEP + LOOKAHEAD_STEP / LOOKAHEAD_SCAN_N  # 0.65 m
I_AHEAD, I_INTERSECTION = 5, 5 + LOOKAHEAD_N  # indices of h_1 and of intersection_ahead
STATE_BOUND = 2.0  # every lane feature is clipped to [-2, 2] (random drives stayed within [-1.6, 1.6])


def import_simulator() -> Any:
    """The simulator's ``DuckietownEnv`` class; raises :class:`MissingExtraError` where it is not installed.

    Sets ``PYGLET_DEBUG_GL=0`` (unless the user set it) before pyglet is first imported, silences the
    simulator's per-step debug logging and the import-time banners of gym 0.26 and pyglet.
    """
    os.environ.setdefault("PYGLET_DEBUG_GL", "0")
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            from gym_duckietown.envs import DuckietownEnv as Sim
    except ImportError as e:
        raise MissingExtraError(
            f"the Duckietown environments need the gym-duckietown simulator ({e}): {DUCKIETOWN_INSTALL}"
        ) from e
    except Exception as e:  # e.g. numpy 2 in the main venv: the simulator fails while importing
        raise MissingExtraError(
            f"the gym-duckietown simulator failed to import ({type(e).__name__}: {e}); it needs numpy 1.x: "
            f"{DUCKIETOWN_INSTALL}"
        ) from e
    for name in ("gym-duckietown", "duckietown_world", "dt-world", "zuper_typing", "aido_schemas"):
        logging.getLogger(name).setLevel(logging.WARNING)
    _cache_texture_lookup()
    return Sim


def _cache_texture_lookup() -> None:
    """Memoise the simulator's texture-file lookup (a speed-up only; the results are unchanged).

    ``Simulator.reset`` calls ``duckietown_world.get_texture_file`` for every tile, and each call scans the
    package's whole resource list with ``str.endswith`` (~3.5 ms): ~280 ms of the ~290 ms of a reset on
    ``zigzag_dists`` (81 tiles). The list of files shipped with the package does not change while it runs.
    """
    import functools

    import gym_duckietown.simulator as simulator

    if getattr(simulator.get_texture_file, "_ssoc_cached", False):
        return
    lookup = functools.lru_cache(maxsize=None)(lambda name: tuple(original(name)))
    original = simulator.get_texture_file

    def get_texture_file(tex_name: str) -> list:
        return list(lookup(tex_name))

    get_texture_file._ssoc_cached = True  # type: ignore[attr-defined]
    simulator.get_texture_file = get_texture_file


_STATE_SIMULATORS: dict[type, type] = {}


def _state_simulator(sim_cls: type) -> type:
    """A subclass of the simulator class whose ``render_obs`` does nothing (returns ``None``).

    The simulator's ``reset`` and ``step`` end with ``render_obs`` (the camera image through OpenGL); the subclass
    skips that, and the shaped reward that ``step`` computes for a valid pose (``compute_reward``, discarded by
    the env: its reward comes from the pose check alone). The physics, the pose check, the done signal and the
    random draws are the simulator's own. ``camera_image`` is the original ``render_obs``, for ``render()``.
    """
    if sim_cls not in _STATE_SIMULATORS:

        class StateSimulator(sim_cls):  # type: ignore[misc, valid-type]
            def render_obs(self, segment: bool = False) -> None:
                return None

            def compute_reward(self, pos: Any, angle: float, speed: float) -> float:
                return 0.0  # the shaped reward of a valid pose, which the env discards (~0.4 ms a step)

            def camera_image(self, segment: bool = False) -> np.ndarray:
                return super().render_obs(segment=segment)

        StateSimulator.__name__ = StateSimulator.__qualname__ = f"State{sim_cls.__name__}"
        _STATE_SIMULATORS[sim_cls] = StateSimulator
    return _STATE_SIMULATORS[sim_cls]


def _heading(tangent: np.ndarray) -> float:
    """The simulator's heading angle of a direction ``(x, y, z)`` (0 towards +x, pi/2 towards -z)."""
    return math.atan2(-float(tangent[2]), float(tangent[0]))


def _wrap(angle: float) -> float:
    return math.remainder(angle, 2 * math.pi)


class DuckietownEnv(gym.Env):
    """Lane keeping in Gym-Duckietown with the paper's sparse reward (``-1`` off the road, else ``0``).

    Args:
        map_name: a map shipped with ``duckietown-world`` (default ``zigzag_dists``).
        render_mode: ``None`` or ``"rgb_array"`` (the 160x120 RGB camera image).
        speed: constant forward velocity command of the simulator's ``(velocity, steering)`` action.
        steer_scale: the steering command is ``steer_scale * action``.
        domain_rand: the simulator's domain randomisation (lighting, colours, camera, optional objects).
        frame_rate: simulated steps per second (the simulator's default, 30).
        accept_start_angle_deg: random starts are at most this far from the lane direction.
        crop_rows: ``(start, stop)`` camera rows kept (default ``(30, 120)``: the sky and horizon are dropped).
        observation: ``"image"`` (the gray camera image) or ``"state"`` (the vector :data:`STATE_FEATURES`, no
            rendering; ids ``ssoc/DuckietownState-v0`` and ``ssoc/DuckietownArrowsState-v0``).

    State observation, ``Box(-2, 2, (10,), float32)`` (see :meth:`lane_state`): ``[lane_dist / 0.3 m,
    sin(lane_angle), cos(lane_angle), speed / 0.25 m/s, yaw_rate / 2.5 rad/s, h_1 .. h_4, intersection_ahead]``,
    with ``lane_dist``, ``lane_angle`` the simulator's ``get_lane_pos2`` (> 0: right of the lane centre /
    pointing right of the lane direction), ``h_k`` the lane's heading change ``k * 0.15`` m ahead along its
    curve over pi/2 (a left curve > 0; ``yaw_rate`` > 0 turning left) and ``intersection_ahead`` how near the
    next intersection tile is.

    ``reset(options={"start_pose": (x, z, heading)})`` starts the episode at that pose (metres, radians, the
    simulator's frame: heading 0 drives towards +x, pi/2 towards -z) instead of a random one.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}
    default_map: str = "zigzag_dists"

    def __init__(
        self,
        map_name: str | None = None,
        render_mode: str | None = None,
        speed: float = 0.35,
        steer_scale: float = 5.0,
        domain_rand: bool = False,
        frame_rate: int = 30,
        accept_start_angle_deg: float = 60.0,
        crop_rows: tuple[int, int] = (CROP_TOP, CAMERA_HEIGHT),
        observation: str = "image",
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        Sim = import_simulator()
        from gym_duckietown.exceptions import NotInLane

        self._not_in_lane = NotInLane
        self.observation = observation
        if observation == "state":
            Sim = _state_simulator(Sim)
        self.render_mode = render_mode
        self.map_name = map_name or self.default_map
        self.speed = float(speed)
        self.steer_scale = float(steer_scale)
        r0, r1 = (int(r) for r in crop_rows)
        if not 0 <= r0 < r1 <= CAMERA_HEIGHT:
            raise ValueError(f"crop_rows must satisfy 0 <= start < stop <= {CAMERA_HEIGHT}, got {crop_rows}")
        self.crop_rows = (r0, r1)
        with contextlib.redirect_stdout(io.StringIO()):
            self.sim = Sim(
                map_name=self.map_name,
                domain_rand=bool(domain_rand),
                camera_width=CAMERA_WIDTH,
                camera_height=CAMERA_HEIGHT,
                frame_rate=frame_rate,
                accept_start_angle_deg=accept_start_angle_deg,
                max_steps=2**62,  # the Gymnasium TimeLimit truncates, not the simulator
                seed=0,
            )
        self._setup_map()
        self._map_start = (self.sim.user_tile_start, self.sim.start_pose)  # (None, None): random starts
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.image_space = spaces.Box(0, 255, shape=(r1 - r0, CAMERA_WIDTH, 1), dtype=np.uint8)
        n = len(STATE_FEATURES)
        self.state_space = spaces.Box(-STATE_BOUND, STATE_BOUND, shape=(n,), dtype=np.float32)
        self.observation_space = self._make_observation_space()
        self._rgb: np.ndarray | None = None
        self._steps = 0
        self._done = True
        self._started = False  # reset() was called

    # ------------------------------------------------------------------ hooks for the arrow variant
    def _setup_map(self) -> None:
        pass

    def _make_observation_space(self) -> spaces.Space:
        return self.state_space if self.observation == "state" else self.image_space

    def _before_reset(self, options: dict[str, Any] | None) -> None:
        """Called before the simulator's reset (e.g. to set its start pose)."""

    def _after_reset(self, options: dict[str, Any] | None) -> np.ndarray | None:
        """Called after the simulator's reset; may return a re-rendered first camera image."""
        return None

    def _observe(self, rgb: np.ndarray | None) -> Any:
        return self.lane_state() if self.observation == "state" else self._image(rgb)

    def _outcome(self, offroad: bool) -> tuple[float, bool, dict[str, Any]]:
        """(reward, terminated, extra info) of a step."""
        return (-1.0 if offroad else 0.0), offroad, {}

    # ------------------------------------------------------------------ helpers
    def _set_start_pose(self, x: float, z: float, heading: float) -> None:
        """Start the next episode at ``(x, z)`` metres, ``heading`` radians (the simulator's frame and its own
        start-pose mechanism, so its dynamics state is initialised there)."""
        ts = self.sim.road_tile_size
        i, j = int(x // ts), int(z // ts)
        self.sim.user_tile_start = (i, j)
        self.sim.start_pose = [[float(x) - i * ts, 0.0, float(z) - j * ts], float(heading)]

    def _reset_gl_matrix(self) -> None:
        """Load the identity modelview matrix before the simulator's ``reset``.

        ``reset`` sets the light with ``glLightfv(GL_POSITION)``, which OpenGL transforms by the *current*
        modelview matrix: whatever camera pose the previous frame left behind. Without this, the lighting of
        an episode (and so every pixel) depends on the last frame of the episode before it, and a seeded reset
        is not reproducible. The identity is the matrix a fresh simulator has at its first reset.
        """
        from pyglet import gl

        self.sim.shadow_window.switch_to()
        gl.glMatrixMode(gl.GL_MODELVIEW)
        gl.glLoadIdentity()

    def _image(self, rgb: np.ndarray) -> np.ndarray:
        r0, r1 = self.crop_rows
        return rgb_to_gray(np.ascontiguousarray(rgb[r0:r1]))

    def lane_state(self) -> np.ndarray:
        """The state observation of the current pose (:data:`STATE_FEATURES`), computed without rendering (with
        either ``observation``).

        ``lane_dist`` and the lane angle are the simulator's ``get_lane_pos2`` (the lane is the curve of the
        current tile that the simulator picks by heading: the right lane when driving along the road; inside an
        intersection the curve whose direction best matches the heading). ``speed`` and ``yaw_rate`` are the
        velocities of the simulator's dynamics (they lag the commands: a 0.15 s delay, then time constants of
        0.2 s and 0.25 s). The lane ahead is followed from the closest lane point in steps of 0.15 m: a step
        along the current tangent, then the simulator's ``closest_curve_point`` there (heading along the tangent)
        gives the next point and tangent (on a curve the samples lie a little closer than ``k * 0.15`` m along
        the lane: up to ~17 % in the tightest right curves). The path is checked every 0.05 m: from the first
        point on an intersection (a ``3way`` / ``4way`` tile) or off the drivable tiles, the samples go straight
        on, so they never say which way an intersection is left; ``intersection_ahead`` is ``1 - d / 0.65`` for
        an intersection first met ``d`` metres ahead (``1`` inside one, ``0`` for none within 0.6 m). Where the
        robot's own position is in no lane (a pose the simulator rejects, so only on the terminal step), the
        lane entries are 0 and ``lane_angle_cos`` is 1.

        Signs are the simulator's (measured; its code comments say the opposite): ``lane_dist > 0`` right of the
        lane centre, ``lane_angle > 0`` pointing right of the lane direction. ``yaw_rate`` and the lane heading
        changes are > 0 turning left (counter-clockwise seen from above), as a positive steering action.
        """
        sim = self.sim
        out = np.zeros(len(STATE_FEATURES), np.float64)
        out[2] = 1.0
        _, vel = sim.state.TSE2_from_state()  # se(2) velocity: [[0, -w, vx], [w, 0, vy], [0, 0, 0]]
        out[3] = float(vel[0, 2]) / SPEED_SCALE
        out[4] = float(vel[1, 0]) / YAW_RATE_SCALE
        pos, angle = sim.cur_pos, sim.cur_angle
        try:
            lane = sim.get_lane_pos2(pos, angle)
        except self._not_in_lane:
            return np.clip(out, -STATE_BOUND, STATE_BOUND).astype(np.float32)
        out[0] = float(lane.dist) / LANE_DIST_SCALE
        out[1] = math.sin(float(lane.angle_rad))
        out[2] = float(lane.dot_dir)
        point, tangent = sim.closest_curve_point(pos, angle)
        heading0 = heading = _heading(tangent)
        following = not self._at_intersection(pos)
        if not following:
            out[I_INTERSECTION] = 1.0
        sub = LOOKAHEAD_STEP / LOOKAHEAD_SCAN_N
        for k in range(LOOKAHEAD_N):
            if following:
                for j in range(1, LOOKAHEAD_SCAN_N + 1):
                    q = point + j * sub * tangent
                    tile = sim._get_tile(*sim.get_grid_coords(q))
                    if tile is None or not tile["drivable"] or self._at_intersection(q, tile):
                        following = False
                        if tile is not None and tile["drivable"]:
                            out[I_INTERSECTION] = 1.0 - (k * LOOKAHEAD_STEP + j * sub) / INTERSECTION_RANGE
                        break
            point = point + LOOKAHEAD_STEP * tangent
            if following:
                point, tangent = sim.closest_curve_point(point, heading)
                heading = _heading(tangent)
            out[I_AHEAD + k] = _wrap(heading - heading0) / HEADING_SCALE
        return np.clip(out, -STATE_BOUND, STATE_BOUND).astype(np.float32)

    def _at_intersection(self, point: np.ndarray, tile: dict | None = None) -> bool:
        tile = self.sim._get_tile(*self.sim.get_grid_coords(point)) if tile is None else tile
        return tile is not None and str(tile["kind"]).startswith(INTERSECTIONS)

    def _pose_info(self) -> dict[str, Any]:
        x, _, z = self.sim.cur_pos
        return {
            "position": np.array((x, z)),
            "heading": float(self.sim.cur_angle),
            "tile": tuple(int(c) for c in self.sim.get_grid_coords(self.sim.cur_pos)),
            "step": self._steps,
        }

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self.sim.seed(int(seed))
        self.sim.user_tile_start, self.sim.start_pose = self._map_start
        self._before_reset(options)
        if options and options.get("start_pose") is not None:
            self._set_start_pose(*options["start_pose"])
        self._reset_gl_matrix()
        self._rgb = self.sim.reset()
        self._steps = 0
        rgb = self._after_reset(options)
        if rgb is not None:
            self._rgb = rgb
        self._done = False
        self._started = True
        return self._observe(self._rgb), {**self._pose_info(), "offroad": False, **self._reset_info()}

    def _reset_info(self) -> dict[str, Any]:
        return {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        if self._done:
            raise RuntimeError("Duckietown: step() after the episode ended; call reset()")
        try:
            a = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"action must be an array of shape (1,), got {action!r}") from None
        if not math.isfinite(a):  # np.clip keeps a NaN, and the simulator would drive with it
            raise ValueError(f"action must be finite, got {action!r}")
        a = min(max(a, -1.0), 1.0)
        steer = self.steer_scale * a
        rgb, sim_reward, done, sim_info = self.sim.step(np.array([self.speed, steer]))
        self._rgb = rgb
        self._steps += 1
        msg = str(sim_info.get("Simulator", {}).get("msg", ""))
        offroad = bool(done and (sim_reward == REWARD_INVALID_POSE or "invalid pose" in msg))
        reward, terminated, extra = self._outcome(offroad)
        truncated = bool(done and not terminated)  # only if the simulator stops for another reason
        self._done = terminated or truncated
        info = {**self._pose_info(), "offroad": offroad, "msg": msg, "steering": steer, **extra}
        return self._observe(rgb), float(reward), bool(terminated), truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self.observation == "state":  # rendered on demand (the steps render nothing)
            return self.sim.camera_image() if self._started else None
        return None if self._rgb is None else self._rgb.copy()

    def close(self) -> None:
        sim = getattr(self, "sim", None)
        if sim is not None:
            sim.close()


class DuckietownArrowsEnv(DuckietownEnv):
    """Goal task with arrow signs (``ssoc/DuckietownArrows-v0``): drive to one of three goals on ``udem1``.

    ``udem1`` is the simulator's default town: two loops joined by four T-intersections, with houses, trees,
    buses and duckies. Each episode starts in the right lane of tile (2, 3), heading east towards the
    T-intersection (3, 3) (uniform jitter: 0.1-0.4 tile along the lane, +-2 cm across, +-0.1 rad), with a goal
    drawn uniformly (or ``options={"goal": k}``). Every decision is taken at a T approached from its stem, so
    it is a left / right choice:

    - goal 0: left at (3, 3), left at (3, 1) -> window around the centre of tile (2, 1);
    - goal 1: left at (3, 3), right at (3, 1) -> tile (4, 1);
    - goal 2: right at (3, 3), right at (3, 5) -> tile (2, 5).

    **Arrows**: real simulator objects, the simulator's own ``sign_oneway_left`` / ``sign_oneway_right`` signs
    (0.18 m, the map's sign height), added to the map at load time. One stands beyond each T, across the road
    from the stem, facing the approaching robot (it stays in view during the whole approach). At each reset
    only the signs on the way to the episode's goal are shown, pointing along its path; the others are hidden.
    Caveat: the paper's crop drops the top 30 rows, i.e. everything above the camera's height (0.108 m), so the
    arrow glyph (the upper part of the sign) is cut off and the observation shows the lower part, the sign's
    AprilTag, which differs between the left and the right sign. ``crop_rows=(0, 90)`` keeps the arrows (and
    drops the 30 rows just in front of the robot instead), with the same observation shape.

    **Rewards** (as the corridor goal tasks): ``+1`` when the robot's centre enters the 0.4 m x 0.4 m window of
    the episode's goal (``info["success"]``), ``-0.5`` for another goal's window, ``-1`` when it leaves the road;
    each ends the episode (``terminated``); ``0`` otherwise. Time limit: 500 steps (a scripted driver needs
    217-311 steps for the three paths, seeds 0-19).

    Observation: ``Dict(image=(90, 160, 1) uint8, goal=(3,) float32 one-hot)``; with ``observation="state"``
    (``ssoc/DuckietownArrowsState-v0``) a ``float32`` vector of 13: the lane state of :class:`DuckietownEnv`
    (10, :data:`STATE_FEATURES`) followed by the goal one-hot (3, the vector's tail). Nothing in it tells which
    way the goal's route turns (the lane ahead is the simulator's, the same for every goal; the signs are not
    observed): the one-hot is the cue.
    """

    default_map = "udem1"
    START_TILE: tuple[int, int] = (2, 3)
    START_LANE_Z = 0.7  # the eastbound lane centre of a straight tile, in tiles (measured with the simulator)
    GOALS: tuple[tuple[float, float], ...] = ((2.5, 1.5), (4.5, 1.5), (2.5, 5.5))  # window centres, tiles
    GOAL_HALF_SIZE = 0.2  # metres: a 0.4 x 0.4 window
    # decision point -> (sign position in tiles, rotation in degrees so that it faces the approaching robot)
    SIGN_POSES: dict[str, tuple[tuple[float, float], float]] = {
        "T33": ((4.05, 3.5), 180.0),  # eastbound approach; the sign stands beyond the T, east of it
        "T31": ((3.5, 0.95), 90.0),  # northbound approach
        "T35": ((3.5, 6.05), -90.0),  # southbound approach
    }
    # goal -> the turn shown at each decision point on its way (others hidden)
    ROUTES: tuple[dict[str, str], ...] = (
        {"T33": "left", "T31": "left"},
        {"T33": "left", "T31": "right"},
        {"T33": "right", "T35": "right"},
    )
    SIGN_HEIGHT = 0.18

    def __init__(
        self,
        map_name: str | None = None,
        render_mode: str | None = None,
        crop_rows: tuple[int, int] = (CROP_TOP, CAMERA_HEIGHT),
        goal_reward: float = 1.0,
        wrong_goal_reward: float = -0.5,
        offroad_reward: float = -1.0,
        **kwargs: Any,
    ) -> None:
        if (map_name or self.default_map) != self.default_map:
            raise ValueError(f"DuckietownArrowsEnv is laid out on {self.default_map!r}, got map_name={map_name!r}")
        self.n_goals = len(self.GOALS)
        self.goal_reward = float(goal_reward)
        self.wrong_goal_reward = float(wrong_goal_reward)
        self.offroad_reward = float(offroad_reward)
        self.goal = 0
        self._signs: dict[tuple[str, str], Any] = {}
        super().__init__(map_name=self.default_map, render_mode=render_mode, crop_rows=crop_rows, **kwargs)

    def _setup_map(self) -> None:
        import copy

        sim = self.sim
        data = copy.deepcopy(sim.map_data)
        objects = data.setdefault("objects", {})
        names = []
        for point, ((x, z), rot) in self.SIGN_POSES.items():
            for turn in ("left", "right"):
                name = f"ssoc_arrow_{point}_{turn}"
                objects[name] = {
                    "kind": f"sign_oneway_{turn}",
                    "pos": [x, z],
                    "rotate": rot,
                    "height": self.SIGN_HEIGHT,
                }
                names.append((point, turn))
        sim._interpret_map(data)  # the simulator's own map loader, on the map it shipped plus our signs
        added = sim.objects[-len(names) :]
        for key, obj in zip(names, added, strict=True):
            assert obj.kind == f"sign_oneway_{key[1]}", obj.kind
            self._signs[key] = obj

    def _make_observation_space(self) -> spaces.Space:
        if self.observation == "state":  # the lane state, then the goal one-hot at the end ("tail:3")
            n = len(STATE_FEATURES)
            low = np.concatenate([np.full(n, -STATE_BOUND), np.zeros(self.n_goals)]).astype(np.float32)
            high = np.concatenate([np.full(n, STATE_BOUND), np.ones(self.n_goals)]).astype(np.float32)
            return spaces.Box(low, high, dtype=np.float32)
        return spaces.Dict({"image": self.image_space, "goal": spaces.Box(0.0, 1.0, (self.n_goals,), np.float32)})

    def _before_reset(self, options: dict[str, Any] | None) -> None:
        if options and "goal" in options:
            goal = int(options["goal"])
            if not 0 <= goal < self.n_goals:
                raise ValueError(f"goal {goal} out of range for {self.n_goals} goals")
        else:
            goal = int(self.np_random.integers(self.n_goals))
        self.goal = goal
        ts = self.sim.road_tile_size
        rng = self.np_random
        i, j = self.START_TILE
        x = (i + float(rng.uniform(0.1, 0.4))) * ts
        z = (j + self.START_LANE_Z) * ts + float(rng.uniform(-0.02, 0.02))
        self._set_start_pose(x, z, float(rng.uniform(-0.1, 0.1)))

    def _after_reset(self, options: dict[str, Any] | None) -> np.ndarray:
        route = self.ROUTES[self.goal]
        for (point, turn), obj in self._signs.items():
            obj.visible = route.get(point) == turn
        if self.observation == "state":
            return None
        return self.sim.render_obs()  # the simulator rendered its first image before the signs were set

    def _observe(self, rgb: np.ndarray | None) -> Any:
        onehot = np.zeros(self.n_goals, np.float32)
        onehot[self.goal] = 1.0
        if self.observation == "state":
            return np.concatenate([self.lane_state(), onehot])
        return {"image": self._image(rgb), "goal": onehot}

    def goal_at(self, position: np.ndarray) -> int | None:
        """The goal whose window holds ``position`` (x, z in metres), or None."""
        ts = self.sim.road_tile_size
        for k, (gx, gz) in enumerate(self.GOALS):
            if abs(position[0] - gx * ts) <= self.GOAL_HALF_SIZE and abs(position[1] - gz * ts) <= self.GOAL_HALF_SIZE:
                return k
        return None

    def _outcome(self, offroad: bool) -> tuple[float, bool, dict[str, Any]]:
        if offroad:
            return self.offroad_reward, True, {"goal": self.goal, "goal_reached": None, "success": False}
        x, _, z = self.sim.cur_pos
        reached = self.goal_at(np.array((x, z)))
        if reached is None:
            return 0.0, False, {"goal": self.goal, "goal_reached": None, "success": False}
        success = reached == self.goal
        reward = self.goal_reward if success else self.wrong_goal_reward
        return reward, True, {"goal": self.goal, "goal_reached": reached, "success": success}

    def _reset_info(self) -> dict[str, Any]:
        return {"goal": self.goal, "goal_reached": None, "success": False}
