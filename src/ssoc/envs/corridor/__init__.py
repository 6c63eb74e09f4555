"""The corridor environment family: Panda3D first-person corridor mazes (the paper's 3D testbed).

Importing this package is cheap: Panda3D is loaded only when an environment is built. The main
entry points are the environment classes in :mod:`ssoc.envs.corridor.env` (registered as
``ssoc/Corridor-v0``, ``ssoc/CorridorColor-v0``, ``ssoc/CorridorInstruction-v0`` and
``ssoc/CorridorArrows-v0`` by ``import ssoc``, and their range-finder versions ``ssoc/Corridor*Rays-v0``:
``observation="rays"``, no rendering), :class:`~ssoc.envs.corridor.layout.Layout`,
:func:`~ssoc.envs.corridor.layout.load_layout` and
:func:`~ssoc.envs.corridor.generate.generate_layout`.
"""

from ssoc.envs.corridor.generate import generate_layout
from ssoc.envs.corridor.kinematics import VehicleParams
from ssoc.envs.corridor.layout import Layout, LayoutError, available_layouts, load_layout

__all__ = ["Layout", "LayoutError", "VehicleParams", "available_layouts", "generate_layout", "load_layout"]
