"""Every command's options, written once (runtime/options.py): the API's keywords (tools/api.py), the command line's
flags (tools/cli/), their checks and the launcher's defaults all come from these classes.

A light module: it loads no world, so that the command line can build every parser before it knows which
command runs (`swarmsplit agent` must stay small).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from swarmsplit.agents.config import DEFAULT_PRESET, PRESET_HELP
from swarmsplit.agents.interface import BUILTIN, CONTROLLER_HELP, DEFAULT_CONTROLLER
from swarmsplit.runtime.options import NO_FLAG, REQUIRED, like, option
from swarmsplit.runtime.typed_toml import ConfigError, parse_sets, parse_value

MAX_SEEDS = 100_000  # seeds (or trials) of one sweep or study: its cells are listed up front
MAX_JOBS = 4096  # worker processes of one study
SCENARIOS = ("paper", "real_board")  # the packaged scenarios (world/scenarios/*.toml)


# --------------------------------------------------------------------------- values as a user writes them


def name_or_file(value: Any, label: str) -> Any:
    """A preset's or scenario's name or its file: not empty (which would be the current directory)."""
    if isinstance(value, str) and not value.strip():
        raise ConfigError(f"{label}: empty: expected a name or a TOML file")
    return value


def key_values(value: Any, label: str) -> dict[str, Any]:
    """Fields set to values (`set`, `fix`) as Python writes them: a mapping, a list of (key, value) pairs, or the
    command line's KEY=VALUE strings (one, or a list of them); a dict of dotted keys."""
    if isinstance(value, Mapping):
        items = list(value.items())
    elif isinstance(value, str):
        return _key_value_strings([value], label)
    elif isinstance(value, list | tuple) and all(isinstance(v, str) for v in value):
        return _key_value_strings(list(value), label)
    elif isinstance(value, list | tuple) and all(isinstance(v, list | tuple) and len(v) == 2 for v in value):
        items = [tuple(v) for v in value]
    else:
        raise ConfigError(
            f"{label}: expected a mapping {{'channel.loss': 0.3}}, a list of (key, value) pairs or 'KEY=VALUE' "
            f"strings, got {value!r}"
        )
    bad = [k for k, _ in items if not isinstance(k, str) or not k.strip()]
    if bad:
        raise ConfigError(f"{label}: {bad[0]!r} is not a field name, e.g. 'channel.loss'")
    return {k.strip(): v for k, v in items}


def _key_value_strings(items: list[str], label: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key = item.partition("=")[0].strip()
        if key in out:
            raise ConfigError(f"{label} {key}: given twice")
        try:
            out |= parse_sets([item])
        except ConfigError as exc:
            raise ConfigError(f"{label} {str(exc).removeprefix('--set ')}") from None
    return out


def split_values(text: str) -> list[str]:
    """`a,b,[1,2]` -> `["a", "b", "[1,2]"]`: commas inside brackets do not split."""
    out, depth, cur = [], 0, []
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur).strip())
    return out if any(out) else []


def parse_grid(items: Iterable[str], flag: str = "--set") -> dict[str, list[Any]]:
    """`["channel.loss=0,0.1", "controller.pairing.c_star=2,3"]` -> ordered dict of value lists."""
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"{flag} {item!r}: expected key=v1,v2,... e.g. channel.loss=0,0.1,0.3")
        raw = split_values(values)
        if not raw:
            raise ConfigError(f"{flag} {item!r}: no values")
        if "" in raw:  # `0,,0.1` or a trailing comma: a value left out by mistake, not one to drop silently
            raise ConfigError(f"{flag} {item!r}: an empty value between commas")
        vals = [parse_value(v) for v in raw]
        if key in grid:
            raise ConfigError(f"{flag} {key}: given twice")
        grid[key] = distinct(vals, f"{flag} {key}")
    return grid


def grid_values(value: Any, label: str) -> dict[str, list[Any]]:
    """A sweep's grid as Python writes it: {field: values}, a scalar a one-value axis; or the command line's
    `KEY=V1,V2` strings. Empty or repeated values are refused (a repeated value would run one cell twice and
    count it as two runs)."""
    if isinstance(value, str) or (isinstance(value, list | tuple) and all(isinstance(v, str) for v in value)):
        return parse_grid([value] if isinstance(value, str) else list(value), flag=label)
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"{label}: expected a mapping of a field to its values, e.g. {{'channel.loss': [0, 0.3]}}, got {value!r}"
        )
    out: dict[str, list[Any]] = {}
    for key, values in value.items():
        if not isinstance(key, str) or not key.strip():
            raise ConfigError(f"{label}: {key!r} is not a field name, e.g. 'channel.loss'")
        vals = list(values) if isinstance(values, list | tuple) else [values]
        if not vals:
            raise ConfigError(f"{label} {key}: no values")
        out[key.strip()] = distinct(vals, f"{label} {key}")
    return out


