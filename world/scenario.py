"""Scenario: everything the world needs to stage a run, as validated TOML data.

The default is `world/scenarios/paper.toml`, the paper's experiment; command-line flags and
`key=value` overrides (dotted, e.g. `channel.loss=0.3`) change single fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from swarmsplit.bus_schema.messages import MAX_DT, MAX_PLATFORM_M, MIN_DT
from swarmsplit.bus_schema.platform import Platform
from swarmsplit.runtime.typed_toml import ConfigError, bounded, build, named_or_file, to_dict
from swarmsplit.world.payload import PayloadBudget
from swarmsplit.world.real_board import load_range_table


@dataclass(frozen=True, slots=True, kw_only=True)
class RunSection:
    robots: int = bounded(min=1, max=100_000)
    seed: int = bounded(min=0, max=0xFFFFFFFF)
    duration_s: float = bounded(min=0.0, max=1e6)
    dt: float = bounded(min=MIN_DT, max=MAX_DT, doc="the control period, s: the one owner of it")


@dataclass(frozen=True, slots=True, kw_only=True)
class PlatformSection:
    """The robot (docs/method.md, "The robot"): its body, its wheels and its board. Its body and wheels are sent
    to the robots in every Rx (eq. 12 and eq. 17-18 need them); the world alone uses the rest."""

    body_radius_m: float = bounded(min=0.005, max=MAX_PLATFORM_M, doc="r: bodies touch at 2r (eq. 12)")
    wheel_base_m: float = bounded(min=0.005, max=MAX_PLATFORM_M, doc="l, between the wheels (eq. 17-18)")
    wheel_radius_m: float = bounded(min=0.001, max=MAX_PLATFORM_M, doc="r_w (eq. 17-18)")
    max_wheel_rpm: float = bounded(min=1.0, max=1e4, doc="each wheel's speed limit, rpm")
    board_range_m: float = bounded(
        min=0.01, max=100.0, doc="R: the range-and-bearing board's range, and the distance that makes a group"
    )

    @property
    def for_robots(self) -> Platform:
        """What a robot is sent of its platform with every Rx."""
        return Platform(self.body_radius_m, self.wheel_base_m, self.wheel_radius_m)

    @property
    def rpm_per_mps(self) -> float:
        """Wheel rpm per m/s of rim speed: the factor 60 / (2 pi r_w) of eq. 17-18."""
        return self.for_robots.rpm_per_mps


@dataclass(frozen=True, slots=True, kw_only=True)
class InitSection:
    square_m: float | None = bounded(
        None,
        min=0.01,
        max=1000.0,
        doc="robots start uniform in a square this wide (unset: the paper's density, 0.5 m for 10 robots, growing "
        "as the square root of the number of robots)",
    )
    min_separation_m: float = bounded(min=0.0, max=1.0, doc="centre distance kept at start (> 2r)")


@dataclass(frozen=True, slots=True, kw_only=True)
class StimulusSection:
    t_on: float = bounded(min=0.0)
    t_off: float = bounded(min=0.0)
    vectors: list[tuple[float, float]] = bounded(doc="a^e per direction, world frame")
    robots: str | list[int] = bounded(
        doc="'edge' (the robot furthest along each direction at t_on) or one robot id per vector"
    )
    frame: Literal["world", "flock"] = bounded(
        doc="world: vectors as given; flock: turned by the flock's mean heading at t_on (x = its heading)"
    )

    def __post_init__(self) -> None:
        if self.t_off < self.t_on:
            raise ConfigError(f"stimulus.t_off: {self.t_off} is before stimulus.t_on {self.t_on}")
        if isinstance(self.robots, str) and self.robots != "edge":
            raise ConfigError(f"stimulus.robots: {self.robots!r} is neither 'edge' nor a list of ids")
        if isinstance(self.robots, list):
            if len(self.robots) != len(self.vectors):
                raise ConfigError(f"stimulus.robots: {len(self.robots)} ids for {len(self.vectors)} stimulus vectors")
            if len(set(self.robots)) != len(self.robots):
                raise ConfigError(f"stimulus.robots: ids repeat in {self.robots}")


@dataclass(frozen=True, slots=True, kw_only=True)
class RabSection:
    """The IR range-and-bearing board (eq. 2-6)."""

    receivers: int = bounded(min=3, max=64)
    fov_deg: float = bounded(min=5.0, max=180.0, doc="half-width of a receiver's triangular angular response")
    bearing_noise_deg: float = bounded(min=0.0, max=180.0, doc="Gaussian noise added to eq. 2")
    power_noise_sigma: float = bounded(min=0.0, max=3.0, doc="lognormal sigma of received power")
    range_model: Literal["analytic", "real_epuck"] = bounded(
        doc="analytic: eq. 4-6 on the receivers' powers; real_epuck: the real board's measured power per gap, "
        "turned back into a gap by its calibration curve (world/real_board.py)",
    )
    range_table: str = bounded(
        doc="real_epuck: a TSV of gap_cm, mu, sigma ('': the packaged ARGoS e-puck fit); the gap is measured "
        "between the scenario's bodies (centre distance minus 2 platform.body_radius_m)",
    )
    occlusion: bool = bounded(doc="a robot's body between two others blocks their packets (ARGoS's medium)")


@dataclass(frozen=True, slots=True, kw_only=True)
class ChannelSection:
    """The radio channel between boards (models documented in `world/channel.py`)."""

    model: Literal["bernoulli", "gilbert_elliott"] = bounded(doc="packet loss model")
    loss: float = bounded(min=0.0, max=1.0, doc="bernoulli: loss probability per packet")
    ge_p_gb: float = bounded(min=0.0, max=1.0, doc="gilbert_elliott: P(good -> bad) per packet on a link")
    ge_p_bg: float = bounded(min=0.0, max=1.0, doc="gilbert_elliott: P(bad -> good) per packet on a link")
    ge_loss_good: float = bounded(min=0.0, max=1.0, doc="gilbert_elliott: loss probability in the good state")
    ge_loss_bad: float = bounded(min=0.0, max=1.0, doc="gilbert_elliott: loss probability in the bad state")
    latency_ms: float = bounded(min=0.0, max=60000.0, doc="delay, rounded to whole ticks")
    jitter_ms: float = bounded(min=0.0, max=60000.0, doc="scale of the jitter added to the delay")
    jitter: Literal["normal", "exponential", "uniform"] = bounded(doc="jitter distribution")
    reorder: bool = bounded(doc="false: each link delivers in order (FIFO)")
    rx_cap: int = bounded(min=0, max=100000, doc="packets a board decodes per tick; the excess collide (0: no cap)")
    range_spread: float = bounded(
        min=0.0, max=0.9, doc="each sender's range is R (1 + spread U(-1, 1)): one-way links (0: symmetric R)"
    )
    loss_at_range: float | None = bounded(
        None, min=0.0, max=1.0, doc="bernoulli: loss grows with distance, p(d) = loss + (this - loss)(d / R)^k"
    )
    loss_exponent: float = bounded(min=1e-3, max=100.0, doc="k of the distance-dependent loss (> 0)")
    collision_per_packet: float = bounded(
        min=0.0,
        max=1.0,
        doc="loss with load: a packet arriving with m others at a board in one tick survives with (1 - this)^m",
    )
    measure_at: Literal["send", "delivery"] = bounded(
        doc="a delayed packet's range and bearing measured when it was sent, or when it arrives (only its "
        "payload is old)",
    )
    payload_bytes: int = bounded(
        min=0, max=1024, doc="the board's bytes a message: each field quantised, bearings in turn (0: no budget)"
    )

    def __post_init__(self) -> None:
        if self.model == "gilbert_elliott" and self.ge_p_gb + self.ge_p_bg <= 0.0:
            raise ConfigError("channel.ge_p_bg: ge_p_gb + ge_p_bg must be positive")
        if self.loss_at_range is not None and self.model != "bernoulli":
            raise ConfigError("channel.loss_at_range: distance-dependent loss works with channel.model = bernoulli")

    @property
    def mean_loss(self) -> float:
        """Stationary loss probability of the configured model (at zero distance for distance-dependent loss)."""
        if self.model == "bernoulli":
            return self.loss
        pi_b = self.ge_p_gb / (self.ge_p_gb + self.ge_p_bg)
        return pi_b * self.ge_loss_bad + (1.0 - pi_b) * self.ge_loss_good


@dataclass(frozen=True, slots=True, kw_only=True)
class OdometrySection:
    """What a robot's wheel odometry tells it of its own motion (eq. 7 and the control filter read it)."""

    slip_sigma: float = bounded(
        min=0.0, max=1.0, doc="each wheel's measured travel is the true one times 1 + N(0, this^2), each tick"
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class LockstepSection:
    reply_timeout_s: float = bounded(min=0.001, max=60.0, doc="wait this long for a robot's tick-k reply")
    watchdog_ticks: int = bounded(min=0, max=1000, doc="keep the last command this many missed ticks, then stop")
    join_timeout_s: float = bounded(min=0.1, max=3600.0, doc="wait this long for every robot to join")


HISTORY_BYTES_PER_ROBOT_TICK = 48  # the world keeps pose (24), omega, group label and partner (8 each) per tick
MAX_HISTORY_GB = 16


@dataclass(frozen=True, slots=True, kw_only=True)
class Scenario:
    name: str = bounded(doc="what the scenario is called in summaries and tables (a file's: its own, or its stem)")
    description: str = bounded(doc="one line on what it is for")
    run: RunSection
    platform: PlatformSection
    init: InitSection
    stimulus: StimulusSection
    rab: RabSection
    channel: ChannelSection
    odometry: OdometrySection
    lockstep: LockstepSection

    def __post_init__(self) -> None:
        if isinstance(self.stimulus.robots, list):
            bad = [r for r in self.stimulus.robots if not 0 <= r < self.run.robots]
            if bad:
                raise ConfigError(f"stimulus.robots: ids {bad} outside 0..{self.run.robots - 1}")
        elif len(self.stimulus.vectors) > self.run.robots:
            raise ConfigError(f"stimulus.vectors: {len(self.stimulus.vectors)} directions need at least as many robots")
        contact = 2.0 * self.platform.body_radius_m
        if self.init.min_separation_m <= contact:
            raise ConfigError(
                f"init.min_separation_m: {self.init.min_separation_m:g} m is not above two body radii "
                f"(platform.body_radius_m {self.platform.body_radius_m:g}): the robots would start "
                "touching"
            )
        if self.rab.range_model == "real_epuck":
            load_range_table(self.rab.range_table, offset_m=contact)  # the file, checked now
        PayloadBudget(self.run.robots, self.channel.payload_bytes)  # the header must fit
        gb = (self.ticks + 1) * self.run.robots * HISTORY_BYTES_PER_ROBOT_TICK / 1e9
        if gb > MAX_HISTORY_GB:
            raise ConfigError(
                f"run.duration_s: {self.ticks} ticks of {self.run.robots} robots keep {gb:.0f} GB of "
                f"history in the world (at most {MAX_HISTORY_GB} GB); shorten the run or use fewer "
                "robots"
            )

    def warnings(self) -> list[str]:
        """What is allowed but makes the run meaningless, said in the summary and by `swarmsplit run`."""
        ch, out = self.channel, []
        if ch.mean_loss >= 1.0 and (ch.loss_at_range is None or ch.loss_at_range >= 1.0):
            out.append("every packet is lost on the channel (channel loss 1)")
        if ch.collision_per_packet >= 1.0:
            out.append("every packet that shares a tick with another is lost (channel.collision_per_packet = 1)")
        if ch.payload_bytes and PayloadBudget(self.run.robots, ch.payload_bytes).entries == 0:
            out.append(
                f"channel.payload_bytes = {ch.payload_bytes} carries no bearing: no robot can form a "
                "relative heading (eq. 3)"
            )
        return out

    @property
    def square_m(self) -> float:
        """The side of the start square: the scenario's, or the paper's density at this number of robots."""
        return self.init.square_m if self.init.square_m is not None else paper_square(self.run.robots)

    @property
    def ticks(self) -> int:
        return int(round(self.run.duration_s / self.run.dt))

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)


