"""Every command's options are written once (tools/options.py): the command line's flags and the API's keywords come
from them, and a bad value is refused with the same words either way."""

from __future__ import annotations

import inspect
import subprocess
import sys
from pathlib import Path

import pytest

import swarmsplit
from swarmsplit.runtime.options import defaults_of, make
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.cli import build_parser
from swarmsplit.tools.options import RunOptions, SweepOptions

CLI = [sys.executable, "-m", "swarmsplit.tools.cli"]


@pytest.mark.parametrize(
    ("keywords", "argv", "message"),
    [
        ({"robots": 0}, ["--robots", "0"], "expected an integer >= 1, got 0"),
        ({"loss": 1.5}, ["--loss", "1.5"], "expected a number from 0 to 1, got 1.5"),
        ({"jitter_ms": -1.0}, ["--jitter-ms", "-1"], "expected a number >= 0, got -1"),
        ({"set": "channel.loss"}, ["--set", "channel.loss"], "expected key=value"),
    ],
)
def test_a_bad_run_option_is_refused_with_the_same_words_by_the_api_and_the_command_line(keywords, argv, message):
    with pytest.raises(ConfigError, match=message):
        swarmsplit.check_run(transport="inproc", **keywords)
    r = subprocess.run(
        [*CLI, "run", "--check", "--transport", "inproc", *argv], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and message.replace("-1", "-1") in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    ("keywords", "message"),
    [
        ({"transport": "bogus"}, "transport: 'bogus' is not one of zenoh, inproc"),
        ({"robot_view": "maybe"}, "robot_view: 'maybe' is not one of auto, on, off"),
        ({"record": "no"}, "record: expected True or False, got 'no'"),
        ({"robotz": 3}, "run: unknown keyword robotz"),
        ({"set": 7}, "set: expected a mapping"),
    ],
)
def test_the_api_refuses_what_its_options_cannot_hold(keywords, message):
    with pytest.raises(ConfigError, match=message):
        swarmsplit.check_run(**keywords)


def test_an_unknown_keyword_is_a_config_error_and_pythons_type_error():
    with pytest.raises(TypeError, match="unknown keyword robot"):
        swarmsplit.run(robot=3)


def test_set_takes_a_mapping_a_list_of_pairs_or_the_command_lines_strings():
    forms = ({"channel.loss": 0.1}, [("channel.loss", 0.1)], "channel.loss=0.1", ["channel.loss=0.1"])
    assert {make(RunOptions, {"set": f}, where="run").set["channel.loss"] for f in forms} == {0.1}


def test_a_grid_refuses_an_empty_or_repeated_value_and_takes_a_scalar_as_one_value():
    def grid(g):
        return make(SweepOptions, {"out": "x", "grid": g}, where="sweep").grid

    assert grid({"channel.loss": 0.3}) == {"channel.loss": [0.3]}
    with pytest.raises(ConfigError, match="no values"):
        grid({"channel.loss": []})
    with pytest.raises(ConfigError, match="0 is given twice"):
        grid({"channel.loss": [0, 0]})
    with pytest.raises(ConfigError, match=r"--fix channel\.loss: also varied"):
        make(SweepOptions, {"out": "x", "grid": {"channel.loss": [0, 1]}, "fix": {"channel.loss": 0}}, where="sweep")


def test_the_flags_and_the_keywords_are_the_options_with_one_default_each():
    parser = build_parser()
    run = next(a for a in parser._subparsers._group_actions[0].choices.items() if a[0] == "run")[1]
    dests = {a.dest: run.get_default(a.dest) for a in run._actions if a.dest not in ("help", "check_here")}
    defaults = defaults_of(RunOptions)
    assert set(dests) <= set(defaults)
    differ = {k: (dests[k], defaults[k]) for k in dests if dests[k] != defaults[k]}
    assert differ == {"progress": (True, False), "set": ([], None)}  # a command shows progress unless --quiet
    assert list(inspect.signature(swarmsplit.run).parameters) == list(defaults)


