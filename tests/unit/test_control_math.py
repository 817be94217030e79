"""The paper's equations as pure functions: each term on hand-built cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmsplit.agents import control_math as cm
from swarmsplit.world.kinematics import wheel_speeds_to_unicycle
from swarmsplit.world.scenario import load_scenario

EPUCK = load_scenario(None).platform  # the paper's robot (Table 1), as the default scenario has it

R = EPUCK.body_radius_m


def unit(angle):
    return (math.cos(angle), math.sin(angle))


def force(d, **kw):
    """f(d) of eq. 12 with its parameters, once bound."""
    return cm.force_law(**kw)(d)


def test_wrap_maps_every_angle_into_minus_pi_exclusive_to_pi_inclusive():
    for a in np.linspace(-20, 20, 2001):
        w = cm.wrap(a)
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert cm.wrap(math.pi) == pytest.approx(math.pi)
    assert cm.wrap(-math.pi) == pytest.approx(math.pi)


def test_relative_heading_from_two_bearings_is_the_true_heading_difference():
    rng = np.random.default_rng(1)
    for _ in range(500):
        pi_, pj = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        ti, tj = rng.uniform(-math.pi, math.pi, 2)
        psi = math.atan2(*(pj - pi_)[::-1])
        beta_ij = cm.wrap(psi - ti)  # bearing of j seen by i
        beta_ji = cm.wrap(psi + math.pi - tj)  # bearing of i seen by j
        phi = cm.relative_heading(beta_ij, beta_ji)  # eq. 3
        assert math.isclose(math.cos(phi - (tj - ti)), 1.0, abs_tol=1e-9)


def test_turn_rate_is_the_absolute_wrapped_heading_change_per_second():
    assert cm.turn_rate(0.064, 0.064) == pytest.approx(1.0)
    assert cm.turn_rate(-0.128, 0.064) == pytest.approx(2.0)
    assert cm.turn_rate(2 * math.pi + 0.064, 0.064) == pytest.approx(1.0)


def test_glj_force_repels_below_and_attracts_above_its_zero_at_sqrt2_sigma():
    kw = dict(law="glj", units="cm", sigma_m=0.02, k_f=4.0, body_radius_m=R, min_gap_m=1e-4)
    gap0 = math.sqrt(2) * 0.02  # the generalised Lennard-Jones zero: x = sqrt(2) sigma
    d0 = 2 * R + gap0
    assert abs(force(d0, **kw)) < 1e-9
    assert force(d0 - 0.005, **kw) < 0 < force(d0 + 0.005, **kw)
    assert force(2 * R, **kw) < -1e3  # near contact the repulsion is huge but finite


def test_paper_force_as_printed_balances_at_sqrt2_in_its_units():
    kw = dict(law="paper", units="m", sigma_m=0.01, k_f=4.0, body_radius_m=R, min_gap_m=1e-4)
    d0 = 2 * R + math.sqrt(2)
    assert abs(force(d0, **kw)) < 1e-12
    assert force(d0 - 0.1, **kw) < 0 < force(d0 + 0.1, **kw)
    # so within the 0.4 m sensing radius the printed law only ever repels
    assert all(force(d, **kw) < 0 for d in np.linspace(2 * R, 0.4, 50))


def test_force_units_cm_equals_si_glj_force_scaled():
    si = dict(law="glj", units="m", sigma_m=0.02, k_f=4.0, body_radius_m=R, min_gap_m=1e-4)
    cmu = dict(si, units="cm")
    for d in (0.05, 0.08, 0.2):
        # f_cm(x) = -k (2 (100 s)^4 / (100 x)^5 - (100 s)^2 / (100 x)^3) = f_si(x) / 100
        assert force(d, **cmu) == pytest.approx(force(d, **si) / 100.0)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0.0, 0.5),
    st.sampled_from(["glj", "paper"]),
    st.sampled_from(["cm", "m"]),
    st.floats(0.005, 0.05),
    st.floats(0.5, 20.0),
)
def test_the_bound_force_law_gives_eq_12_to_the_last_bit(d, law, units, sigma, k_f):
    # the position term's force_law computes its constant powers once; every run depends on it being exact
    x, s = max(d - 2.0 * R, 1e-4), sigma
    if units == "cm":
        x, s = 100.0 * x, 100.0 * s
    s2, x3 = s * s, x * x * x  # powers as products: `**` on floats is the C library's pow (docs/architecture.md)
    expected = -k_f * (2.0 * s2 * s2 / (x3 * x * x) - (s2 * s2 if law == "paper" else s2) / x3)
    kw = dict(law=law, units=units, sigma_m=sigma, k_f=k_f, body_radius_m=R, min_gap_m=1e-4)
    assert cm.force_law(**kw)(d) == expected


def test_alignment_points_along_the_mean_of_neighbour_headings():
    h = cm.alignment([0.5, 0.5, 0.5])
    assert h == pytest.approx(unit(0.5))
    assert cm.alignment([]) == (0.0, 0.0)
    assert math.hypot(*cm.alignment([0.1, 2.0, -1.0])) == pytest.approx(1.0)


def test_position_term_pulls_towards_far_neighbours_and_pushes_from_near_ones():
    kw = dict(law="glj", units="cm", sigma_m=0.02, k_f=4.0, body_radius_m=R, min_gap_m=1e-4)
    far = cm.position_term([(0.3, 0.7)], cm.force_law(**kw))
    near = cm.position_term([(0.045, 0.7)], cm.force_law(**kw))
    assert math.atan2(far[1], far[0]) == pytest.approx(0.7)
    assert math.atan2(near[1], near[0]) == pytest.approx(cm.wrap(0.7 + math.pi))


def test_pairing_term_literal_subtracts_the_heading_and_follow_does_not():
    a_l = unit(1.0)
    assert cm.pairing_term(a_l, "difference") == pytest.approx((a_l[0] - 1.0, a_l[1]))
    assert cm.pairing_term(a_l, "follow") == a_l
    assert cm.pairing_term(None, "follow") == (0.0, 0.0)
    with pytest.raises(ValueError):
        cm.pairing_term(a_l, "other")


def test_leader_is_the_most_excited_neighbour_above_threshold():
    cands = [(1, 0.5), (2, 3.5), (3, 2.0)]
    assert cm.select_leader(cands, c_star=1.0) == 2
    assert cm.select_leader(cands, c_star=4.0) is None
    assert cm.select_leader([(5, 2.0), (4, 2.0)], c_star=1.0) == 4  # ties: lowest id, deterministic


def test_stimulus_term_is_the_vector_only_when_sensed():
    assert cm.stimulus_term(None) == (0.0, 0.0)
    assert cm.stimulus_term((5.0, -5.0)) == (5.0, -5.0)


def test_control_vector_is_the_normalised_weighted_sum_or_the_heading():
    a = cm.control_vector((1, 0), (0, 1), (0, 0), (0, 0), alpha=1, beta=1, gamma=1, eta=1)
    assert a == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    assert cm.control_vector((0, 0), (0, 0), (0, 0), (0, 0), alpha=1, beta=1, gamma=1, eta=1) == cm.HEADING


def test_speed_is_the_projection_on_the_heading_and_zero_behind():
    assert cm.linear_speed(unit(0.0), 0.03) == pytest.approx(0.03)
    assert cm.linear_speed(unit(math.pi / 3), 0.03) == pytest.approx(0.015)
    assert cm.linear_speed(unit(2.0), 0.03) == 0.0


def test_turn_rate_turns_towards_the_control_vector_and_saturates():
    assert cm.angular_speed(unit(0.1), 5.0, 6.28) == pytest.approx(0.5)
    assert cm.angular_speed(unit(-0.1), 5.0, 6.28) == pytest.approx(-0.5)
    assert cm.angular_speed(unit(3.0), 5.0, 6.28) == 6.28


def test_wheel_speeds_invert_to_the_commanded_unicycle_within_limits():
    for v, w in [(0.01, 0.0), (0.0, 1.0), (0.02, -2.0)]:
        wl, wr = cm.wheel_rpm(v, w, EPUCK.wheel_base_m, EPUCK.wheel_radius_m)
        vv, ww = wheel_speeds_to_unicycle(np.array([wl]), np.array([wr]), EPUCK)
        assert vv[0] == pytest.approx(v) and ww[0] == pytest.approx(w)
    wl, wr = cm.wheel_rpm(0.0, 1.0, EPUCK.wheel_base_m, EPUCK.wheel_radius_m)
    assert wr > 0 > wl  # counter-clockwise: right wheel forward


def test_the_control_filter_averages_with_the_previous_vector_and_weight_1_is_no_filter():
    a, prev = (1.0, 0.0), (0.0, 1.0)
    assert cm.smooth(a, prev, 1.0) == a
    assert cm.smooth(a, prev, 0.5) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    assert cm.smooth((1.0, 0.0), (-1.0, 0.0), 0.5) == cm.HEADING  # they cancel: keep the heading