def distinct(values: list[Any], label: str) -> list[Any]:
    """The values, each once, or ConfigError naming the one given twice."""
    seen: list[Any] = []
    for v in values:
        if any(v == s and type(v) is type(s) for s in seen):
            raise ConfigError(f"{label}: {v!r} is given twice (its runs would be counted twice)")
        seen.append(v)
    return seen


def strings(value: Any, label: str) -> list[str]:
    """A list of strings as Python writes it: a list, or one string (one value, not its letters)."""
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list | tuple) or not all(isinstance(v, str) for v in items):
        raise ConfigError(f"{label}: expected a string or a list of strings, got {value!r}")
    return list(items)


def paths(value: Any, label: str) -> list[Path]:
    """A list of paths as Python writes it: a list, or one path."""
    items = [value] if isinstance(value, str | os.PathLike) else value
    if not isinstance(items, list | tuple) or not all(isinstance(v, str | os.PathLike) and str(v) for v in items):
        raise ConfigError(f"{label}: expected a path or a list of paths, got {value!r}")
    return [Path(v) for v in items]


def positive_ints(value: Any, label: str) -> list[int]:
    """`10,50,100` (the command line) or [10, 50, 100] (Python): positive integers."""
    if isinstance(value, str):
        try:
            value = [int(x) for x in value.split(",") if x.strip()]
        except ValueError:
            raise ConfigError(
                f"{label} {value!r}: expected positive integers separated by commas, e.g. 10,50"
            ) from None
    items = [value] if isinstance(value, int) else value
    if (
        not isinstance(items, list | tuple)
        or not items
        or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in items)
    ):
        raise ConfigError(f"{label} {value!r}: expected positive integers, e.g. 10,50")
    return list(items)


# --------------------------------------------------------------------------- an experiment file

EXPERIMENT_HELP = (
    "an experiment file (TOML): scenario, preset, controller, the fields it holds ([set]) and, for a sweep, seeds, "
    "grid and conditions (docs/api.md, 'One experiment file'); the flags lay over it, and it is copied into the "
    "output"
)
RUN_FILE_KEYS = ("description", "scenario", "preset", "controller", "set")
SWEEP_FILE_KEYS = (*RUN_FILE_KEYS, "seeds", "seed_start", "grid", "conditions")


def conditions_of(value: Any, label: str) -> dict[str, dict[str, Any]]:
    """{name: {field: value}}: a sweep's conditions, each a set of fields."""
    if not isinstance(value, Mapping) or not value:
        raise ConfigError(f'{label}: expected named tables of fields, e.g. [conditions.lossy] "channel.loss" = 0.3')
    out = {}
    for name, fields in value.items():
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"{label}: {name!r} is not a condition's name")
        out[name] = key_values(fields, f"{label}.{name}")
    return out


def experiment_keywords(path: Any, command: str) -> dict[str, Any]:
    """The keywords an experiment file gives `command` (run or sweep): its [set] as a run's `set` or a sweep's
    `fix`; a scenario or preset named by a relative path is found beside the file. ConfigError naming the file
    and the key."""
    from swarmsplit.runtime.typed_toml import read_toml

    where = Path(path)
    data = read_toml(where)
    allowed = RUN_FILE_KEYS if command == "run" else SWEEP_FILE_KEYS
    bad = [k for k in data if k not in allowed]
    if bad:
        extra = " (a sweep's: swarmsplit sweep --experiment)" if command == "run" and bad[0] in SWEEP_FILE_KEYS else ""
        raise ConfigError(
            f"{where}: {bad[0]}: not a key of a {command}'s experiment{extra}; it takes {', '.join(allowed)}"
        )
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key == "description":
            continue
        if key in ("scenario", "preset") and isinstance(value, str) and value.endswith(".toml"):
            beside = where.parent / value
            value = str(beside) if beside.exists() else value
        out[{"set": "set" if command == "run" else "fix"}.get(key, key)] = value
    return out