SCENARIOS = ("paper", "real_board")
PAPER_ROBOTS, PAPER_SQUARE_M = 10, 0.5  # the paper's start: 10 robots uniform in a 0.5 m square


def paper_square(robots: int) -> float:
    """The side of the square that holds `robots` at the paper's density."""
    return PAPER_SQUARE_M * math.sqrt(robots / PAPER_ROBOTS)


# fields that existed once: a scenario or --set that names one gets this instead of "unknown field"
REMOVED = {
    "rab.range_offset_m": "removed: the range table's gap is measured between the scenario's bodies, two "
    "platform.body_radius_m (docs/robustness.md, 'The real E-puck')"
}


def load_scenario(name_or_path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> Scenario:
    """A scenario by name (`paper`, the default, or `real_board`) or a path to a scenario TOML file, with dotted
    overrides (`channel.loss`). A scenario may start from a named one (`base = "paper"`)."""
    where, data = named_or_file(
        str(name_or_path or "paper"),
        kind="scenario",
        package="swarmsplit.world",
        folder="scenarios",
        names=SCENARIOS,
        complete="paper",
    )
    named = [f"{k}.{f}" for k, table in data.items() if isinstance(table, dict) for f in table]
    for key in [*named, *(overrides or {})]:
        if key in REMOVED:
            raise ConfigError(f"{where}: {key}: {REMOVED[key]}")
    return build(Scenario, data, where=where, overrides=overrides)
