"""Gymnasium environments of the corridor family (the paper's 3D navigation testbed).

A vehicle drives at constant speed through a maze of one-cell-wide corridors, seen through a
first-person camera; the action steers it. Four variants share :class:`CorridorEnv`:

- :class:`CorridorEnv` (``ssoc/Corridor-v0``): reach the other end without touching a wall.
- :class:`CorridorColorEnv` (``ssoc/CorridorColor-v0``): RGB; green/red cues before junctions.
- :class:`CorridorInstructionEnv` (``ssoc/CorridorInstruction-v0``): a one-hot instruction picks
  the goal branch (left/centre/right) of a junction.
- :class:`CorridorArrowsEnv` (``ssoc/CorridorArrows-v0``): a one-hot goal id; arrows on the walls
  show the way to that goal.

See ``docs/corridor.md`` for the full description.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ssoc.envs.corridor.generate import generate_layout
from ssoc.envs.corridor.geometry import WallIndex, first_collision_prepared, prepare_segments
from ssoc.envs.corridor.kinematics import VehicleParams
from ssoc.envs.corridor.layout import Cell, Layout, LayoutError, load_layout
from ssoc.envs.corridor.render import CorridorRenderer
from ssoc.envs.corridor.tasks import TASKS, EpisodePlan, PlainTask
from ssoc.envs.corridor.topdown import draw_map

__all__ = ["CorridorArrowsEnv", "CorridorColorEnv", "CorridorEnv", "CorridorInstructionEnv"]

_RANDOM = "random"


class CorridorEnv(gym.Env):
    """Drive through a corridor maze without touching the walls (the plain variant).

    Observation: ``(H, W, 1)`` uint8 gray first-person image (``(H, W, 3)`` RGB with ``rgb=True``).
    Action: ``Box(-1, 1, (1,), float32)``; the steering angle is ``30 * a`` degrees, positive steers
    right. One decision every 0.25 s of simulated time at 2 m/s (see :class:`VehicleParams`).
    Reward: ``collision_reward`` (-1) when the vehicle touches a wall, which ends the episode
    (``terminated``); ``goal_reward`` (0) when it reaches the end (``terminated``,
    ``info["success"]``); 0 otherwise. Registered with a 1000-step time limit (``truncated``).

    Args:
        layout: a shipped layout name, a path to a layout text file, a :class:`Layout`, or
            ``"random"`` for a procedurally generated layout per episode (see ``layout_seeds``).
            Defaults to the variant's own layout.
        render_mode: None or ``"rgb_array"`` (a larger first-person view of ``render_size``).
        image_size: observation size ``(height, width)``.
        render_size: ``render()`` size ``(height, width)``.
        rgb: RGB observations instead of gray (default: the variant's).
        fov_deg: horizontal field of view of the camera in degrees.
        vehicle: kinematic constants (:class:`VehicleParams`).
        start: ``"random"`` (uniform over the layout's ``S`` cells, per reset) or an index into them.
        layout_seeds: with ``layout="random"``: None draws a fresh seed from the env's RNG at each
            reset; a sequence draws one of its seeds (e.g. train on ``range(100)``, test on
            ``range(1000, 1100)``).
        layout_kwargs: extra arguments of :func:`generate_layout` (``size``, ``length``).
        layout_cache: with ``layout="random"``, how many recently used layouts keep their built
            scene and collision index (a reset to one of them costs no rebuild).
        collision_reward, goal_reward, wrong_goal_reward: the reward values.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 4}
    task_name: ClassVar[str] = "plain"
    default_layout: ClassVar[str] = "twisty"
    default_rgb: ClassVar[bool] = False
    default_goal_reward: ClassVar[float] = 0.0
    vector_key: ClassVar[str | None] = None

    def __init__(
        self,
        layout: str | Layout | None = None,
        *,
        render_mode: str | None = None,
        image_size: tuple[int, int] = (36, 64),
        render_size: tuple[int, int] = (240, 426),
        rgb: bool | None = None,
        fov_deg: float = 90.0,
        vehicle: VehicleParams | None = None,
        start: str | int = "random",
        layout_seeds: Sequence[int] | None = None,
        layout_kwargs: dict[str, Any] | None = None,
        layout_cache: int = 16,
        collision_reward: float = -1.0,
        goal_reward: float | None = None,
        wrong_goal_reward: float = -0.5,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.image_size = self._check_size("image_size", image_size)
        self.render_size = self._check_size("render_size", render_size)
        if not (isinstance(fov_deg, int | float) and 10 <= fov_deg <= 170):
            raise ValueError(f"fov_deg must be a number in [10, 170], got {fov_deg!r}")
        self.fov_deg = float(fov_deg)
        if vehicle is not None and not isinstance(vehicle, VehicleParams):
            raise TypeError(f"vehicle must be a VehicleParams, got {type(vehicle).__name__}")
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
        self._current: tuple[int | None, tuple] | None = None
        self._bundles: OrderedDict[int, tuple] = OrderedDict()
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
        if self.vector_key is None:
            self.observation_space = image_space
        else:
            self.n_goals = self.task.n_goals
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
        self._info: dict[str, Any] = {}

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
        """Switch to ``layout``: task analysis, collision index and renderer (cached per layout seed)."""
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
            renderer = CorridorRenderer(
                layout, self.image_size, self.render_size, self.fov_deg, special_faces=task.special_faces()
            )
            bundle = (layout, task, walls, renderer, {})
        if self._renderer is not None and self._current is not None:
            cur_seed, cur = self._current
            if cur_seed is not None and self._layout_cache > 0:
                self._bundles[cur_seed] = cur
                while len(self._bundles) > self._layout_cache:
                    _, old = self._bundles.popitem(last=False)
                    old[3].close()
            else:
                self._renderer.close()
        self.layout, self.task, self._walls, self._renderer, self._gate_cache = bundle
        self.layout_seed = seed
        self._current = (seed, bundle)
        # A move shorter than this stays inside the 3x3 block of cells around its start.
        self._local_ok = self.vehicle.step_length + self.vehicle.radius < layout.cell_size
        self._n_sub = self.vehicle.n_substeps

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
            if len(self._gate_cache) >= 1024:
                self._gate_cache.clear()
            cached = self._gate_cache[plan.gates] = (gate_segments, gate_prepared, override)
        self._gate_segments, self._gate_prepared, self._near_override = cached
        rend = self._renderer
        assert rend is not None
        rend.set_face_styles(plan.face_styles)
        rend.set_gates({(a, b) for a, b in plan.gates if a <= b})
        x, y = lay.cell_center(start)
        self._pose = (x, y, plan.heading)
        self._cell = start
        self._traj = [(x, y)]
        self._steps = 0
        self._distance = 0.0
        self._done = False
        rend.set_pose(*self._pose)
        info = self._make_info(None, False, False)
        return self._observe(), info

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
        rend = self._renderer
        img = rend.render() if self.rgb else rend.render_gray()  # type: ignore[union-attr]
        if self.vector_key is None:
            return img
        onehot = np.zeros(self.n_goals, np.float32)
        onehot[self.plan.target] = 1.0  # type: ignore[index,union-attr]
        return {"image": img, self.vector_key: onehot}

    def render(self) -> np.ndarray | None:
        """With ``render_mode="rgb_array"``: the first-person view as an RGB array of ``render_size``."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        self._check_open()
        return self._renderer.render_view()  # type: ignore[union-attr]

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

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the environment is closed")

    def close(self) -> None:
        """Release the renderer (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for b in self._bundles.values():
            b[3].close()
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
    :class:`CorridorInstructionEnv`.
    """

    task_name = "arrows"
    default_layout = "arrows"
    default_goal_reward = 1.0
    vector_key = "goal"