def with_experiment(cls: type, keywords: Mapping[str, Any], command: str) -> dict[str, Any]:
    """The keywords with an experiment file's under them: a keyword given wins, a `set`, `fix` or `grid` given
    is laid over the file's field by field."""
    from swarmsplit.runtime.options import check_value

    path = keywords.get("experiment")
    if path is None:
        return dict(keywords)
    given = dict(keywords)
    merged: dict[str, Any] = {}
    for key, value in experiment_keywords(check_value(cls, "experiment", path), command).items():
        merged[key] = check_value(cls, key, value, label=f"{path}: {key}")
    for key, value in given.items():
        if key in ("set", "fix", "grid", "conditions") and key in merged and value is not None:
            merged[key] = {**merged[key], **check_value(cls, key, value)}
        else:
            merged[key] = value
    return merged


# --------------------------------------------------------------------------- one run

SCENARIO_HELP = "scenario: " + ", ".join(SCENARIOS) + " (the default: paper), or a scenario TOML file"
QUIET_HELP = "no progress bar (or lines, when not on a terminal)"


def _run_id(value: Any, label: str) -> Any:
    """A run id the bus's keys can carry (bus_schema/keys.py), refused before a session opens."""
    from swarmsplit.bus_schema.keys import Keys

    try:
        Keys(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{label}: {exc}") from None
    return value


def _controller(value: Any, label: str) -> Any:
    if isinstance(value, str) and value not in BUILTIN and ":" not in value:
        raise ConfigError(f"{label}: {value!r}: expected module:Class or one of {sorted(BUILTIN)}")
    return value


@dataclass(frozen=True, kw_only=True)
class RunOptions:
    """One run (`swarmsplit run` and `world`; `swarmsplit.run`)."""

    experiment: Path | None = option(None, EXPERIMENT_HELP, metavar="FILE.toml")
    scenario: str | Path | None = option(None, SCENARIO_HELP, metavar="NAME|FILE.toml", convert=name_or_file)
    preset: str | Path = option(DEFAULT_PRESET, PRESET_HELP, metavar="NAME", convert=name_or_file)
    controller: str = option(
        DEFAULT_CONTROLLER, CONTROLLER_HELP, metavar="MODULE:CLASS", convert=_controller, show_default=False
    )
    robots: int | None = option(None, "number of robots (default: the scenario's, 10)", metavar="N", low=1)
    seed: int | None = option(
        None, "run seed: initial poses, sensor noise, channel (default: the scenario's, 0)", metavar="S", low=0
    )
    duration: float | None = option(
        None, "simulated duration, s (default: the scenario's, 120)", metavar="SECONDS", low=0.0
    )
    loss: float | None = option(None, "per-packet loss probability in [0, 1]", metavar="P", low=0.0, high=1.0)
    latency_ms: float | None = option(
        None, "channel latency, rounded to whole ticks of the control period", metavar="MS", low=0.0
    )
    jitter_ms: float | None = option(None, "std of Gaussian latency jitter", metavar="MS", low=0.0)
    set: Mapping[str, Any] | None = option(
        None,
        "override a scenario field (--set rab.bearing_noise_deg=5) or, with the prefix controller., a preset "
        "field (--set controller.pairing.c_star=2); repeatable",
        metavar="KEY=VALUE",
        repeat=True,
        convert=key_values,
    )
    out: Path | None = option(None, "output directory (default: runs/<time>-seed<S>)", metavar="DIR")
    mode: Literal["lockstep", "realtime"] = option(
        "lockstep",
        "lockstep: wait for every robot each tick, deterministic; realtime: tick on the wall clock every "
        "dt with the commands that have arrived",
    )
    record: bool = option(True, "do not write the rerun recording", off_flag="--no-record")
    robot_view: Literal["auto", "on", "off"] = option(
        "auto",
        "record what each robot perceived and decided (its neighbours, leader, terms, c): auto is on up to 20 robots",
    )
    from_summary: Path | None = option(
        None,
        "run again the run this summary.json reports: its scenario, preset and controller as resolved (the "
        "same trajectory, for a lockstep run of the same code); outputs in --out (default: next to it, -again)",
        flag="--from",
        metavar="SUMMARY.json",
    )
    transport: Literal["zenoh", "inproc"] = option(
        "zenoh",
        "zenoh: one OS process per robot; inproc: every controller in this process (the same runs, bit for "
        "bit; for studies)",
    )
    progress: bool = option(False, QUIET_HELP, off_flag="--quiet")
    insecure: bool = option(False, "no per-robot credentials or access control on the bus (default: both on)")
    tls: Path | None = option(
        None,
        "encrypt the bus with TLS: DIR/ca.pem checks the world's certificate (the world also needs DIR/world.pem "
        "and DIR/world-key.pem; `swarmsplit certs DIR --host ADDRESS` makes them); endpoints are tls/HOST:PORT",
        metavar="DIR",
    )
    listen: str | None = option(
        None,
        "the world's zenoh endpoint (default: a free port on 127.0.0.1); with --dask on other hosts, an address "
        "of this host they reach, e.g. tcp/192.0.2.10:7447",
        metavar="ENDPOINT",
    )
    connect: str | None = option(
        None,
        "join an existing zenoh router (e.g. zenohd) instead of being the router; the robots connect to it too, "
        "and its configuration does authentication and access control",
        metavar="ENDPOINT",
    )
    run_id: str | None = option(
        None, "run id the robots must be given (default: random, printed)", metavar="RUN", convert=_run_id
    )
    zenoh_config: str | None = option(None, "a full zenoh configuration for the world's session", metavar="FILE.json5")
    credentials_dir: Path | None = option(
        None,
        "the run's credentials (world.json, robot-<i>.json; generated if missing, mode 0600); copy "
        "robot-<i>.json to the host of robot i (default: a private temporary directory)",
        metavar="DIR",
    )
    dask: str | None = option(
        None,
        "start the robot processes on the workers of the Dask cluster at ADDRESS (tcp://HOST:8786), each worker "
        "given only its robots' credentials; the world's --listen endpoint must be reachable from the workers "
        '(pip install -e ".[dask]")',
        metavar="ADDRESS",
    )
    spawn_agents: bool = option(
        True, "start the robot processes here (False: `swarmsplit world`: they join)", flag=NO_FLAG
    )

    def __post_init__(self) -> None:
        if self.dask is not None and self.transport != "zenoh":
            raise ConfigError("dask: the robot processes on a cluster need transport zenoh (--transport zenoh)")


# the flags of `swarmsplit run` and `world`, in the order --help lists them
RUN_FLAGS = (
    "experiment",
    "robots",
    "seed",
    "preset",
    "scenario",
    "duration",
    "loss",
    "latency_ms",
    "jitter_ms",
    "set",
    "out",
    "mode",
    "record",
    "robot_view",
    "controller",
    "from_summary",
)
WORLD_FLAGS = ("listen", "connect", "run_id", "zenoh_config", "credentials_dir", "insecure", "tls", "progress")
WORLD_DEFAULTS = {"listen": "tcp/127.0.0.1:7447"}  # `swarmsplit world` listens where robots can be told to connect
CLI_DEFAULTS = {"progress": True}  # a command shows its progress unless --quiet; a Python call does not unless asked


# --------------------------------------------------------------------------- many runs


@dataclass(frozen=True, kw_only=True)
class StudyOptions:
    """What every study of many runs takes (sweep, ablate, optimize)."""

    out: Path = option(REQUIRED, "the study's directory (resumable)", metavar="DIR")
    seeds: int = option(10, "seeds per combination", metavar="N", low=1, high=MAX_SEEDS)
    seed_start: int = option(0, "first seed", metavar="S", low=0)
    jobs: int | None = option(
        None, f"runs in parallel, 1 to {MAX_JOBS} (default: the cores)", metavar="J", low=1, high=MAX_JOBS
    )
    preset: str | Path = like(RunOptions, "preset")
    scenario: str | Path | None = like(RunOptions, "scenario")
    fix: Mapping[str, Any] | None = option(
        None,
        "a field held at one value in every run, e.g. run.robots=20 (repeatable)",
        metavar="KEY=VALUE",
        repeat=True,
        convert=key_values,
    )
    progress: bool = like(RunOptions, "progress")


@dataclass(frozen=True, kw_only=True)
class SweepOptions(StudyOptions):
    """A grid of runs (`swarmsplit sweep`; `swarmsplit.sweep`)."""

    experiment: Path | None = like(RunOptions, "experiment")
    conditions: Mapping[str, Any] | None = option(
        None,
        "named sets of fields, each a value of the grid's axis `condition` (an experiment file's [conditions])",
        flag=NO_FLAG,
        convert=lambda v, label: conditions_of(v, label),
    )
    dask: str | None = option(
        None,
        "run the cells on an existing Dask distributed cluster, e.g. tcp://scheduler:8786 (workers need this "
        'package installed; pip install -e ".[dask]" here); default: local worker processes',
        metavar="ADDRESS",
    )

    grid: Mapping[str, Any] | None = option(
        None,
        "a field and its values: a scenario field, or a preset field with the prefix controller.; preset and "
        "scenario may be varied too (repeatable: the grid is their product)",
        flag="--set",
        metavar="KEY=V1,V2,...",
        repeat=True,
        convert=grid_values,
    )
    transport: Literal["zenoh", "inproc"] = like(RunOptions, "transport", default="inproc")
    record: bool = option(False, "keep a rerun recording and trajectory of every run")
    controller: str = like(RunOptions, "controller")

    def __post_init__(self) -> None:
        both = sorted(set(self.grid or {}) & set(self.fix or {}))
        if both:
            raise ConfigError(f"--fix {both[0]}: also varied by --set (grid); give each field one of them")
        if self.dask is not None and self.transport != "inproc":
            raise ConfigError("dask: the cells run in process on the cluster's workers: transport inproc")


CONDITIONS_FLAG = "--condition"
CONDITIONS_METAVAR = "NAME:[scenario=S,]KEY=VALUE,..."


@dataclass(frozen=True, kw_only=True)
class AblateOptions(StudyOptions):
    """Each field in which two presets differ, alone (`swarmsplit ablate`; `swarmsplit.ablate`)."""

    seeds: int = like(StudyOptions, "seeds", default=50)
    preset: str | Path = like(RunOptions, "preset", help="the preset whose fields are reverted")
    against: str | Path = option("paper", "the preset they are reverted to", metavar="NAME", convert=name_or_file)
    conditions: list[str] = option(
        [],
        "run every variant under this condition too (repeatable): a variant's rate pools its splits under all, "
        "ablation.csv gives each",
        flag=CONDITIONS_FLAG,
        metavar=CONDITIONS_METAVAR,
        repeat=True,
        convert=strings,
    )
    dask: str | None = like(SweepOptions, "dask")


@dataclass(frozen=True, kw_only=True)
class OptimizeOptions(StudyOptions):
    """A search of preset (or scenario) fields (`swarmsplit optimize`; `swarmsplit.optimize`)."""

    params: list[str] = option(
        [], "a field to search (repeatable)", flag="--param", metavar="KEY=SPEC", repeat=True, convert=strings
    )
    params_file: Path | None = option(
        None, "fields to search, as a [params] table", flag="--params", metavar="FILE.toml"
    )
    preset: str | Path = like(RunOptions, "preset", help="the preset the trials change")
    conditions: list[str] = option(
        [],
        "run every trial under this condition too (repeatable): the score pools the splits of all, the report "
        "gives each",
        flag=CONDITIONS_FLAG,
        metavar=CONDITIONS_METAVAR,
        repeat=True,
        convert=strings,
    )
    seeds: int = like(StudyOptions, "seeds", default=20, help="seeds a trial runs")
    seed_start: int = like(StudyOptions, "seed_start", help="first search seed")
    holdout: int = option(50, "held-out seeds for the final report", low=1, high=MAX_SEEDS, metavar="N")
    holdout_start: int = option(1000, "first held-out seed", low=0, metavar="S")
    trials: int = option(40, "trials in all, counting those already done", low=1, high=MAX_SEEDS, metavar="T")
    sampler: Literal["tpe", "cmaes"] = option("tpe", "Optuna's sampler")
    stages: list[int] = option(
        [],
        "seeds after which a trial that cannot beat the best is pruned, e.g. 10,30 (default: none, every trial "
        "runs every seed); a study may resume with other stages, recorded in its study.json",
        metavar="N,N,...",
        convert=lambda v, label: positive_ints(v, label) if v not in ([], ()) else [],
    )
    controller: str = like(RunOptions, "controller")
    starts: list[Path] = option(
        [],
        "a preset whose values of the searched fields are a trial to run first, after the base (repeatable): a "
        "point someone measured, for the sampler to start from",
        flag="--start",
        metavar="PRESET.toml",
        repeat=True,
        convert=paths,
    )


@dataclass(frozen=True, kw_only=True)
class ResultsOptions:
    """The headline studies of a results plan (`swarmsplit results`; `swarmsplit.results`)."""

    plan: Path = option(Path("studies/results/plan.toml"), "the studies to run and tabulate", metavar="FILE.toml")
    out: Path = option(Path("studies/results"), "where the studies are", metavar="DIR")
    run: bool = option(False, "run every study of the plan that has not finished")
    only: list[str] = option([], "only this study (repeatable)", metavar="NAME", repeat=True, convert=strings)
    presets: list[str] = option(
        [],
        "with --run: only this preset of each study (repeatable); the rest keep their finished runs, or, where "
        "none is kept (a clone), their rows of the committed tables",
        flag="--preset",
        metavar="NAME",
        repeat=True,
        convert=strings,
    )
    write: bool = option(
        False, "write OUT/results.md and tools/experiment/rates.json (the rates `swarmsplit run` quotes)"
    )
    docs: list[Path] = option(
        [],
        "replace each generated block of this page (between '<!-- swarmsplit results: NAME -->' and "
        "'<!-- /swarmsplit results -->'; NAME: table, failures, criterion, claims, 'search DIRNAME' or "
        "'ablation DIRNAME', the plan's) by the table it names, from the committed studies (repeatable)",
        metavar="PAGE.md",
        repeat=True,
        parse=Path,
        convert=lambda v, label: paths(v, label),
    )
    jobs: int | None = like(StudyOptions, "jobs")
    progress: bool = like(RunOptions, "progress")


@dataclass(frozen=True, kw_only=True)
class ReproduceOptions:
    """The paper's experiment reproduced (`swarmsplit reproduce`; `swarmsplit.reproduce`)."""

    out: Path = like(RunOptions, "out", default=Path("runs/reproduce"), help="output directory")
    seeds: int = like(StudyOptions, "seeds", default=20, help="seeds of the batch")
    seed_start: int = like(StudyOptions, "seed_start", flag="--seed", help="the batch's first seed")
    scenario: str | Path | None = like(RunOptions, "scenario")
    preset: str | Path = like(RunOptions, "preset")
    controller: str = like(RunOptions, "controller")
    robots: int | None = like(RunOptions, "robots")
    duration: float | None = like(RunOptions, "duration")
    loss: float | None = like(RunOptions, "loss")
    latency_ms: float | None = like(RunOptions, "latency_ms")
    jitter_ms: float | None = like(RunOptions, "jitter_ms")
    set: Mapping[str, Any] | None = like(RunOptions, "set")
    transport: Literal["zenoh", "inproc"] = like(
        RunOptions,
        "transport",
        help="how the run shown is run: zenoh, one OS process per robot; inproc, in this process",
    )
    robot_view: Literal["auto", "on", "off"] = like(RunOptions, "robot_view")
    jobs: int | None = like(StudyOptions, "jobs")
    progress: bool = like(RunOptions, "progress")


# --------------------------------------------------------------------------- measuring and reviewing


def _window(value: Any, label: str) -> tuple[float, float] | None:
    """`35,60` (the command line) or (35, 60) (Python): a span of the run, s, its start before its end."""
    if value is None:
        return None
    if isinstance(value, str):
        try:
            value = tuple(float(x) for x in value.split(","))
        except ValueError:
            raise ConfigError(f"{label} {value!r}: expected two times in s, FROM,TO, e.g. 35,60") from None
    ok = (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in value)
        and 0 <= value[0] < value[1]
    )
    if not ok:
        raise ConfigError(f"{label} {value!r}: expected two times in s, 0 <= FROM < TO, e.g. 35,60")
    return float(value[0]), float(value[1])


