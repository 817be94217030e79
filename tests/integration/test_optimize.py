"""A small study run end to end: interrupted, resumed with the same command, reported on held-out seeds."""

from __future__ import annotations

import csv
import json
import os
import signal

import pytest

from swarmsplit.agents.config import load_preset
from tests.conftest import wait_until

pytestmark = pytest.mark.timeout(300)

STUDY = (
    "--preset",
    "announced",
    "--seeds",
    "3",
    "--holdout",
    "2",
    "--jobs",
    "2",
    "--fix",
    "run.duration_s=12",
    "--fix",
    "stimulus.t_on=3",
    "--fix",
    "stimulus.t_off=6",
    "--param",
    "controller.weights.alpha=float:1:12",
    "--param",
    "controller.perception.track_headings=bool",
    "--quiet",
)


def _complete_trials(out) -> dict[int, tuple[dict, float, object]]:
    """The study's finished trials in its database: number -> (values, score, when it finished). The time tells a
    trial kept from one made again: the runs are deterministic, so a study rebuilt from nothing would make the
    same trials with the same values and scores."""
    import optuna

    if not (out / "trials.csv").exists():  # written after the first trial: the database is made by then (opened
        return {}  # while the study creates it, both would create its tables, and one fails)
    try:
        study = optuna.load_study(study_name="swarmsplit", storage=f"sqlite:///{out / 'study.db'}")
    except KeyError:  # the study is not in the database yet
        return {}
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    return {t.number: (t.params, t.value, t.datetime_complete) for t in done}


def _complete_in_csv(out) -> int:
    """How many trials the study's trials.csv lists as complete."""
    path = out / "trials.csv"
    return sum(r["state"] == "complete" for r in csv.DictReader(path.open())) if path.exists() else 0


def test_a_study_resumes_after_an_interruption_and_reports_on_held_out_seeds(cli, tmp_path):
    out = tmp_path / "study"
    p = cli.start("optimize", "--out", str(out), "--trials", "40", *STUDY)
    # trials.csv is rewritten (atomically) after every trial: polled instead of the database, whose writer the
    # study is, so that the test never holds a lock on it while the study commits a trial
    assert wait_until(lambda: _complete_in_csv(out) >= 2, timeout=180, step=0.2)
    os.kill(p.pid, signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err.decode()[-3000:]
    before = _complete_trials(out)
    total = len(before) + 2  # --trials counts the trials already done: two more
    r = cli.run("optimize", "--out", str(out), "--trials", str(total), *STUDY, timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    after = _complete_trials(out)
    # the trials made before the interruption are kept (numbers, values, scores, finishing times); two more follow
    assert {n: after[n] for n in before} == before and len(after) == total
    assert min(set(after) - set(before)) > max(before)
    report = json.loads((out / "report.json").read_text())
    assert report["trials"] == total and report["holdout_seeds"] == [1000, 1001]
    assert report["holdout_best"]["runs"] == 2 and report["holdout_base"]["runs"] == 2
    cfg = load_preset(str(out / "best.toml"))
    assert cfg.weights.alpha == pytest.approx(report["best_params"]["controller.weights.alpha"])
    assert "held-out seeds" in (out / "report.md").read_text() and "best on held-out seeds" in r.stdout
    md = (out / "report.md").read_text()
    assert "![The search's history](history.png)" in md and "optuna-dashboard sqlite:///" in md
    assert (out / "history.png").stat().st_size > 0 and (out / "importance.png").exists() == bool(report["importance"])
    again = cli.run("optimize", "--out", str(out), "--trials", "4", *STUDY[:-1], "--preset", "calibrated", timeout=60)
    assert again.returncode == 2 and "holds another study" in again.stderr


def test_a_study_under_several_conditions_pools_their_splits_and_reports_each(cli, tmp_path):
    out = tmp_path / "conditions"
    r = cli.run(
        "optimize",
        "--out",
        str(out),
        "--trials",
        "2",
        *STUDY[:-5],
        "--condition",
        "clean:",
        "--condition",
        "lossy:channel.loss=0.4",
        "--param",
        "controller.weights.alpha=float:1:12",
        "--quiet",
        timeout=240,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    assert report["search_runs"] == 6  # 3 seeds x 2 conditions
    by = {c["name"]: c for c in report["conditions"]}
    assert set(by) == {"clean", "lossy"} and by["lossy"]["fixed"]["channel.loss"] == 0.4
    assert sum(by[n]["holdout_best"]["splits"] for n in by) == report["holdout_best"]["splits"]
    assert all(by[n]["holdout_best"]["runs"] == 2 for n in by)
    lossy = [json.loads(p.read_text()) for p in (out / "cells").glob("*/summary.json")]
    assert {s["channel"]["loss"] for s in lossy} == {0.0, 0.4}  # both conditions ran
    assert "| lossy |" in (out / "report.md").read_text()
    bad = cli.run("optimize", "--out", str(tmp_path / "bad"), *STUDY, "--condition", "a:", "--condition", "a:")
    assert bad.returncode == 2 and "must differ" in bad.stderr
