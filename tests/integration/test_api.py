"""The Python API (docs/api.md): what the command line does, by keyword, returning typed records and tables;
and the example study in docs/examples/, run as a user would run it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import swarmsplit
from swarmsplit.runtime.typed_toml import ConfigError

ROOT = Path(__file__).resolve().parents[2]


def test_a_run_returns_its_typed_summary_and_trajectory_and_reads_back_the_same(tmp_path):
    r = swarmsplit.run(transport="inproc", robots=4, duration=2.0, seed=3, out=tmp_path / "run", record=False)
    assert isinstance(r.summary, swarmsplit.RunSummary) and r.exit_code == 0 and r.summary.completed
    assert r.summary.seed == 3 and r.summary.robots == 4 and r.summary.ticks == round(2.0 / 0.064)
    assert r.trajectory["pose"].shape == (r.summary.ticks + 1, 4, 3)
    again = swarmsplit.load(tmp_path / "run")
    assert isinstance(again, swarmsplit.Run) and again.summary == r.summary


def test_bad_input_is_a_config_error_naming_it_and_an_unknown_keyword_a_type_error(tmp_path):
    with pytest.raises(ConfigError, match=r"robots: expected an integer >= 1, got 0"):
        swarmsplit.check_run(robots=0, transport="inproc")
    with pytest.raises(ConfigError, match="no such directory"):
        swarmsplit.load(tmp_path / "nowhere")
    with pytest.raises(TypeError):
        swarmsplit.run(robot=3)  # type: ignore[call-arg]


def test_the_example_study_runs_and_draws_its_figure(tmp_path):
    out = tmp_path / "study"
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "docs/examples/loss_study.py"),
            "--out",
            str(out),
            "--seeds",
            "2",
            "--duration",
            "3",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert (out / "split_rate_by_loss.png").stat().st_size > 0
    for controller in ("pairing", "flocking"):
        s = swarmsplit.load(out / controller)
        assert isinstance(s, swarmsplit.Sweep) and len(s.runs) == 6 and sorted(s.rates["channel.loss"]) == [0, 0.2, 0.4]