@dataclass(frozen=True, kw_only=True)
class ExplainOptions:
    """Why one run split or did not (`swarmsplit explain`; `swarmsplit.explain`): a run directory made again, or
    the run the flags describe."""

    run: Path | None = option(
        None,
        "a run's directory (or its summary.json), made again in this process as it was, with every robot's view; "
        "or a study's (a sweep's), whose runs that did not split are each made again, a row of a table each",
        flag=NO_FLAG,
    )
    all_runs: bool = option(False, "with a study: every run of it, not only those that did not split")
    where: Mapping[str, Any] | None = option(
        None,
        "with a study: only its runs whose column KEY (a field its grid varies, seed, outcome) is VALUE "
        "(--where scenario=real_board); repeatable, each must hold",
        metavar="KEY=VALUE",
        repeat=True,
        convert=key_values,
    )
    jobs: int | None = like(StudyOptions, "jobs", help="with a study: runs made again in parallel (default: the cores)")
    scenario: str | Path | None = like(RunOptions, "scenario")
    preset: str | Path = like(RunOptions, "preset")
    controller: str = like(RunOptions, "controller")
    robots: int | None = like(RunOptions, "robots")
    seed: int | None = like(RunOptions, "seed")
    duration: float | None = like(RunOptions, "duration")
    loss: float | None = like(RunOptions, "loss")
    latency_ms: float | None = like(RunOptions, "latency_ms")
    jitter_ms: float | None = like(RunOptions, "jitter_ms")
    set: Mapping[str, Any] | None = like(RunOptions, "set")
    out: Path | None = like(
        RunOptions,
        "out",
        help="output directory (default: RUN/explain, or runs/<time>-seed<S>-explain)",
    )
    window: tuple[float, float] | None = option(
        None,
        "the figure's span of the run, s (default: 5 s before t_on to the end)",
        metavar="FROM,TO",
        parse=str,
        convert=_window,
    )
    progress: bool = like(RunOptions, "progress")


