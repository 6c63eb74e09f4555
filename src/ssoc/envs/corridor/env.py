"""Gymnasium environments of the corridor family (the paper's 3D navigation testbed).

A vehicle drives at constant speed through a maze of one-cell-wide corridors, seen through a
first-person camera; the action steers it. Four variants share :class:`CorridorEnv`:

- :class:`CorridorEnv` (``ssoc/Corridor-v0``): reach the other end without touching a wall.
- :class:`CorridorColorEnv` (``ssoc/CorridorColor-v0``): RGB; green/red cues before junctions.
- :class:`CorridorInstructionEnv` (``ssoc/CorridorInstruction-v0``): a one-hot instruction picks
  the goal branch (left/centre/right) of a junction.
- :class:`CorridorArrowsEnv` (``ssoc/CorridorArrows-v0``): a one-hot goal id; arrows on the walls
  show the way to that goal.

Every variant also takes ``observation="rays"``: a range-finder vector instead of the camera image
(``ssoc/CorridorRays-v0`` and the other ``...Rays-v0`` ids), computed from the exact 2D geometry
with no rendering at all. :meth:`CorridorEnv.get_state` / :meth:`CorridorEnv.set_state` snapshot
and restore the simulator.

See ``docs/corridor.md`` for the full description.
"""

from __future__ import annotations

import copy
import math
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ssoc.envs.corridor.generate import generate_layout
from ssoc.envs.corridor.geometry import (
    BoundRays,
    RayFan,
    RayIndex,
    WallIndex,
    first_collision_prepared,
    prepare_segments,
)
from ssoc.envs.corridor.kinematics import VehicleParams
from ssoc.envs.corridor.layout import Cell, Layout, LayoutError, load_layout
from ssoc.envs.corridor.render import CorridorRenderer
from ssoc.envs.corridor.tasks import TASKS, EpisodePlan, PlainTask
from ssoc.envs.corridor.topdown import draw_map

__all__ = ["CorridorArrowsEnv", "CorridorColorEnv", "CorridorEnv", "CorridorInstructionEnv"]

_RANDOM = "random"
OBSERVATIONS = ("image", "rays")
MAX_START_HEADING_JITTER_DEG = 45.0  # the largest start_heading_jitter_deg
_STATE_VERSION = 1
_CUE_CODES = {"green": 1, "red": 2}


