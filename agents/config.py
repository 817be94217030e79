"""Controller configuration: the paper's parameters and the readings of its ambiguities, as validated data.

Presets are TOML files in `agents/presets/` (`paper`, `calibrated`, `announced`, `robust`); a preset may also be given
as a path to a TOML file of the same shape, and may start from a named preset (`base = "calibrated"`) and
give only what it changes. docs/method.md says which field selects which reading of which equation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from swarmsplit.runtime.typed_toml import ConfigError, bounded, build, named_or_file, to_dict

PRESETS = ("paper", "calibrated", "hand_tuned", "announced", "robust", "flocking_control")
# presets since folded into another, named so that an older command says where its preset went (docs/changelog.md)
FOLDED = {
    "robust_epuck": "folded into robust (one preset for both robots); its values are the preset file "
    "studies/search/robust_epuck/best.toml of the repository, its runs bit for bit"
}
# presets searched for a controller other than the paper's (agents/interface.py: BUILTIN), said when run with another
CONTROL_PRESETS = {"flocking_control": "flocking"}
CONTROLLER_PREFIX = "controller."  # a --set key with it names a preset field, without it a scenario field
PRESET_HELP = (
    "controller preset: " + ", ".join(PRESETS) + " (docs/method.md, 'Readings of the paper's ambiguities', says what "
    "each is), or a preset TOML file"
)
DEFAULT_PRESET = "calibrated"  # the preset every command and the API run unless told: the paper's method as searched
# preset fields added after runs were first recorded, each with the value under which every earlier run ran (the
# fingerprints held when it was added): a recorded configuration without one is read with that value
ADDED_FIELDS = {
    "perception.range_quantile": 0.5,
    "perception.flock_memory_ticks": 1000,
    "weights.follower_alignment": 1.0,
    "pairing.hold_after_s": 0.0,
    "weights.alignment_m": 100.0,
    "weights.alignment_at_least": 0,
}


def with_added_fields(recorded: dict[str, Any]) -> dict[str, Any]:
    """A recorded controller configuration (a summary's) with every field in ADDED_FIELDS it predates filled in, so
    that a run made before a field existed compares equal to the same preset now."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in recorded.items()}
    for dotted, value in ADDED_FIELDS.items():
        section, field = dotted.split(".", 1)
        if isinstance(out.get(section), dict):
            out[section].setdefault(field, value)
    return out


# Options that existed once and were removed because no preset used them and no study in docs/ needs them;
# docs/changelog.md ("Options removed") says what each did and where its results are recorded. A preset that
# still sets one gets this error instead of "unknown field".
_GONE = "removed: no preset used it (docs/changelog.md, 'Options removed')"
REMOVED = {
    "perception.dt": "the control period is the scenario's run.dt, sent to the robots in every Rx",
    "motion.turn_deadband_deg": _GONE,
}
_REMOVED_PAIRING = (
    "require_more_excited",
    "relay_decay",
    "hold_s",
    "threshold_on",
    "keep_lost_leader",
    "sticky_grace_s",
    "sticky_yields",
    "sticky_yield_factor",
    "sticky_yield_c",
    "sticky_yield_once",
    "repair_on_onset",
    "repair_delay_s",
    "repair_spread_s",
    "sticky_min_c",
    "radius_m",
    "exclusive",
    "close_in",
    "announce_relay",
)
for _name in _REMOVED_PAIRING:
    REMOVED[f"pairing.{_name}"] = _GONE
for _name in ("range_filter", "alignment_radius_m", "heading_lag_compensation", "alignment_weight"):
    REMOVED[f"perception.{_name}"] = _GONE
REMOVED["weights.alignment_nearest"] = "replaced by weights.alignment_at_least (docs/changelog.md)"


@dataclass(frozen=True, slots=True, kw_only=True)
class Weights:
    """Weights of the four terms of the control vector (eq. 9)."""

    alpha: float = bounded(min=0.0, doc="heading alignment h_i")
    beta: float = bounded(min=0.0, doc="position term p_i")
    gamma: float = bounded(min=0.0, doc="pairing term d_i")
    eta: float = bounded(min=0.0, doc="stimulus term s_i")
    follower_alignment: float = bounded(
        min=0.0,
        max=1.0,
        doc="beyond the paper: a robot that follows a leader weighs eq. 10's alignment by alpha times this, so that "
        "it heads with its leader more than with the flock it is leaving (1: alpha whatever; docs/method.md, "
        "'A follower's alignment')",
    )
    alignment_m: float = bounded(
        min=0.01,
        max=100.0,
        doc="beyond the paper: eq. 10 sums only the neighbours whose range I estimate at most this, so that a robot "
        "between two parting subgroups aligns with the nearer (100, or R and more: every neighbour; docs/method.md, "
        "'A nearer alignment')",
    )
    alignment_at_least: int = bounded(
        min=0,
        max=1000,
        doc="beyond the paper: with fewer than this many neighbours within alignment_m, eq. 10 sums this many, the "
        "nearest by my range estimate, whatever their range (0: off; docs/method.md, 'A nearer alignment')",
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class Force:
    """Distance force f(d) of eq. 12 (docs/method.md, "The force law")."""

    law: Literal["paper", "glj"] = bounded(
        doc="paper: -k(2s^4/x^5 - s^4/x^3) as printed; glj: -k(2s^4/x^5 - s^2/x^3) (Ferrante 2012)"
    )
    units: Literal["m", "cm"] = bounded(doc="units in which x = d - 2r and sigma enter the law")
    sigma_m: float = bounded(min=1e-5, max=1.0)
    k_f: float = bounded(min=0.0)
    min_gap_m: float = bounded(min=1e-6, max=0.1, doc="x is clamped to this: f is finite at contact")
    direction: Literal["bearing", "heading"] = bounded(
        doc="eq. 11: f(d_ij) along the bearing of j, or along theta_j, j's relative heading, as printed",
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class Pairing:
    """Self-organized pairing: who a robot follows (eq. 7-8) and how it follows (eq. 13)."""

    c_star: float = bounded(min=0.0, doc="threshold c* of eq. 8, rad/s (not given in the paper)")
    term: Literal["difference", "follow"] = bounded(
        doc="difference: d = a_l - a_ic (eq. 13 as printed); follow: d = a_l"
    )
    intensity_source: Literal["broadcast", "relative"] = bounded(
        doc="broadcast: c_j is j's own turn rate from its odometry, as j broadcasts it; relative: c_j is the rate "
        "of change of j's relative heading phi_ij as I measure it (eq. 7 on eq. 3's relative heading)",
    )
    relative_window_ticks: int = bounded(min=1, max=100, doc="relative: differentiate phi_ij over this many ticks")
    score: Literal["intensity", "intensity_over_range"] = bounded(
        doc="rank the candidates by c_j (eq. 8) or by c_j / d_ij (the nearer of two as excited wins)"
    )
    avoid_mutual: bool = bounded(doc="never pair with a neighbour that is paired with me")
    sticky_s: float = bounded(min=0.0, doc="keep the leader up to this long while in range (0: re-pick each tick)")
    hold_after_s: float = bounded(
        min=0.0,
        max=120.0,
        doc="beyond the paper: keep the leader this long after it last had c_j >= c* (it stopped announcing, or "
        "turns less), while I still perceive it with a heading, so that a subgroup keeps its course past t_off "
        "(0: off; docs/method.md, 'A hold past the stimulus')",
    )
    stimulated_leads: bool = bounded(
        doc="a robot that senses the stimulus follows no one while it does (it leads, eq. 14 alone)"
    )
    announce_stimulus: bool = bounded(
        doc="beyond the paper: a robot that senses the stimulus broadcasts the intensity c = 1000 rad/s (no turn "
        "reaches it), and a neighbour that hears such a c takes it as that robot's c_j, whatever it measures",
    )
    announce_recruit: float = bounded(
        min=1.0,
        max=10.0,
        doc="announce_stimulus: while no neighbour follows me, my announced c grows by this factor a tick (up to "
        "1e5 times) and falls back to 1000 as soon as one does; a sticky hold yields to an announcement so raised "
        "unless that leaves its own announcing leader with no follower (1: off)",
    )

    def __post_init__(self) -> None:
        if self.announce_recruit > 1.0 and not self.announce_stimulus:
            raise ConfigError("pairing.announce_recruit raises the announcement, so it needs pairing.announce_stimulus")


@dataclass(frozen=True, slots=True, kw_only=True)
class Motion:
    """Speed and turn-rate laws (eq. 15-16)."""

    v_max: float = bounded(min=0.0, max=0.2, doc="m/s")
    w_max: float = bounded(min=0.0, max=20.0, doc="rad/s")
    k_w: float = bounded(min=0.0)
    control_filter: float = bounded(
        min=0.01, max=1.0, doc="weight of the new a_i in a moving average of the control vector (1: none)"
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class Perception:
    """How the robot turns what its board received into what it knows of its neighbours."""

    neighborhood_m: float = bounded(
        min=0.01,
        max=100.0,
        doc="R: my neighbours are the robots whose range I estimate at most this (N_i = {j : d_ij <= R}, Table 1's "
        "0.4 m), whatever the board's reach (docs/method.md, 'Three ranges')",
    )
    neighbor_memory_ticks: int = bounded(min=0, max=1000, doc="keep a neighbour this many ticks after its last packet")
    flock_memory_ticks: int = bounded(
        min=0,
        max=1000,
        doc="eq. 10-12 (alignment and position) read a neighbour only this many ticks after its last packet; the "
        "pairing (eq. 8, 13) reads it as long as the table keeps it (neighbor_memory_ticks, if that is less: 1000 "
        "reads every neighbour kept; docs/method.md, 'Perception on the real board')",
    )
    track_headings: bool = bounded(
        doc="carry each neighbour's relative heading and bearing between the packets that give them, turned by my "
        "odometry and by its turn read from its control vector (docs/method.md, 'Perception on the real board')",
    )
    range_window_ticks: int = bounded(
        min=1, max=100, doc="range: the log-domain median of the last this many of the sender's ticks (1: the last)"
    )
    range_quantile: float = bounded(
        min=0.05,
        max=0.95,
        doc="with range_window_ticks > 1: the range is this quantile of the window's log ranges, not its median "
        "(0.5); above 0.5 a neighbour whose readings spread widely reads farther, one whose readings agree as it "
        "is (docs/method.md, 'Perception on the real board')",
    )
    extrapolate_turn: bool = bounded(
        doc="with track_headings: carry a neighbour's relative heading forward by its own turn too (read from its "
        "control vector, over the age of its measurement and between packets); false: by my odometry alone "
        "(docs/method.md, 'Perception on the real board')",
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class ControllerConfig:
    """A complete controller configuration (one preset)."""

    name: str = bounded(doc="what the preset is called in summaries and tables (a file's: its own, or its stem)")
    description: str = bounded(doc="one line on what it is for")
    weights: Weights
    force: Force
    pairing: Pairing
    motion: Motion
    perception: Perception

    def to_dict(self) -> dict:
        return to_dict(self)


def load_preset(
    name_or_path: str, overrides: dict[str, Any] | None = None, *, config_type: type[Any] | None = None
) -> Any:
    """A preset by name (`paper`, `calibrated`, `announced`, `robust`) or a path to a preset TOML file, with dotted
    overrides (`pairing.c_star`), validated into `config_type` (default: `ControllerConfig`; another
    controller's `Config`, agents/interface.py)."""
    config_type = config_type or ControllerConfig
    where, data = preset_tables(name_or_path, paper_under=config_type is ControllerConfig)
    if config_type is ControllerConfig:
        for key in [*_dotted(data), *(overrides or {})]:
            if key in REMOVED:
                raise ConfigError(f"{where}: {key}: {REMOVED[key]}")
    return build(config_type, data, where=where, overrides=overrides)


def _dotted(data: dict[str, Any]) -> list[str]:
    return [f"{k}.{f}" for k, table in data.items() if isinstance(table, dict) for f in table]


def preset_tables(name_or_path: str, *, paper_under: bool = True) -> tuple[str, dict[str, Any]]:
    """Where a preset comes from and its tables, those of its `base` preset under its own; without a base, the
    paper's (which sets every field) unless `paper_under` is off (another controller's own preset shape)."""
    if name_or_path in FOLDED:
        raise ConfigError(f"preset {name_or_path!r}: {FOLDED[name_or_path]}")
    return named_or_file(
        name_or_path,
        kind="preset",
        package="swarmsplit.agents",
        folder="presets",
        names=PRESETS,
        complete="paper" if paper_under else None,
    )


def preset_sets(values: Mapping[str, Any]) -> dict[str, Any]:
    """Preset fields set by a robot's own --set: the controller. prefix that `swarmsplit run --set` needs is
    optional here, where every key is a preset field."""
    out = {k.removeprefix(CONTROLLER_PREFIX): v for k, v in values.items()}
    sections = {f.name for f in dataclasses.fields(ControllerConfig)}
    for key in out:
        if key.split(".", 1)[0] not in sections:
            raise ConfigError(
                f"--set {key}: not a field of the robot's preset (its sections: {', '.join(sorted(sections))}); "
                "a scenario's field, such as channel.loss, is the world's: swarmsplit world --set"
            )
    return out


def split_sets(values: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Dotted keys of a run (`--set`, a sweep's grid, a study's space) parted into the scenario's fields and the
    preset's (those with the `controller.` prefix, which goes)."""
    scenario = {k: v for k, v in values.items() if not k.startswith(CONTROLLER_PREFIX)}
    controller = {k.removeprefix(CONTROLLER_PREFIX): v for k, v in values.items() if k.startswith(CONTROLLER_PREFIX)}
    return scenario, controller