def _robot_counts(value: Any, label: str) -> tuple[int, ...]:
    return tuple(positive_ints(value, label))


def _time_s(high: float) -> Any:
    """A convert for a duration that must be > 0 (and at most `high`)."""

    def convert(value: Any, label: str) -> float:
        ok = isinstance(value, int | float) and not isinstance(value, bool) and 0 < value <= high
        if not ok:
            raise ConfigError(f"{label}: expected a time > 0 (up to {high:g}), got {value!r}")
        return float(value)

    return convert


def _interpreter(value: Any, label: str) -> Path | None:
    """An executable file: the Python of another install (a baseline checkout's virtual environment)."""
    if value is None:
        return None
    path = Path(value)
    if not path.is_file() or not os.access(path, os.X_OK):
        raise ConfigError(f"{label}: {str(path)!r} is not an executable file (give a venv's bin/python)")
    return path


def study_runs(value: Any, label: str) -> dict[int, int]:
    """`10=16,50=4` (the command line) or {10: 16, 50: 4} (Python): the runs K of the shorter sweep at N."""
    bad = ConfigError(f"{label} {value!r}: expected N=K pairs of positive integers, e.g. 10=16,50=4")
    if isinstance(value, str):
        pairs = [item.partition("=") for item in filter(None, (x.strip() for x in value.split(",")))]
        if any(not eq for _n, eq, _k in pairs):
            raise bad
        try:
            value = {int(n): int(k) for n, _eq, k in pairs}
        except ValueError:
            raise bad from None
    if not isinstance(value, Mapping) or any(
        isinstance(x, bool) or not isinstance(x, int) or x < 1 for kv in value.items() for x in kv
    ):
        raise bad
    return dict(value)


