"""A command's options written once: a frozen dataclass whose fields carry their type, default, bounds and help,
from which its command-line flags, its Python keywords and the checks of both come (docs/architecture.md, "One
definition of every option").

    @dataclass(frozen=True, kw_only=True)
    class SweepOptions:
        seeds: int = option(10, "seeds per combination", low=1, high=100_000, metavar="N")

    add_flags(parser, SweepOptions)                      # --seeds N, with "(default: 10)" in its help
    SweepOptions(**checked(SweepOptions, {"seeds": 3}))  # the API's keywords, checked as the flags are

Every value, typed on a command line or passed from Python, goes through `check_value`: the same refusal with
the same words either way (ConfigError naming the flag or the keyword, and what would be valid). Pure Python
and argparse only: the robot process takes its flags this way too.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

from swarmsplit.runtime.typed_toml import ConfigError

NO_FLAG = ""  # an option with no flag: the API's alone (e.g. `spawn_agents`, set by the command that runs)


class UnknownKeyword(ConfigError, TypeError):
    """A keyword the function does not take: a ConfigError as every bad input, and the TypeError Python raises for
    an unexpected keyword argument."""


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()  # the default of an option that must be given (a study's `out`)


@dataclasses.dataclass(frozen=True, slots=True)
class Opt:
    """What a field of an options class says of itself, beside its type and default."""

    help: str
    flag: str | None = None  # None: --field-name; NO_FLAG: no flag
    metavar: str | None = None
    low: float | None = None  # numbers: the least valid value
    high: float | None = None  # and the greatest
    off_flag: str | None = None  # a bool whose flag turns it off (`record` is --no-record, `progress` --quiet)
    parse: Callable[[str], Any] | None = None  # the flag's text into the value (default: by the field's type)
    repeat: bool = False  # the flag may be given several times; its values gather in a list
    convert: Callable[[Any, str], Any] | None = None  # a value as Python passes it into the field's (label given)
    show_default: bool = True  # "(default: X)" ends the help


def option(default: Any, help: str, **opt: Any) -> Any:
    """A field of an options class: its default and what `Opt` takes."""
    if isinstance(default, list):  # a list default is shared: each object gets a copy
        return dataclasses.field(default_factory=lambda: list(default), metadata={"opt": Opt(help, **opt)})
    return dataclasses.field(default=default, metadata={"opt": Opt(help, **opt)})


def like(cls: type, name: str, *, default: Any = dataclasses.MISSING, **changes: Any) -> Any:
    """A field of another options class that is the same option here (one definition), with a default or a
    part of its `Opt` of this command's own."""
    f = fields_of(cls)[name]
    o = dataclasses.replace(opt_of(f), **changes)
    return option(
        default_of(f) if default is dataclasses.MISSING else default,
        o.help,
        **{k: getattr(o, k) for k in Opt.__slots__ if k != "help"},
    )


def default_of(f: dataclasses.Field) -> Any:
    """A field's default (a list default's copy)."""
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return f.default


def opt_of(f: dataclasses.Field) -> Opt:
    return f.metadata.get("opt") or Opt(help="")


def flag_of(f: dataclasses.Field) -> str:
    """The flag a field is typed as (`--latency-ms` for latency_ms); "" when it has none."""
    o = opt_of(f)
    if o.flag == NO_FLAG:
        return ""
    if o.off_flag:
        return o.off_flag
    return o.flag or "--" + f.name.replace("_", "-")


def fields_of(cls: type) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls)}


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _choices(hint: Any) -> tuple[Any, ...] | None:
    """The values of a Literal (within an Optional), or None."""
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) is Literal:
        return typing.get_args(hint)
    if _is_union(hint) and len(args) == 1 and typing.get_origin(args[0]) is Literal:
        return typing.get_args(args[0])
    return None


def _is_union(hint: Any) -> bool:
    return typing.get_origin(hint) in (typing.Union, types.UnionType)


def _base(hint: Any) -> Any:
    """The type of a value, without the None an Optional allows."""
    if _is_union(hint):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return args[0] if len(args) == 1 else hint
    return hint


def _allows_none(hint: Any) -> bool:
    return _is_union(hint) and type(None) in typing.get_args(hint)


