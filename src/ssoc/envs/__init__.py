"""Stand-alone Gymnasium environments of ssoc (never import agents or torch from here).

Importing this package registers the corridor family with Gymnasium (entry points are strings, so
registration loads nothing heavy):

- ``ssoc/Corridor-v0``: plain corridor, gray ``(36, 64, 1)`` images.
- ``ssoc/CorridorColor-v0``: RGB ``(36, 64, 3)``; green/red cues before junctions.
- ``ssoc/CorridorInstruction-v0``: ``Dict(image, instruction)``; left/centre/right instruction.
- ``ssoc/CorridorArrows-v0``: ``Dict(image, goal)``; arrows show the way to the goal.

and their range-finder versions (``observation="rays"``: a float32 vector of wall distances, no
rendering; see ``docs/corridor.md``): ``ssoc/CorridorRays-v0``, ``ssoc/CorridorColorRays-v0``,
``ssoc/CorridorInstructionRays-v0``, ``ssoc/CorridorArrowsRays-v0``. ``env_kwargs={"observation":
"rays"}`` on any image id gives the same env.

All have a 1000-step time limit (``gymnasium.make(id, max_episode_steps=N)`` changes it).

The survival suite (:mod:`ssoc.envs.survival`): ``ssoc/SurvivalHopper-v0``, ``ssoc/SurvivalWalker2d-v0`` (extra
``mujoco``) and ``ssoc/SurvivalCartPole-v0``, standard tasks with the paper's reward (-1 at the fall).
"""

from gymnasium.envs.registration import register, registry

CORRIDOR_IDS = {
    "ssoc/Corridor-v0": "ssoc.envs.corridor.env:CorridorEnv",
    "ssoc/CorridorColor-v0": "ssoc.envs.corridor.env:CorridorColorEnv",
    "ssoc/CorridorInstruction-v0": "ssoc.envs.corridor.env:CorridorInstructionEnv",
    "ssoc/CorridorArrows-v0": "ssoc.envs.corridor.env:CorridorArrowsEnv",
}
CORRIDOR_RAYS_IDS = {
    "ssoc/CorridorRays-v0": "ssoc.envs.corridor.env:CorridorEnv",
    "ssoc/CorridorColorRays-v0": "ssoc.envs.corridor.env:CorridorColorEnv",
    "ssoc/CorridorInstructionRays-v0": "ssoc.envs.corridor.env:CorridorInstructionEnv",
    "ssoc/CorridorArrowsRays-v0": "ssoc.envs.corridor.env:CorridorArrowsEnv",
}
"""The corridor variants with range-finder observations (``observation="rays"``)."""
MAX_EPISODE_STEPS = 1000

for _id, _entry in CORRIDOR_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry, max_episode_steps=MAX_EPISODE_STEPS)
for _id, _entry in CORRIDOR_RAYS_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry, max_episode_steps=MAX_EPISODE_STEPS, kwargs={"observation": "rays"})

from ssoc.envs import external as external  # noqa: E402,F401  (River Raid, Duckietown: optional extras)
from ssoc.envs import survival as survival  # noqa: E402,F401  (Hopper, Walker2d, CartPole with -1 at the fall)

if "ssoc/Drift-v0" not in registry:  # a tiny vector env for quick checks of option learners
    register(id="ssoc/Drift-v0", entry_point="ssoc.envs.toy:DriftEnv")

__all__ = ["CORRIDOR_IDS", "CORRIDOR_RAYS_IDS", "MAX_EPISODE_STEPS"]
