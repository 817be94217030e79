"""No traceback for any user input: every command's options, and scenario and preset files, fuzzed.

Each generated case runs `swarmsplit --check COMMAND ...` in this process (--check validates everything a
command would use and starts nothing) and must end in exit 0, or exit 2 with one line that names what is
wrong: an option, field or file of the case (not the command's name, which every line starts with), and no
option or field that does not exist. A share of the `run` cases run for real instead (a short in-process run,
with its output directory among the values drawn), so that what --check does not see is tried too. The cases
are written to `cli_fuzz_cases.jsonl` in the test's temporary directory (its path is printed), one JSON line
each: argv, exit code, the error line.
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

from swarmsplit.tools.cli import build_parser, main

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
    "run.robots",
    "run.seed",
    "run.duration_s",
    "run.dt",
    "init.square_m",
    "init.min_separation_m",
    "stimulus.t_on",
    "stimulus.t_off",
    "stimulus.vectors",
    "channel.loss",
    "channel.latency_ms",
    "channel.rx_cap",
    "channel.model",
    "channel.payload_bytes",
    "rab.range_model",
    "rab.bearing_noise_deg",
    "lockstep.reply_timeout_s",
    "controller.weights.alpha",
    "controller.motion.k_w",
    "controller.pairing.c_star",
    "controller.perception.track_headings",
    "odometry.slip_sigma",
    "nosuch.field",
    "run.nosuch",
]
# the values a real run may not take from the fuzzer: they would make it long or start processes
REAL_RUN_SKIPS = {"--duration", "--robots", "--transport", "--from", "--out"}
REAL_RUN_FIELDS = [f for f in FIELDS if f not in ("run.robots", "run.duration_s", "run.dt")]
REAL_RUN_EVERY = 3  # one run case in three runs for real
CASES: list[dict] = []
# the suite runs a fixed set of examples (derandomized: the same cases every run); SWARMSPLIT_FUZZ_EXAMPLES=5000
# explores further, with fresh random cases
EXAMPLES = int(os.environ.get("SWARMSPLIT_FUZZ_EXAMPLES", "0"))
FUZZ = settings(
    max_examples=EXAMPLES or 250,
    derandomize=not EXAMPLES,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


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
    files = st.sampled_from(
        [str(tmp / "missing.toml"), str(tmp / "empty.toml"), str(tmp / "binary.toml"), str(tmp), str(tmp / "junk.toml")]
    )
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


def _all_options() -> set[str]:
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    return {o for p in [build_parser(), *sub.choices.values()] for a in p._actions for o in a.option_strings}


def _all_fields() -> set[str]:
    """Every field of a scenario and a preset, dotted (run.robots, pairing.c_star, controller.pairing.c_star),
    and its table alone (run, pairing)."""
    import dataclasses
    import typing

    from swarmsplit.agents.config import ControllerConfig
    from swarmsplit.world.scenario import Scenario

    out = set()
    for cls, prefixes in ((Scenario, ("",)), (ControllerConfig, ("", "controller."))):
        for name, kind in typing.get_type_hints(cls).items():
            if dataclasses.is_dataclass(kind):
                for f in dataclasses.fields(kind):
                    out |= {f"{pre}{name}.{f.name}" for pre in prefixes}
            out.add(name)
    return out


OPTIONS, KNOWN_FIELDS = _all_options(), _all_fields()


def _offender_named(line: str, command: str, argv: list[str], fixed: int) -> str | None:
    """What is wrong with the error line `line`, or None: it must name an option, field, value or file of the
    case (the options of argv after its `fixed` leading items, or a field or option of the command), beyond the
    command's own name, and every option and field it names must exist."""
    body = re.sub(rf"^swarmsplit( {command})?:( error:)? ", "", line)
    flags = set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", body))
    if flags - OPTIONS:
        return f"names options that do not exist: {sorted(flags - OPTIONS)}"
    dotted = {
        d
        for d in re.findall(r"(?<![\w./-])[a-z_]+(?:\.[a-z_]+)+(?![\w./-])", body)
        if not re.search(r"\.(toml|json|csv|md|rrd|pem|py|txt)$", d)
    }
    argv_words = {w for a in argv for w in re.split(r"[=,]", a)}
    if dotted - KNOWN_FIELDS - argv_words:
        return f"names fields that do not exist: {sorted(dotted - KNOWN_FIELDS - argv_words)}"
    own = argv[fixed:]
    tokens = {t for a in own for t in {a, *re.split(r"[=,]", a)} if t.strip()} | flags | (dotted & KNOWN_FIELDS)
    tokens |= {a for a in argv if a.startswith("/")}  # a file or directory, wherever it came from
    tokens |= {repr(t)[1:-1] for t in tokens}  # a control character is shown escaped, to keep the error one line
    if not any(re.search(rf"(?<![\w.]){re.escape(t)}(?![\w])", body) for t in tokens - {command}):
        return "names no option, field, value or file of the case"
    return None


