"""Controller configuration: every parameter of the paper and every reading of DESIGN section 2.

Presets are TOML files in `agents/presets/` (`paper`, `calibrated`); a preset may also be given
as a path to a TOML file of the same shape.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from bus_schema.toml_schema import ConfigError, apply_overrides, bounded, build, read_toml, to_dict

PRESETS = ("paper", "calibrated", "announced")


@dataclass(frozen=True, slots=True)
class Weights:
    """Weights of the four terms of the control vector (eq. 9)."""

    alpha: float = bounded(2.0, min=0.0, doc="heading alignment h_i")
    beta: float = bounded(5.0, min=0.0, doc="position term p_i")
    gamma: float = bounded(10.0, min=0.0, doc="pairing term d_i")
    eta: float = bounded(50.0, min=0.0, doc="stimulus term s_i")


@dataclass(frozen=True, slots=True)
class Force:
    """Distance force f(d) of eq. 12 (DESIGN 2.1)."""

    law: Literal["paper", "glj"] = bounded(
        "paper", doc="paper: -k(2s^4/x^5 - s^4/x^3) as printed; glj: -k(2s^4/x^5 - s^2/x^3) (Ferrante 2012)"
    )
    units: Literal["m", "cm"] = bounded("m", doc="units in which x = d - 2r and sigma enter the law")
    sigma_m: float = bounded(0.01, min=1e-5, max=1.0)
    k_f: float = bounded(4.0, min=0.0)
    min_gap_m: float = bounded(0.001, min=1e-6, max=0.1, doc="x is clamped to this: f is finite at contact")


@dataclass(frozen=True, slots=True)
class Pairing:
    """Self-organized pairing (eq. 8, 13) and DESIGN 2.2-2.3."""

    c_star: float = bounded(1.0, min=0.0, doc="threshold c* of eq. 8, rad/s (not given in the paper)")
    term: Literal["difference", "follow", "pursue"] = bounded(
        "difference",
        doc="difference: d = a_l - a_ic (eq. 13 literal); follow: d = a_l; pursue: d = a_l + unit vector towards l",
    )
    require_more_excited: bool = bounded(False, doc="pair only with a neighbour with c_l > c_i")
    avoid_mutual: bool = bounded(False, doc="never pair with a neighbour that is paired with me")
    sticky_s: float = bounded(0.0, min=0.0, doc="keep the leader up to this long while in range (0: re-pick each tick)")
    relay_decay: float = bounded(
        0.0, min=0.0, max=0.999, doc="broadcast max(own c, decay x leader's c): intensity relayed down the chain"
    )
    hold_s: float = bounded(0.0, min=0.0, max=1000.0, doc="time constant of a decaying peak-hold of own c (0: none)")
    intensity_source: Literal["broadcast", "relative"] = bounded(
        "broadcast",
        doc="broadcast: c_j is j's own turn rate from its odometry (DESIGN 2.4); relative: c_j is the rate of "
        "change of j's relative heading phi_ij as I measure it (eq. 7 with eq. 3's relative heading)",
    )
    relative_window_ticks: int = bounded(4, min=1, max=100, doc="relative: differentiate phi_ij over this many ticks")
    threshold_on: Literal["score", "intensity"] = bounded(
        "score", doc="apply c* to the pairing score (c_j or c_j / d_ij) or to the intensity c_j itself (eq. 8)"
    )
    keep_lost_leader: bool = bounded(
        False, doc="a leader lost from sight within the sticky hold is still followed, on its last seen direction"
    )
    sticky_grace_s: float = bounded(
        0.0, min=0.0, max=1000.0, doc="a new leader is re-picked freely for this long before the sticky hold starts"
    )
    sticky_yields: bool = bounded(
        False, doc="a sticky pairing still yields to a neighbour more excited than the leader was when paired"
    )
    sticky_yield_factor: float = bounded(
        1.0, min=1.0, max=1000.0, doc="sticky_yields: yield only to a score this many times the leader's at pairing"
    )
    sticky_yield_c: float = bounded(
        0.0,
        min=0.0,
        max=1000.0,
        doc="a sticky pairing yields to the best candidate if its c_j is at least this (0: never)",
    )
    sticky_yield_once: bool = bounded(
        False, doc="sticky_yield_c: a leader taken from a sticky hold is itself held without yielding"
    )
    repair_on_onset: bool = bounded(
        False,
        doc="a robot that starts sensing the stimulus calls a re-pairing, flooded through the flock (payload "
        "epoch): every robot that hears it drops its sticky hold once and picks a leader afresh",
    )
    repair_delay_s: float = bounded(
        0.0, min=0.0, max=100.0, doc="repair_on_onset: how long after hearing the call a robot re-picks"
    )
    repair_spread_s: float = bounded(
        0.0,
        min=0.0,
        max=100.0,
        doc="repair_on_onset: robots re-pick spread over this long after the delay, each at its own fixed offset "
        "(a fraction of the spread given by its id: frac(id x 0.618))",
    )
    sticky_min_c: float = bounded(
        0.0, min=0.0, max=1000.0, doc="hold a leader (sticky_s) only if its intensity c_l was at least this when paired"
    )
    radius_m: float = bounded(
        0.0, min=0.0, max=10.0, doc="pair only with neighbours measured within this range (0: any)"
    )
    score: Literal["intensity", "intensity_over_range", "nearest"] = bounded(
        "intensity",
        doc="intensity: argmax c_j (eq. 8); intensity_over_range: argmax c_j / d_ij (nearer wins ties); "
        "nearest: the nearest neighbour with c_j >= c* (with threshold_on = intensity)",
    )
    exclusive: bool = bounded(
        False, doc="pairs, not stars: never follow a neighbour that another neighbour follows (lower id keeps it)"
    )
    stimulated_leads: bool = bounded(
        False, doc="a robot that senses the stimulus follows no one while it does (it leads, eq. 14 alone)"
    )
    announce_stimulus: bool = bounded(
        False,
        doc="beyond the paper: a robot that senses the stimulus broadcasts the intensity c = 1000 rad/s (no turn "
        "reaches it), and a neighbour that hears such a c takes it as that robot's c_j, whatever it measures "
        "(with relay_decay its followers relay the announcement down the pairing chain)",
    )
    announce_recruit: float = bounded(
        1.0,
        min=1.0,
        max=10.0,
        doc="announce_stimulus: while no neighbour follows me, my announced c grows by this factor a tick (up to "
        "1e5 times) and falls back to 1000 as soon as one does; a sticky hold yields to an announcement so raised "
        "unless that leaves its own announcing leader with no follower (1: off)",
    )

    def __post_init__(self) -> None:
        if self.score == "nearest" and self.threshold_on != "intensity":
            raise ConfigError(
                "pairing.score: 'nearest' ranks by range alone, so it needs pairing.threshold_on = 'intensity'"
            )
        if self.announce_recruit > 1.0 and not self.announce_stimulus:
            raise ConfigError("pairing.announce_recruit raises the announcement, so it needs pairing.announce_stimulus")


@dataclass(frozen=True, slots=True)
class Motion:
    """Speed and turn-rate laws (eq. 15-16)."""

    v_max: float = bounded(0.01, min=0.0, max=0.2, doc="m/s")
    w_max: float = bounded(6.28, min=0.0, max=20.0, doc="rad/s")
    k_w: float = bounded(5.0, min=0.0)
    control_filter: float = bounded(
        1.0, min=0.01, max=1.0, doc="weight of the new a_i in a moving average of the control vector (1: none)"
    )
    turn_deadband_deg: float = bounded(
        0.0, min=0.0, max=90.0, doc="no turn while a_i is within this angle of the heading (rides out sensor noise)"
    )


@dataclass(frozen=True, slots=True)
class Perception:
    """How the robot turns what its board received into neighbour estimates."""

    dt: float = bounded(0.064, min=1e-3, max=1.0, doc="control period, s")
    neighbor_memory_ticks: int = bounded(
        0, min=0, max=1000, doc="keep a neighbour this many ticks after its last packet"
    )
    range_filter: float = bounded(
        1.0, min=0.01, max=1.0, doc="weight of a new range in each neighbour's moving average (1: no filter)"
    )
    alignment_radius_m: float = bounded(
        0.0, min=0.0, max=10.0, doc="align only with neighbours measured within this range (0: every neighbour)"
    )
    heading_lag_compensation: bool = bounded(
        False, doc="correct the neighbour's one-tick-old bearing of me by its commanded turn (eq. 3)"
    )
    alignment_weight: Literal["equal", "inverse_range"] = bounded(
        "equal", doc="equal: eq. 10 as printed; inverse_range: each neighbour's heading weighted by 1 / its range"
    )


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """A complete controller configuration (one preset)."""

    name: str = "custom"
    description: str = ""
    weights: Weights = field(default_factory=Weights)
    force: Force = field(default_factory=Force)
    pairing: Pairing = field(default_factory=Pairing)
    motion: Motion = field(default_factory=Motion)
    perception: Perception = field(default_factory=Perception)

    def to_dict(self) -> dict:
        return to_dict(self)


def load_preset(name_or_path: str, overrides: dict[str, Any] | None = None) -> ControllerConfig:
    """A preset by name (`paper`, `calibrated`, `announced`) or a path to a preset TOML file, with dotted
    overrides. A preset may start from another one (`base = "calibrated"`) and give only what it changes."""
    where, data = _preset_tables(name_or_path)
    return build(ControllerConfig, data, where=where, overrides=overrides)


def _preset_tables(name_or_path: str, seen: tuple[str, ...] = ()) -> tuple[str, dict[str, Any]]:
    """Where a preset comes from and its tables, those of its `base` preset (if any) under its own."""
    if name_or_path in PRESETS:
        where = f"preset {name_or_path}"
        data = tomllib.loads(resources.files("agents").joinpath(f"presets/{name_or_path}.toml").read_text())
    else:
        p = Path(name_or_path)
        if not (p.suffix == ".toml" or p.exists()):
            raise ConfigError(f"preset {name_or_path!r}: not one of {list(PRESETS)} and not a TOML file")
        where, data = str(p), read_toml(p)
    if "base" not in data:
        return where, data
    base = data.pop("base")
    if not isinstance(base, str) or base not in PRESETS or base in (*seen, name_or_path):
        raise ConfigError(f"{where}: base: expected a preset name, one of {list(PRESETS)} and not itself, got {base!r}")
    _, under = _preset_tables(base, (*seen, name_or_path))
    own = {f"{k}.{f}": v for k, table in data.items() if isinstance(table, dict) for f, v in table.items()}
    own |= {k: v for k, v in data.items() if not isinstance(v, dict)}
    return where, apply_overrides(under, own)
