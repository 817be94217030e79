"""What the real E-puck range-and-bearing board adds to the analytic model of world/rab.py.

- Range from the real board's measured received power (`rab.range_model = "real_epuck"`): the ARGoS e-puck
  plugin's fit of the real board (docs/robustness.md, "The real E-puck") gives, per gap (the centre distance
  minus two body radii: the plugin's two 3.5 cm e-puck radii, the scenario's platform.body_radius_m here), the
  received power as a lognormal law, exp(N(mu, sigma)), with mu and sigma measured at 0, 2, 5, 10, 15, 30, 45,
  60 and 80 cm (`world/data/epuck_real_range_noise.tsv`). The board turns a power P back into a gap with its
  calibration curve gap_cm = exp(a + b P). Between rows mu and sigma are interpolated linearly and beyond the
  ends the end rows' lines extended, as the plugin does (the last two rows are equal: beyond 80 cm the law
  stays at theirs). At a 30 cm gap the +-1 sigma band of the measured gap is about 14-55 cm; above 45 cm mu no
  longer falls, so the board cannot tell 45 cm from 80 cm.
- Occlusion by robot bodies (`rab.occlusion`): a packet is not received when the segment between the two
  robots' centres passes through the body of a third robot, as ARGoS's range-and-bearing medium checks with a
  ray between the two.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.world import kernels

if TYPE_CHECKING:
    from swarmsplit.world.draws import Draws

# the board's calibration curve, power -> gap (cm): gap = exp(A + B P), from the same plugin
CALIBRATION_A = 9.06422181283387
CALIBRATION_B = -0.00565074879677167


@dataclass(frozen=True)
class RangeTable:
    """The real board's received power per gap: lognormal mu and sigma (natural log) at each gap (cm)."""

    gap_cm: np.ndarray
    mu: np.ndarray
    sigma: np.ndarray
    offset_m: float  # centre distance at which the table's gap is 0: two of the scenario's body radii

    def draw(self, distance_m: np.ndarray, draws: Draws) -> np.ndarray:
        """Measured centre distances (m) for true centre distances, one lognormal power draw each."""
        return self.draw_gap_cm(distance_m, draws) / 100.0 + self.offset_m

    def draw_gap_cm(self, distance_m: np.ndarray, draws: Draws) -> np.ndarray:
        """The gaps (cm) the board measures for true centre distances: a received power drawn from the table's
        lognormal law at the true gap, turned back into a gap by the calibration curve."""
        gap = 100.0 * (np.asarray(distance_m, dtype=np.float64) - self.offset_m)
        return self._gaps(gap, draws.normals(gap.shape))

    def quantiles(self, distance_m: float, z: float) -> float:
        """The measured centre distance at z standard deviations of the power draw (z > 0: a stronger power,
        a shorter range): the band a user can read the noise from."""
        gap = np.array([100.0 * (distance_m - self.offset_m)])
        return float(self._gaps(gap, np.array([z]))[0] / 100.0 + self.offset_m)

    def _gaps(self, gap_cm: np.ndarray, z: np.ndarray) -> np.ndarray:
        # mu and sigma linear between the table's rows and extended beyond its ends, as the plugin's interpolation
        return kernels.real_board_gaps(
            np.ascontiguousarray(gap_cm.ravel()),
            self.gap_cm,
            self.mu,
            self.sigma,
            np.ascontiguousarray(z.ravel()),
            CALIBRATION_A,
            CALIBRATION_B,
        ).reshape(gap_cm.shape)


def load_range_table(path: str, *, offset_m: float, field: str = "rab.range_table") -> RangeTable:
    """The table in `path` (tab-separated gap_cm, mu, sigma; '#' comments), or the packaged one for ''.
    Every problem is a ConfigError naming the field."""
    if path:
        p = Path(path)
        try:
            text = p.read_text()
        except FileNotFoundError:
            raise ConfigError(f"{field}: {p}: no such file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{field}: {p}: cannot be read ({exc})") from None
        where = str(p)
    else:
        text = resources.files("swarmsplit.world").joinpath("data/epuck_real_range_noise.tsv").read_text()
        where = "the packaged table"
    rows = []
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line or line.startswith("gap_cm"):
            continue
        parts = line.split()
        try:
            if len(parts) != 3:
                raise ValueError
            rows.append(tuple(float(x) for x in parts))
        except ValueError:
            raise ConfigError(f"{field}: {where} line {n}: expected gap_cm, mu and sigma, got {line!r}") from None
    if len(rows) < 2:
        raise ConfigError(f"{field}: {where}: needs at least two rows of gap_cm, mu, sigma")
    gap, mu, sigma = (np.array(col) for col in zip(*rows, strict=True))
    if not np.all(np.isfinite([gap, mu, sigma])):
        raise ConfigError(f"{field}: {where}: every value must be finite")
    if np.any(np.diff(gap) <= 0):
        raise ConfigError(f"{field}: {where}: gap_cm must increase from row to row")
    if np.any(sigma < 0):
        raise ConfigError(f"{field}: {where}: sigma must not be negative")
    return RangeTable(gap, mu, sigma, offset_m)


def occluded(xy: np.ndarray, rx: np.ndarray, tx: np.ndarray, radius: float) -> np.ndarray:
    """For each ordered pair (receiver rx[n], emitter tx[n]) of robots within range: does a third robot's body
    (a disc of `radius`) cut the segment between their centres? A third robot that can is within range of the
    receiver, so each pair is checked against the receiver's other neighbours in the same list."""
    m = len(rx)
    hidden = np.zeros(m, dtype=bool)
    if m == 0:
        return hidden
    order = np.argsort(rx, kind="stable")
    rx_s, tx_s = rx[order], tx[order]
    starts = np.searchsorted(rx_s, rx_s, side="left")
    ends = np.searchsorted(rx_s, rx_s, side="right")
    counts = ends - starts
    # every (packet, candidate) pair: the candidates of packet n are the emitters heard by the same receiver
    pk = np.repeat(np.arange(m), counts)
    cand = tx_s[np.repeat(starts, counts) + (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts))]
    keep = cand != tx_s[pk]
    pk, cand = pk[keep], cand[keep]
    a, b, c = xy[rx_s[pk]], xy[tx_s[pk]], xy[cand]
    ab = b - a
    ca = c - a
    length2 = np.maximum(ab[:, 0] * ab[:, 0] + ab[:, 1] * ab[:, 1], 1e-18)
    s = (ca[:, 0] * ab[:, 0] + ca[:, 1] * ab[:, 1]) / length2
    inside = (s > 0.0) & (s < 1.0)  # the third robot lies between the two, not behind either
    closest = a + s[:, None] * ab
    off = c - closest
    near = off[:, 0] * off[:, 0] + off[:, 1] * off[:, 1] < radius * radius
    blocked = np.zeros(m, dtype=bool)
    np.logical_or.at(blocked, pk[inside & near], True)
    hidden[order] = blocked
    return hidden
