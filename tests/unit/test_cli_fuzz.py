"""No traceback for any user input: every command's options, and scenario and preset files, fuzzed.

Each generated case runs `swarmsplit --check COMMAND ...` in this process (--check validates everything a
command would use and starts nothing) and must end in exit 0, or exit 2 with one line that names what is
wrong. The cases generated are written to `cli_fuzz_cases.jsonl` in the test's temporary directory (its path
is printed), one JSON line each: argv, exit code, the error line.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tools.cli import build_parser, main

COMMANDS = {  # what each command needs to get past argparse, so that the values themselves get tested
    "run": ["--transport", "inproc"],
    "world": [],
    "reproduce": ["--transport", "inproc"],
    "sweep": ["--out", "{tmp}/sweep"],
    "optimize": ["--out", "{tmp}/study"],
    "bench": [],
    "view": ["{tmp}/nothing"],
    "table": ["{tmp}"],
    "agent": ["--id", "0", "--run", "r"],
    "certs": ["{tmp}/certs"],
    "netproxy": ["--listen", "127.0.0.1:1", "--to", "127.0.0.1:2"],
}
FIELDS = [  # real fields, so that files and --set reach the validation of their values
    "run.robots", "run.seed", "run.duration_s", "run.dt", "init.square_m", "init.min_separation_m",
    "stimulus.t_on", "stimulus.t_off", "stimulus.vectors", "channel.loss", "channel.latency_ms", "channel.rx_cap",
    "channel.model", "channel.payload_bytes", "rab.range_model", "rab.bearing_noise_deg", "lockstep.reply_timeout_s",
    "controller.weights.alpha", "controller.motion.k_w", "controller.pairing.c_star",
    "controller.perception.track_headings", "odometry.slip_sigma", "nosuch.field", "run.nosuch",
]  # fmt: skip
CASES: list[dict] = []
# the suite runs a fixed set of examples (derandomized: the same cases every run); SWARMSPLIT_FUZZ_EXAMPLES=5000
# explores further, with fresh random cases
EXAMPLES = int(os.environ.get("SWARMSPLIT_FUZZ_EXAMPLES", "0"))
FUZZ = settings(max_examples=EXAMPLES or 250, derandomize=not EXAMPLES, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip


def _options(command: str) -> list[tuple[str, bool]]:
    """(option string, takes a value) of a subcommand, from the parser itself."""
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    parser = sub.choices[command]
    out = []
    for action in parser._actions:
        if action.option_strings and action.dest != "help":
            out.append((action.option_strings[-1], action.nargs != 0))
    return out


numbers = st.one_of(
    st.integers(min_value=-(10**20), max_value=10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1, 2**31, 2**63, 1e308, -1e-308]),
)
words = st.one_of(st.text(max_size=12), st.sampled_from(["", " ", "a,b", "=", "x=", "[1,", "tcp/1.2.3.4:99999"]))


def _value(tmp: Path) -> st.SearchStrategy[str]:
    files = st.sampled_from([str(tmp / "missing.toml"), str(tmp / "empty.toml"), str(tmp / "binary.toml"),
                             str(tmp), str(tmp / "junk.toml")])  # fmt: skip
    pairs = st.builds(lambda k, v: f"{k}={v}", st.sampled_from(FIELDS), st.one_of(numbers.map(str), words))
    return st.one_of(numbers.map(str), words, files, pairs)


def _tmp_files(tmp: Path) -> None:
    (tmp / "empty.toml").write_text("")
    (tmp / "binary.toml").write_bytes(bytes(range(256)) * 4)
    (tmp / "junk.toml").write_text("[run]\nrobots = 'many'\n[[x]]\n")


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code if isinstance(exc.code, int) else 2
    return code, out.getvalue(), err.getvalue()


def _names_something(line: str, argv: list[str]) -> bool:
    """The error says which option, field or file: one of the arguments, or a dotted field name."""
    tokens = [a.split("=")[0] for a in argv if len(a) > 1] + [a for a in argv if a.startswith("/")]
    return any(t and t in line for t in tokens) or re.search(r"[a-z_]+\.[a-z_]+|--[a-z]", line) is not None


def _check(argv: list[str]) -> None:
    code, out, err = _run(argv)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    CASES.append({"argv": argv, "exit": code, "error": lines[-1] if lines else ""})
    assert "Traceback" not in err + out, f"{argv}: {err[-2000:]}"
    assert code in (0, 2), f"{argv}: exit {code}: {err[-2000:]}"
    if code == 2:
        assert len(lines) == 1, f"{argv}: the error takes {len(lines)} lines: {err}"
        assert _names_something(lines[0], argv), f"{argv}: {lines[0]!r} names no option or field"


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    _tmp_files(d)
    yield d
    cases = d / "cli_fuzz_cases.jsonl"
    cases.write_text("".join(json.dumps(c, default=str) + "\n" for c in CASES))
    by_exit = {code: sum(c["exit"] == code for c in CASES) for code in sorted({c["exit"] for c in CASES})}
    print(f"\n{len(CASES)} generated cases (exit code: count {by_exit}) listed in {cases}")


@FUZZ
@given(data=st.data())
def test_every_option_of_every_command_ends_in_exit_0_or_one_line_naming_what_is_wrong(tmp, data):
    command = data.draw(st.sampled_from(sorted(COMMANDS)))
    opts = _options(command)
    chosen = data.draw(st.lists(st.sampled_from(opts), max_size=4, unique=True)) if opts else []
    argv = ["--check", command, *(a.format(tmp=tmp) for a in COMMANDS[command])]
    for flag, takes in chosen:
        argv += [flag, data.draw(_value(tmp))] if takes else [flag]
    _check(argv)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return json.dumps(str(v))


toml_values = st.recursive(
    st.one_of(numbers, st.booleans(), st.text(max_size=8)), lambda inner: st.lists(inner, max_size=3), max_leaves=6
)


@FUZZ
@given(data=st.data())
def test_every_scenario_and_preset_file_ends_in_exit_0_or_one_line_naming_the_field(tmp, data):
    keys = data.draw(st.lists(st.sampled_from([*FIELDS, "base", "name", "weights", "x.y.z"]), max_size=5))
    tables: dict[str, dict[str, object]] = {}
    top: dict[str, object] = {}
    for key in keys:
        value = data.draw(toml_values)
        parts = key.removeprefix("controller.").split(".")
        if len(parts) == 1:
            top[parts[0]] = value
        else:
            tables.setdefault(".".join(parts[:-1]), {})[parts[-1]] = value
    text = "".join(f"{k} = {_toml_value(v)}\n" for k, v in top.items())
    text += "".join(f"\n[{t}]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in fields.items())
                    for t, fields in tables.items())  # fmt: skip
    if data.draw(st.booleans()):
        text = data.draw(st.sampled_from(["", "= =", "[run", "\x00\xff", text[: len(text) // 2]]))
    path = tmp / f"case{len(CASES)}.toml"
    path.write_text(text, errors="surrogateescape")
    flag = data.draw(st.sampled_from(["--scenario", "--preset"]))
    command = data.draw(st.sampled_from(["run", "sweep"]))
    extra = ["--transport", "inproc"] if command == "run" else ["--out", str(tmp / "sweep")]
    _check(["--check", command, *extra, flag, str(path)])


def test_ctrl_c_in_any_command_is_one_line_and_exit_130(monkeypatch, capsys):
    import tools.cli as cli

    def interrupted(_args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "cmd_table", interrupted)
    assert main(["table", "nowhere"]) == 130
    assert capsys.readouterr().err == "swarmsplit table: interrupted\n"
