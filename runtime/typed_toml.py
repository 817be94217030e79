"""Typed loading of TOML data files into frozen dataclasses, with errors that name the field.

Both sides keep their configuration as data (controller presets, world scenarios); this is the one
loader they share. A dataclass field may carry `metadata={"min": .., "max": .., "choices": (..)}`.
Unknown keys are errors (a typo must not be silently ignored); missing keys take the default.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import tomllib
import types
import typing
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value that is missing, of the wrong type or out of range; names the field."""


def bounded(
    default: Any = dataclasses.MISSING,
    *,
    min: float | None = None,
    max: float | None = None,
    choices: tuple[Any, ...] | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with validation bounds. It has no default: every value comes from a data file (the
    kind's `paper` file is complete, the others lay over it), except `None`, "unset", which TOML cannot write."""
    meta = {"min": min, "max": max, "choices": choices, "doc": doc}
    if default is not dataclasses.MISSING and default is not None:
        raise TypeError("bounded: the only default a field takes is None (unset); values live in the data files")
    return dataclasses.field(default=default, metadata=meta)


def _check_scalar(value: Any, tp: Any, name: str) -> Any:
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"{name}: {value!r} is not one of {list(typing.get_args(tp))}")
        return value
    if origin in (types.UnionType, typing.Union):
        errors = []
        for alt in typing.get_args(tp):
            if alt is type(None):
                if value is None:
                    return None
                continue
            try:
                return _check_scalar(value, alt, name)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{name}: {value!r} matches none of {tp}")
    if origin in (list, tuple):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{name}: expected a list, got {type(value).__name__}")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{name}: expected {len(args)} items, got {len(value)}")
            return tuple(_check_scalar(v, a, f"{name}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
        inner = args[0] if args else Any
        items = [_check_scalar(v, inner, f"{name}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return from_dict(tp, value, name)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{name}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{name}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"{name}: unsupported field type {tp}")


def from_dict(cls: type[T], data: Any, path: str = "") -> T:
    """Build dataclass `cls` from a dict, validating every field."""
    where = path or cls.__name__
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {unknown}; known: {sorted(fields)}")
    values = {}
    missing: list[str] = []
    for name, f in fields.items():
        full = f"{path}.{name}" if path else name
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                missing.append(full)
            continue
        value = _check_scalar(data[name], hints[name], full)
        meta = f.metadata
        if meta.get("choices") is not None and value not in meta["choices"]:
            raise ConfigError(f"{full}: {value!r} is not one of {list(meta['choices'])}")
        if isinstance(value, int | float) and not isinstance(value, bool):
            if meta.get("min") is not None and value < meta["min"]:
                raise ConfigError(f"{full}: {value} is below the minimum {meta['min']}")
            if meta.get("max") is not None and value > meta["max"]:
                raise ConfigError(f"{full}: {value} is above the maximum {meta['max']}")
        values[name] = value
    if missing:
        raise ConfigError(f"{where}: missing field(s) {missing}")
    try:
        return cls(**values)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def to_dict(obj: Any) -> Any:
    """A dataclass as plain TOML/JSON-ready data."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def to_toml(data: dict[str, Any]) -> str:
    """TOML text of a dict of scalars, lists of scalars and one level of tables of them (presets, scenarios)."""

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int | float):
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list | tuple):
            return "[" + ", ".join(value(x) for x in v) + "]"
        raise TypeError(f"cannot write {type(v).__name__} as TOML")

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict) and v is not None]
    for k, table in data.items():
        if isinstance(table, dict):
            lines += ["", f"[{k}]", *(f"{f} = {value(v)}" for f, v in table.items() if v is not None)]
    return "\n".join(lines) + "\n"


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file; a missing or malformed file is an error naming it."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: a directory, not a TOML file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a text file (not UTF-8), so not TOML") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot be read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None


def name_or_file(text: str) -> str:
    """An option's value that names a shipped data file or a path to one (argparse `type=`): not empty, which
    would be the current directory."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty: expected a name or a TOML file")
    return text


def named_or_file(
    name_or_path: str,
    *,
    kind: str,
    package: str,
    folder: str,
    names: tuple[str, ...],
    complete: str | None = None,
    seen: tuple[str, ...] = (),
) -> tuple[str, dict[str, Any]]:
    """Where a data file comes from and its tables: one of `names` (a TOML file shipped in `package/folder/`) or
    a path to a TOML file. A file may start from a named one (`base = "..."`) and give only what it changes,
    its tables laid over those of its base; with `complete` (the kind's file that sets every field), a file
    without a base lays over that one, and one that names itself nowhere is named after its file."""
    if not name_or_path.strip():
        raise ConfigError(f"an empty {kind} name: expected one of {list(names)} or a TOML file")
    if name_or_path in names:
        where = f"{kind} {name_or_path}"
        data = tomllib.loads(resources.files(package).joinpath(f"{folder}/{name_or_path}.toml").read_text())
    else:
        p = Path(name_or_path)
        if not (p.suffix == ".toml" or p.exists()):
            raise ConfigError(f"{kind} {name_or_path!r}: not one of {list(names)} and not a TOML file")
        where, data = str(p), read_toml(p)
        if complete is not None and "base" not in data:
            data.setdefault("name", p.stem)
            data.setdefault("description", "")
    if "base" not in data and complete is not None and name_or_path != complete:
        data["base"] = complete
    if "base" not in data:
        return where, data
    base = data.pop("base")
    if not isinstance(base, str) or base not in names or base in (*seen, name_or_path):
        raise ConfigError(f"{where}: base: expected a {kind} name, one of {list(names)} and not itself, got {base!r}")
    _, under = named_or_file(
        base, kind=kind, package=package, folder=folder, names=names, complete=complete, seen=(*seen, name_or_path)
    )
    own = {f"{k}.{f}": v for k, table in data.items() if isinstance(table, dict) for f, v in table.items()}
    own |= {k: v for k, v in data.items() if not isinstance(v, dict)}
    return where, apply_overrides(under, own)


def build(cls: type[T], data: dict[str, Any], *, where: str, overrides: dict[str, Any] | None = None) -> T:
    """Validate `data` (with dotted-key overrides applied) into `cls`; errors start with `where`."""
    if overrides:
        data = apply_overrides(data, overrides)
    try:
        return from_dict(cls, data)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def apply_overrides(data: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Set dotted keys (`channel.loss`) in a nested dict, returning a new dict."""
    out = _deepcopy(data)
    for dotted, value in overrides.items():
        node = out
        parts = dotted.split(".")
        for part in parts[:-1]:
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"{dotted}: {part} is not a table")
            node = nxt
        node[parts[-1]] = value
    return out


def _deepcopy(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _deepcopy(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_deepcopy(v) for v in d]
    return d


def parse_value(text: str) -> Any:
    """A `key=value` value: TOML scalar or array syntax, else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_sets(items: list[str]) -> dict[str, Any]:
    """`["a.b=1", "c=x"]` -> `{"a.b": 1, "c": "x"}`; errors name the bad item."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected key=value, e.g. channel.loss=0.3")
        out[key.strip()] = parse_value(value.strip())
    return out


def output_dir(path: str | Path, *, flag: str = "--out", create: bool = True) -> Path:
    """The directory a command writes into: created (with its parents), or a ConfigError naming the flag, the
    path and why. With create=False (`--check`) only whether it could be: the path is a directory already, or a
    probe directory can be made (and is removed at once) in its nearest existing ancestor."""
    import tempfile

    p = Path(path)
    if create:
        try:
            p.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise ConfigError(f"{flag} {p}: exists and is not a directory") from None
        except OSError as exc:
            raise ConfigError(f"{flag} {p}: cannot create the directory ({exc.strerror or exc})") from None
        return p
    at = p
    while not at.exists() and at != at.parent:
        at = at.parent
    if not at.is_dir():
        raise ConfigError(f"{flag} {p}: {at} is not a directory")
    try:
        Path(tempfile.mkdtemp(prefix=".swarmsplit-check-", dir=at)).rmdir()
    except OSError as exc:
        raise ConfigError(f"{flag} {p}: cannot create a directory in {at} ({exc.strerror or exc})") from None
    return p
