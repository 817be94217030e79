"""The interface every swarm controller meets, and how a controller is chosen (`--controller module:Class`).

A controller is a class that meets `SwarmController`, below, which `controller_class` checks member by member
before anything runs. It sees only its `Rx` and answers with its `Tx` (bus_schema); it never imports zenoh,
numpy or anything of the world. The robot process and the in-process transport run any such class: the world,
the board, the channel, sweeps and the recording serve it as they serve the paper's controller.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

from swarmsplit.agents.config import load_preset
from swarmsplit.bus_schema.messages import Rx, Tx, View
from swarmsplit.runtime.typed_toml import ConfigError

DEFAULT_CONTROLLER = "swarmsplit.agents.controller:PairingController"
BUILTIN = {"pairing": DEFAULT_CONTROLLER, "flocking": "swarmsplit.agents.flocking:FlockingController"}
# how the built-in controllers were named before the folders were installed under swarmsplit (docs/changelog.md):
# the summaries, sweeps and studies made then name them so
LEGACY = {
    "agents.controller:PairingController": DEFAULT_CONTROLLER,
    "agents.flocking:FlockingController": BUILTIN["flocking"],
}


CONTROLLER_HELP = (
    "the robots' controller: pairing (the paper's, default), flocking (the same without pairing: a baseline), or "
    "any module:Class that meets agents/interface.py"
)


def controller_name(spec: str) -> str:
    """How a controller is said to a reader: a built-in one by its short name (pairing, flocking)."""
    full = controller_spec(spec)
    return next((short for short, target in BUILTIN.items() if target == full), full)


def controller_spec(spec: str) -> str:
    """The `module:Class` a controller name stands for: a short name's (pairing, flocking) or an older name's of a
    built-in one; any other spec as it is."""
    return LEGACY.get(spec) or BUILTIN.get(spec, spec)


class SwarmController(Protocol):
    """What the robot process and the in-process transport call on a controller, and nothing else."""

    Config: ClassVar[type]  # a frozen dataclass: the preset's tables are validated into it (agents/config.py)

    def __init__(self, robot_id: int, config: Any) -> None:
        """One robot's controller, built from the validated preset."""

    def reset(self) -> None:
        """Forget everything learnt (ARGoS's Reset)."""

    def step(self, rx: Rx) -> Tx:
        """One control period: what the board received in, the wheel command and the broadcast out."""

    def view(self, tick: int) -> View | None:
        """What it perceived and decided at its last step, for the recording; None if it has nothing to show."""


# the members a controller class must have: the Protocol's own, read from it so that they cannot disagree
MEMBERS = tuple(
    n for n in [*SwarmController.__annotations__, *vars(SwarmController)] if n == "__init__" or not n.startswith("_")
)


def check_controller(cls: Any, spec: str) -> None:
    """ConfigError naming what `cls` lacks of SwarmController: a member, a dataclass Config, a constructor
    that takes (robot_id, config)."""
    missing = [m for m in MEMBERS if m != "__init__" and not hasattr(cls, m)]
    if missing:
        raise ConfigError(
            f"--controller {spec!r}: {cls.__name__} lacks {', '.join(missing)} (agents/interface.py: SwarmController)"
        )
    if not dataclasses.is_dataclass(cls.Config):
        raise ConfigError(f"--controller {spec!r}: {cls.__name__}.Config is not a dataclass")
    not_methods = [m for m in MEMBERS if m not in ("Config", "__init__") and not callable(getattr(cls, m))]
    if not_methods:
        raise ConfigError(f"--controller {spec!r}: {cls.__name__}.{not_methods[0]} is not a method")
    try:
        inspect.signature(cls).bind(0, None)
    except TypeError:
        raise ConfigError(f"--controller {spec!r}: {cls.__name__}(robot_id, config) is not how it is built") from None
    except ValueError:  # a compiled class whose signature Python cannot read: built and seen at its first run
        pass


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
    target = controller_spec(spec)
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
    check_controller(cls, spec)
    return cls


def neighbourhood_m(config: Any) -> float | None:
    """R of a controller's preset, its `perception.neighborhood_m` (docs/method.md, "Three ranges"): the radius
    of the split criterion's groups; None for a controller whose preset has none (the board's reach then)."""
    r = getattr(getattr(config, "perception", None), "neighborhood_m", None)
    return float(r) if isinstance(r, int | float) else None


def controller_factory(spec: str, preset: str, overrides: dict[str, Any] | None = None) -> ControllerFactory:
    """Validate the preset for the chosen controller once; the factory then builds any robot's controller."""
    cls = controller_class(spec)
    return ControllerFactory(cls, load_preset(preset, overrides, config_type=cls.Config))
