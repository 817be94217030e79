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

import numpy as np

from world import kernels

EMITTER_POWER = 1.0
MIN_RANGING_GAIN = kernels.MIN_RANGING_GAIN  # a receiver at the edge of its response gives no usable range (eq. 4)


@dataclass(frozen=True, slots=True)
class RabModel:
    """Parameters of the board model."""

    robot_radius_m: float
    receivers: int = 12
    fov_deg: float = 30.0
    bearing_noise_deg: float = 0.0
    power_noise_sigma: float = 0.0

    @property
    def receiver_angles(self) -> np.ndarray:
        return 2.0 * np.pi * np.arange(self.receivers) / self.receivers

    @property
    def receiver_gaps(self) -> np.ndarray:
        """(K, K): the wrapped angle from receiver k1's axis to receiver k2's, for eq. 2's interpolation."""
        gaps = _RECEIVER_GAPS.get(self.receivers)
        if gaps is None:
            phi = self.receiver_angles
            gaps = _RECEIVER_GAPS[self.receivers] = _wrap(phi[None, :] - phi[:, None])
        return gaps

    def gain(self, alpha: np.ndarray) -> np.ndarray:
        """Angular response of one receiver: 1 on axis, falling linearly to 0 at +-fov."""
        return np.clip(1.0 - np.abs(alpha) / math.radians(self.fov_deg), 0.0, None)


_RECEIVER_GAPS: dict[int, np.ndarray] = {}


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angle wrapped to [-pi, pi]: arg(exp(i a)), as atan2(sin a, cos a) on real arrays (no complex temporaries;
    the board model makes five wraps a packet)."""
    return np.arctan2(np.sin(a), np.cos(a))


def _source(pose_rx: np.ndarray, xy_tx: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """The emitting point (the rim of j facing i) and its bearing from i's centre, world frame, shape (M, 1)."""
    centre = pose_rx[:, :2]
    to_rx = centre - xy_tx
    d = np.linalg.norm(to_rx, axis=1, keepdims=True)
    source = xy_tx + r * to_rx / np.maximum(d, 1e-12)
    return source, np.arctan2(source[:, 1:2] - centre[:, 1:2], source[:, 0:1] - centre[:, 0:1])


def _powers(
    model: RabModel, pose_rx: np.ndarray, source: np.ndarray, bearing: np.ndarray, phi: np.ndarray
) -> np.ndarray:
    """Noise-free power on receivers at body angles `phi` ((1, K) for all, or (M, c) per row)."""
    r = model.robot_radius_m
    axes = pose_rx[:, 2:3] + phi  # world angle of each receiver axis
    qx = pose_rx[:, 0:1] + r * np.cos(axes)
    qy = pose_rx[:, 1:2] + r * np.sin(axes)
    ux = source[:, 0:1] - qx
    uy = source[:, 1:2] - qy
    rho2 = np.maximum(ux * ux + uy * uy, 1e-12)
    # far-field response: the incidence angle is the source's bearing from the centre minus the axis
    alpha = _wrap(bearing - axes)
    return EMITTER_POWER * model.gain(alpha) / rho2


def received_power(
    model: RabModel, pose_rx: np.ndarray, xy_tx: np.ndarray, rng: np.random.Generator | None
) -> np.ndarray:
    """Power on each receiver of each receiving robot, shape (M, K), from M receiver poses and emitter positions."""
    source, bearing = _source(pose_rx, xy_tx, model.robot_radius_m)
    mu = _powers(model, pose_rx, source, bearing, model.receiver_angles[None, :])
    if rng is not None and model.power_noise_sigma > 0.0:
        mu = mu * np.exp(model.power_noise_sigma * rng.standard_normal(mu.shape))
    return mu


def decode(model: RabModel, mu: np.ndarray, rng: np.random.Generator | None) -> tuple[np.ndarray, np.ndarray]:
    """The board's range and bearing estimates from receiver powers (M, K) -> (range_m, bearing) of shape (M,)."""
    m = mu.shape[0]
    if m == 0:
        return np.empty(0), np.empty(0)
    rows = np.arange(m)
    order = np.argsort(-mu, axis=1)
    k1, k2 = order[:, 0], order[:, 1]
    return _decode_top2(model, k1, k2, mu[rows, k1], mu[rows, k2], rng)


