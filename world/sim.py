"""The world: true poses, kinematics, the range-and-bearing board, the channel and the stimulus.

One tick k (world/loop.py runs them):

    rx = world.sense_batch()    # what each robot's board delivers at tick k (from poses at tick k)
    ... robots answer with Tx ...
    world.step(replies)         # apply wheel commands (watchdog for missing ones), integrate to k + 1

The world never runs a controller; it only sees what the robots send (decoded by bus_schema).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from swarmsplit.bus_schema.messages import Payload, Tx
from swarmsplit.bus_schema.rx_batch import PACKET_DTYPE, PayloadTable, RxBatch, TxBatch
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.world.channel import Channel
from swarmsplit.world.draws import Draws
from swarmsplit.world.kinematics import (
    close_pairs,
    integrate_unicycle,
    resolve_contacts,
    touching,
    wheel_speeds_to_unicycle,
)
from swarmsplit.world.metrics import labels_from_pairs, mean_heading, polarization
from swarmsplit.world.payload import PayloadBudget
from swarmsplit.world.rab import RabModel, measure
from swarmsplit.world.real_board import load_range_table, occluded
from swarmsplit.world.scenario import Scenario, load_scenario
from swarmsplit.world.stimulus import edge_robots, in_body_frame, rotate


def initial_poses(n: int, square_m: float, min_sep: float, rng: Draws) -> np.ndarray:
    """Uniform positions in the square (rejection-sampled to keep `min_sep`), uniform headings."""
    xy = np.empty((n, 2))
    placed = 0
    attempts = 0
    while placed < n:
        attempts += 1
        if attempts > 200 * n + 10000:
            raise ConfigError(
                f"init.square_m: cannot place {n} robots {min_sep:g} m apart in a {square_m:g} m square; widen it"
            )
        cand = rng.uniforms_in(0.0, square_m, 2)
        off = xy[:placed] - cand
        if placed and np.min(off[:, 0] * off[:, 0] + off[:, 1] * off[:, 1]) < min_sep * min_sep:
            continue
        xy[placed] = cand
        placed += 1
    theta = rng.uniforms_in(-np.pi, np.pi, n)
    return np.column_stack([xy - square_m / 2.0, theta])


@dataclass(slots=True)
class Counters:
    missed_commands: int = 0
    watchdog_stops: int = 0
    rejected_messages: int = 0
    late_replies: int = 0
    unranged: int = 0  # frames the board could not range (no receiver within its ranging response, eq. 4)
    collisions: int = 0  # new body contacts: pairs touching (kinematics.touching) that were not at the last tick
    contact_ticks: int = 0  # pair-ticks spent touching
    missed_by_robot: dict[int, int] = field(default_factory=dict)


class World:
    """True state of a run and everything computed from it."""

    def __init__(self, scenario: Scenario, *, group_radius_m: float | None = None) -> None:
        """`group_radius_m`: two robots closer than this are in one group (the controller's neighbourhood R, so
        that two groups are independent when no robot of one is a neighbour of the other: docs/method.md, "Three
        ranges"); default the board's reach."""
        self.scenario = scenario
        self.platform = platform = scenario.platform
        self.group_radius_m = platform.board_range_m if group_radius_m is None else float(group_radius_m)
        self.n = scenario.run.robots
        self.dt = scenario.run.dt
        # one stream each, so that changing one model moves no other's draws (a stream added later is spawned
        # after the others: the first ones keep their numbers)
        seeds = np.random.SeedSequence(scenario.run.seed).spawn(5)
        self._rng_init, self._rng_rab, self._rng_chan, rng_links, self._rng_odo = (Draws(s) for s in seeds)
        self.pose = initial_poses(self.n, scenario.square_m, scenario.init.min_separation_m, self._rng_init)
        self.tick = 0
        self.rab = RabModel(scenario.rab, platform.body_radius_m)
        ch = scenario.channel
        self.channel = Channel(ch, dt=self.dt, range_m=platform.board_range_m, rng=self._rng_chan)
        rab = scenario.rab
        # the real board's table measures the gap between two of this scenario's bodies
        contact = 2.0 * platform.body_radius_m
        self.range_table = (
            load_range_table(rab.range_table, offset_m=contact) if rab.range_model == "real_epuck" else None
        )
        self.budget = PayloadBudget(self.n, ch.payload_bytes)
        self._robot_platform = platform.for_robots  # what every Rx tells each robot of its body
        self.view_robots: frozenset[int] = frozenset()  # robots asked each tick for their View (the recording's)
        # one-way links: each sender's range, drawn once per run (all R when range_spread = 0)
        self.tx_range = platform.board_range_m * (1.0 + ch.range_spread * rng_links.uniforms_in(-1.0, 1.0, self.n))
        self.counters = Counters(missed_by_robot={i: 0 for i in range(self.n)})
        self._cmd = np.zeros((self.n, 2))  # last wheel command (rpm), per robot
        self._streak = np.zeros(self.n, dtype=np.int64)  # consecutive missed ticks
        self._payloads = PayloadTable.of([Payload()] * self.n)  # every robot's last broadcast
        self._payload_log: dict[int, PayloadTable] = {}  # tick -> every robot's broadcast at that tick
        self._odometry = np.zeros((self.n, 2))
        self._touching: set[tuple[int, int]] = set()
        self._pairs_cache: tuple[float, np.ndarray, tuple[np.ndarray, np.ndarray]] | None = None
        self.stimulated: list[int] | None = (
            list(scenario.stimulus.robots) if isinstance(scenario.stimulus.robots, list) else None
        )
        self._stim_vectors = np.asarray(scenario.stimulus.vectors, dtype=float).reshape(-1, 2)
        self._stimulus_placed = False
        ticks = scenario.ticks
        # filled, not just reserved: the world's memory is all taken at the start, so that a long run's RSS is flat
        self.history_pose = np.full((ticks + 1, self.n, 3), 0.0)
        self.history_omega = np.full((ticks, self.n), 0.0)
        self.history_labels = np.full((ticks + 1, self.n), 0, dtype=np.int64)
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
        return self._payloads.partners()

    def labels(self) -> np.ndarray:
        return self.history_labels[self.tick]

    def polarization(self) -> float:
        return polarization(self.pose[:, 2])

    # ------------------------------------------------------------------ one tick

    def sense_batch(self) -> RxBatch:
        """What every robot's board and odometry deliver at the current tick, as arrays (`RxBatch`)."""
        if not self._stimulus_placed and self.stimulus_active():
            self._place_stimulus()
        broadcasting = self._streak <= self.scenario.lockstep.watchdog_ticks
        xy = self.pose[:, :2]
        reach = float(self.tx_range.max())
        i, j = self._close_pairs(reach)
        rx_idx = np.concatenate([i, j])
        tx_idx = np.concatenate([j, i])
        on = broadcasting[tx_idx]
        if self.tx_range.min() < reach:  # one-way links: each sender's own range (pairs are within the longest)
            on &= self._distance(rx_idx, tx_idx) <= self.tx_range[tx_idx]
        if self.scenario.rab.occlusion:  # a third body between the two (silent robots block light too)
            on &= ~occluded(xy, rx_idx, tx_idx, self.platform.body_radius_m)
        if not on.all():
            rx_idx, tx_idx = rx_idx[on], tx_idx[on]
        tick = self.tick
        records = self._measure(rx_idx, tx_idx, tick)
        ranged = np.isfinite(records["range"])
        if not ranged.all():  # no receiver in its ranging response (eq. 4): the board drops the frame
            self.counters.unranged += int((~ranged).sum())
            rx_idx, tx_idx, records = rx_idx[ranged], tx_idx[ranged], records[ranged]
        self._payload_log[tick] = self._payloads  # what each sender broadcasts at this tick
        distance = None if self.scenario.channel.loss_at_range is None else self._distance(rx_idx, tx_idx)
        self.channel.send(tick, tx_idx, rx_idx, records, distance)
        receivers, arrived = self.channel.deliver(tick)
        if len(receivers) == 0:
            arrived = records[:0]
        elif self.scenario.channel.measure_at == "delivery" and np.any(arrived["measured"] != tick):
            receivers, arrived = self._measure_on_arrival(receivers, arrived, tick)
        # a board's packets in the order (measuring tick, sender), as receivers keep them: one sort on one
        # integer key (receiver, tick, sender), unique per packet
        ticks = arrived["tick"]
        t_min = int(ticks.min()) if len(ticks) else 0
        span = int(ticks.max()) - t_min + 1 if len(ticks) else 1
        key = (receivers * span + (ticks - t_min)) * self.n + arrived["sender"]
        order = np.argsort(key)
        arrived = arrived[order]
        offsets = np.searchsorted(receivers[order], np.arange(self.n + 1)).tolist()
        stim_of: dict[int, tuple[float, float]] = {}
        if self.stimulated is not None and self.stimulus_active():
            for rid, vec in zip(self.stimulated, self._stim_vectors, strict=True):
                stim_of[rid] = in_body_frame(vec, float(self.pose[rid, 2]))
        in_batch = [t_min] if span == 1 else np.unique(ticks).tolist()
        logs = {k: self._payload_log[k] for k in in_batch} if len(ticks) else {}
        self._forget_payloads()
        return RxBatch(
            tick,
            self.t,
            self.dt,
            self._robot_platform,
            self._odometry.tolist(),
            stim_of,
            offsets,
            arrived,
            logs,
            self.view_robots,
        )

    def _measure(self, rx_idx: np.ndarray, tx_idx: np.ndarray, tick: int) -> np.ndarray:
        """The board's range and bearing of each emitter at each receiver, now (eq. 2, 4-6, or the real board's
        range table), as packet records measured at `tick`."""
        rng_m, brg_m = measure(self.rab, self.pose[rx_idx], self.pose[tx_idx, :2], self._rng_rab)
        if self.range_table is not None:
            rng_m = self.range_table.draw(self._distance(rx_idx, tx_idx), self._rng_rab)
        records = np.empty(len(tx_idx), dtype=PACKET_DTYPE)
        records["sender"], records["range"], records["bearing"] = tx_idx, rng_m, brg_m
        records["tick"] = records["measured"] = tick
        return records

    def _distance(self, rx_idx: np.ndarray, tx_idx: np.ndarray) -> np.ndarray:
        d = self.pose[rx_idx, :2] - self.pose[tx_idx, :2]
        return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])

    def _measure_on_arrival(
        self, receivers: np.ndarray, arrived: np.ndarray, tick: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """channel.measure_at = "delivery": a late packet's range and bearing as the board measures them on its
        arrival; one whose sender is out of range by then does not arrive."""
        late = np.flatnonzero(arrived["measured"] != tick)
        fresh = self._measure(receivers[late], arrived["sender"][late], tick)
        arrived = arrived.copy()
        arrived["range"][late], arrived["bearing"][late], arrived["measured"][late] = (
            fresh["range"],
            fresh["bearing"],
            tick,
        )
        far = self._distance(receivers[late], arrived["sender"][late]) > self.tx_range[arrived["sender"][late]]
        gone = late[far | ~np.isfinite(fresh["range"])]
        if len(gone):
            self.channel.counters.delivered -= len(gone)
            self.channel.counters.out_of_range += len(gone)
            keep = np.ones(len(arrived), dtype=bool)
            keep[gone] = False
            receivers, arrived = receivers[keep], arrived[keep]
        return receivers, arrived

    def _forget_payloads(self) -> None:
        """Drop the broadcasts that no packet in flight refers to any more."""
        oldest = min((int(r["tick"].min()) for r in self.channel.queued() if len(r)), default=self.tick + 1)
        for k in [k for k in self._payload_log if k < oldest]:
            del self._payload_log[k]

    def _place_stimulus(self) -> None:
        """At t_on: turn the vectors into the flock's frame if asked, then pick the edge robots (docs/method.md,
        "Which robots sense the stimulus")."""
        if self.scenario.stimulus.frame == "flock":
            h = mean_heading(self.pose[:, 2])
            self._stim_vectors = np.array([rotate(v, h) for v in self._stim_vectors.tolist()]).reshape(-1, 2)
        if self.stimulated is None:
            self.stimulated = edge_robots(self.pose[:, :2], self._stim_vectors)
        self._stimulus_placed = True

    @property
    def stimulus_vectors(self) -> np.ndarray:
        """The stimulus vectors in the world frame as applied (turned into the flock's frame once placed)."""
        return self._stim_vectors

    def step(self, replies: dict[int, Tx] | TxBatch) -> None:
        """Apply this tick's replies (missing ones: keep the last command, then stop) and integrate: the robots'
        Tx one by one, or every robot's at once as columns (a TxBatch, the batched controllers')."""
        watchdog = self.scenario.lockstep.watchdog_ticks
        if isinstance(replies, TxBatch) and not self.budget.bytes and len(replies) == self.n:
            # every robot answered this tick: its command and broadcast as they are, column by column
            self._cmd[:, 0], self._cmd[:, 1] = replies.wheel_left_rpm, replies.wheel_right_rpm
            self._payloads = replies.payloads
            missing = np.zeros(self.n, dtype=bool)
        else:
            if isinstance(replies, TxBatch):  # what the board can carry of it is packed message by message
                replies = replies.messages()
            payloads = list(self._payloads.objects())  # the logged table stays as it was sent
            missing = np.ones(self.n, dtype=bool)
            for rid, tx in replies.items():
                if 0 <= rid < self.n and tx.tick == self.tick and tx.robot_id == rid:
                    self._cmd[rid] = (tx.wheel_left_rpm, tx.wheel_right_rpm)
                    payloads[rid] = self.budget.pack(rid, tx.payload)  # what the board can carry of it
                    missing[rid] = False
            self._payloads = PayloadTable.of(payloads)
        self._streak[~missing] = 0
        silent = np.flatnonzero(missing)
        if len(silent):
            self.counters.missed_commands += len(silent)
            for rid in silent.tolist():
                self.counters.missed_by_robot[rid] += 1
            self._streak[silent] += 1
            self.counters.watchdog_stops += int(np.count_nonzero(self._streak[silent] == watchdog + 1))
            stopped = silent[self._streak[silent] > watchdog].tolist()
            if stopped:
                payloads = list(self._payloads.objects())
                for rid in stopped:
                    self._cmd[rid] = 0.0  # motor watchdog
                    payloads[rid] = Payload()
                self._payloads = PayloadTable.of(payloads)
        v, w = wheel_speeds_to_unicycle(self._cmd[:, 0], self._cmd[:, 1], self.platform)
        moved = integrate_unicycle(self.pose, v, w, self.dt)
        moved[:, :2] = resolve_contacts(moved[:, :2], self.platform.body_radius_m)
        now_touching = touching(moved[:, :2], self.platform.body_radius_m)
        self.counters.collisions += len(now_touching - self._touching)
        self.counters.contact_ticks += len(now_touching)
        self._touching = now_touching
        # wheel odometry: what the wheels turned, not where the robot ended up after a contact
        slip = self.scenario.odometry.slip_sigma
        if slip > 0.0:  # each wheel's measured travel off by its own slip (docs/robustness.md, "The models")
            vl, vr = v - 0.5 * w * self.platform.wheel_base_m, v + 0.5 * w * self.platform.wheel_base_m
            ml, mr = np.stack([vl, vr]) * (1.0 + slip * self._rng_odo.normals((2, self.n)))
            self._odometry[:, 0] = 0.5 * (ml + mr) * self.dt
            self._odometry[:, 1] = (mr - ml) / self.platform.wheel_base_m * self.dt
        else:
            self._odometry[:, 0] = v * self.dt
            self._odometry[:, 1] = w * self.dt
        self.history_omega[self.tick] = w
        self.history_partner[self.tick] = self.partners()
        self.pose = moved
        self.tick += 1
        self._record_state()

    def _record_state(self) -> None:
        self.history_pose[self.tick] = self.pose
        reach = float(self.tx_range.max())
        if self.group_radius_m < reach:  # the groups' pairs from the board's, which the next tick needs anyway
            i, j = self._close_pairs(reach)
            xy = self.pose[:, :2]
            dx, dy = xy[i, 0] - xy[j, 0], xy[i, 1] - xy[j, 1]
            near = dx * dx + dy * dy < self.group_radius_m * self.group_radius_m  # as close_pairs compares
            pairs = (i[near], j[near])
        else:
            pairs = self._close_pairs(self.group_radius_m)
        self.history_labels[self.tick] = labels_from_pairs(self.n, *pairs)

    def _close_pairs(self, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Robot pairs closer than `radius` now; the groups' pairs are reused by the next tick's board model."""
        xy = self.pose[:, :2]
        cached = self._pairs_cache
        if cached is not None and cached[0] == radius and np.array_equal(cached[1], xy):
            return cached[2]
        pairs = close_pairs(xy, radius)
        self._pairs_cache = (radius, xy.copy(), pairs)
        return pairs


def warm_up() -> float:
    """Compile every kernel a world tick runs (world/kernels.py, the Rx encoder), or load them from numba's cache,
    on a small flock before a distributed run begins: on a fresh install the first compile takes seconds (9 s on a
    2-core machine), longer than a robot waits for its next tick once ticks have begun. Returns the seconds taken."""
    t0 = time.perf_counter()
    world = World(load_scenario(None, {"run.robots": 10, "run.duration_s": 0.2}))
    for _ in range(2):
        world.sense_batch().encode()
        world.step({})
    return time.perf_counter() - t0
