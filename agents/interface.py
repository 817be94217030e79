"""The interface every swarm controller meets, and how a controller is chosen (`--controller module:Class`).

A controller is a class with

    Config                      a frozen dataclass: the preset's tables are validated into it (agents.config)
    __init__(robot_id, config)  one robot's controller, built from the preset's data
    reset()                     forget everything learnt (ARGoS's Reset)
    step(rx: Rx) -> Tx          one control period: what the board received in, wheel command and broadcast out

It sees only its `Rx` and answers with its `Tx` (bus_schema); it never imports zenoh, numpy or anything of the
world. The robot process and the in-process transport run any such class: the world, the board, the channel,
sweeps and the recording serve it as they serve the paper's controller.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, Protocol

from agents.config import load_preset
from bus_schema.messages import Rx, Tx
from support.typed_toml import ConfigError

DEFAULT_CONTROLLER = "agents.controller:PairingController"
BUILTIN = {"pairing": DEFAULT_CONTROLLER, "flocking": "agents.flocking:FlockingController"}


class SwarmController(Protocol):
    def reset(self) -> None: ...

    def step(self, rx: Rx) -> Tx: ...


@dataclass(frozen=True, slots=True)
class ControllerFactory:
    """A controller class and its validated preset: `factory(i)` is robot i's controller."""

    cls: Any
    config: Any

    def __call__(self, robot_id: int) -> SwarmController:
        return self.cls(robot_id, self.config)


def controller_class(spec: str) -> Any:
    """The class named by `module:Class` (or a built-in short name: pairing, flocking); ConfigError if it is
    not a controller."""
    target = BUILTIN.get(spec, spec)
    module_name, sep, class_name = target.partition(":")
    if not sep or not module_name or not class_name:
        raise ConfigError(f"--controller {spec!r}: expected module:Class or one of {sorted(BUILTIN)}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"--controller {spec!r}: cannot import {module_name} ({exc})") from None
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ConfigError(f"--controller {spec!r}: {module_name} has no {class_name}")
    missing = [a for a in ("Config", "reset", "step") if not hasattr(cls, a)]
    if missing:
        raise ConfigError(f"--controller {spec!r}: {class_name} lacks {', '.join(missing)} (see agents/interface.py)")
    return cls


def controller_factory(spec: str, preset: str, overrides: dict[str, Any] | None = None) -> ControllerFactory:
    """Validate the preset for the chosen controller once; the factory then builds any robot's controller."""
    cls = controller_class(spec)
    return ControllerFactory(cls, load_preset(preset, overrides, config_type=cls.Config))