def _decode_top2(
    model: RabModel, k1: np.ndarray, k2: np.ndarray, mu1: np.ndarray, mu2: np.ndarray, rng: np.random.Generator | None
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 2 and 4-6 from the two strongest receivers (indices k1, k2 and their powers)."""
    m = len(k1)
    phi = model.receiver_angles
    # eq. 2: xi = (phi1 mu1 + phi2 mu2) / (mu1 + mu2), interpolated on the circle
    frac = np.where(mu1 + mu2 > 0, mu2 / np.maximum(mu1 + mu2, 1e-300), 0.0)
    xi = phi[k1] + frac * model.receiver_gaps[k1, k2]  # the same numbers as _wrap(phi[k2] - phi[k1])
    if rng is not None and model.bearing_noise_deg > 0.0:
        xi = xi + math.radians(model.bearing_noise_deg) * rng.standard_normal(m)
    xi = _wrap(xi)

    r = model.robot_radius_m
    lam_sum = np.zeros(m)
    lam_n = np.zeros(m)
    for k, mu_k in ((k1, mu1), (k2, mu2)):
        delta = np.abs(_wrap(xi - phi[k]))
        g = model.gain(delta)
        ok = (mu_k > 0) & (g >= MIN_RANGING_GAIN)
        rho = np.sqrt(EMITTER_POWER * g / np.where(ok, mu_k, 1.0))  # distance rho_k from signal strength
        # eq. 4: lambda^2 - 2 r lambda cos|xi - phi_k| + (r^2 - rho_k^2) = 0, positive root
        disc = np.maximum(rho * rho - (r * np.sin(delta)) ** 2, 0.0)
        lam = r * np.cos(delta) + np.sqrt(disc)
        lam_sum += np.where(ok, lam, 0.0)
        lam_n += ok
    lam_mean = lam_sum / np.maximum(lam_n, 1)  # eq. 5
    rng_est = np.where(lam_n > 0, lam_mean + r, np.nan)  # eq. 6: d = lambda + r
    return rng_est, xi


def measure(
    model: RabModel, pose_rx: np.ndarray, xy_tx: np.ndarray, rng: np.random.Generator | None
) -> tuple[np.ndarray, np.ndarray]:
    """Range and bearing of each emitter as each receiver's board reports them."""
    if model.fov_deg * model.receivers == 360.0 and model.receivers >= 3:
        return _measure_two(model, pose_rx, xy_tx, rng)
    return decode(model, received_power(model, pose_rx, xy_tx, rng), rng)


def _measure_two(
    model: RabModel, pose_rx: np.ndarray, xy_tx: np.ndarray, rng: np.random.Generator | None
) -> tuple[np.ndarray, np.ndarray]:
    """`decode(received_power(...))` when the response's half-width is one receiver spacing (the default).

    Then only the two receivers either side of the source's bearing see any power, so the model and the
    decoder need only those two, and only their noise is drawn (two power draws and one bearing draw a
    packet). The same model as the general path, noise-free to the last bit and noisy in distribution
    (tests/unit/test_rab.py checks both), computed by one compiled loop (world/kernels.py).
    """
    m = pose_rx.shape[0]
    if m == 0:
        return np.empty(0), np.empty(0)
    z = rng.standard_normal((m, 3)) if rng is not None else np.zeros((m, 3))
    bearing_sigma = math.radians(model.bearing_noise_deg) if rng is not None else 0.0
    power_sigma = model.power_noise_sigma if rng is not None else 0.0
    pose, xy = np.ascontiguousarray(pose_rx, dtype=np.float64), np.ascontiguousarray(xy_tx, dtype=np.float64)
    return kernels.board_two(pose, xy, model.robot_radius_m, model.receivers, math.radians(model.fov_deg), z,
                             bearing_sigma, power_sigma)  # fmt: skip


def true_range_bearing(pose_rx: np.ndarray, xy_tx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact centre distance and body-frame bearing, for tests and metrics."""
    delta = xy_tx - pose_rx[:, :2]
    return np.linalg.norm(delta, axis=1), _wrap(np.arctan2(delta[:, 1], delta[:, 0]) - pose_rx[:, 2])