@dataclass(frozen=True, kw_only=True)
class BenchOptions:
    """The distributed run against the bare bus, and the world alone (`swarmsplit bench`; `swarmsplit.bench`)."""

    robots: tuple[int, ...] = option(
        (10, 50, 100),
        "robot counts",
        metavar="N,N,...",
        parse=lambda text: positive_ints(text, "--robots"),
        convert=_robot_counts,
    )
    ticks: int = option(300, "measured ticks per repetition", low=1)
    warmup: int = option(30, "ticks before measuring", low=0)
    repeats: int = option(3, "repetitions; medians are reported", low=1)
    scaling: tuple[int, ...] = option(
        (10, 100, 1000, 3000),
        "robot counts for the world-alone measurement",
        flag="--world-scaling",
        metavar="N,N,...",
        parse=lambda text: positive_ints(text, "--world-scaling"),
        convert=_robot_counts,
    )
    preset: str | Path = like(RunOptions, "preset")
    zenoh_config: str | None = like(
        RunOptions,
        "zenoh_config",
        help="a zenoh configuration for the world's session and every robot's (its settings measured; it should "
        "turn multicast scouting off, as the bench's own configuration does)",
    )
    progress: bool = like(RunOptions, "progress")


STUDY_RUNS = {10: 16, 50: 4}  # `bench --study`: the shorter sweep's runs at N (else 160 / N): about 10 s of work each


