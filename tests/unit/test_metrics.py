"""Flock metrics and the split verdict on hand-built histories."""

from __future__ import annotations

import numpy as np
import pytest

from swarmsplit.world.metrics import evaluate_split, group_labels, groups_from_labels, polarization

DT = 0.064
R = 0.4


def history(xy_per_tick, theta_per_tick, omega=None):
    """labels, poses and omega of a hand-built run."""
    labels = np.array([group_labels(np.asarray(xy), R) for xy in xy_per_tick])
    theta = np.asarray(theta_per_tick, dtype=float)
    pose = np.concatenate([np.asarray(xy_per_tick, dtype=float), theta[:, :, None]], axis=2)
    if omega is None:
        omega = np.zeros((len(labels) - 1, labels.shape[1]))
    return labels, pose, np.asarray(omega, dtype=float)


def verdict(labels, pose, omega, *, stimulated=(0, 9), t_on=40.0, t_off=60.0):
    return evaluate_split(
        labels=labels,
        pose=pose,
        omega=omega,
        dt=DT,
        t_on=t_on,
        t_off=t_off,
        stimulated=list(stimulated) if stimulated else None,
        directions=2,
    )


def test_two_far_groups_are_two_groups():
    xy = np.array([[0, 0], [0.1, 0], [0.2, 0], [5, 5], [5.1, 5]])
    assert groups_from_labels(group_labels(xy, R)) == [[0, 1, 2], [3, 4]]


def test_a_chain_within_range_is_one_group():
    xy = np.column_stack([np.arange(6) * 0.35, np.zeros(6)])
    assert groups_from_labels(group_labels(xy, R)) == [[0, 1, 2, 3, 4, 5]]


def test_polarization_is_one_for_agreement_and_small_for_opposition():
    assert polarization(np.full(5, 1.2)) == pytest.approx(1.0, abs=1e-15)
    assert polarization(np.array([0.0, np.pi])) < 1e-12


def _split_history(ticks=1875, t_on=40.0, spin=False, parted_at=100, apart_speed=0.02):
    """One aligned group until t_on, then (parted_at ticks after t_on) two aligned groups of 5 moving apart."""
    n = 10
    k_on = int(round(t_on / DT))
    xy = []
    for k in range(ticks + 1):
        base = np.column_stack([np.arange(n) * 0.05, np.zeros(n)])
        if k > k_on + parted_at:
            base[5:] += [0, 10.0 + apart_speed * (k - k_on - parted_at) * DT]
        xy.append(base)
    theta = np.zeros((ticks + 1, n))
    theta[k_on + parted_at :, 5:] = 1.0
    omega = np.zeros((ticks, n))
    if spin:
        omega[:, 3] = 3.0
    return history(xy, theta, omega)


def test_clean_split_is_a_split_with_its_time():
    labels, pose, omega = _split_history()
    rep = verdict(labels, pose, omega)
    assert rep.split, rep.checks
    assert rep.final_groups == [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9]]
    assert abs(rep.split_time_s - (int(round(40 / DT)) + 101) * DT) < 1e-9
    assert rep.polarization_at_stimulus == 1.0


def test_one_robot_still_turning_fails_the_settled_criterion_though_the_swarms_mean_passes():
    labels, pose, omega = _split_history()
    omega[-200:, 3] = 0.5  # one robot of ten turning at 0.5 rad/s over the last 10 s: a swarm mean of 0.05
    rep = verdict(labels, pose, omega)
    assert rep.mean_abs_omega_final < 0.1 and rep.max_robot_abs_omega_final == pytest.approx(0.5)
    assert rep.checks["omega_settled"] is False and not rep.split


def test_a_group_unpolarized_at_one_second_of_the_window_fails_though_the_last_instant_passes():
    labels, pose, omega = _split_history()
    pose[-210:-190, :5, 2] = np.linspace(-2.0, 2.0, 5)  # group 1 scattered for 1.3 s, 13 s before the end
    rep = verdict(labels, pose, omega)
    assert rep.final_group_polarization[0] == pytest.approx(1.0) and rep.min_group_polarization_window < 0.9
    assert rep.checks["groups_polarized"] is False and rep.as_dict()["outcome"] == "groups not polarized"
    assert not rep.split


