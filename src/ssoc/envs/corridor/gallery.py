"""Write example images of every corridor variant: ``python -m ssoc.envs.corridor.gallery OUT_DIR``.

For each variant the scripted :class:`CenterlineController` drives one episode (seed 0); the script
saves first-person observations (64x36, upscaled 6x without smoothing) at the start, just before
the first decision point and in the turn, the larger ``rgb_array`` view at the same moments, and
the top-down map of the whole episode.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

from ssoc.envs.corridor.controller import CenterlineController

VARIANTS = {
    "plain": "ssoc/Corridor-v0",
    "color": "ssoc/CorridorColor-v0",
    "instruction": "ssoc/CorridorInstruction-v0",
    "arrows": "ssoc/CorridorArrows-v0",
}


def _image(obs: object) -> np.ndarray:
    img = obs["image"] if isinstance(obs, dict) else obs
    img = np.asarray(img)
    return np.repeat(img, 3, axis=2) if img.shape[2] == 1 else img


def _strip(frames: list[np.ndarray], pad: int = 4) -> np.ndarray:
    h = max(f.shape[0] for f in frames)
    out = [np.pad(f, ((0, h - f.shape[0]), (0, pad), (0, 0)), constant_values=255) for f in frames]
    return np.concatenate(out, axis=1)[:, :-pad]


def _decision_steps(env: gym.Env, path: list) -> list[int]:
    """Index along the route of the first junction cell (where the choice is made), else first corner."""
    lay = env.unwrapped.layout
    for i, cell in enumerate(path[1:], 1):
        if len(lay.open_dirs(cell)) >= 3:
            return [i]
    for i in range(1, len(path) - 1):
        if (path[i][0] - path[i - 1][0], path[i][1] - path[i - 1][1]) != (
            path[i + 1][0] - path[i][0],
            path[i + 1][1] - path[i][1],
        ):
            return [i]
    return [len(path) // 3]


def episode_frames(env_id: str, seed: int = 0, upscale: int = 6) -> dict[str, np.ndarray]:
    """Drive one episode and return ``{"obs": strip, "view": strip, "map": image}``."""
    import ssoc  # noqa: F401  (registers the ids)

    env = gym.make(env_id, render_mode="rgb_array")
    obs, info = env.reset(seed=seed)
    driver = CenterlineController(env)
    driver.reset()
    u = env.unwrapped
    (j_idx,) = _decision_steps(env, driver.path)
    j_cell = driver.path[j_idx]
    jx, jy = u.layout.cell_center(j_cell)
    shots: list[tuple[np.ndarray, np.ndarray]] = [(_image(obs), env.render())]
    taken = {"before": False, "turn": False}
    done = False
    while not done:
        x, y, _ = u.pose
        dist = np.hypot(x - jx, y - jy)
        if not taken["before"] and dist <= 2.5 * u.layout.cell_size:
            shots.append((_image(obs), env.render()))
            taken["before"] = True
        elif taken["before"] and not taken["turn"] and dist <= 0.3 * u.layout.cell_size:
            shots.append((_image(obs), env.render()))
            taken["turn"] = True
        obs, _, terminated, truncated, info = env.step(driver.act())
        done = terminated or truncated
    big = [np.repeat(np.repeat(o, upscale, 0), upscale, 1) for o, _ in shots]
    out = {"obs": _strip(big), "view": _strip([v for _, v in shots]), "map": u.top_down(scale=14)}
    env.close()
    return out


def main(argv: list[str] | None = None) -> None:
    """Write ``corridor_<variant>_{obs,view,map}.png`` into the output folder."""
    import imageio.v3 as iio

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="output folder, e.g. docs/img")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name, env_id in VARIANTS.items():
        imgs = episode_frames(env_id, args.seed)
        for kind, img in imgs.items():
            path = args.out / f"corridor_{name}_{kind}.png"
            iio.imwrite(path, img)
            print(path)


if __name__ == "__main__":
    main()
