"""Vehicle model: a kinematic bicycle at constant speed, integrated exactly along circular arcs.

State ``(x, y, heading)``; the steering angle ``delta`` is held for one decision interval ``dt``.
The yaw rate is ``v / L * tan(delta)``; a positive action steers right (clockwise), matching the
paper's convention. With constant ``delta`` the path is a circle of radius ``L / tan(delta)``, so
each decision moves the vehicle along an exact arc, cut into sub-step chords for collision tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["VehicleParams", "arc_points"]


@dataclass(frozen=True)
class VehicleParams:
    """Kinematic constants.

    Defaults: 2 m/s, one decision every 0.25 s (0.5 m per decision, 4 decisions per 2 m cell),
    steering ``30 * a`` degrees, wheelbase chosen so that the full-lock turning radius is 1 m, half
    the 2 m corridor width: a full-lock 90-degree turn started on the centre line follows the
    centre line around a corner (quarter circle about the inner corner), with 0.8 m clearance to
    both the inner corner and the outer walls for the 0.2 m vehicle radius.

    Args:
        speed: forward speed in m/s.
        dt: simulated seconds per decision.
        max_steer_deg: steering angle at ``|action| = 1``, in degrees (< 90).
        turn_radius: turning radius at full lock in metres; sets the wheelbase
            ``L = turn_radius * tan(max_steer)``.
        radius: collision radius of the vehicle in metres.
        max_substep: longest sub-step chord in metres (arc accuracy of the collision test).
    """

    speed: float = 2.0
    dt: float = 0.25
    max_steer_deg: float = 30.0
    turn_radius: float = 1.0
    radius: float = 0.2
    max_substep: float = 0.1

    def __post_init__(self) -> None:
        for name in ("speed", "dt", "turn_radius", "radius", "max_substep"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"VehicleParams.{name} must be a positive number, got {v!r}")
        if not 0 < self.max_steer_deg < 90:
            raise ValueError(f"VehicleParams.max_steer_deg must be in (0, 90), got {self.max_steer_deg!r}")

    @property
    def wheelbase(self) -> float:
        """Wheelbase ``L`` in metres."""
        return self.turn_radius * math.tan(math.radians(self.max_steer_deg))

    @property
    def step_length(self) -> float:
        """Distance travelled per decision, in metres."""
        return self.speed * self.dt

    @property
    def n_substeps(self) -> int:
        """Chords per decision."""
        return max(1, math.ceil(self.step_length / self.max_substep - 1e-9))

    def yaw_rate(self, action: float) -> float:
        """Yaw rate (rad/s, counter-clockwise positive) for an action in ``[-1, 1]``."""
        delta = math.radians(self.max_steer_deg) * action
        return -self.speed * math.tan(delta) / self.wheelbase


def arc_points(x: float, y: float, heading: float, yaw_rate: float, speed: float, dt: float, n: int) -> np.ndarray:
    """Exact poses along a constant-curvature move, at ``n + 1`` equally spaced times in ``[0, dt]``.

    Returns an ``(n + 1, 3)`` array of ``x, y, heading`` (heading not wrapped).
    """
    t = np.linspace(0.0, dt, n + 1)
    th = heading + yaw_rate * t
    out = np.empty((n + 1, 3))
    if abs(yaw_rate) < 1e-12:
        out[:, 0] = x + speed * t * math.cos(heading)
        out[:, 1] = y + speed * t * math.sin(heading)
    else:
        k = speed / yaw_rate
        out[:, 0] = x + k * (np.sin(th) - math.sin(heading))
        out[:, 1] = y - k * (np.cos(th) - math.cos(heading))
    out[:, 2] = th
    return out