def test_the_bench_and_view_flags_are_their_options_classes():
    from swarmsplit.tools.options import BenchOptions, BenchScaleOptions, BenchStudyOptions, ViewOptions

    sub = build_parser()._subparsers._group_actions[0].choices
    bench, view = sub["bench"], sub["view"]
    assert bench.get_default("robots") == defaults_of(BenchOptions)["robots"] == (10, 50, 100)
    assert bench.get_default("scale_robots") == defaults_of(BenchScaleOptions)["robots"]
    assert view.get_default("port") == defaults_of(ViewOptions)["port"] == 9090
    assert list(inspect.signature(swarmsplit.bench_study).parameters) == [*defaults_of(BenchStudyOptions), "check"]
    assert bench.parse_args(["--study", "--study-runs", "10=4"]).study_runs == {10: 4}


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: swarmsplit.bench_scale(robots="10,abc", check=True), r"--scale-robots|robots.*positive integers"),
        (lambda: swarmsplit.bench_scale(seconds=0, check=True), "seconds: expected a time > 0"),
        (lambda: swarmsplit.bench_study(runs={10: 0}, check=True), "N=K pairs of positive integers"),
        (lambda: swarmsplit.bench(ticks=0, check=True), "ticks: expected an integer >= 1"),
        (lambda: swarmsplit.bench_soak(robots=0, check=True), "robots: expected an integer from 1 to 5000"),
        (lambda: swarmsplit.bench(zenoh_config="/nonexistent.json5", check=True), "no such file"),
        (lambda: swarmsplit.view(["x"], port=99999, check=True), "port: expected a TCP port"),
        (lambda: swarmsplit.view(["x"], porr=1, check=True), "view: unknown keyword porr"),
    ],
)
def test_the_bench_and_view_keywords_are_checked_as_their_flags(call, message):
    with pytest.raises(ConfigError, match=message):
        call()


def test_bench_scale_takes_the_command_lines_string_of_counts():
    from swarmsplit.tools.options import BenchScaleOptions

    assert make(BenchScaleOptions, {"robots": "10,50"}, where="bench_scale").robots == (10, 50)


def test_bench_scale_refuses_an_interpreter_that_is_not_an_executable_file(tmp_path):
    from swarmsplit.tools.options import BenchScaleOptions

    plain = tmp_path / "python"
    plain.write_text("")
    for bad in (tmp_path / "absent", plain):
        with pytest.raises(ConfigError, match=r"python: .* is not an executable file"):
            make(BenchScaleOptions, {"python": bad}, where="bench_scale")
    assert make(BenchScaleOptions, {"python": sys.executable}, where="bench_scale").python == Path(sys.executable)


def test_an_endpoints_port_beyond_65535_is_refused_before_a_session_opens():
    from swarmsplit.runtime.zenoh_session import make_config

    with pytest.raises(ConfigError, match="the port '99999' is not 0-65535"):
        make_config(mode="router", listen=["tcp/127.0.0.1:99999"])
    make_config(mode="router", listen=["tcp/127.0.0.1:0"])  # 0: the system chooses


def test_a_robots_set_of_a_scenario_field_says_whose_field_it_is():
    from swarmsplit.agents.config import preset_sets

    assert preset_sets({"controller.weights.alpha": 2.0, "pairing.c_star": 1.0}) == {
        "weights.alpha": 2.0,
        "pairing.c_star": 1.0,
    }
    with pytest.raises(ConfigError, match=r"a scenario's field.*swarmsplit world --set"):
        preset_sets({"channel.loss": 0.1})


def test_view_refuses_a_file_that_is_not_a_recording(tmp_path):
    (tmp_path / "notes.txt").write_text("not a recording")
    with pytest.raises(ConfigError, match="not a rerun recording"):
        swarmsplit.view([tmp_path / "notes.txt"], web=True, check=True)


def test_a_run_that_cannot_answer_its_question_is_warned_of_before_it_starts():
    from swarmsplit.tools.api import run_warnings
    from swarmsplit.tools.options import RunOptions
    from swarmsplit.world.scenario import load_scenario

    sc = load_scenario(None)
    assert run_warnings(RunOptions(transport="inproc"), sc) == []
    short = load_scenario(None, {"run.duration_s": 50.0})
    assert "before the split can be judged" in run_warnings(RunOptions(transport="inproc"), short)[0]
    control = run_warnings(RunOptions(preset="flocking_control", transport="inproc"), sc)
    assert len(control) == 1 and "searched for --controller flocking" in control[0]
    assert run_warnings(RunOptions(preset="flocking_control", controller="flocking", transport="inproc"), sc) == []