def test_groups_whose_headings_meet_within_the_window_or_that_do_not_move_apart_fail():
    labels, pose, omega = _split_history()
    pose[-150:-130, 5:, 2] = 0.0  # the two groups head the same way for 1.3 s of the window
    rep = verdict(labels, pose, omega)
    assert rep.checks["groups_head_apart"] is False and not rep.split
    labels, pose, omega = _split_history(apart_speed=-0.02)  # parted, then closing in again
    rep = verdict(labels, pose, omega)
    assert rep.checks["groups_moving_apart"] is False and rep.centroid_separation_m[1] < rep.centroid_separation_m[0]
    assert rep.split and not rep.split_strict  # a check of the project's own, beside the paper's claims


def test_subgroups_whose_headings_part_only_after_the_stimulus_ended_are_no_split():
    labels, pose, omega = _split_history(parted_at=int(round(25.0 / DT)))  # apart 65 s in: after t_off = 60 s
    rep = verdict(labels, pose, omega)
    assert rep.checks["subgroups_formed_by_t_off"] is False and rep.heading_separation_at_t_off_deg == 0.0
    assert not rep.split and rep.as_dict()["outcome"] == "headings not apart at t_off"
    assert verdict(labels, pose, omega, t_off=70.0).split  # the same run, with the stimulus lasting past it


def test_subgroups_that_head_apart_by_t_off_but_part_in_space_after_it_split_though_not_strictly():
    labels, pose, omega = _split_history(parted_at=int(round(10.0 / DT)))  # headings apart 50 s in
    k_off = int(round(60.0 / DT))
    labels[: k_off + 50] = 0  # one group in space until after t_off
    rep = verdict(labels, pose, omega)
    assert rep.checks["subgroups_formed_by_t_off"] is True and rep.heading_separation_at_t_off_deg > 50.0
    assert rep.checks["split_during_stimulus"] is False and rep.split_time_s > 60.0
    assert rep.split and not rep.split_strict


def test_both_stimulated_robots_in_one_group_is_not_a_split():
    labels, pose, omega = _split_history()
    rep = verdict(labels, pose, omega, stimulated=(0, 1))
    assert not rep.split and rep.checks["one_stimulated_robot_per_group"] is False
    assert rep.split_time_s is None


def test_a_lone_robot_leaving_is_not_a_split():
    n, ticks = 10, 1875
    xy = [np.column_stack([np.arange(n) * 0.05, np.zeros(n)]) for _ in range(ticks + 1)]
    for k in range(800, ticks + 1):
        xy[k] = xy[k].copy()
        xy[k][9] = [20, 20]
    labels, pose, omega = history(xy, np.zeros((ticks + 1, n)))
    rep = verdict(labels, pose, omega)
    assert not rep.split and rep.checks["groups_of_at_least_two"] is False


def test_membership_that_changed_recently_is_not_stable():
    labels, pose, omega = _split_history(ticks=1875)
    labels[-10:, 4] = 5  # robot 4 hops to the other group in the last ticks
    rep = verdict(labels, pose, omega)
    assert rep.checks["membership_stable"] is False and not rep.split


def test_a_run_shorter_than_t_on_has_no_stimulus_polarization():
    labels, pose, omega = _split_history(ticks=100)
    rep = verdict(labels, pose, omega, stimulated=None)
    assert rep.polarization_at_stimulus is None and not rep.split


def test_group_labels_equal_a_union_find_reference_on_random_swarms():
    from swarmsplit.world.kinematics import close_pairs

    rng = np.random.default_rng(0)
    for n in (30, 300, 1500):
        xy = rng.uniform(0, 0.25 * np.sqrt(n), (n, 2))
        parent = list(range(n))

        def find(a, parent=parent):
            while parent[a] != a:
                a = parent[a]
            return a

        i, j = close_pairs(xy, R)
        for a, b in zip(i.tolist(), j.tolist(), strict=True):
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
        assert np.array_equal(group_labels(xy, R), [find(a) for a in range(n)])


