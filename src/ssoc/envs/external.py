"""Registration of the external testbeds (optional extras): River Raid (ALE) and Gym-Duckietown.

The ids are always registered, with string entry points, so importing this module loads neither the emulator
nor the simulator. Making an id whose extra is not installed raises :class:`MissingExtraError`, a one-line
message with the install command (the CLI prints it and exits with code 2).

- ``ssoc/RiverRaid-v0``, ``ssoc/RiverRaidRAM-v0`` (the console's 128-byte RAM as the observation): extra
  ``atari`` (``pip install -e ".[atari]"``), see :mod:`ssoc.envs.riverraid`.
- ``ssoc/Duckietown-v0``, ``ssoc/DuckietownArrows-v0`` (and ``ssoc/DuckietownState-v0``,
  ``ssoc/DuckietownArrowsState-v0``: a lane-state vector, no rendering): the simulator pins an old numpy, so it
  lives in its own virtualenv, ``make duckietown`` -> ``.venv-duckietown``; see :mod:`ssoc.envs.duckietown` and
  ``docs/envs.md``.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from ssoc.errors import UserError

__all__ = ["EXTERNAL_IDS", "MissingExtraError", "ATARI_INSTALL", "DUCKIETOWN_INSTALL"]

ATARI_INSTALL = 'pip install -e ".[atari]" (or `make venv`, which installs it)'
DUCKIETOWN_INSTALL = (
    'make duckietown (a venv of its own with the extra: pip install -e ".[duckietown]"), then use '
    ".venv-duckietown/bin/python (see docs/envs.md)"
)


class MissingExtraError(UserError, ImportError):
    """An environment's optional dependency is not installed (message: what to install)."""


# id -> (entry point, max_episode_steps)
EXTERNAL_IDS: dict[str, tuple[str, int]] = {
    # 27 000 agent steps = 108 000 emulator frames, the ALE v5 episode cap.
    "ssoc/RiverRaid-v0": ("ssoc.envs.riverraid:RiverRaidEnv", 27_000),
    "ssoc/RiverRaidRAM-v0": ("ssoc.envs.riverraid:RiverRaidEnv", 27_000),
    "ssoc/Duckietown-v0": ("ssoc.envs.duckietown:DuckietownEnv", 1500),
    "ssoc/DuckietownArrows-v0": ("ssoc.envs.duckietown:DuckietownArrowsEnv", 500),
    # the same two with a lane-state vector instead of the camera image (no rendering)
    "ssoc/DuckietownState-v0": ("ssoc.envs.duckietown:DuckietownEnv", 1500),
    "ssoc/DuckietownArrowsState-v0": ("ssoc.envs.duckietown:DuckietownArrowsEnv", 500),
}
_KWARGS: dict[str, dict] = {
    "ssoc/RiverRaidRAM-v0": {"observation": "ram"},
    "ssoc/DuckietownState-v0": {"observation": "state"},
    "ssoc/DuckietownArrowsState-v0": {"observation": "state"},
}

for _id, (_entry, _steps) in EXTERNAL_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry, max_episode_steps=_steps, kwargs=_KWARGS.get(_id, {}))
