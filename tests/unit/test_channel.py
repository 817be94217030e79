"""The channel models against their parameters: loss, bursts, latency, reordering, the receiver cap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmsplit.world.channel import Channel
from swarmsplit.world.draws import Draws
from swarmsplit.world.scenario import load_scenario
from swarmsplit.world.sim import World

DT = 0.064


def channel(*, rng: Draws | None = None, range_m: float = 1.0, **fields) -> Channel:
    """The paper's channel (no loss, no delay) with some of its `[channel]` fields changed."""
    section = load_scenario(None, {f"channel.{k}": v for k, v in fields.items()}).channel
    return Channel(section, dt=DT, range_m=range_m, rng=rng or Draws(7))


def pump(ch: Channel, ticks: int, links: int = 20) -> list[list[tuple[int, int]]]:
    """Send one packet per link per tick; return what arrived per tick as (link, sent tick)."""
    senders = np.arange(links)
    receivers = np.full(links, 999)
    got = []
    for k in range(ticks):
        ch.send(k, senders, receivers, np.column_stack([senders, np.full(links, k)]))  # records: (link, tick)
        to, records = ch.deliver(k)
        assert np.all(to == 999)
        got.append([(int(a), int(b)) for a, b in records])
    return got


def test_the_receiver_cap_draws_per_receiver_in_order_of_first_arrival_and_keeps_arrival_order():
    ch = channel(rx_cap=2)
    receivers = np.array([5, 3, 5, 3, 5, 1, 3])
    ch.send(0, np.arange(7), receivers, np.arange(7))
    to, kept = ch.deliver(0)
    ref = Draws(7)  # the same stream: receiver 5 draws first, then 3; 1 is under the cap
    first = ref.subset(3, 2)
    second = ref.subset(3, 2)
    want = sorted([[0, 2, 4][k] for k in first] + [[1, 3, 6][k] for k in second] + [5])
    assert kept.tolist() == want and to.tolist() == receivers[want].tolist()
    assert ch.counters.collided == 2 and ch.counters.delivered == 5


def test_bernoulli_drop_rate_is_within_a_binomial_tolerance_of_the_configured_one():
    for p in (0.1, 0.5, 0.9):
        ch = channel(loss=p)
        pump(ch, 2000)
        n = ch.counters.sent
        assert abs(ch.counters.dropped / n - p) < 4 * math.sqrt(p * (1 - p) / n)


def test_gilbert_elliott_bursts_have_the_configured_length_and_mean_loss():
    p_gb, p_bg = 0.05, 0.25  # mean burst 1 / p_bg = 4 packets, stationary loss p_gb / (p_gb + p_bg) = 1/6
    ch = channel(model="gilbert_elliott", ge_p_gb=p_gb, ge_p_bg=p_bg, ge_loss_good=0.0, ge_loss_bad=1.0)
    got = pump(ch, 5000, links=10)
    arrived = np.zeros((5000, 10), dtype=bool)
    for k, pks in enumerate(got):
        for link, _ in pks:
            arrived[k, link] = True
    bursts = []
    for link in range(10):
        run = 0
        for ok in arrived[:, link]:
            if not ok:
                run += 1
            elif run:
                bursts.append(run)
                run = 0
    bursts = np.array(bursts)
    assert bursts.mean() == pytest.approx(1 / p_bg, rel=0.1)
    # geometric: P(length = 1) = p_bg
    assert (bursts == 1).mean() == pytest.approx(p_bg, abs=0.05)
    assert (~arrived).mean() == pytest.approx(p_gb / (p_gb + p_bg), rel=0.1)


def test_latency_is_whole_ticks_and_jitter_has_the_configured_histogram():
    ch = channel(latency_ms=2 * 64.0)
    got = pump(ch, 50)
    assert all(k - sent == 2 for k, pks in enumerate(got) for _, sent in pks)
    ch = channel(latency_ms=4 * 64.0, jitter_ms=64.0)
    got = pump(ch, 3000)
    delays = np.array([k - sent for k, pks in enumerate(got) for _, sent in pks])
    # round(4 + N(0, 1)) ticks: P(4) = P(|z| < 0.5) = 0.383, P(3) = P(5) = 0.242
    hist = {d: (delays == d).mean() for d in (3, 4, 5)}
    assert hist[4] == pytest.approx(0.383, abs=0.02)
    assert hist[3] == pytest.approx(0.242, abs=0.02) and hist[5] == pytest.approx(0.242, abs=0.02)


def test_without_reordering_each_link_delivers_in_order():
    ch = channel(latency_ms=3 * 64.0, jitter_ms=128.0, reorder=False)
    got = pump(ch, 500, links=5)
    last = {}
    for pks in got:
        for link, sent in pks:
            assert sent >= last.get(link, -1)
            last[link] = sent
    ch = channel(latency_ms=3 * 64.0, jitter_ms=128.0, reorder=True)
    got = pump(ch, 500, links=5)
    last, reordered = {}, 0
    for pks in got:
        for link, sent in pks:
            reordered += sent < last.get(link, -1)
            last[link] = max(sent, last.get(link, -1))
    assert reordered > 0


def test_a_board_never_decodes_more_than_its_cap_per_tick():
    ch = channel(rx_cap=3)
    got = pump(ch, 100, links=10)
    assert max(len(p) for p in got) == 3
    assert ch.counters.collided == 100 * 7 and ch.counters.delivered == 300


def test_one_way_links_follow_the_senders_range():
    sc = load_scenario(None, {"run.robots": 30, "init.square_m": 1.2, "channel.range_spread": 0.5})
    world = World(sc)
    rx = world.sense_batch().messages()
    heard = {(pk.sender, r) for r, m in rx.items() for pk in m.packets}
    xy = world.pose[:, :2]
    one_way = 0
    for s, r in heard:
        assert np.linalg.norm(xy[s] - xy[r]) <= world.tx_range[s] + 1e-12
        one_way += (r, s) not in heard
    assert one_way > 0


def test_mean_loss_of_the_burst_model_is_its_stationary_loss():
    sc = load_scenario(
        None,
        {
            "channel.model": "gilbert_elliott",
            "channel.ge_p_gb": 0.1,
            "channel.ge_p_bg": 0.3,
            "channel.ge_loss_bad": 0.8,
            "channel.ge_loss_good": 0.1,
        },
    )
    assert sc.channel.mean_loss == pytest.approx(0.25 * 0.8 + 0.75 * 0.1)


def test_the_cap_picks_its_packets_before_the_loss_as_the_real_board_does():
    # 9 packets reach one board each tick, 5 are decoded, then each is lost with 0.5: 2.5 a tick on average
    # (losing first and capping after would deliver min(5, Binomial(9, 0.5)): 4.1)
    ch = channel(rx_cap=5, loss=0.5)
    got = []
    for tick in range(4000):
        ch.send(tick, np.arange(9), np.zeros(9, dtype=np.int64), np.arange(9))
        got.append(len(ch.deliver(tick)[1]))
    assert np.mean(got) == pytest.approx(2.5, abs=0.08) and max(got) <= 5
    assert ch.counters.collided == 4 * 4000 and ch.counters.dropped == 4000 * 5 - sum(got)