@dataclass(frozen=True, kw_only=True)
class BenchStudyOptions:
    """A study's throughput (`swarmsplit bench --study`; `swarmsplit.bench_study`)."""

    robots: tuple[int, ...] = option(
        (10, 50),
        "robot counts",
        flag="--study-robots",
        metavar="N,N",
        parse=lambda text: positive_ints(text, "--study-robots"),
        convert=_robot_counts,
    )
    runs: Mapping[int, int] | None = option(
        None,
        "runs K of the shorter sweep at N (default: "
        + ",".join(f"{n}={k}" for n, k in STUDY_RUNS.items())
        + ", else 160/N)",
        flag="--study-runs",
        metavar="N=K,...",
        parse=lambda text: study_runs(text, "--study-runs"),
        convert=study_runs,
    )
    baseline: str | None = option(None, "measure that commit's code beside this code's, alternating", metavar="COMMIT")
    jobs: int | None = like(StudyOptions, "jobs")
    repeats: int = like(BenchOptions, "repeats")
    preset: str | Path = like(RunOptions, "preset")
    progress: bool = like(RunOptions, "progress")


@dataclass(frozen=True, kw_only=True)
class BenchSoakOptions:
    """A long run's memory (`swarmsplit bench --soak`; `swarmsplit.bench_soak`)."""

    robots: int = option(50, "robot processes", flag="--soak-robots", metavar="N", low=1, high=5000)
    minutes: float = option(10.0, "wall minutes", flag="--soak-minutes", metavar="M", convert=_time_s(24 * 60))
    preset: str | Path = like(RunOptions, "preset")
    progress: bool = like(RunOptions, "progress")