def _check(argv: list[str], *, fixed: int = 0) -> None:
    code, out, err = _run(argv)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    CASES.append({"argv": argv, "exit": code, "error": lines[-1] if lines else ""})
    assert "Traceback" not in err + out, f"{argv}: {err[-2000:]}"
    assert code in (0, 2), f"{argv}: exit {code}: {err[-2000:]}"
    if code == 2:
        command = next(a for a in argv if not a.startswith("-"))
        if argv[0] != "--check":  # a real run says what it starts before it finds what is wrong: the error is last
            lines = lines[-1:]
        assert len(lines) == 1, f"{argv}: the error takes {len(lines)} lines: {err}"
        wrong = _offender_named(lines[0], command, argv, fixed)
        assert wrong is None, f"{argv}: {lines[0]!r} {wrong}"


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
    real = command == "run" and data.draw(st.integers(0, REAL_RUN_EVERY - 1)) == 0
    opts = [o for o in _options(command) if not (real and o[0] in REAL_RUN_SKIPS)]
    chosen = data.draw(st.lists(st.sampled_from(opts), max_size=4, unique=True)) if opts else []
    fixed = [a.format(tmp=tmp) for a in COMMANDS[command]]
    if real:  # a short run in this process, for real, into a new directory or one it cannot write
        out = data.draw(
            st.sampled_from([str(tmp / f"real{len(CASES)}")] * 3 + [str(tmp / "empty.toml"), "/proc/forbidden/x"])
        )
        fixed += ["--duration", "0.3", "--no-record", "--quiet", "--out", out]
    argv = ([] if real else ["--check"]) + [command, *fixed]
    head = len(argv) - (2 if real else 0)  # a real run's --out is the case's own
    for flag, takes in chosen:
        if not takes:
            argv += [flag]
        elif flag == "--set" and real:
            argv += [
                flag,
                data.draw(
                    st.builds(
                        lambda k, v: f"{k}={v}", st.sampled_from(REAL_RUN_FIELDS), st.one_of(numbers.map(str), words)
                    )
                ),
            ]
        else:
            argv += [flag, data.draw(_value(tmp))]
    _check(argv, fixed=head)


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
    text += "".join(
        f"\n[{t}]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in fields.items()) for t, fields in tables.items()
    )
    if data.draw(st.booleans()):
        text = data.draw(st.sampled_from(["", "= =", "[run", "\x00\xff", text[: len(text) // 2]]))
    path = tmp / f"case{len(CASES)}.toml"
    path.write_text(text, errors="surrogateescape")
    flag = data.draw(st.sampled_from(["--scenario", "--preset"]))
    command = data.draw(st.sampled_from(["run", "sweep"]))
    extra = ["--transport", "inproc"] if command == "run" else ["--out", str(tmp / "sweep")]
    if command == "run" and data.draw(st.integers(0, REAL_RUN_EVERY - 1)) == 0:  # for real: short and small
        extra += ["--robots", "4", "--duration", "0.3", "--no-record", "--quiet", "--out", str(tmp / f"r{len(CASES)}")]
        _check([command, *extra, flag, str(path)], fixed=len(extra) + 1)
    else:
        _check(["--check", command, *extra, flag, str(path)], fixed=len(extra) + 2)


def test_ctrl_c_in_any_command_is_one_line_and_exit_130(monkeypatch, capsys):
    import swarmsplit.tools.cli.studies as studies

    def interrupted(_args):
        raise KeyboardInterrupt

    monkeypatch.setattr(studies, "cmd_table", interrupted)
    assert main(["table", "nowhere"]) == 130
    assert capsys.readouterr().err == "swarmsplit table: interrupted\n"


@pytest.mark.parametrize("out", ["/proc/forbidden/x", "{tmp}/empty.toml/x", "{tmp}/empty.toml"])
@pytest.mark.parametrize(
    "command",
    [
        ["run", "--transport", "inproc", "--duration", "0.3", "--no-record", "--quiet"],
        ["sweep", "--seeds", "1", "--set", "run.duration_s=0.3", "--quiet"],
        ["bench", "--ticks", "1", "--repeats", "1", "--robots", "2", "--world-scaling", "2", "--quiet"],
    ],
    ids=lambda c: c[0],
)
def test_an_output_directory_that_cannot_be_made_ends_in_one_line_naming_out_for_real(tmp, command, out):
    path = out.format(tmp=tmp)
    flag = ["--out", f"{path}/bench.json"] if command[0] == "bench" else ["--out", path]
    code, _out, err = _run([*command, *flag])
    last = err.strip().splitlines()[-1]
    assert code == 2 and "Traceback" not in err, err[-2000:]
    assert re.match(rf"swarmsplit {command[0]}: error: --out {re.escape(path)}", last), last