class CorridorEnv(gym.Env):
    """Drive through a corridor maze without touching the walls (the plain variant).

    Observation: ``(H, W, 1)`` uint8 gray first-person image (``(H, W, 3)`` RGB with ``rgb=True``);
    with ``observation="rays"`` a range-finder vector instead (see below).
    Action: ``Box(-1, 1, (1,), float32)``; the steering angle is ``30 * a`` degrees, positive steers
    right. One decision every 0.25 s of simulated time at 2 m/s (see :class:`VehicleParams`).
    Reward: ``collision_reward`` (-1) when the vehicle touches a wall, which ends the episode
    (``terminated``); ``goal_reward`` (0) when it reaches the end (``terminated``,
    ``info["success"]``); 0 otherwise. Registered with a 1000-step time limit (``truncated``).

    Range-finder observations (``observation="rays"``): ``Box(0, 1, (D,), float32)``, no Panda3D
    rendering on reset/step (a renderer is made only if :meth:`render` is called). Entries:

    - ``[0, n_rays)``: the distance from the vehicle's centre (the camera's position) along ray ``i``
      to the first wall or gate segment (the segments the collision test uses), divided by
      ``ray_range`` and clipped at 1. Ray ``i`` points ``fov_deg / 2 - (i + 0.5) * fov_deg / n_rays``
      degrees counter-clockwise of the heading: the rays split the camera's horizontal field of view
      into equal angular sectors, ray 0 is the **leftmost** (like image column 0) and ray
      ``n_rays - 1`` the rightmost; with an odd ``n_rays`` the middle ray points straight ahead.
      (Heading: radians counter-clockwise from +x; a positive action steers right, towards the
      higher ray indices.)
    - colour variant only, ``[n_rays, 2 n_rays)`` and ``[2 n_rays, 3 n_rays)``: 1.0 where ray ``i``
      hits a green (resp. red) cue face within range, else 0.
    - goal variants only, the last ``n_goals`` entries: the episode's one-hot instruction / goal id
      (the vector the image variants put in the Dict).

    No position or heading is part of the observation.

    Args:
        layout: a shipped layout name, a path to a layout text file, a :class:`Layout`, or
            ``"random"`` for a procedurally generated layout per episode (see ``layout_seeds``).
            Defaults to the variant's own layout.
        render_mode: None or ``"rgb_array"`` (a larger first-person view of ``render_size``).
        image_size: observation size ``(height, width)``.
        render_size: ``render()`` size ``(height, width)``.
        rgb: RGB observations instead of gray (default: the variant's).
        fov_deg: horizontal field of view of the camera in degrees.
        vehicle: kinematic constants (:class:`VehicleParams`, or a dict of its fields as JSON env_kwargs give).
        start: ``"random"`` (uniform over the layout's ``S`` cells, per reset) or an index into them.
        layout_seeds: with ``layout="random"``: None draws a fresh seed from the env's RNG at each
            reset; a sequence draws one of its seeds (e.g. train on ``range(100)``, test on
            ``range(1000, 1100)``).
        layout_kwargs: extra arguments of :func:`generate_layout` (``size``, ``length``).
        layout_cache: with ``layout="random"``, how many recently used layouts keep their built
            scene and collision index (a reset to one of them costs no rebuild).
        collision_reward, goal_reward, wrong_goal_reward: the reward values.
        observation: ``"image"`` (the camera) or ``"rays"`` (range finders, see above).
        n_rays: number of rays with ``observation="rays"``.
        ray_range: the rays' length in metres (default 8 m: 4 cells of the default 2 m corridor).
        start_heading_jitter_deg: turn the start heading by a uniform draw in +-this many degrees at each reset
            (from the env's RNG; 0, the paper's setting, draws nothing). The paper's corridor starts at one of
            two fixed poses, so a deterministic policy drives at most two distinct episodes there; a small
            jitter makes evaluation episodes distinct (not part of the paper's protocol).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 4}
    task_name: ClassVar[str] = "plain"
    default_layout: ClassVar[str] = "twisty"
    default_rgb: ClassVar[bool] = False
    default_goal_reward: ClassVar[float] = 0.0
    vector_key: ClassVar[str | None] = None
    cue_colors: ClassVar[bool] = False
    """Whether ray observations carry the green/red cue colour of the face each ray hits."""

    def __init__(
        self,
        layout: str | Layout | None = None,
        *,
        render_mode: str | None = None,
        image_size: tuple[int, int] = (36, 64),
        render_size: tuple[int, int] = (240, 426),
        rgb: bool | None = None,
        fov_deg: float = 90.0,
        vehicle: VehicleParams | dict[str, float] | None = None,
        start: str | int = "random",
        layout_seeds: Sequence[int] | None = None,
        layout_kwargs: dict[str, Any] | None = None,
        layout_cache: int = 16,
        collision_reward: float = -1.0,
        goal_reward: float | None = None,
        wrong_goal_reward: float = -0.5,
        observation: str = "image",
        n_rays: int = 16,
        ray_range: float = 8.0,
        start_heading_jitter_deg: float = 0.0,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.image_size = self._check_size("image_size", image_size)
        self.render_size = self._check_size("render_size", render_size)
        if not (isinstance(fov_deg, int | float) and 10 <= fov_deg <= 170):
            raise ValueError(f"fov_deg must be a number in [10, 170], got {fov_deg!r}")
        self.fov_deg = float(fov_deg)
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        self.observation = observation
        self._rays = observation == "rays"
        if not (isinstance(n_rays, int | np.integer) and not isinstance(n_rays, bool) and 1 <= n_rays <= 4096):
            raise ValueError(f"n_rays must be an integer in [1, 4096], got {n_rays!r}")
        self.n_rays = int(n_rays)
        if not (isinstance(ray_range, int | float) and math.isfinite(ray_range) and ray_range > 0):
            raise ValueError(f"ray_range must be a positive number of metres, got {ray_range!r}")
        self.ray_range = float(ray_range)
        jitter = start_heading_jitter_deg
        top = MAX_START_HEADING_JITTER_DEG
        if not (isinstance(jitter, int | float) and not isinstance(jitter, bool) and 0 <= jitter <= top):
            raise ValueError(f"start_heading_jitter_deg must be a number in [0, {top:g}], got {jitter!r}")
        self.start_heading_jitter_deg = float(jitter)
        i = np.arange(self.n_rays)
        self.ray_angles = np.radians(self.fov_deg / 2 - (i + 0.5) * self.fov_deg / self.n_rays)
        """Ray angles relative to the heading (radians, counter-clockwise positive; ray 0 leftmost)."""
        self._fan = RayFan(self.ray_angles, self.ray_range)
        if isinstance(vehicle, dict):  # from JSON env_kwargs, e.g. {"vehicle": {"speed": 3.0}}
            try:
                vehicle = VehicleParams(**vehicle)
            except TypeError as e:
                raise ValueError(f"vehicle: {e}") from e
        if vehicle is not None and not isinstance(vehicle, VehicleParams):
            raise TypeError(f"vehicle must be a VehicleParams or a dict of its fields, got {type(vehicle).__name__}")
        self.vehicle = vehicle or VehicleParams()
        self.rgb = self.default_rgb if rgb is None else bool(rgb)
        if not (start == "random" or (isinstance(start, int | np.integer) and not isinstance(start, bool))):
            raise ValueError(f"start must be 'random' or an index of an 'S' cell, got {start!r}")
        self._start_opt = start
        self.collision_reward = float(collision_reward)
        self.goal_reward = float(self.default_goal_reward if goal_reward is None else goal_reward)
        self.wrong_goal_reward = float(wrong_goal_reward)
        self._layout_kwargs = dict(layout_kwargs or {})
        bad = set(self._layout_kwargs) - {"size", "length"}
        if bad:
            raise ValueError(f"unknown layout_kwargs {sorted(bad)}; allowed: size, length")
        spec = self.default_layout if layout is None else layout
        self._random = isinstance(spec, str) and spec == _RANDOM
        if layout_seeds is not None:
            if not self._random:
                raise ValueError("layout_seeds only applies to layout='random'")
            layout_seeds = [int(s) for s in layout_seeds]
            if not layout_seeds or min(layout_seeds) < 0:
                raise ValueError("layout_seeds must be a non-empty sequence of non-negative integers")
        self._layout_seeds = layout_seeds
        self.layout_seed: int | None = None
        self.layout: Layout
        self.task: PlainTask
        self._renderer: CorridorRenderer | None = None
        self._current: tuple[int | None, list] | None = None
        self._bundles: OrderedDict[int, list] = OrderedDict()
        if not (isinstance(layout_cache, int) and layout_cache >= 0):
            raise ValueError(f"layout_cache must be a non-negative integer, got {layout_cache!r}")
        self._layout_cache = layout_cache
        self._closed = False
        if self._random:
            first = layout_seeds[0] if layout_seeds else 0
            self._load(generate_layout(first, self.task_name, **self._layout_kwargs), first)
        else:
            self._load(load_layout(spec), None)
        h, w = self.image_size
        image_space = spaces.Box(0, 255, (h, w, 3 if self.rgb else 1), np.uint8)
        if self.vector_key is not None:
            self.n_goals = self.task.n_goals
        if self._rays:
            dim = self.n_rays * (3 if self.cue_colors else 1) + (self.n_goals if self.vector_key is not None else 0)
            self.observation_space = spaces.Box(0.0, 1.0, (dim,), np.float32)
        elif self.vector_key is None:
            self.observation_space = image_space
        else:
            self.observation_space = spaces.Dict(
                {"image": image_space, self.vector_key: spaces.Box(0.0, 1.0, (self.n_goals,), np.float32)}
            )
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.plan: EpisodePlan | None = None
        self._pose = (0.0, 0.0, 0.0)
        self._traj: list[tuple[float, float]] = []
        self._steps = 0
        self._distance = 0.0
        self._done = False
        self._cell: Cell = (0, 0)
        self._info: dict[str, Any] = {}
        self._rays_near: RayIndex | None = None
        self._cue_lut: np.ndarray | None = None

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _check_size(name: str, size: Any) -> tuple[int, int]:
        try:
            h, w = (int(v) for v in size)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be (height, width), got {size!r}") from None
        if h < 8 or w < 8 or h > 2048 or w > 2048:
            raise ValueError(f"{name} must have both sides in [8, 2048], got {size!r}")
        return (h, w)

    def _load(self, layout: Layout, seed: int | None) -> None:
        """Switch to ``layout``: task analysis, collision index and renderer (cached per layout seed).

        With ``observation="rays"`` the renderer is not made here (see :meth:`_get_renderer`) and a
        :class:`RayIndex` takes its place.
        """
        bundle = self._bundles.pop(seed, None) if seed is not None else None
        if bundle is None:
            task = TASKS[self.task_name](layout)
            if self.vector_key is not None and hasattr(self, "n_goals") and task.n_goals != self.n_goals:
                raise LayoutError(
                    f"layout {layout.name!r} has {task.n_goals} goals, the observation space {self.n_goals}"
                )
            if isinstance(self._start_opt, int | np.integer) and not 0 <= self._start_opt < len(layout.starts):
                raise ValueError(
                    f"start={self._start_opt} but layout {layout.name!r} has {len(layout.starts)} start cells"
                )
            if self.vehicle.radius >= layout.cell_size / 2:
                raise ValueError("vehicle radius must be below half the corridor width")
            walls = WallIndex(layout)
            renderer = None if self._rays else self._make_renderer(layout, task)
            rays = RayIndex(layout, walls.segments, self._fan) if self._rays else None
            # [layout, task, walls, renderer or None, gate cache, ray index or None]
            bundle = [layout, task, walls, renderer, {}, rays]
        if self._current is not None:
            cur_seed, cur = self._current
            if cur_seed is not None and self._layout_cache > 0:
                self._bundles[cur_seed] = cur
                while len(self._bundles) > self._layout_cache:
                    _, old = self._bundles.popitem(last=False)
                    self._release(old)
            else:
                self._release(cur)
        self.layout, self.task, self._walls, self._renderer, self._gate_cache, self._ray_index = bundle
        self.layout_seed = seed
        self._current = (seed, bundle)
        # A move shorter than this stays inside the 3x3 block of cells around its start.
        self._local_ok = self.vehicle.step_length + self.vehicle.radius < layout.cell_size
        self._n_sub = self.vehicle.n_substeps

    def _make_renderer(self, layout: Layout, task: PlainTask) -> CorridorRenderer:
        return CorridorRenderer(
            layout, self.image_size, self.render_size, self.fov_deg, special_faces=task.special_faces()
        )

    @staticmethod
    def _release(bundle: list) -> None:
        if bundle[3] is not None:
            bundle[3].close()
            bundle[3] = None

    def _get_renderer(self) -> CorridorRenderer:
        """The current layout's renderer, made on first use with ``observation="rays"``, showing the current state."""
        self._check_open()
        rend = self._renderer
        if rend is None:
            rend = self._renderer = self._make_renderer(self.layout, self.task)
            assert self._current is not None
            self._current[1][3] = rend
        if self._rays:
            self._sync_renderer(rend)
        return rend

    def _sync_renderer(self, rend: CorridorRenderer) -> None:
        """Show the current plan (styled faces, gates) and pose (no-ops where nothing changed)."""
        plan = self.plan
        if plan is not None:
            rend.set_face_styles(plan.face_styles)
            rend.set_gates({(a, b) for a, b in plan.gates if a <= b})
        rend.set_pose(*self._pose)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode.

        ``options`` may hold ``"start"`` (index of the ``S`` cell) and, for the goal tasks,
        ``"goal"`` / ``"instruction"`` (the episode's goal id).
        """
        super().reset(seed=seed)
        self._check_open()
        options = dict(options or {})
        if self._random:
            if self._layout_seeds is None:
                lseed = int(self.np_random.integers(2**31 - 1))
            else:
                lseed = self._layout_seeds[int(self.np_random.integers(len(self._layout_seeds)))]
            if lseed != self.layout_seed:
                cached = self._bundles.get(lseed)
                layout = (
                    cached[0] if cached is not None else generate_layout(lseed, self.task_name, **self._layout_kwargs)
                )
                self._load(layout, lseed)
        lay = self.layout
        start_opt = options.pop("start", self._start_opt)
        if start_opt == "random":
            si = int(self.np_random.integers(len(lay.starts)))
        else:
            si = int(start_opt)
            if not 0 <= si < len(lay.starts):
                raise ValueError(f"start index {si} out of range for {len(lay.starts)} start cells")
        target = None
        for key in ("goal", "instruction"):
            if key in options:
                target = int(options.pop(key))
                if not 0 <= target < max(1, self.task.n_goals):
                    raise ValueError(f"{key} {target} out of range for {self.task.n_goals} goals")
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}")
        start = lay.starts[si]
        plan = self.task.plan(start, self.np_random, target)
        self.plan = plan
        self._apply_plan(plan)
        x, y = lay.cell_center(start)
        heading = plan.heading
        if self.start_heading_jitter_deg > 0:
            turn = math.radians(float(self.np_random.uniform(-1.0, 1.0)) * self.start_heading_jitter_deg)
            heading = math.remainder(heading + turn, 2 * math.pi)
        self._pose = (x, y, heading)
        self._cell = start
        self._traj = [(x, y)]
        self._steps = 0
        self._distance = 0.0
        self._done = False
        if not self._rays:
            rend = self._renderer
            assert rend is not None
            self._sync_renderer(rend)
        info = self._make_info(None, False, False)
        return self._observe(), info

    def _apply_plan(self, plan: EpisodePlan) -> None:
        """Collision (and ray) segments of the plan's gates, cached per gate set; the cue colours for rays."""
        lay = self.layout
        cached = self._gate_cache.get(plan.gates)
        if cached is None:
            gate_segments = self._gate_array(plan)
            gate_prepared = prepare_segments(gate_segments)
            override: dict[Cell, tuple] = {}
            if len(gate_segments):
                for a, _b in plan.gates:
                    for dr in (-1, 0, 1):
                        for dc in (-1, 0, 1):
                            cell = (a[0] + dr, a[1] + dc)
                            if cell not in override and lay.is_open(cell):
                                override[cell] = self._walls.near(cell) + gate_prepared
            rays = self._ray_index
            if rays is not None and len(gate_segments):
                rays = rays.with_extra(gate_segments)
            if len(self._gate_cache) >= 1024:
                self._gate_cache.clear()
            cached = self._gate_cache[plan.gates] = (gate_segments, gate_prepared, override, rays)
        self._gate_segments, self._gate_prepared, self._near_override, self._rays_near = cached
        if self._rays and self.cue_colors:
            lut = np.zeros(lay.height * lay.width * 4 + 1, np.int8)  # last entry: no face (RayIndex.no_face)
            for (r, c, d), style in plan.face_styles.items():
                if style in _CUE_CODES:
                    lut[(r * lay.width + c) * 4 + d] = _CUE_CODES[style]
            self._cue_lut = lut

    def _gate_array(self, plan: EpisodePlan) -> np.ndarray:
        segs = []
        for a, b in plan.gates:
            if a <= b:
                d = next(d for d in range(4) if (a[0] + (-1, 0, 1, 0)[d], a[1] + (0, 1, 0, -1)[d]) == b)
                segs.append(self.layout.face_segment(a, d))
        return np.asarray(segs, np.float64).reshape(-1, 4)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Steer for one decision interval; see the class docstring for rewards and termination."""
        if self.plan is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode has ended: call reset() before step()")
        try:
            a = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"action must be an array of shape (1,), got {action!r}") from None
        if not math.isfinite(a):
            raise ValueError(f"action must be finite, got {action!r}")
        a = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
        p = self.vehicle
        x, y, th = self._pose
        n = self._n_sub
        w = p.yaw_rate(a)
        dt = p.dt / n
        if abs(w) < 1e-12:
            c, sn = p.speed * dt * math.cos(th), p.speed * dt * math.sin(th)
            xs = [x + k * c for k in range(n + 1)]
            ys = [y + k * sn for k in range(n + 1)]
            ths = [th] * (n + 1)
        else:
            kk = p.speed / w
            ths = [th + w * dt * k for k in range(n + 1)]
            s0, c0 = math.sin(th), math.cos(th)
            xs = [x + kk * (math.sin(t) - s0) for t in ths]
            ys = [y - kk * (math.cos(t) - c0) for t in ths]
        if self._local_ok:
            segs = self._near_override.get(self._cell)
            if segs is None:
                segs = self._walls.near(self._cell)
        else:
            segs = self._walls.prepared + self._gate_prepared
        hit = first_collision_prepared(xs, ys, segs, p.radius)
        # Goal regions entered along the move (cells of the sub-step points).
        lay = self.layout
        cs = lay.cell_size
        hgt = lay.height
        goal_map = self.plan.goal_of
        goal_k = None
        last = None
        for k in range(1, n + 1):
            cell = (hgt - 1 - math.floor(ys[k] / cs), math.floor(xs[k] / cs))
            if cell == last:
                continue
            last = cell
            if cell in goal_map:
                goal_k = k
                break
        collided = False
        goal: int | None = None
        if hit is not None and (goal_k is None or hit[0] <= goal_k - 1):
            i, t = hit
            end = (xs[i] + t * (xs[i + 1] - xs[i]), ys[i] + t * (ys[i + 1] - ys[i]), ths[i] + t * (ths[i + 1] - ths[i]))
            n_used = i + t
            collided = True
        elif goal_k is not None:
            end = (xs[goal_k], ys[goal_k], ths[goal_k])
            n_used = goal_k
            goal = goal_map[cell]
        else:
            end = (xs[n], ys[n], ths[n])
            n_used = n
        nx, ny = end[0], end[1]
        nth = math.remainder(end[2], 2 * math.pi)
        self._pose = (nx, ny, nth)
        self._cell = (hgt - 1 - math.floor(ny / cs), math.floor(nx / cs))
        self._distance += p.step_length * n_used / n
        self._steps += 1
        self._traj.append((nx, ny))
        if collided:
            reward = self.collision_reward
        elif goal is not None:
            reward = self.goal_reward if goal == self.plan.target else self.wrong_goal_reward
        else:
            reward = 0.0
        terminated = collided or goal is not None
        self._done = terminated
        if not self._rays:
            self._renderer.set_pose(nx, ny, nth)  # type: ignore[union-attr]
        info = self._make_info(goal, collided, goal is not None and goal == self.plan.target)
        return self._observe(), reward, terminated, False, info

    def _make_info(self, goal: int | None, collided: bool, success: bool) -> dict[str, Any]:
        x, y, th = self._pose
        info: dict[str, Any] = {
            "position": np.array((x, y)),
            "heading": th,
            "distance": self._distance,
            "step": self._steps,
            "goal_reached": goal,
            "success": success,
            "collision": collided,
        }
        if self.vector_key is not None:
            info[self.vector_key] = self.plan.target  # type: ignore[union-attr]
        if self.layout_seed is not None:
            info["layout_seed"] = self.layout_seed
        return info

    def _observe(self) -> Any:
        if self._rays:
            return self._observe_rays()
        rend = self._renderer
        img = rend.render() if self.rgb else rend.render_gray()  # type: ignore[union-attr]
        if self.vector_key is None:
            return img
        onehot = np.zeros(self.n_goals, np.float32)
        onehot[self.plan.target] = 1.0  # type: ignore[index,union-attr]
        return {"image": img, self.vector_key: onehot}

    def _observe_rays(self) -> np.ndarray:
        x, y, th = self._pose
        rays: BoundRays = self._rays_near.near(self._cell)  # type: ignore[union-attr]
        n = self.n_rays
        out = np.zeros(self.observation_space.shape, np.float32)
        if self.cue_colors:
            dist, idx, pos = rays.cast_with_position(x, y, th)
            cue = self._ray_cues(idx, pos)
            out[n : 2 * n] = cue == 1
            out[2 * n : 3 * n] = cue == 2
        else:
            dist, _ = rays.cast(x, y, th)
        out[:n] = dist / self.ray_range
        if self.vector_key is not None:
            out[len(out) - self.n_goals + self.plan.target] = 1.0  # type: ignore[operator,union-attr]
        return out

    def _ray_cues(self, idx: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Cue code (0 none, 1 green, 2 red) of the wall face each ray hits (0 where it hits nothing)."""
        first, last, keys = self._rays_near.face_keys(self._cell)  # type: ignore[union-attr]
        k = np.maximum(pos // self.layout.cell_size, 0.0).astype(np.int64)
        return self._cue_lut[keys[np.minimum(first[idx] + k, last[idx])]]  # type: ignore[index]

    def current_observation(self) -> Any:
        """The observation at the current state (what the last ``reset``/``step`` returned, or the state
        :meth:`set_state` restored); rays are recomputed, images re-rendered (bit-exact)."""
        self._check_open()
        if self.plan is None:
            raise RuntimeError("call reset() (or set_state()) before current_observation()")
        return self._observe()

    def render(self) -> np.ndarray | None:
        """With ``render_mode="rgb_array"``: the first-person view as an RGB array of ``render_size``.

        With ``observation="rays"`` the first call builds the Panda3D renderer.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return self._get_renderer().render_view()

    def top_down(self, scale: int = 12, trajectory: bool = True, vehicle: bool = True) -> np.ndarray:
        """Top-down map of the current episode (walls, goals, cues, gates, trajectory, vehicle) as RGB uint8."""
        traj = np.asarray(self._traj) if (trajectory and self._traj) else None
        pose = self._pose if (vehicle and self.plan is not None) else None
        return draw_map(
            self.layout, scale=scale, plan=self.plan, trajectory=traj, pose=pose, radius=self.vehicle.radius
        )

    @property
    def pose(self) -> tuple[float, float, float]:
        """Current ``(x, y, heading)`` of the vehicle (metres, radians)."""
        return self._pose

    # ------------------------------------------------------------------ snapshots
    def get_state(self) -> dict[str, Any]:
        """A snapshot of everything the rest of the episode (and later resets) depends on.

        Holds the pose, current cell, step count, distance, trajectory, done flag, the episode plan
        (start, goals, gates, styled faces; plans are never modified, so it is shared, not copied), the
        env's ``np_random`` state, and what identifies the layout (the :class:`Layout` and, for
        ``layout="random"``, its seed). Restore it with :meth:`set_state` on this env or another one
        built with the same arguments; observation mode, ``n_rays`` etc. may differ.

        Wrappers keep their own state outside: gymnasium's ``TimeLimit`` counts ``_elapsed_steps``
        (equal to ``state["steps"]`` within an episode) and ``OrderEnforcing`` wants a ``reset()``
        first; step ``env.unwrapped`` or set those yourself.
        """
        self._check_open()
        return {
            "version": _STATE_VERSION,
            "task": self.task_name,
            "vehicle": self.vehicle,
            "layout": self.layout,
            "layout_seed": self.layout_seed,
            "layout_kwargs": dict(self._layout_kwargs),
            "plan": self.plan,
            "pose": self._pose,
            "cell": self._cell,
            "steps": self._steps,
            "distance": self._distance,
            "trajectory": list(self._traj),
            "done": self._done,
            "np_random": copy.deepcopy(self.np_random.bit_generator.state),
            "np_random_seed": self._np_random_seed,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`get_state` snapshot: stepping with the same actions then gives bit-identical
        observations, rewards, flags and infos to those that followed the snapshot.

        Raises:
            ValueError: the snapshot is from another task, vehicle or layout. A fixed-layout env only
                restores snapshots of its own layout; a ``layout="random"`` env restores any of its
                layout seeds (it switches layout, from its cache or the snapshot's :class:`Layout`)
                but not snapshots made with other ``layout_kwargs`` or from a fixed-layout env.
        """
        self._check_open()
        if not isinstance(state, dict) or state.get("version") != _STATE_VERSION:
            raise ValueError("not a CorridorEnv.get_state() snapshot (or one of another version)")
        if state["task"] != self.task_name:
            raise ValueError(f"snapshot of the {state['task']!r} task, this env runs {self.task_name!r}")
        if state["vehicle"] != self.vehicle:
            raise ValueError(f"snapshot made with {state['vehicle']}, this env has {self.vehicle}")
        seed = state["layout_seed"]
        layout: Layout = state["layout"]
        if self._random:
            if seed is None or state["layout_kwargs"] != self._layout_kwargs:
                raise ValueError(
                    "this env generates random layouts; the snapshot is from a fixed layout or other layout_kwargs"
                )
            if seed != self.layout_seed:
                cached = self._bundles.get(seed)
                self._load(cached[0] if cached is not None else layout, seed)
        elif seed is not None:
            raise ValueError(f"snapshot of a layout='random' env; this env has the fixed layout {self.layout.name!r}")
        if self.layout != layout:
            raise ValueError(
                f"snapshot of layout {layout.name!r}, this env has layout {self.layout.name!r}: restoring into a "
                "different layout is not supported"
            )
        plan = state["plan"]
        self.plan = plan
        if plan is not None:
            self._apply_plan(plan)
        self._pose = tuple(state["pose"])  # type: ignore[assignment]
        self._cell = tuple(state["cell"])  # type: ignore[assignment]
        self._steps = int(state["steps"])
        self._distance = float(state["distance"])
        self._traj = list(state["trajectory"])
        self._done = bool(state["done"])
        rng_state = copy.deepcopy(state["np_random"])
        bit_gen = getattr(np.random, rng_state["bit_generator"])()
        bit_gen.state = rng_state
        self._np_random = np.random.Generator(bit_gen)
        self._np_random_seed = state["np_random_seed"]
        if not self._rays and self._renderer is not None:
            self._sync_renderer(self._renderer)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the environment is closed")

    def close(self) -> None:
        """Release the renderer (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for b in self._bundles.values():
            self._release(b)
        self._bundles.clear()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finalizer
            pass


class CorridorColorEnv(CorridorEnv):
    """RGB variant: before each junction two wall faces ahead are coloured green or red.

    Green means "turn towards the coloured side", red "turn away from it"; colour and side are
    drawn per episode, and the wrong branch is a dead end (gated when the layout has a loop there).
    ``info["junctions"]`` is not exposed; the episode's decisions are in ``env.unwrapped.plan``.
    """

    task_name = "color"
    default_layout = "color"
    default_rgb = True
    cue_colors = True


class CorridorInstructionEnv(CorridorEnv):
    """Goal task: a one-hot instruction ``[left, centre, right]`` names the branch to take.

    Observation ``Dict(image=(H, W, 1) uint8, instruction=Box(0, 1, (3,), float32))``. Reaching the
    instructed goal region gives ``goal_reward`` (+1, success), another goal ``wrong_goal_reward``
    (-0.5), a wall ``collision_reward`` (-1); each ends the episode.
    """

    task_name = "instruction"
    default_layout = "instruction"
    default_goal_reward = 1.0
    vector_key = "instruction"


class CorridorArrowsEnv(CorridorEnv):
    """Goal task with arrows: a one-hot goal id; arrows at each junction of the way to that goal.

    Observation ``Dict(image=(H, W, 1) uint8, goal=Box(0, 1, (2,), float32))``. A downward arrow
    marks the goal, whose region is the 1x1-cell window around it. Rewards as in
    :class:`CorridorInstructionEnv`. With ``observation="rays"`` the arrows are not observed (the
    rays measure distances only): the goal one-hot is the only cue.
    """

    task_name = "arrows"
    default_layout = "arrows"
    default_goal_reward = 1.0
    vector_key = "goal"