def _numbers(o: Opt) -> str:
    if o.low is not None and o.high is not None:
        return f"from {o.low:g} to {o.high:g}"
    if o.low is not None:
        return f">= {o.low:g}"
    if o.high is not None:
        return f"<= {o.high:g}"
    return ""


def check_value(cls: type, name: str, value: Any, *, label: str | None = None) -> Any:
    """`value` as field `name` of `cls` holds it (a str path made a Path, an int a float where a float is
    wanted); ConfigError naming `label` (default: the keyword) and what would be valid."""
    f = fields_of(cls)[name]
    o, hint = opt_of(f), _hints(cls)[name]
    label = label or name
    if o.convert is not None and value is not None:
        value = o.convert(value, label)
    if value is REQUIRED or (value is None and default_of(f) is REQUIRED):
        raise ConfigError(f"{label}: required")
    if value is None:
        if _allows_none(hint) or default_of(f) is None:
            return None
        raise ConfigError(f"{label}: a value is needed (default: {default_of(f)!r})")
    choices = _choices(hint)
    if choices is not None:
        if value not in choices or isinstance(value, bool) != isinstance(choices[0], bool):
            raise ConfigError(f"{label}: {value!r} is not one of {', '.join(map(str, choices))}")
        return value
    base = _base(hint)
    origin = typing.get_origin(base) or base
    if base is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{label}: expected True or False, got {value!r}")
        return value
    if base is int or base is float:
        kind = "an integer" if base is int else "a number"
        ok = isinstance(value, int) if base is int else isinstance(value, int | float)
        if isinstance(value, bool) or not ok or (base is float and not math.isfinite(value)):
            bounds = _numbers(o)
            raise ConfigError(f"{label}: expected {kind}{' ' + bounds if bounds else ''}, got {value!r}")
        if (o.low is not None and value < o.low) or (o.high is not None and value > o.high):
            raise ConfigError(f"{label}: expected {kind} {_numbers(o)}, got {value!r}")
        return float(value) if base is float else value
    if base is str:
        if not isinstance(value, str):
            raise ConfigError(f"{label}: expected a string, got {value!r}")
        return value
    if base is Path:
        if not isinstance(value, str | os.PathLike) or not str(value):
            raise ConfigError(f"{label}: expected a path, got {value!r}")
        return Path(value)
    if _is_union(base):  # e.g. str | Path: a name or a file
        if isinstance(value, str | os.PathLike) and str(value):
            return value
        raise ConfigError(f"{label}: expected a name or a path, got {value!r}")
    if origin in (list, tuple, Sequence):
        if isinstance(value, str | bytes) or not isinstance(value, list | tuple):
            raise ConfigError(f"{label}: expected a list, got {value!r}")
        return tuple(value) if origin is tuple else list(value)
    if origin in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{label}: expected a mapping, got {value!r}")
        return dict(value)
    return value


def checked(cls: type, keywords: Mapping[str, Any], *, where: str) -> dict[str, Any]:
    """The keywords a Python caller gave, each checked as its flag is (`check_value`); ConfigError for one that
    `cls` does not take, naming those it does."""
    known = fields_of(cls)
    unknown = sorted(set(keywords) - set(known))
    if unknown:
        raise UnknownKeyword(
            f"{where}: unknown keyword{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} (it takes "
            f"{', '.join(sorted(known))})"
        )
    return {k: check_value(cls, k, v) for k, v in keywords.items()}


def make(cls: type, keywords: Mapping[str, Any], *, where: str) -> Any:
    """An options object from a Python caller's keywords, checked (a required one missing is named)."""
    values = checked(cls, keywords, where=where)
    missing = [n for n, f in fields_of(cls).items() if default_of(f) is REQUIRED and n not in values]
    if missing:
        raise ConfigError(f"{where}: {missing[0]} is required")
    return cls(**values)


def _help(default: Any, o: Opt) -> str:
    if isinstance(default, tuple) and default and o.show_default:  # a list of numbers as the flag takes it
        return f"{o.help} (default: {','.join(map(str, default))})"
    if not o.show_default or o.off_flag or default in (None, False, REQUIRED) or isinstance(default, list | tuple):
        return o.help
    return f"{o.help} (default: {default})"


def _path(text: str) -> Path:
    if not text.strip():
        raise ValueError("empty")
    return Path(text)


