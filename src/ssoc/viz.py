"""Small image helpers for videos and figures (numpy only, no GUI)."""

from __future__ import annotations

from typing import Any

import numpy as np

# One colour per option (tab10), as RGB uint8.
OPTION_COLORS = np.array(
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189], [140, 86, 75],
     [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]],
    dtype=np.uint8,
)  # fmt: skip


def to_rgb(frame: np.ndarray) -> np.ndarray:
    """(H, W), (H, W, 1) or (H, W, 3) uint8 -> (H, W, 3) uint8."""
    f = np.asarray(frame)
    if f.ndim == 2:
        f = f[..., None]
    if f.shape[-1] == 1:
        f = np.repeat(f, 3, axis=-1)
    return np.ascontiguousarray(f.astype(np.uint8))


def annotate_frame(frame: np.ndarray | None, act_info: dict[str, Any], border: int = 4) -> np.ndarray:
    """Frame for a video: a border in the colour of the acting option (when the agent has options)."""
    if frame is None:
        raise ValueError("the evaluation environment returned no frame: create it with render_mode='rgb_array'")
    f = to_rgb(frame).copy()
    opt = act_info.get("option")
    if opt is not None:
        c = OPTION_COLORS[int(opt) % len(OPTION_COLORS)]
        f[:border], f[-border:], f[:, :border], f[:, -border:] = c, c, c, c
    return f


def _figure_to_array(fig) -> np.ndarray:  # noqa: ANN001
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def policy_panel(
    dists: list[tuple[float, float]] | list[np.ndarray], active: int | None, height: int, width: int = 240
) -> np.ndarray:
    """Each option's action distribution at the current state, the acting one filled (the paper's figure of
    the learned policies). ``dists`` holds (mu, sigma) of the pre-tanh Gaussian per option (continuous) or
    the action probabilities per option (discrete)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width / 80, height / 80), dpi=80)
    ax = fig.add_subplot(111)
    for i, d in enumerate(dists):
        color = OPTION_COLORS[i % len(OPTION_COLORS)] / 255.0
        if isinstance(d, tuple):
            mu, sigma = float(d[0]), max(float(d[1]), 1e-3)
            a = np.linspace(-0.999, 0.999, 400)
            x = np.arctanh(a)
            dens = np.exp(-0.5 * ((x - mu) / sigma) ** 2) / (sigma * np.sqrt(2 * np.pi)) / (1 - a**2)
            ax.plot(a, dens, color=color, lw=1.5, label=f"option {i + 1}")
            if i == active:
                ax.fill_between(a, dens, color=color, alpha=0.5)
        else:
            p = np.asarray(d, float)
            xs = np.arange(len(p)) + (i - (len(dists) - 1) / 2) * 0.8 / max(len(dists), 1)
            ax.bar(xs, p, width=0.8 / max(len(dists), 1), color=color, alpha=1.0 if i == active else 0.35,
                   label=f"option {i + 1}")  # fmt: skip
    ax.set_yticks([])
    ax.set_xlabel("action (steering: - left, + right)" if dists and isinstance(dists[0], tuple) else "action")
    ax.legend(loc="upper left", fontsize=7, frameon=False)
    fig.tight_layout(pad=0.3)
    return _figure_to_array(fig)


def side_by_side(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    h = max(left.shape[0], right.shape[0])

    def pad(img: np.ndarray) -> np.ndarray:
        out = np.full((h, img.shape[1], 3), 255, np.uint8)
        out[: img.shape[0]] = img
        return out

    return np.concatenate([pad(to_rgb(left)), pad(to_rgb(right))], axis=1)


def option_map(
    background: np.ndarray,
    extent: tuple[float, float, float, float],
    positions: np.ndarray,
    options: np.ndarray,
    path: str,
    title: str = "",
) -> None:
    """Save a top-down map with every visited position coloured by the option that acted there (the paper's
    picture of the state space partitioned by the termination functions)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    h, w = background.shape[:2]
    fig = Figure(figsize=(8, 8 * h / w + 0.6), dpi=100)
    ax = fig.add_subplot(111)
    ax.imshow(background, extent=extent, interpolation="nearest")
    n = int(options.max()) + 1 if len(options) else 0
    for i in range(n):
        m = options == i
        ax.scatter(positions[m, 0], positions[m, 1], s=4, color=OPTION_COLORS[i % len(OPTION_COLORS)] / 255.0)
    handles = [
        Line2D([], [], marker="o", ls="", color=OPTION_COLORS[i % len(OPTION_COLORS)] / 255.0, label=f"option {i + 1}")
        for i in range(n)
    ]
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