def test_recruits_counts_the_robots_whose_partner_chains_end_at_each_stimulated_robot():
    from swarmsplit.world.metrics import recruitment, recruits

    partners = np.array([-1, 0, 1, 0, -1, 4, 4, 5, 9, 8])  # 8 and 9 follow each other: a cycle, no root
    assert recruits(partners, [0, 4]) == [4, 4]
    assert recruits(partners, [5]) == [2]  # 5 follows 4 but still leads 7 (and itself)
    assert recruits(partners, [4, 5]) == [2, 2]  # 4 and 6 are 4's; 5 and 7 (which reaches 5 first) are 5's
    assert recruits(partners, [8]) == [2]  # 9 follows 8 (their cycle is cut at the stimulated robot)
    history = np.full((200, 10), -1)
    history[int(round(2.0 / 0.064)) :] = partners  # the forest forms 2 s into the run
    out = recruitment(history, 0.064, t_on=1.5, t_off=12.0, stimulated=[0, 4])
    assert out == {
        "recruits_before_t_on": [1, 1],
        "recruits_after_t_on": [4, 4],
        "recruits_at_t_off": [4, 4],
        "paired_before_t_on": 0,
    }
    formed = recruitment(history, 0.064, t_on=3.0, t_off=12.0, stimulated=[0, 4])
    assert formed["recruits_before_t_on"] == [4, 4] and formed["paired_before_t_on"] == 8
    early = recruitment(history, 0.064, t_on=0.0, t_off=12.0, stimulated=[0, 4])
    assert early["recruits_after_t_on"] == [1, 1]  # at 1 s nobody follows yet: each leads only itself
    assert recruitment(history, 0.064, t_on=1.5, t_off=12.0, stimulated=None)["recruits_at_t_off"] is None


def test_geometry_at_t_on_gives_the_flock_heading_and_the_stimulated_robots_distance():
    from swarmsplit.world.metrics import geometry_at

    pose = np.zeros((10, 3, 3))
    pose[5, :, 2] = np.radians([170.0, -170.0, 180.0])  # headings around 180 degrees: the mean wraps
    pose[5, 0, :2], pose[5, 2, :2] = (0.0, 0.0), (0.3, 0.4)
    out = geometry_at(pose, 0.1, 0.5, [0, 2])
    assert abs(abs(out["flock_heading_at_t_on_deg"]) - 180.0) < 1e-9
    assert abs(out["stimulated_separation_m"] - 0.5) < 1e-12
    assert geometry_at(pose, 0.1, 5.0, [0, 2])["flock_heading_at_t_on_deg"] is None  # t_on after the run


def test_a_run_that_did_not_split_is_named_by_the_first_criterion_it_fails():
    from swarmsplit.world.metrics import OUTCOMES, outcome

    ok = {key: True for key, _ in OUTCOMES}
    assert outcome(ok, 2) == "split"
    assert outcome(ok | {"one_group_per_direction": False, "one_stimulated_robot_per_group": False}, 1) == "one flock"
    assert outcome(ok | {"aligned_single_group_at_t_on": False, "one_group_per_direction": False}, 1) == (
        "not aligned at t_on"
    )
    assert outcome(ok | {"groups_of_at_least_two": False, "omega_settled": False}, 2) == "a lone robot"
    assert outcome(ok | {"omega_settled": False}, 2) == "not settled"
    assert outcome(ok | {"groups_head_apart": False}, 2) == "groups heading together"


def test_an_outcome_under_its_older_name_is_read_as_it_is_named_now():
    from swarmsplit.world.metrics import OUTCOMES, RENAMED_OUTCOMES, failure_counts, outcome_named_now
    from swarmsplit.world.summary import RunSummary

    (old,) = RENAMED_OUTCOMES  # "... (9-1)": the sizes held only at 10 robots
    assert outcome_named_now(old) == "a lone robot" and outcome_named_now("not settled") == "not settled"
    assert RunSummary.from_dict({"outcome": old}).outcome == "a lone robot"
    assert RunSummary.from_dict({"outcome": "not settled"}).outcome == "not settled"
    assert failure_counts([old, "a lone robot", "split", "not settled"]) == "2 a lone robot, 1 not settled"
    assert old.startswith("a lone robot (") and "a lone robot" in dict(OUTCOMES).values()