def _parser_of(cls: type, name: str, flag: str) -> Callable[[str], Any]:
    """The flag's text into a value, or argparse's one-line error naming the flag."""
    f = fields_of(cls)[name]
    o, base = opt_of(f), _base(_hints(cls)[name])
    if o.parse is not None:
        parse = o.parse
    elif base is int:
        parse = int
    elif base is float:
        parse = float
    elif base is Path:
        parse = _path
    else:
        parse = str

    def typed(text: str) -> Any:
        try:
            return parse(text)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        except (TypeError, ValueError):
            kind = {int: "an integer", float: "a number", Path: "a path"}.get(base, "a value")
            raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None

    typed.__name__ = flag
    return typed


def add_flags(
    parser: Any,
    cls: type,
    *,
    only: Sequence[str] | None = None,
    skip: Sequence[str] = (),
    defaults: Mapping[str, Any] | None = None,
    helps: Mapping[str, str] | None = None,
    prefix: str = "",
) -> None:
    """The flags of `cls`'s fields (`only` those, in their order; else all but `skip`) on an argparse parser or
    group. `defaults` and `helps` replace a field's for this command (`swarmsplit world --listen` has a default
    that `run --listen` has not). `prefix` goes before each parsed value's name, for two classes on one parser
    that both have a field of that name (`bench --scale-robots` beside `bench --robots`)."""
    fields = fields_of(cls)
    names = list(only) if only is not None else [n for n in fields if n not in skip]
    hints = _hints(cls)
    for name in names:
        f = fields[name]
        o, flag = opt_of(f), flag_of(f)
        if not flag:
            continue
        default = defaults[name] if defaults and name in defaults else default_of(f)
        o = dataclasses.replace(o, help=helps[name]) if helps and name in helps else o
        text = _help(default, o)
        choices = _choices(hints[name])
        if _base(hints[name]) is bool and choices is None:
            if o.off_flag:  # the flag turns off what is on unless it is given
                parser.add_argument(flag, dest=prefix + name, action="store_false", help=text)
                parser.set_defaults(**{prefix + name: True if default is False else default})
            else:
                parser.add_argument(flag, dest=prefix + name, action="store_true", default=default, help=text)
            continue
        kw: dict[str, Any] = {"dest": prefix + name, "help": text, "metavar": o.metavar}
        if choices is not None:
            kw["choices"] = choices
            kw.pop("metavar")
        else:
            kw["type"] = _parser_of(cls, name, flag)
        if o.repeat:
            parser.add_argument(flag, action="append", default=[], **kw)
        elif default is REQUIRED:
            parser.add_argument(flag, required=True, **kw)
        else:
            parser.add_argument(flag, default=default, **kw)


def from_args(
    cls: type,
    args: argparse.Namespace,
    *,
    only: Sequence[str] | None = None,
    given: Any = None,
    always: Sequence[str] = (),
    prefix: str = "",
) -> dict[str, Any]:
    """The keywords of `cls`'s fields that the parsed flags give (`only` those), each checked as the API checks
    it, with the flag's name in an error. With `given` (the parser), only those typed on the command line (their
    value is not the parser's default) and those in `always`: what an experiment file's values yield to. With
    `prefix` (as given to `add_flags`), a field's value is the prefixed one where there is one."""
    out = {}
    for name, f in fields_of(cls).items():
        dest = prefix + name if prefix and hasattr(args, prefix + name) else name
        if (only is not None and name not in only) or not hasattr(args, dest):
            continue
        value = getattr(args, dest)
        if given is not None and name not in always and value == given.get_default(dest):
            continue
        out[name] = check_value(cls, name, value, label=flag_of(f) or name)
    return out


def signature_of(cls: type, **extra: Any) -> Any:
    """A keyword-only signature of `cls`'s fields with their defaults (and `extra` keywords of the function's own),
    for a function that takes them as **keywords (`help(swarmsplit.run)` then lists them)."""
    import inspect

    hints = _hints(cls)
    params = [
        inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY, default=default_of(f), annotation=hints[n])
        for n, f in fields_of(cls).items()
    ]
    params += [inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY, default=v) for n, v in extra.items()]
    return inspect.Signature(params)


def defaults_of(cls: type) -> dict[str, Any]:
    """Each field's default, by name."""
    return {n: default_of(f) for n, f in fields_of(cls).items()}
