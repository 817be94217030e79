"""The emulated range-and-bearing board: error bounds over a grid of poses, noise statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmsplit.world.draws import Draws
from swarmsplit.world.rab import RabModel, measure
from swarmsplit.world.scenario import load_scenario

EPUCK = load_scenario(None).platform  # the paper's robot (Table 1), as the default scenario has it

R = EPUCK.body_radius_m


def board(body_radius_m: float = R, **fields) -> RabModel:
    """The paper's board without noise (unless given), some of its `[rab]` fields changed."""
    noise_free = {"bearing_noise_deg": 0.0, "power_noise_sigma": 0.0}
    section = load_scenario(None, {f"rab.{k}": v for k, v in (noise_free | fields).items()}).rab
    return RabModel(section, body_radius_m)


def true_range_bearing(pose_rx: np.ndarray, xy_tx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact centre distance and body-frame bearing."""
    delta = xy_tx - pose_rx[:, :2]
    return np.linalg.norm(delta, axis=1), np.angle(np.exp(1j * (np.arctan2(delta[:, 1], delta[:, 0]) - pose_rx[:, 2])))


def grid(d: float) -> tuple[np.ndarray, np.ndarray]:
    """Emitters at distance d all round a receiver, for 13 receiver headings."""
    ang = np.linspace(-np.pi, np.pi, 721)
    th = np.linspace(-np.pi, np.pi, 13)
    a, t = (x.ravel() for x in np.meshgrid(ang, th))
    pose = np.column_stack([np.full_like(a, 0.3), np.full_like(a, -0.2), t])
    xy = pose[:, :2] + d * np.column_stack([np.cos(a), np.sin(a)])
    return pose, xy


def errors(model: RabModel, d: float, rng=None) -> tuple[np.ndarray, np.ndarray]:
    pose, xy = grid(d)
    rng_m, brg_m = measure(model, pose, xy, rng)
    tr, tb = true_range_bearing(pose, xy)
    return np.abs(np.angle(np.exp(1j * (brg_m - tb)))), rng_m - tr


@pytest.mark.parametrize(
    "d, max_bearing_deg, max_range_mm",
    [(2 * R, 7.0, 4.0), (0.045, 3.5, 1.5), (0.06, 1.0, 0.6), (0.1, 0.3, 0.5), (0.2, 0.1, 0.4), (0.4, 0.05, 0.4)],
)
def test_noise_free_board_is_accurate_over_a_grid_of_poses(d, max_bearing_deg, max_range_mm):
    """Without noise the eq. 2 / eq. 4-6 decoder inverts the board model; errors are near-field only."""
    eb, er = errors(board(body_radius_m=R), d)
    assert np.all(np.isfinite(er))
    assert math.degrees(eb.max()) < max_bearing_deg
    assert np.abs(er).max() * 1000 < max_range_mm


def test_bearing_noise_has_the_configured_spread():
    model = board(body_radius_m=R, bearing_noise_deg=5.0)
    pose, xy = grid(0.2)
    _, brg = measure(model, pose, xy, Draws(0))
    _, tb = true_range_bearing(pose, xy)
    err = np.degrees(np.angle(np.exp(1j * (brg - tb))))
    assert abs(err.mean()) < 0.2
    assert err.std() == pytest.approx(5.0, rel=0.05)


def test_power_noise_makes_range_error_grow_with_distance():
    model = board(body_radius_m=R, power_noise_sigma=0.2)
    spread = []
    for d in (0.08, 0.2, 0.4):
        _, er = errors(model, d, Draws(1))
        spread.append(er.std())
    assert spread[0] < spread[1] < spread[2]
    # lognormal power with sigma s gives about s/2 relative error in range (mu ~ 1/rho^2)
    assert spread[2] / 0.4 == pytest.approx(0.1, rel=0.35)


def test_the_two_strongest_receivers_bracket_the_source():
    model = board(body_radius_m=R)
    pose = np.array([[0.0, 0.0, 0.0]])
    for deg in (0.0, 10.0, 15.0, 29.0, 100.0, -170.0):
        b = math.radians(deg)
        _, brg = measure(model, pose, 0.2 * np.array([[math.cos(b), math.sin(b)]]), None)
        assert math.degrees(brg[0]) == pytest.approx(deg, abs=0.1)


def _random_geometry(seed: int, m: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    g = np.random.default_rng(seed)
    m = m or int(g.integers(1, 2000))
    pose = np.column_stack([g.uniform(-1, 1, m), g.uniform(-1, 1, m), g.uniform(-np.pi, np.pi, m)])
    ang, dist = g.uniform(-np.pi, np.pi, m), g.uniform(2 * EPUCK.body_radius_m, 0.4, m)
    xy = pose[:, :2] + np.column_stack([dist * np.cos(ang), dist * np.sin(ang)])
    pose[:3, 2] = 0.0  # three sources right on receiver axes 0, 3 and 6: one receiver alone sees them
    xy[:3] = pose[:3, :2] + 0.1 * np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    return pose, xy


@pytest.mark.parametrize("seed", range(20))
def test_the_two_receiver_fast_path_gives_the_general_models_noise_free_numbers_to_the_last_bit(seed):
    model = board(body_radius_m=EPUCK.body_radius_m, bearing_noise_deg=2.0, power_noise_sigma=0.05)
    pose, xy = _random_geometry(seed)
    general = measure(model, pose, xy, None, general=True)
    fast = measure(model, pose, xy, None)
    assert np.array_equal(general[0], fast[0], equal_nan=True) and np.array_equal(general[1], fast[1])


def test_the_fast_paths_noise_has_the_general_models_distribution():
    model = board(body_radius_m=EPUCK.body_radius_m, bearing_noise_deg=2.0, power_noise_sigma=0.3)
    pose, xy = _random_geometry(7, m=10)
    pose, xy = np.repeat(pose[3:4], 40_000, axis=0), np.repeat(xy[3:4], 40_000, axis=0)  # one geometry, many draws
    general = measure(model, pose, xy, Draws(1), general=True)
    fast = measure(model, pose, xy, Draws(3))
    for g, f in zip(general, fast, strict=True):
        assert f.mean() == pytest.approx(g.mean(), rel=2e-3, abs=2e-4) and f.std() == pytest.approx(g.std(), rel=0.03)


def test_a_wider_response_than_one_spacing_is_modelled_by_every_receiver():
    wide = board(body_radius_m=R, fov_deg=45.0)
    eb, er = errors(wide, 0.2)
    assert math.degrees(eb.max()) < 15.0 and np.all(np.isfinite(er))
