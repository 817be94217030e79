"""`swarmsplit optimize`'s search space and its outputs, without running a study."""

from __future__ import annotations

import pytest

from swarmsplit.agents.config import load_preset
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.studies.optimize import (
    Condition,
    Param,
    best_preset,
    params_from_toml,
    parse_condition,
    parse_param,
    score,
    start_values,
)


def test_search_fields_are_read_from_the_command_line():
    assert parse_param("controller.weights.alpha=float:1:12") == Param("controller.weights.alpha", "float", 1.0, 12.0)
    assert parse_param("controller.pairing.c_star=float:0.1:3:log").log
    assert parse_param("k=int:2:8").ends() == (2, 8)
    assert parse_param("k=bool").ends() == (False, True)
    assert parse_param("controller.pairing.score=choice:intensity,intensity_over_range").choices == (
        "intensity",
        "intensity_over_range",
    )


@pytest.mark.parametrize(
    "text, message",
    [
        ("k", "expected KEY="),
        ("k=float:1", "expected float:LO:HI"),
        ("k=float:a:b", "must be numbers"),
        ("k=float:3:1", "low must be below high"),
        ("k=float:0:1:log", "log range needs low > 0"),
        ("k=choice:a", "at least two"),
        ("k=normal:0:1", "is not one of"),
        ("k=float:1:nan", "finite"),
    ],
)
def test_a_bad_search_field_is_refused_naming_it(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_param(text)


def test_search_fields_are_read_from_a_toml_file(tmp_path):
    f = tmp_path / "space.toml"
    f.write_text(
        '[params]\n"controller.weights.alpha" = {kind = "float", low = 1, high = 12, log = true}\n'
        '"controller.perception.track_headings" = {kind = "bool"}\n'
    )
    assert [p.key for p in params_from_toml(str(f))] == [
        "controller.weights.alpha",
        "controller.perception.track_headings",
    ]
    f.write_text('[params]\n"x" = {kind = "float", low = 1, high = 2, step = 3}\n')
    with pytest.raises(ConfigError, match=r"params\.x: unknown field"):
        params_from_toml(str(f))
    f.write_text("[other]\n")
    with pytest.raises(ConfigError, match="one \\[params\\] table"):
        params_from_toml(str(f))


def test_the_score_is_the_wilson_lower_bound_and_a_missing_run_counts_as_no_split():
    from swarmsplit.world.summary import RunSummary

    ten = [RunSummary(split=True)] * 10
    assert score(ten, 10)[0] == pytest.approx(0.722, abs=1e-3) and score(ten, 10)[1] == 10
    assert score(ten[:9], 10)[0] < score(ten, 10)[0]


def test_trials_with_as_many_splits_are_ranked_by_how_near_their_runs_come_and_never_above_one_more_split():
    from swarmsplit.world.metrics import HEADLINE
    from swarmsplit.world.summary import RunSummary

    def run(passed: int, split: bool = False) -> RunSummary:
        return RunSummary(split=split, split_checks={key: i < passed for i, key in enumerate(HEADLINE)})

    never, aligned, near = [run(0)] * 180, [run(1)] * 180, [run(len(HEADLINE) - 1)] * 180
    assert score(never, 180)[0] == 0.0 < score(aligned, 180)[0] < score(near, 180)[0]
    one_split = [run(len(HEADLINE), split=True)] + [run(0)] * 179
    assert score(near, 180)[0] < score(one_split, 180)[0]  # partial credit never outweighs a split


def test_the_best_preset_file_loads_as_the_base_with_the_best_values(tmp_path):
    text = best_preset(
        "announced",
        {"controller.weights.alpha": 6.5, "controller.perception.track_headings": True, "channel.loss": 0.2},
    )
    assert "searched scenario field, not a preset field: channel.loss = 0.2" in text
    path = tmp_path / "best.toml"
    path.write_text(text)
    cfg = load_preset(str(path))
    assert cfg.weights.alpha == 6.5 and cfg.perception.track_headings and cfg.pairing.announce_stimulus
    full = tmp_path / "full.toml"
    full.write_text(best_preset(str(path), {"controller.motion.k_w": 3.0}))  # from a preset file: every field
    again = load_preset(str(full))
    assert again.motion.k_w == 3.0 and again.weights.alpha == 6.5


def test_a_start_point_is_its_preset_s_searched_values_or_a_refusal_naming_the_field(tmp_path):
    from swarmsplit.tools.studies.optimize import StudyRequest

    fields = [
        parse_param("controller.motion.v_max=float:0.01:0.05"),
        parse_param("controller.pairing.term=choice:difference,follow"),
    ]
    req = StudyRequest(out=tmp_path, params=fields, preset="paper")
    assert start_values(req, "calibrated") == {
        "controller.motion.v_max": load_preset("calibrated").motion.v_max,
        "controller.pairing.term": load_preset("calibrated").pairing.term,
    }
    fast = tmp_path / "fast.toml"
    fast.write_text('base = "paper"\n[motion]\nv_max = 0.1\n')
    with pytest.raises(ConfigError, match=r"--start .*fast.toml: controller.motion.v_max = 0.1 lies outside"):
        start_values(req, str(fast))


def test_a_condition_names_its_scenario_and_fields():
    assert parse_condition("board:scenario=real_board") == Condition("board", "real_board", {})
    assert parse_condition("lossy:channel.loss=0.3, channel.latency_ms=64") == Condition(
        "lossy", None, {"channel.loss": 0.3, "channel.latency_ms": 64}
    )
    assert parse_condition("clean:") == Condition("clean", None, {})


@pytest.mark.parametrize(
    "text, message",
    [("nocolon", "expected NAME:"), (":channel.loss=1", "expected NAME:"), ("x:channel.loss", "is not KEY=VALUE")],
)
def test_a_bad_condition_is_refused_naming_it(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_condition(text)


def test_a_trial_is_pruned_only_when_even_its_99_percent_upper_bound_is_below_the_best_score():
    from swarmsplit.tools.studies.optimize import cannot_beat

    assert cannot_beat(15, 30, 0.80)  # half its runs split: it will not reach a lower bound of 0.8
    assert not cannot_beat(25, 30, 0.80)  # 83 %: it still can
    assert not cannot_beat(0, 30, 0.0)  # no best yet: nothing is pruned
    assert StudyRequest_stages([10, 30], 100) == [10, 30, 100]
    assert StudyRequest_stages([10, 200], 100) == [10, 100]  # a stage at or beyond every seed is the last


def StudyRequest_stages(stages, seeds):
    from pathlib import Path

    from swarmsplit.tools.studies.optimize import StudyRequest

    return StudyRequest(out=Path("."), params=[], seeds=seeds, stages=stages).seed_stages()


def test_a_study_is_restored_from_its_trials_table_with_the_same_numbers_values_and_states(tmp_path):
    import optuna

    from swarmsplit.tools.studies.optimize import StudyRequest, restore_trials, write_trials

    params = [
        parse_param("controller.weights.alpha=float:1:12"),
        parse_param("controller.pairing.term=choice:a,b"),
        parse_param("controller.perception.track_headings=bool"),
    ]
    req = StudyRequest(out=tmp_path, params=params, conditions=[Condition("t30"), Condition("t50")])
    made = optuna.create_study(direction="maximize")
    trials = [
        (2.5, "a", True, "complete"),
        (4.0, "b", True, "fail"),
        (7.0, "b", False, "pruned"),
        (11.0, "a", False, "complete"),
    ]
    for n, (alpha, term, track, state) in enumerate(trials):
        complete = state == "complete"
        made.add_trial(
            optuna.trial.create_trial(
                params={
                    "controller.weights.alpha": alpha,
                    "controller.pairing.term": term,
                    "controller.perception.track_headings": track,
                },
                distributions={p.key: p.distribution() for p in params},
                state=getattr(optuna.trial.TrialState, state.upper()),
                value=0.5 + n / 7 if complete else None,  # not a short decimal: the table keeps every bit
                intermediate_values={} if complete else {20: 0.25},
                user_attrs={
                    "splits": 10 + n,
                    "runs": 200 if complete else 20,
                    "mean_abs_omega_final": 0.05,
                    "splits_by_condition": {"t30": 5, "t50": 5 + n},
                },
            )
        )
    write_trials(req, made)
    again = optuna.create_study(direction="maximize")
    restore_trials(again, req)
    # a trial cut short (failed) is not in the table; its number stays taken, so every trial keeps its number
    assert [t.state for t in again.trials] == [t.state for t in made.trials]
    for a, b in zip(made.trials, again.trials, strict=True):
        if a.state != optuna.trial.TrialState.FAIL:
            assert (a.number, a.params, a.value, a.user_attrs) == (b.number, b.params, b.value, b.user_attrs)
    assert again.best_trial.number == 3


def test_a_study_resumed_with_other_stages_records_from_which_trial_each_applied(tmp_path):
    import json

    from swarmsplit.tools.studies.optimize import StudyRequest, _stages_text, _what_is_searched, with_stage_history

    req = StudyRequest(
        out=tmp_path, params=[parse_param("controller.weights.alpha=float:1:12")], seeds=100, stages=[10, 30]
    )
    first = with_stage_history(req.setup(), None, 0)
    assert first["stage_history"] == [{"from_trial": 0, "stages": [10, 30]}]
    assert with_stage_history(req.setup(), first, 12) == first  # the same stages again: nothing to record
    # a study.json written before the history existed still says its stages; they applied from trial 0
    later = StudyRequest(out=tmp_path, params=req.params, seeds=100, stages=[10, 30, 60])
    old = {k: v for k, v in first.items() if k != "stage_history"}
    now = with_stage_history(later.setup(), old, 57)
    assert now["stage_history"] == [{"from_trial": 0, "stages": [10, 30]}, {"from_trial": 57, "stages": [10, 30, 60]}]
    assert _what_is_searched(now) == _what_is_searched(first)  # the same study: only how soon a trial stops differs
    (tmp_path / "study.json").write_text(json.dumps(now))
    assert _stages_text(later) == "10, 30 (trials 0-56); 10, 30, 60 (from trial 57) seeds"
    more_seeds = StudyRequest(out=tmp_path, params=req.params, seeds=200, stages=[10, 30])
    assert _what_is_searched(more_seeds.setup()) != _what_is_searched(first)  # more seeds: another study


def test_an_error_raised_while_an_interrupt_unwinds_is_the_interrupt():
    """`swarmsplit optimize` exits 130 on SIGTERM even when it lands inside optuna's write of a trial and ends as
    the database's error (its context the interrupt); an error of its own is not taken for one."""
    from swarmsplit.tools.cli.studies import _from_interrupt

    def unwound() -> BaseException:
        try:
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt:
                raise RuntimeError("database is locked") from None  # `from None` keeps the context
        except RuntimeError as exc:
            return exc

    assert _from_interrupt(KeyboardInterrupt()) and _from_interrupt(unwound())
    assert not _from_interrupt(RuntimeError("a bug")) and not _from_interrupt(None)
