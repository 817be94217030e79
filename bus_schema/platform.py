"""E-puck platform constants, loaded from `epuck.toml`."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources


@dataclass(frozen=True, slots=True)
class Platform:
    """Physical constants of one robot: what both the world and the controller must agree on."""

    wheel_base_m: float
    robot_radius_m: float
    wheel_radius_m: float
    sensing_radius_m: float
    max_wheel_rpm: float

    @property
    def rpm_per_mps(self) -> float:
        """Wheel rpm per m/s of rim speed: the factor 60 / (2 pi r_w) of eq. 17-18."""
        return 60.0 / (2.0 * math.pi * self.wheel_radius_m)

    @property
    def max_wheel_speed_mps(self) -> float:
        return self.max_wheel_rpm / self.rpm_per_mps


def load_platform() -> Platform:
    text = resources.files("bus_schema").joinpath("epuck.toml").read_text()
    data = tomllib.loads(text)
    fields = set(Platform.__dataclass_fields__)
    if set(data) != fields:
        raise ValueError(f"epuck.toml: expected fields {sorted(fields)}, got {sorted(data)}")
    return Platform(**{k: float(v) for k, v in data.items()})


EPUCK = load_platform()
