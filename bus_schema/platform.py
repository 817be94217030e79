"""What a robot knows of its own body: the part of the scenario's platform it needs, sent in every Rx.

The scenario's `[platform]` section is the one owner of the robot's dimensions (world/scenario.py); the world
sends these three to every robot with each tick's Rx, as it sends dt, because the controller's equations need
them: eq. 12 measures the gap x = d - 2r from the body's radius, eq. 17-18 turn (v, w) into wheel speeds with
the wheel base and the wheel radius.
"""

from __future__ import annotations

import math
from typing import NamedTuple


class Platform(NamedTuple):
    """The robot's body radius r, wheel base l and wheel radius r_w, in metres."""

    body_radius_m: float
    wheel_base_m: float
    wheel_radius_m: float

    @property
    def rpm_per_mps(self) -> float:
        """Wheel rpm per m/s of rim speed: the factor 60 / (2 pi r_w) of eq. 17-18."""
        return 60.0 / (2.0 * math.pi * self.wheel_radius_m)