@dataclass(frozen=True, kw_only=True)
class BenchRecordingOptions:
    """What the recording costs (`swarmsplit bench --recording`; `swarmsplit.bench_recording`)."""

    robots: tuple[int, ...] = option(
        (100,),
        "robot counts",
        flag="--recording-robots",
        metavar="N,N",
        parse=lambda text: positive_ints(text, "--recording-robots"),
        convert=_robot_counts,
    )
    seconds: float = option(
        30.0, "simulated seconds per run", flag="--recording-seconds", metavar="S", convert=_time_s(1e5)
    )
    repeats: int = like(BenchOptions, "repeats")
    robot_view: Literal["auto", "on", "off"] = like(
        RunOptions, "robot_view", help="the robots' view in the recordings (as `swarmsplit run`)"
    )
    viewer: bool = option(False, "then time the web viewer opening the last recording")
    keep: Path | None = option(None, "keep the runs (and recordings) in DIR", metavar="DIR")
    preset: str | Path = like(RunOptions, "preset")
    progress: bool = like(RunOptions, "progress")


@dataclass(frozen=True, kw_only=True)
class BenchScaleOptions:
    """A run's cost as N grows, in process (`swarmsplit bench --scale`; `swarmsplit.bench_scale`)."""

    robots: tuple[int, ...] = option(
        (100, 1000, 10000),
        "robot counts",
        flag="--scale-robots",
        metavar="N,N",
        parse=lambda text: positive_ints(text, "--scale-robots"),
        convert=_robot_counts,
    )
    seconds: float = option(
        120.0, "simulated seconds per run", flag="--scale-seconds", metavar="S", convert=_time_s(1e5)
    )
    python: Path | None = option(
        None,
        "the interpreter of another install whose code runs the same runs, e.g. a baseline checkout's "
        ".venv/bin/python (default: this one)",
        flag="--scale-python",
        metavar="FILE",
        convert=_interpreter,
    )
    preset: str | Path = like(RunOptions, "preset")
    progress: bool = like(RunOptions, "progress")


def _port(value: Any, label: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 65535:
        raise ConfigError(f"{label}: expected a TCP port from 1 to 65535, got {value!r}")
    return value


@dataclass(frozen=True, kw_only=True)
class ViewOptions:
    """A run's recording in the rerun viewer (`swarmsplit view`; `swarmsplit.view`)."""

    web: bool = option(False, "serve the web viewer on 127.0.0.1 instead of a native window")
    port: int = option(9090, "web viewer port", convert=_port)
    blueprint: Path | None = option(
        None,
        "open with this layout instead of the default: one saved from the viewer (its menu, 'Save blueprint'; "
        "docs/recording.md)",
        metavar="FILE.rbl",
    )
