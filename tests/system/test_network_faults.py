"""The real bus degraded between two hosts (network namespaces the test creates): delay, jitter and loss through
a userspace TCP proxy, a partition healed or not, and TLS on the link (tools/netlab/netfaults.py does the work;
docs/operations.md has the table of every case).

Skipped with the reason where namespaces cannot be made, or failing under SWARMSPLIT_REQUIRE_SYSTEM=1 (CI).
"""

from __future__ import annotations

import pytest

from swarmsplit.runtime.tls import make_certificates
from swarmsplit.tools.netlab.netfaults import CLEAN, Case, Fault, in_ns, ip, run_case, same_trajectory

pytestmark = pytest.mark.timeout(300)


WAN = {"reply_timeout_s": 10.0, "world_timeout_s": 15.0}  # what docs/operations.md tells an operator to set


def test_a_healed_partition_stalls_lockstep_and_leaves_its_trajectory_bit_identical(hosts, tmp_path):
    clean = run_case(hosts, Case(CLEAN, duration_s=150.0, **WAN), tmp_path / "clean")
    cut = run_case(
        hosts,
        Case(Fault("3 s partition", partition_s=3.0), duration_s=150.0, **WAN),
        tmp_path / "cut",
        partition_after_s=0.5,
    )
    assert clean["completed"] and cut["completed"] and cut["ticks"] == cut["ticks_planned"]
    assert cut["missed_commands"] == 0 and cut["watchdog_stops"] == 0 and cut["robots_lost"] == []
    assert cut["longest_tick_ms"] > 2000  # the world waited out the partition ...
    assert same_trajectory(tmp_path / "clean" / "run", tmp_path / "cut" / "run")  # ... so nothing changed
    assert cut["agent_reasons"] == ["4 x run ended (world finished)"]  # the robots carried on


def test_robots_that_lose_the_world_for_longer_than_their_timeout_exit_with_the_reason(hosts, tmp_path):
    gone = run_case(
        hosts,
        Case(Fault("never back", partition_s=float("inf")), duration_s=240.0),
        tmp_path / "gone",
        partition_after_s=0.5,
    )
    assert gone["world_exit"] == 0 and gone["completed"]  # the world finishes the run without them
    assert gone["missed_commands"] > 0 and gone["watchdog_stops"] == 4
    assert gone["agent_reasons"] == ["4 x no tick for 2.5 s: the world is gone"] and gone["agents_exit"] == 3
    link = ip("-n", hosts.agent_ns, "link", "show", hosts.agent_dev).stdout
    assert ",UP" in link.split(">")[0], link  # the host is back for whatever runs next on these hosts


def test_delay_jitter_and_loss_slow_lockstep_down_and_change_nothing_else(hosts, tmp_path):
    clean = run_case(hosts, Case(CLEAN, duration_s=6.0), tmp_path / "clean")
    bad = run_case(
        hosts, Case(Fault("wan", delay_ms=20.0, jitter_ms=10.0, loss=0.05), duration_s=6.0), tmp_path / "bad"
    )
    assert bad["completed"] and bad["missed_commands"] == 0
    assert bad["wall_s"] > 2 * clean["wall_s"] and bad["wall_s"] > bad["ticks"] * 0.04  # two 20 ms legs a tick
    assert same_trajectory(tmp_path / "clean" / "run", tmp_path / "bad" / "run")


def test_realtime_keeps_the_clock_through_a_partition_and_the_robots_pick_up_when_it_heals(hosts, tmp_path):
    r = run_case(
        hosts,
        Case(Fault("3 s partition", partition_s=3.0), mode="realtime", duration_s=10.0, **WAN),
        tmp_path / "rt",
        partition_after_s=1.0,
    )
    assert r["completed"] and r["ticks"] == r["ticks_planned"]  # the clock did not stop
    assert r["missed_commands"] >= 4 * 30 and r["watchdog_stops"] >= 4  # about 47 ticks without replies
    assert r["agent_reasons"] == ["4 x run ended (world finished)"]  # and they were back for the end


def _capture(hosts, seconds: float, out):
    return in_ns(
        hosts.agent_ns,
        "capture",
        "--dev",
        hosts.agent_dev,
        "--seconds",
        str(seconds),
        "--out",
        str(out),
        module="swarmsplit.tools.netlab.netfaults",
    )


def _end(cap) -> None:
    """The run is over: the capture ends on SIGTERM with what it saw (its 30 s are a bound, not a wait)."""
    cap.terminate()
    assert cap.wait(timeout=10) == 0


def test_tls_encrypts_the_bus_and_a_robot_without_the_authority_cannot_join(hosts, tmp_path):
    tls = tmp_path / "tls"
    make_certificates(tls, [hosts.world_ip])
    plain_cap, tls_cap = tmp_path / "plain.bin", tmp_path / "tls.bin"
    cap = _capture(hosts, 30.0, plain_cap)
    plain = run_case(hosts, Case(CLEAN, duration_s=4.0), tmp_path / "plain")
    _end(cap)
    cap = _capture(hosts, 30.0, tls_cap)
    secret = run_case(hosts, Case(CLEAN, duration_s=4.0, tls=tls), tmp_path / "secret")
    _end(cap)
    assert plain["completed"] and secret["completed"] and secret["missed_commands"] == 0
    assert secret["agent_reasons"] == ["4 x run ended (world finished)"]
    # the key expressions (swarmsplit/<run>/robot/<i>/tx ...) travel in clear on plain TCP, never under TLS
    assert b"swarmsplit/" in plain_cap.read_bytes()
    assert len(tls_cap.read_bytes()) > 10_000 and b"swarmsplit/" not in tls_cap.read_bytes()

    other = tmp_path / "other"  # an authority the world's certificate does not come from
    make_certificates(other, [hosts.world_ip])
    (other / "world.pem").unlink()
    stranger = run_case(
        hosts,
        Case(CLEAN, duration_s=60.0, tls=tls, extra={"agent_tls": other}),
        tmp_path / "stranger",
        join_timeout_s=8.0,
    )
    assert stranger["agents_exit"] == 5 and all("cannot join the world" in r for r in stranger["agent_reasons"])
    assert not stranger["completed"] and stranger["world_exit"] != 0
