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
        raise ValueError(
            "the evaluation environment returned no frame: create it with render_mode='rgb_array'"
        )
    f = to_rgb(frame).copy()
    opt = act_info.get("option")
    if opt is not None:
        c = OPTION_COLORS[int(opt) % len(OPTION_COLORS)]
        f[:border], f[-border:], f[:, :border], f[:, -border:] = c, c, c, c
    return f
