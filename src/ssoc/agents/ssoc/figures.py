"""The option figures of a trained SSOC run: ``options.json``, the option map and the option video."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ssoc.agents.ssoc.agent import SSOCAgent
from ssoc.checkpoint import write_json_atomic
from ssoc.config import RunConfig

FIGURE_LAYOUT_SEED = 1_000_003  # the maze of the option figures of runs on random mazes


def figure_env_kwargs(cfg: RunConfig) -> dict[str, Any]:
    """The run's env kwargs, except that a run on random mazes gets one maze for every figure episode, so that the
    option map draws each episode on the maze it drove."""
    kwargs = dict(cfg.env_kwargs)
    if kwargs.get("layout") == "random" and "layout_seeds" not in kwargs:
        kwargs["layout_seeds"] = [FIGURE_LAYOUT_SEED]
    return kwargs


def write_option_figures(
    agent: SSOCAgent, cfg: RunConfig, run_dir: str | Path, episodes: int = 8, video_steps: int = 300
) -> dict[str, str]:
    """Write the option visuals of a trained SSOC run into ``run_dir``:

    * ``options.json``: why and when each option finished, its held-out termination accuracy;
    * ``option_map.png``: positions of ``episodes`` evaluation episodes coloured by the acting option
      (environments that report ``info["position"]`` and have a ``layout``: the corridor family);
    * ``options.mp4``: an evaluation episode, the first-person view framed in the acting option's colour
      beside each option's action distribution (the active one filled).
    """
    import imageio.v2 as imageio

    from ssoc.envs.factory import make_env
    from ssoc.viz import annotate_frame, option_map, policy_panel, side_by_side

    run_dir = Path(run_dir)
    written = {"options": str(run_dir / "options.json")}
    write_json_atomic(run_dir / "options.json", agent.history)
    env = make_env(cfg.env, cfg.frame_stack, figure_env_kwargs(cfg), render_mode="rgb_array")
    prev_env = agent.bind_env(env)  # oracle selection reads this env's state
    try:
        positions, options, frames = [], [], []
        for ep in range(episodes):
            obs, info = env.reset(seed=2_000_003 + ep)
            agent.begin_episode(training=False)
            done = False
            while not done:
                action = agent.act(obs, explore=False)
                opt = agent.act_info()["option"]
                if ep == 0 and len(frames) < video_steps:
                    view = annotate_frame(env.render(), agent.act_info(), border=6)
                    panel = policy_panel(agent.option_distributions(obs), opt, height=view.shape[0])
                    frames.append(side_by_side(view, panel))
                if "position" in info:
                    positions.append(np.asarray(info["position"], float)[:2])
                    options.append(opt)
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
        if frames:
            imageio.mimsave(str(run_dir / "options.mp4"), frames, fps=cfg.video_fps, macro_block_size=1)
            written["video"] = str(run_dir / "options.mp4")
        base = env.unwrapped
        if positions and hasattr(base, "layout"):
            from ssoc.envs.corridor.topdown import draw_map

            lay = base.layout
            extent = (0.0, lay.width * lay.cell_size, 0.0, lay.height * lay.cell_size)
            title = f"{cfg.env}: acting option over {episodes} evaluation episodes ({agent.k} options)"
            option_map(draw_map(lay, scale=12), extent, np.array(positions), np.array(options),
                       str(run_dir / "option_map.png"), title)  # fmt: skip
            written["map"] = str(run_dir / "option_map.png")
    finally:
        agent.bind_env(prev_env)
        env.close()
    return written
