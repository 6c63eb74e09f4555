"""Build an environment from an id: ``gymnasium.make`` plus the frame stacking the agents expect."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ssoc.errors import UserError


class UnknownEnvError(UserError):
    """The environment id is not registered."""


def is_image_space(space: gym.Space) -> bool:
    """True for a uint8 image Box (H, W, C) or a Dict whose 'image' entry is one."""
    if isinstance(space, gym.spaces.Dict):
        space = space.spaces.get("image")
    return isinstance(space, gym.spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3


def unknown_env(env_id: str, e: Exception) -> UnknownEnvError:
    known = sorted(k for k in gym.registry if k.startswith("ssoc/"))
    return UnknownEnvError(f"unknown environment {env_id!r} ({type(e).__name__}); ssoc ids: {', '.join(known)}")


def check_env_id(env_id: str) -> None:
    """Refuse an id that ``gymnasium.make`` would not find, without making the env (a sweep, when planned)."""
    import ssoc  # noqa: F401 - registers the ssoc/ ids

    try:
        gym.spec(env_id)
    except gym.error.Error as e:
        raise unknown_env(env_id, e) from e


def make_env(
    env_id: str,
    frame_stack: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    render_mode: str | None = None,
) -> gym.Env:
    """``gymnasium.make(env_id)``; image observations are stacked over the last ``frame_stack`` frames."""
    import ssoc  # noqa: F401 - registers the ssoc/ ids

    kwargs = dict(env_kwargs or {})
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.Error as e:
        raise unknown_env(env_id, e) from e
    except (TypeError, ValueError) as e:
        if isinstance(e, UserError) or not env_kwargs:
            raise  # without env_kwargs a TypeError is a bug, not bad input: keep its traceback
        first = str(e).splitlines()[0] if str(e) else ""
        raise UserError(f"{env_id} refuses env_kwargs {env_kwargs}: {type(e).__name__}: {first}") from e
    if frame_stack and frame_stack > 0 and is_image_space(env.observation_space):
        from ssoc.envs.wrappers import FrameStack

        env = FrameStack(env, frame_stack)
    return env
