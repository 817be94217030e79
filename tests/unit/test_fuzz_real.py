"""Real invocations, not --check: every command of the command line and every function of the API, run for real
with generated bad values (each kept cheap: runs of a fraction of a second, in process, into the test's own
directory). Each must end in success, in one line naming what is wrong (exit 2; a ConfigError from the API), or
in one line saying why it stopped (a run that failed, exit 1; a robot that found no world, exit 5). A traceback,
an exception other than ConfigError, an unexplained exit, or an exit 0 on nonsense (a value no run can use, said
neither by a refusal nor by a warning) fails.

`SWARMSPLIT_FUZZ_EXAMPLES=500` explores further with fresh random cases; the suite runs a fixed set.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarmsplit
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.cli import main

EXAMPLES = int(os.environ.get("SWARMSPLIT_FUZZ_EXAMPLES", "0"))
FUZZ = settings(
    max_examples=EXAMPLES or 60,
    derandomize=not EXAMPLES,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
SHORT = "0.5"  # seconds of simulated time of a run the fuzzer makes
EXPLAINED = {0, 1, 2, 5}  # success; a run that failed; bad input; a robot that found no world (each said in a line)


def _run(argv: list[str]) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code if isinstance(exc.code, int) else 2
    return code, out.getvalue() + err.getvalue()


@pytest.fixture(scope="module")
def tmp(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fuzz-real")
    (d / "junk.toml").write_text("[run]\nrobots = 'many'\n")
    (d / "exp.toml").write_text('preset = "paper"\n[set]\n"run.duration_s" = 0.5\n')
    return d


# each command as it runs for real, cheaply: its fixed flags, and the flags the fuzzer may give bad values to
def commands(tmp: Path, n: int) -> dict[str, tuple[list[str], list[str]]]:
    out = str(tmp / f"case{n}")
    run = ["--transport", "inproc", "--no-record", "--quiet", "--duration", SHORT, "--out", out]
    study = ["--quiet", "--jobs", "1", "--seeds", "1", "--fix", f"run.duration_s={SHORT}", "--out", out]
    return {
        "run": (
            run,
            [
                "--robots",
                "--seed",
                "--loss",
                "--latency-ms",
                "--jitter-ms",
                "--set",
                "--preset",
                "--scenario",
                "--robot-view",
                "--mode",
                "--controller",
                "--experiment",
                "--from",
            ],
        ),
        "sweep": (
            study,
            [
                "--set",
                "--fix",
                "--seeds",
                "--seed-start",
                "--jobs",
                "--preset",
                "--scenario",
                "--controller",
                "--experiment",
            ],
        ),
        "ablate": ([*study, "--against", "calibrated"], ["--preset", "--against", "--seeds", "--fix"]),
        "optimize": (
            [*study, "--trials", "1", "--holdout", "1", "--param", "controller.motion.k_w=float:1:2"],
            ["--param", "--condition", "--trials", "--holdout", "--stages", "--sampler"],
        ),
        "reproduce": (
            ["--transport", "inproc", "--quiet", "--seeds", "1", "--duration", SHORT, "--out", out],
            ["--seeds", "--seed", "--robots", "--loss", "--set", "--preset"],
        ),
        "table": ([str(tmp)], []),
        "view": ([out], ["--port", "--blueprint", "--screenshot"]),
        "certs": ([out, "--host", "127.0.0.1"], ["--host", "--days"]),
        "agent": (
            ["--run", "fuzz", "--connect", "tcp/127.0.0.1:9", "--idle-timeout-s", "0.5"],
            ["--id", "--ids", "--preset", "--set", "--world-timeout-s"],
        ),
        "results": (["--plan", str(tmp / "junk.toml"), "--out", out], ["--only", "--preset", "--jobs", "--docs"]),
        "bench": (
            [
                "--quiet",
                "--ticks",
                "1",
                "--repeats",
                "1",
                "--warmup",
                "0",
                "--robots",
                "2",
                "--world-scaling",
                "2",
                "--out",
                f"{out}.json",
            ],
            ["--robots", "--ticks", "--world-scaling", "--repeats"],
        ),
    }


numbers = st.sampled_from(["0", "-1", "1", "2", "0.5", "1e308", "-1e-9", "nan", "inf", "99999", "3.7"])
words = st.sampled_from(["", " ", "x", "a,b", "=", "x=", "[1,", "5-2", "0,0", "tcp/1.2.3.4:99999", "\x00", "../"])
fields = st.sampled_from(
    [
        "channel.loss",
        "run.robots",
        "stimulus.t_on",
        "controller.pairing.c_star",
        "nosuch.x",
        "rab.range_model",
        "run.duration_s",
    ]
)
pairs = st.builds(lambda k, v: f"{k}={v}", fields, st.one_of(numbers, words))


def nonsense(flag: str, value: str) -> bool:
    """A value no run can use, or one that makes a run unable to answer: it must be refused or warned about."""
    try:
        x = float(value)
    except ValueError:
        x = None
    if flag in ("--seeds", "--trials", "--holdout", "--repeats", "--ticks", "--jobs", "--days", "--robots"):
        return x is None or not x >= 1 or x != int(x) or math.isinf(x)
    if flag in ("--loss",):
        return x is None or not 0 <= x <= 1
    if flag in ("--latency-ms", "--jitter-ms", "--seed", "--seed-start"):
        return x is None or not x >= 0 or math.isinf(x)
    return False


@FUZZ
@given(data=st.data())
def test_every_command_run_for_real_with_bad_values_ends_in_success_a_refusal_or_a_reason(tmp, data):
    n = data.draw(st.integers(0, 10**6))
    name = data.draw(st.sampled_from(sorted(commands(tmp, 0))))
    fixed, bad = commands(tmp, n)[name]
    argv = [name, *fixed]
    drawn = data.draw(st.lists(st.sampled_from(bad), max_size=2, unique=True)) if bad else []
    given_values = []
    for flag in drawn:
        value = data.draw(st.one_of(numbers, words, pairs) if flag in ("--set", "--fix") else st.one_of(numbers, words))
        argv += [flag, value]
        given_values.append((flag, value))
    code, text = _run(argv)
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert "Traceback" not in text, f"{argv}: {text[-2000:]}"
    assert code in EXPLAINED, f"{argv}: exit {code}: {text[-2000:]}"
    if code != 0:
        assert lines and lines[-1].strip(), f"{argv}: exit {code} and nothing said"
    if code == 0 and any(nonsense(f, v) for f, v in given_values):
        assert "warning" in text or "error" in text, f"{argv}: exit 0 on nonsense, nothing said: {text[-1500:]}"


# --------------------------------------------------------------------------- the API

bad_values = st.sampled_from(
    [
        None,
        "",
        "x",
        -1,
        0,
        1.5,
        math.nan,
        math.inf,
        [],
        {},
        {"a": 1},
        [1, 2],
        True,
        ("channel.loss", 0.1),
        "channel.loss=",
        object(),
    ]
)


def api_calls(tmp: Path, n: int) -> dict[str, tuple[Any, dict[str, Any]]]:
    out = tmp / f"api{n}"
    short = {"run.duration_s": float(SHORT)}
    return {
        "run": (swarmsplit.run, {"transport": "inproc", "record": False, "duration": float(SHORT), "out": out}),
        "check_run": (swarmsplit.check_run, {"transport": "inproc"}),
        "sweep": (swarmsplit.sweep, {"out": out, "seeds": 1, "jobs": 1, "fix": short}),
        "ablate": (swarmsplit.ablate, {"out": out, "seeds": 1, "check": True}),
        "optimize": (swarmsplit.optimize, {"out": out, "params": ["controller.motion.k_w=float:1:2"], "check": True}),
        "reproduce": (
            swarmsplit.reproduce,
            {"out": out, "seeds": 1, "duration": float(SHORT), "transport": "inproc", "jobs": 1},
        ),
        "view": (swarmsplit.view, {"dirs": [out], "check": True}),
        "figures": (swarmsplit.figures, {"run_dir": out}),
        "load": (swarmsplit.load, {"path": out}),
        "table": (swarmsplit.table, {"dirs": [out]}),
        "bench": (swarmsplit.bench, {"check": True}),
        "bench_study": (swarmsplit.bench_study, {"check": True}),
        "bench_soak": (swarmsplit.bench_soak, {"check": True}),
        "bench_scale": (swarmsplit.bench_scale, {"check": True}),
        "bench_recording": (swarmsplit.bench_recording, {"check": True}),
    }


@FUZZ
@given(data=st.data())
def test_every_api_function_with_a_bad_keyword_raises_a_config_error_or_works(tmp, data):
    import inspect

    n = data.draw(st.integers(0, 10**6))
    name = data.draw(st.sampled_from(sorted(api_calls(tmp, 0))))
    fn, kw = api_calls(tmp, n)[name]
    params = [p for p in inspect.signature(fn).parameters if p not in ("progress", "check")]
    key = data.draw(st.sampled_from([*params, "nosuch"]))
    value = data.draw(bad_values)
    kw = {**kw, key: value}
    try:
        fn(**kw)
    except ConfigError:
        return
    except TypeError as exc:  # a positional argument of the wrong kind
        assert name in ("view", "figures", "load", "table") and "argument" in str(exc), f"{name}({kw}): {exc!r}"
        return
    assert key != "nosuch", f"{name} took an unknown keyword"
