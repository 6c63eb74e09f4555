"""Observation wrappers for the paper's image preprocessing.

All wrappers act on a single image, which is either the whole observation (a ``Box`` of shape
``(H, W, C)`` or ``(H, W)``) or the entry ``key`` (default ``"image"``) of a ``Dict`` observation. Other
``Dict`` entries (``"instruction"``, ``"goal"``, ...) pass through untouched, so the wrappers compose in any
order, e.g. ``FrameStack(GrayScale(Crop(env, rows=(30, 120))), k=4)`` on an RGB 120x160 camera env (the
registered ``ssoc/Duckietown-v0`` already returns gray, cropped frames).

- :class:`GrayScale`: RGB ``(H, W, 3)`` -> luma ``(H, W, 1)`` uint8 (ITU-R BT.601 weights, bit-exact with
  OpenCV's ``cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)``, the preprocessing of Mnih et al.).
- :class:`Crop`: keep a row / column range of the image (Duckietown: 120x160 -> 90x160).
- :class:`FrameStack`: stack the last ``k`` images into ``(k, H, W, C)``, oldest first, padding at reset by
  repeating the first frame (Gymnasium's ``FrameStackObservation(..., padding_type="reset")``). This is
  the layout :class:`ssoc.replay.ReplayBuffer` stores frame by frame.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["Crop", "FrameStack", "GrayScale"]


class _ImageWrapper(gym.ObservationWrapper):
    """Base class: applies :meth:`_image` to the image (whole ``Box`` observation or ``Dict`` entry ``key``).

    Subclasses set ``self._image_space`` (the transformed image space) in ``__init__`` via
    :meth:`_set_image_space` and implement :meth:`_image`.
    """

    def __init__(self, env: gym.Env, key: str = "image") -> None:
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        self._key = key
        if isinstance(space, spaces.Dict):
            if key not in space.spaces:
                raise ValueError(f"Dict observation space has no key {key!r} (keys: {list(space.spaces)})")
            image_space = space.spaces[key]
            self._is_dict = True
        else:
            image_space = space
            self._is_dict = False
        if not isinstance(image_space, spaces.Box) or len(image_space.shape) not in (2, 3):
            raise ValueError(
                f"{type(self).__name__} expects a Box image of shape (H, W) or (H, W, C), got {image_space}"
            )
        self.input_image_space: spaces.Box = image_space

    def _set_image_space(self, image_space: spaces.Box) -> None:
        self.image_space = image_space
        if self._is_dict:
            parent = self.env.observation_space
            assert isinstance(parent, spaces.Dict)
            self.observation_space = spaces.Dict(
                {k: (image_space if k == self._key else s) for k, s in parent.spaces.items()}
            )
        else:
            self.observation_space = image_space

    def _check(self, image: Any) -> np.ndarray:
        image = np.asarray(image)
        if image.shape != self.input_image_space.shape:
            raise ValueError(
                f"{type(self).__name__}: image has shape {image.shape}, expected {self.input_image_space.shape}"
            )
        return image

    def _image(self, image: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def observation(self, observation: Any) -> Any:
        if self._is_dict:
            out = dict(observation)
            out[self._key] = self._image(self._check(observation[self._key]))
            return out
        return self._image(self._check(observation))


class GrayScale(_ImageWrapper, gym.utils.RecordConstructorArgs):
    """Convert an RGB uint8 image ``(H, W, 3)`` to gray ``(H, W, 1)`` uint8.

    Uses the ITU-R BT.601 luma weights ``0.299 R + 0.587 G + 0.114 B`` in OpenCV's 15-bit fixed point with
    rounding, so the result is bit-identical to ``cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)`` (the DQN
    preprocessing the paper follows for River Raid) without depending on OpenCV.

    Args:
        env: environment whose observation is a ``Box`` image or a ``Dict`` with entry ``key``.
        key: the ``Dict`` entry holding the image (ignored for ``Box`` observations).
    """

    # OpenCV's RGB2GRAY coefficients for 8-bit images (RY15, GY15, BY15 in its colour HAL): 15-bit fixed
    # point, summing to 2**15, so white maps to 255.
    _R, _G, _B, _SHIFT = 9798, 19235, 3735, 15

    def __init__(self, env: gym.Env, key: str = "image") -> None:
        gym.utils.RecordConstructorArgs.__init__(self, key=key)
        _ImageWrapper.__init__(self, env, key)
        src = self.input_image_space
        if len(src.shape) != 3 or src.shape[-1] != 3 or src.dtype != np.uint8:
            raise ValueError(f"GrayScale expects a uint8 RGB image of shape (H, W, 3), got {src}")
        h, w, _ = src.shape
        self._set_image_space(spaces.Box(0, 255, shape=(h, w, 1), dtype=np.uint8))

    def _image(self, image: np.ndarray) -> np.ndarray:
        return rgb_to_gray(image)


def rgb_to_gray(image: np.ndarray) -> np.ndarray:
    """BT.601 luma of a uint8 RGB array ``(..., 3)`` as uint8 ``(..., 1)`` (bit-exact with OpenCV)."""
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.shape[-1:] != (3,):
        raise ValueError(f"expected a uint8 array of shape (..., 3), got {image.dtype} {image.shape}")
    rgb = image.astype(np.uint32)
    gray = rgb[..., 0] * GrayScale._R + rgb[..., 1] * GrayScale._G + rgb[..., 2] * GrayScale._B
    gray += 1 << (GrayScale._SHIFT - 1)
    gray >>= GrayScale._SHIFT
    return gray.astype(np.uint8)[..., None]


class Crop(_ImageWrapper, gym.utils.RecordConstructorArgs):
    """Keep the rows ``rows[0]:rows[1]`` and columns ``cols[0]:cols[1]`` of the image.

    Bounds follow Python slice semantics (negative values count from the end, ``None`` means the edge). The
    returned image is a contiguous copy, so later in-place changes by the environment cannot leak into it.

    Args:
        env: environment whose observation is a ``Box`` image or a ``Dict`` with entry ``key``.
        rows: ``(start, stop)`` of the rows to keep, or ``None`` for all rows.
        cols: ``(start, stop)`` of the columns to keep, or ``None`` for all columns.
        key: the ``Dict`` entry holding the image (ignored for ``Box`` observations).
    """

    def __init__(
        self,
        env: gym.Env,
        rows: tuple[int | None, int | None] | None = None,
        cols: tuple[int | None, int | None] | None = None,
        key: str = "image",
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, rows=rows, cols=cols, key=key)
        _ImageWrapper.__init__(self, env, key)
        src = self.input_image_space
        self._rows = slice(*rows) if rows is not None else slice(None)
        self._cols = slice(*cols) if cols is not None else slice(None)
        low = np.asarray(src.low)[self._rows, self._cols]
        high = np.asarray(src.high)[self._rows, self._cols]
        if low.shape[0] == 0 or low.shape[1] == 0:
            raise ValueError(f"Crop(rows={rows}, cols={cols}) of an image of shape {src.shape} is empty")
        self._set_image_space(spaces.Box(low=low, high=high, dtype=src.dtype))

    def _image(self, image: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(image[self._rows, self._cols])


class FrameStack(_ImageWrapper, gym.utils.RecordConstructorArgs):
    """Stack the last ``k`` images into an array of shape ``(k, H, W, C)``, oldest first.

    A 2-D image ``(H, W)`` gets a channel axis, ``C = 1``. At :meth:`reset` the stack is filled with ``k``
    copies of the first frame (Gymnasium's ``padding_type="reset"``); after ``t`` steps it holds frames
    ``max(0, t-k+1) .. t`` with the missing older ones replaced by frame 0. For ``Dict`` observations only
    the entry ``key`` is stacked; the other entries pass through unchanged.

    Frames live in a ring of ``2k`` slots where every frame is written twice (slots ``i`` and ``i+k``), so
    the current stack is always the contiguous window ``[i+1, i+k]``: one write and one ``memcpy`` per step.
    Each returned stack is a new array that the wrapper never modifies afterwards.

    Args:
        env: environment whose observation is a ``Box`` image or a ``Dict`` with entry ``key``.
        k: number of frames to stack (``K`` in the paper).
        key: the ``Dict`` entry holding the image (ignored for ``Box`` observations).
    """

    def __init__(self, env: gym.Env, k: int, key: str = "image") -> None:
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"FrameStack needs an integer k >= 1, got {k!r}")
        gym.utils.RecordConstructorArgs.__init__(self, k=k, key=key)
        _ImageWrapper.__init__(self, env, key)
        self.k = int(k)
        src = self.input_image_space
        low, high = np.asarray(src.low), np.asarray(src.high)
        if len(src.shape) == 2:
            low, high = low[..., None], high[..., None]
        self._frame_shape: tuple[int, ...] = low.shape
        self._set_image_space(
            spaces.Box(
                low=np.broadcast_to(low, (self.k, *low.shape)).copy(),
                high=np.broadcast_to(high, (self.k, *high.shape)).copy(),
                dtype=src.dtype,
            )
        )
        self._ring = np.zeros((2 * self.k, *self._frame_shape), dtype=src.dtype)
        self._pos = 0
        self._empty = True

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self._empty = True
        return super().reset(seed=seed, options=options)

    def get_state(self) -> dict[str, Any]:
        """The stack's contents (a copy): with the simulator's state, what the next observations depend on."""
        return {"ring": self._ring.copy(), "pos": self._pos, "empty": self._empty}

    def set_state(self, state: dict[str, Any]) -> None:
        """Put back a :meth:`get_state` of a stack of the same shape."""
        if state["ring"].shape != self._ring.shape:
            raise ValueError(f"a frame stack of shape {state['ring'].shape}, not {self._ring.shape}")
        self._ring[:] = state["ring"]
        self._pos, self._empty = int(state["pos"]), bool(state["empty"])

    def _image(self, image: np.ndarray) -> np.ndarray:
        frame = image.reshape(self._frame_shape)
        k = self.k
        if self._empty:
            self._ring[:] = frame
            self._pos = k - 1
            self._empty = False
        else:
            self._pos = (self._pos + 1) % k
            self._ring[self._pos] = frame
            self._ring[self._pos + k] = frame
        return self._ring[self._pos + 1 : self._pos + 1 + k].copy()
