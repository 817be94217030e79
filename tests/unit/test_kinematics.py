"""World motion: exact unicycle integration, wheel limits, bodies that never overlap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmsplit.world.kinematics import (
    CONTACT_GAP_M,
    close_pairs,
    integrate_unicycle,
    resolve_contacts,
    touching,
    wheel_speeds_to_unicycle,
)
from swarmsplit.world.scenario import load_scenario

EPUCK = load_scenario(None).platform  # the paper's robot (Table 1), as the default scenario has it


def test_constant_turn_closes_a_full_circle_exactly():
    pose = np.array([[0.1, -0.2, 0.3]])
    v, w = np.array([0.02]), np.array([0.5])
    steps = 100
    dt = 2 * math.pi / 0.5 / steps
    for _ in range(steps):
        pose = integrate_unicycle(pose, v, w, dt)
    assert pose[0] == pytest.approx([0.1, -0.2, 0.3], abs=1e-9)


def test_exact_integration_lands_on_the_arc():
    pose = np.array([[0.0, 0.0, 0.0]])
    out = integrate_unicycle(pose, np.array([0.03]), np.array([1.0]), 0.064)
    radius = 0.03
    assert out[0, 0] == pytest.approx(radius * math.sin(0.064))
    assert out[0, 1] == pytest.approx(radius * (1 - math.cos(0.064)))
    straight = integrate_unicycle(np.array([[0.0, 0.0, math.pi / 2]]), np.array([0.01]), np.array([0.0]), 1.0)
    assert straight[0] == pytest.approx([0.0, 0.01, math.pi / 2], abs=1e-12)


def test_wheel_speeds_are_clipped_at_the_motor_limit():
    v, w = wheel_speeds_to_unicycle(np.array([1000.0]), np.array([1000.0]), EPUCK)
    assert v[0] == pytest.approx(EPUCK.max_wheel_rpm / EPUCK.rpm_per_mps)
    assert w[0] == 0.0


def test_grid_neighbour_search_equals_brute_force():
    rng = np.random.default_rng(3)
    xy = rng.uniform(-2, 2, size=(700, 2))
    i, j = close_pairs(xy, 0.25)
    got = set(zip(i.tolist(), j.tolist(), strict=True))
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    want = {(a, b) for a, b in zip(*np.nonzero(np.triu(d < 0.25, k=1)), strict=True)}
    assert got == want


def test_resolved_bodies_never_overlap_and_the_touching_pairs_are_those_within_the_contact_gap():
    rng = np.random.default_rng(4)
    xy = rng.uniform(0, 0.2, size=(40, 2))  # far too dense: many overlaps
    out = resolve_contacts(xy, EPUCK.body_radius_m, iterations=200)
    d = np.linalg.norm(out[:, None] - out[None], axis=-1) + np.eye(40)
    assert d.min() >= 2 * EPUCK.body_radius_m - 1e-6
    want = {(a, b) for a, b in zip(*np.nonzero(np.triu(d < 2 * EPUCK.body_radius_m + CONTACT_GAP_M, k=1)), strict=True)}
    assert want and touching(out, EPUCK.body_radius_m) == want
    # separated pairs are left alone
    far = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert np.array_equal(resolve_contacts(far, EPUCK.body_radius_m), far) and not touching(far, EPUCK.body_radius_m)
