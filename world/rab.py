"""Emulation of the E-puck IR range-and-bearing board (paper eq. 2, 4-6).

Robot i carries K receivers evenly spaced on its rim (30 degrees apart for K = 12; receiver 0 faces
forward). An emitting robot j radiates from the point of its rim that faces i. Receiver k sees power

    mu_k = P * g(alpha_k) / rho_k^2 * exp(sigma * N(0, 1))

where rho_k is the distance from the receiver to the source, alpha_k the angle between the
receiver's axis and the source's bearing from the robot's centre (a far-field response: the real
board's receivers sit behind a common diffuser) and g a triangular angular response of half-width
`fov_deg`. With the default half-width of one receiver spacing (30 degrees) the two strongest
receivers split the power linearly in angle, so that eq. 2 and eq. 4-6 invert the noise-free model
exactly; every measurement error then comes from the noise model (bearing noise, lognormal power),
which makes range error grow with distance as on the real board. The board then does
what the paper says: bearing from the two strongest receivers (eq. 2), a distance rho_k per
receiver from its power (inverting the model at the estimated bearing), eq. 4 per receiver, their
mean (eq. 5) and the centre distance d = lambda + r (eq. 6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from swarmsplit.world import kernels

if TYPE_CHECKING:
    from swarmsplit.world.draws import Draws
    from swarmsplit.world.scenario import RabSection

MIN_RANGING_GAIN = kernels.MIN_RANGING_GAIN  # a receiver at the edge of its response gives no usable range (eq. 4)


@dataclass(frozen=True, slots=True)
class RabModel:
    """The board model: the scenario's `[rab]` section on bodies of radius `body_radius_m` (eq. 2-4)."""

    board: RabSection
    body_radius_m: float

    @property
    def two_receivers(self) -> bool:
        """A response one receiver spacing wide: only the two receivers either side of a source see it."""
        return self.board.fov_deg * self.board.receivers == 360.0 and self.board.receivers >= 3


def measure(
    model: RabModel, pose_rx: np.ndarray, xy_tx: np.ndarray, draws: Draws | None, *, general: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Range and bearing of each emitter as each receiver's board reports them (None: noise-free).

    With the default response (`two_receivers`) only the two receivers either side of the source's bearing
    see any power, so only those two are modelled and only their noise drawn (two power draws and one
    bearing draw a packet); otherwise (or `general`) every receiver is. Noise-free the two give the same
    numbers to the last bit (tests/unit/test_rab.py); both are one compiled loop (world/kernels.py)."""
    m = pose_rx.shape[0]
    if m == 0:
        return np.empty(0), np.empty(0)
    pose, xy = np.ascontiguousarray(pose_rx, dtype=np.float64), np.ascontiguousarray(xy_tx, dtype=np.float64)
    bearing_sigma = math.radians(model.board.bearing_noise_deg) if draws is not None else 0.0
    power_sigma = model.board.power_noise_sigma if draws is not None else 0.0
    r, fov = model.body_radius_m, math.radians(model.board.fov_deg)
    if model.two_receivers and not general:
        z = draws.normals((m, 3)) if draws is not None else np.zeros((m, 3))
        return kernels.board_two(pose, xy, r, model.board.receivers, fov, z, bearing_sigma, power_sigma)
    n_rx = model.board.receivers
    z_power = draws.normals((m, n_rx)) if draws is not None else np.zeros((m, n_rx))
    z_bearing = draws.normals(m) if draws is not None else np.zeros(m)
    return kernels.board_general(pose, xy, r, n_rx, fov, z_power, z_bearing, bearing_sigma, power_sigma)
