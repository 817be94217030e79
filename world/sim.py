"""The world: true poses, kinematics, the range-and-bearing board, the channel and the stimulus.

One tick k of lockstep:

    rx = world.sense()          # what each robot's board delivers at tick k (from poses at tick k)
    ... robots answer with Tx ...
    world.step(replies)         # apply wheel commands (watchdog for missing ones), integrate to k + 1

The world never runs a controller; it only sees the bytes robots send (decoded by bus_schema).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from operator import attrgetter

import numpy as np

from bus_schema.messages import Packet, Payload, Rx, Tx
from bus_schema.platform import EPUCK, Platform
from world.channel import Channel
from world.kinematics import close_pairs, integrate_unicycle, resolve_contacts, wheel_speeds_to_unicycle
from world.metrics import group_labels, mean_heading, polarization
from world.rab import RabModel, measure
from world.scenario import Scenario
from world.stimulus import edge_robots, in_body_frame


def initial_poses(n: int, square_m: float, min_sep: float, rng: np.random.Generator) -> np.ndarray:
    """Uniform positions in the square (rejection-sampled to keep `min_sep`), uniform headings."""
    xy = np.empty((n, 2))
    placed = 0
    attempts = 0
    while placed < n:
        attempts += 1
        if attempts > 200 * n + 10000:
            raise ValueError(f"cannot place {n} robots {min_sep} m apart in a {square_m} m square; widen init.square_m")
        cand = rng.uniform(0.0, square_m, size=2)
        if placed and np.min(np.sum((xy[:placed] - cand) ** 2, axis=1)) < min_sep * min_sep:
            continue
        xy[placed] = cand
        placed += 1
    theta = rng.uniform(-np.pi, np.pi, size=n)
    return np.column_stack([xy - square_m / 2.0, theta])


@dataclass(slots=True)
class Counters:
    missed_commands: int = 0
    watchdog_stops: int = 0
    rejected_messages: int = 0
    late_replies: int = 0
    collisions: int = 0  # new body contacts (pair that was not touching at the previous tick)
    contact_ticks: int = 0  # pair-ticks spent in contact
    missed_by_robot: dict[int, int] = field(default_factory=dict)


_BY_TICK_SENDER = attrgetter("tick", "sender")  # the order in which a robot's packets reach it


class World:
    """True state of a run and everything computed from it."""

    def __init__(self, scenario: Scenario, platform: Platform = EPUCK) -> None:
        self.scenario = scenario
        self.platform = platform
        self.n = scenario.run.robots
        self.dt = scenario.run.dt
        seeds = np.random.SeedSequence(scenario.run.seed).spawn(4)
        self._rng_init, self._rng_rab, self._rng_chan, rng_links = (np.random.default_rng(s) for s in seeds)
        self.pose = initial_poses(self.n, scenario.init.square_m, scenario.init.min_separation_m, self._rng_init)
        self.tick = 0
        self.rab = RabModel(
            robot_radius_m=platform.robot_radius_m,
            receivers=scenario.rab.receivers,
            fov_deg=scenario.rab.fov_deg,
            bearing_noise_deg=scenario.rab.bearing_noise_deg,
            power_noise_sigma=scenario.rab.power_noise_sigma,
        )
        ch = scenario.channel
        self.channel = Channel(
            loss=ch.loss, latency_ms=ch.latency_ms, jitter_ms=ch.jitter_ms, dt=self.dt, rng=self._rng_chan,
            model=ch.model, ge_p_gb=ch.ge_p_gb, ge_p_bg=ch.ge_p_bg, ge_loss_good=ch.ge_loss_good,
            ge_loss_bad=ch.ge_loss_bad, jitter=ch.jitter, reorder=ch.reorder, rx_cap=ch.rx_cap,
        )  # fmt: skip
        # one-way links: each sender's range, drawn once per run (all R when range_spread = 0)
        self.tx_range = platform.sensing_radius_m * (1.0 + ch.range_spread * rng_links.uniform(-1.0, 1.0, self.n))
        self.counters = Counters(missed_by_robot={i: 0 for i in range(self.n)})
        self._cmd = np.zeros((self.n, 2))  # last wheel command (rpm), per robot
        self._streak = np.zeros(self.n, dtype=np.int64)  # consecutive missed ticks
        self._payloads: list[Payload] = [Payload() for _ in range(self.n)]
        self._odometry = np.zeros((self.n, 2))
        self._touching: set[tuple[int, int]] = set()
        self.stimulated: list[int] | None = (
            list(scenario.stimulus.robots) if isinstance(scenario.stimulus.robots, list) else None
        )
        self._stim_vectors = np.asarray(scenario.stimulus.vectors, dtype=float).reshape(-1, 2)
        self._stimulus_placed = False
        ticks = scenario.ticks
        self.history_pose = np.zeros((ticks + 1, self.n, 3))
        self.history_omega = np.zeros((ticks, self.n))
        self.history_labels = np.zeros((ticks + 1, self.n), dtype=np.int64)
        self.history_partner = np.full((ticks, self.n), -1, dtype=np.int64)
        self._record_state()

    # ------------------------------------------------------------------ queries

    @property
    def t(self) -> float:
        return self.tick * self.dt

    @property
    def ticks(self) -> int:
        return self.scenario.ticks

    @property
    def done(self) -> bool:
        return self.tick >= self.ticks

    def stimulus_active(self) -> bool:
        s = self.scenario.stimulus
        return s.t_on <= self.t + 1e-9 < s.t_off

    def partners(self) -> list[int]:
        return [p.partner for p in self._payloads]

    def labels(self) -> np.ndarray:
        return self.history_labels[self.tick]

    def polarization(self) -> float:
        return polarization(self.pose[:, 2])

    # ------------------------------------------------------------------ one tick

    def sense(self) -> dict[int, Rx]:
        """What every robot's board and odometry deliver at the current tick."""
        if not self._stimulus_placed and self.stimulus_active():
            self._place_stimulus()
        broadcasting = self._streak <= self.scenario.lockstep.watchdog_ticks
        xy = self.pose[:, :2]
        i, j = close_pairs(xy, float(self.tx_range.max()))
        rx_idx = np.concatenate([i, j])
        tx_idx = np.concatenate([j, i])
        dist = np.linalg.norm(xy[rx_idx] - xy[tx_idx], axis=1)
        on = broadcasting[tx_idx] & (dist <= self.tx_range[tx_idx])
        rx_idx, tx_idx = rx_idx[on], tx_idx[on]
        rng_m, brg_m = measure(self.rab, self.pose[rx_idx], self.pose[tx_idx, :2], self._rng_rab)
        tick, payloads = self.tick, self._payloads
        packets = [
            Packet(s, r, b, tick, payloads[s])
            for s, r, b in zip(tx_idx.tolist(), rng_m.tolist(), brg_m.tolist(), strict=True)
        ]
        self.channel.send(self.tick, tx_idx, rx_idx, packets)
        arrived = self.channel.deliver(self.tick)
        stim_of: dict[int, tuple[float, float]] = {}
        if self.stimulated is not None and self.stimulus_active():
            for rid, vec in zip(self.stimulated, self._stim_vectors, strict=True):
                stim_of[rid] = in_body_frame(vec, float(self.pose[rid, 2]))
        return {
            rid: Rx(
                robot_id=rid,
                tick=self.tick,
                t=self.t,
                odometry=(float(self._odometry[rid, 0]), float(self._odometry[rid, 1])),
                packets=tuple(sorted(arrived.get(rid, ()), key=_BY_TICK_SENDER)),
                stimulus=stim_of.get(rid),
            )
            for rid in range(self.n)
        }

    def _place_stimulus(self) -> None:
        """At t_on: turn the vectors into the flock's frame if asked, then pick the edge robots (DESIGN 2.5)."""
        if self.scenario.stimulus.frame == "flock":
            h = mean_heading(self.pose[:, 2])
            c, s = np.cos(h), np.sin(h)
            self._stim_vectors = self._stim_vectors @ np.array([[c, s], [-s, c]])  # each row rotated by +h
        if self.stimulated is None:
            self.stimulated = edge_robots(self.pose[:, :2], self._stim_vectors)
        self._stimulus_placed = True

    @property
    def stimulus_vectors(self) -> np.ndarray:
        """The stimulus vectors in the world frame as applied (turned into the flock's frame once placed)."""
        return self._stim_vectors

    def step(self, replies: dict[int, Tx]) -> None:
        """Apply this tick's replies (missing ones: keep the last command, then stop) and integrate."""
        watchdog = self.scenario.lockstep.watchdog_ticks
        for rid in range(self.n):
            tx = replies.get(rid)
            if tx is not None and tx.tick == self.tick and tx.robot_id == rid:
                self._cmd[rid] = (tx.wheel_left_rpm, tx.wheel_right_rpm)
                self._payloads[rid] = tx.payload
                self._streak[rid] = 0
                continue
            self.counters.missed_commands += 1
            self.counters.missed_by_robot[rid] += 1
            self._streak[rid] += 1
            if self._streak[rid] == watchdog + 1:
                self.counters.watchdog_stops += 1
            if self._streak[rid] > watchdog:
                self._cmd[rid] = 0.0  # motor watchdog
                self._payloads[rid] = Payload()
        v, w = wheel_speeds_to_unicycle(self._cmd[:, 0], self._cmd[:, 1], self.platform)
        moved = integrate_unicycle(self.pose, v, w, self.dt)
        xy, touching = resolve_contacts(moved[:, :2], self.platform.robot_radius_m)
        moved[:, :2] = xy
        self.counters.collisions += len(touching - self._touching)
        self.counters.contact_ticks += len(touching)
        self._touching = touching
        # wheel odometry: what the encoders saw, not where the robot ended up after a contact
        self._odometry[:, 0] = v * self.dt
        self._odometry[:, 1] = w * self.dt
        self.history_omega[self.tick] = w
        self.history_partner[self.tick] = self.partners()
        self.pose = moved
        self.tick += 1
        self._record_state()

    def _record_state(self) -> None:
        self.history_pose[self.tick] = self.pose
        self.history_labels[self.tick] = group_labels(self.pose[:, :2], self.platform.sensing_radius_m)
