"""What a distributed run does when the network between the world and the robots misbehaves.

Two hosts made of network namespaces joined by a veth pair: the world on one, the robots on the other. A
fault is put on the link between them: delay, jitter and loss by a userspace TCP proxy on the robots' host
(tools/netproxy.py: the kernels here have no netem qdisc), a partition by taking the veth down for a while, or
for good. Each case runs the same seed as a clean run and reports ticks completed, the longest tick (the stall),
missed commands, watchdog stops, robots lost, how each robot process ended, and, for lockstep, whether the
trajectory is bit-identical to the clean run's.

    sudo python -m swarmsplit.tools.netlab.netfaults --out studies/netfaults        # the table of docs/operations.md

Needs root and iproute2 (`ip netns`). The namespaces, veth and processes are the ones made here, removed
and stopped (by pid) afterwards. tests/system/test_network_faults.py runs a few of these cases.
"""

from __future__ import annotations

import argparse
import json
import re
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarmsplit.runtime.processes import stop as stop_processes
from swarmsplit.world.summary import read_summary

PORT = 7447


def ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)


def netns_unavailable() -> str | None:
    """Why network namespaces cannot be made here, or None."""
    if sys.platform != "linux":
        return "network namespaces need Linux"
    probe = f"ssprobe{uuid.uuid4().hex[:6]}"
    try:
        r = ip("netns", "add", probe)
    except FileNotFoundError:
        return "the ip command (iproute2) is not installed"
    if r.returncode != 0:
        return f"cannot create a network namespace here: {r.stderr.strip()}"
    ip("netns", "del", probe)
    return None


@dataclass(frozen=True, slots=True)
class Hosts:
    """The two namespaces, their veth ends and addresses."""

    world_ns: str
    agent_ns: str
    world_dev: str
    agent_dev: str
    world_ip: str
    agent_ip: str


@contextmanager
def two_hosts() -> Iterator[Hosts]:
    """A world host and a robot host joined by a veth pair, deleted afterwards."""
    tag = uuid.uuid4().hex[:6]
    octet = int(tag[:2], 16) % 250 + 1
    h = Hosts(f"ssw{tag}", f"ssa{tag}", f"vw{tag}", f"va{tag}", f"10.213.{octet}.1", f"10.213.{octet}.2")
    steps = [
        ("netns", "add", h.world_ns),
        ("netns", "add", h.agent_ns),
        ("link", "add", h.world_dev, "type", "veth", "peer", "name", h.agent_dev),
        ("link", "set", h.world_dev, "netns", h.world_ns),
        ("link", "set", h.agent_dev, "netns", h.agent_ns),
        ("-n", h.world_ns, "addr", "add", f"{h.world_ip}/30", "dev", h.world_dev),
        ("-n", h.agent_ns, "addr", "add", f"{h.agent_ip}/30", "dev", h.agent_dev),
        ("-n", h.world_ns, "link", "set", h.world_dev, "up"),
        ("-n", h.agent_ns, "link", "set", h.agent_dev, "up"),
        ("-n", h.world_ns, "link", "set", "lo", "up"),
        ("-n", h.agent_ns, "link", "set", "lo", "up"),
    ]
    try:
        for step in steps:
            r = ip(*step)
            if r.returncode != 0:
                raise RuntimeError(f"ip {' '.join(step)}: {r.stderr.strip()}")
        yield h
    finally:
        ip("netns", "del", h.world_ns)
        ip("netns", "del", h.agent_ns)


def in_ns(ns: str, *args: str, module: str = "swarmsplit.tools.cli", log: Any = subprocess.PIPE) -> subprocess.Popen:
    """`python -m module args` inside namespace `ns`, in its own process group."""
    return subprocess.Popen(
        ["ip", "netns", "exec", ns, sys.executable, "-m", module, *args],
        stdin=subprocess.DEVNULL,
        stdout=log,
        stderr=log,
        start_new_session=True,
        cwd=str(Path(__file__).resolve().parents[2]),
    )


def stop(*procs: subprocess.Popen) -> None:
    """SIGTERM then SIGKILL each process group these started (by pid), and reap them."""
    stop_processes(procs, term_s=3.0, kill_s=3.0)


def set_link(h: Hosts, up: bool) -> None:
    r = ip("-n", h.agent_ns, "link", "set", h.agent_dev, "up" if up else "down")
    if r.returncode != 0:
        raise RuntimeError(f"ip link set {h.agent_dev}: {r.stderr.strip()}")


@dataclass(frozen=True, slots=True)
class Fault:
    """One way the network misbehaves."""

    name: str
    delay_ms: float = 0.0  # through the proxy
    jitter_ms: float = 0.0
    loss: float = 0.0
    partition_s: float | None = None  # the robot host's link down this long mid-run; inf: it never comes back
    proxy: bool = False

    @property
    def uses_proxy(self) -> bool:
        return self.proxy or bool(self.delay_ms or self.jitter_ms or self.loss)


CLEAN = Fault("clean")
FAULTS = (
    Fault("delay 20 +- 10 ms", delay_ms=20.0, jitter_ms=10.0),
    Fault("5 % loss", loss=0.05),
    Fault("delay 20 +- 10 ms, 5 % loss", delay_ms=20.0, jitter_ms=10.0, loss=0.05),
    Fault("3 s partition", partition_s=3.0),
    Fault("robot host never back", partition_s=float("inf")),
)


@dataclass(slots=True)
class Case:
    fault: Fault
    mode: str = "lockstep"
    robots: int = 4
    duration_s: float = 40.0
    reply_timeout_s: float = 0.5  # lockstep.reply_timeout_s
    world_timeout_s: float = 2.5  # the robots' --world-timeout-s
    seed: int = 0
    tls: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def run_case(
    h: Hosts, case: Case, out: Path, *, partition_after_s: float = 1.5, join_timeout_s: float = 60.0
) -> dict[str, Any]:
    """One run of `case` on the two hosts; its summary's numbers, how the robots ended, the agents' log.
    `case.extra["agent_tls"]`: the robots' TLS directory when it is not the world's (a stranger's authority)."""
    out.mkdir(parents=True, exist_ok=True)
    run_id = f"nf{uuid.uuid4().hex[:6]}"
    scheme = "tls" if case.tls else "tcp"
    listen = f"{scheme}/{h.world_ip}:{PORT}"
    target = f"{scheme}/{h.agent_ip}:{PORT}" if case.fault.uses_proxy else listen
    creds = out / "credentials"
    tls = ["--tls", str(case.tls)] if case.tls else []
    agent_tls = case.extra.get("agent_tls", case.tls)
    robot_tls = ["--tls", str(agent_tls)] if agent_tls else []
    world_log, agent_log = open(out / "world.log", "wb"), open(out / "agents.log", "wb")  # noqa: SIM115
    world = in_ns(
        h.world_ns,
        "world",
        "--listen",
        listen,
        "--robots",
        str(case.robots),
        "--duration",
        str(case.duration_s),
        "--seed",
        str(case.seed),
        "--run-id",
        run_id,
        "--out",
        str(out / "run"),
        "--quiet",
        "--credentials-dir",
        str(creds),
        "--mode",
        case.mode,
        "--set",
        f"lockstep.reply_timeout_s={case.reply_timeout_s}",
        "--set",
        f"lockstep.join_timeout_s={join_timeout_s}",
        *tls,
        log=world_log,
    )
    procs = [world]
    report: dict[str, Any] = {"fault": case.fault.name, "mode": case.mode}
    try:
        deadline = time.monotonic() + 30
        while not (creds / f"robot-{case.robots - 1}.json").exists():
            if time.monotonic() > deadline or world.poll() is not None:
                raise RuntimeError(f"the world did not start; see {out / 'world.log'}")
            time.sleep(0.05)
        if case.fault.uses_proxy:
            f = case.fault
            procs.append(
                in_ns(
                    h.agent_ns,
                    "--listen",
                    f"{h.agent_ip}:{PORT}",
                    "--to",
                    f"{h.world_ip}:{PORT}",
                    "--delay-ms",
                    str(f.delay_ms),
                    "--jitter-ms",
                    str(f.jitter_ms),
                    "--loss",
                    str(f.loss),
                    "--seed",
                    str(case.seed),
                    module="swarmsplit.tools.netlab.netproxy",
                    log=agent_log,
                )
            )
            _wait_listening(h.agent_ns, h.agent_ip, PORT)
        agents = in_ns(
            h.agent_ns,
            "agent",
            "--ids",
            f"0-{case.robots - 1}",
            "--run",
            run_id,
            "--connect",
            target,
            "--credentials-dir",
            str(creds),
            "--world-timeout-s",
            str(case.world_timeout_s),
            *robot_tls,
            log=agent_log,
        )
        procs.append(agents)
        if case.fault.partition_s is not None:
            rrd = out / "run" / "run.rrd"
            deadline = time.monotonic() + 60
            while not (rrd.exists() and rrd.stat().st_size > 0):  # the recording grows once the run is under way
                if time.monotonic() > deadline or world.poll() is not None:
                    raise RuntimeError(f"the run did not start; see {out / 'world.log'}")
                time.sleep(0.05)
            time.sleep(partition_after_s)
            set_link(h, up=False)
            report["partition_at_wall_s"] = partition_after_s
            if case.fault.partition_s != float("inf"):
                time.sleep(case.fault.partition_s)
                set_link(h, up=True)
        world.wait(timeout=600)
        agents.wait(timeout=30)
    finally:
        stop(*reversed(procs))
        world_log.close()
        agent_log.close()
        if case.fault.partition_s is not None:
            set_link(h, up=True)  # a robot host that never came back does come back for the next case
    report |= {
        "world_exit": world.returncode,
        "agents_exit": agents.returncode,
        "agent_reasons": agent_reasons((out / "agents.log").read_text(errors="replace")),
    }
    try:
        s = read_summary(out / "run")
    except (OSError, ValueError):  # the world gave up before the run began (robots that never joined)
        return report | {"completed": False, "ticks": 0}
    longest = s.tick_wall_max_ms if s.tick_wall_max_ms is not None else s.tick_period_error_max_ms
    report |= {
        "completed": s.completed,
        "ticks": s.ticks,
        "ticks_planned": int(round(case.duration_s / s.dt)),
        "wall_s": s.wall_s,
        "missed_commands": s.missed_commands,
        "watchdog_stops": s.watchdog_stops,
        "late_replies": s.late_replies,
        "robots_lost": s.robots_lost,
        "longest_tick_ms": longest,
    }
    return report


def agent_reasons(log: str) -> list[str]:
    """How the robot processes ended, from their last lines ("agent 3: run ended; 625 ticks, 0 rejected"),
    with how many ended that way."""
    counts: dict[str, int] = {}
    for m in re.finditer(r"^agent \d+: (.+?)(?:; \d+ ticks, \d+ rejected)?$", log, flags=re.MULTILINE):
        if "CPU" in m.group(1):
            continue  # the cpu report line
        counts[m.group(1)] = counts.get(m.group(1), 0) + 1
    return [f"{n} x {reason}" for reason, n in sorted(counts.items())]


def _wait_listening(ns: str, host: str, port: int, timeout_s: float = 20.0) -> None:
    code = f"import socket,sys; s=socket.socket(); s.settimeout(0.5); sys.exit(s.connect_ex(({host!r},{port})))"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        r = subprocess.run(["ip", "netns", "exec", ns, sys.executable, "-c", code], capture_output=True, timeout=10)
        if r.returncode == 0:
            return
        time.sleep(0.1)
    raise RuntimeError(f"nothing listens on {host}:{port} in {ns}")


def same_trajectory(a: Path, b: Path) -> bool:
    """Are two runs' trajectories (every array of trajectory.npz) bit-identical?"""
    import numpy as np

    ta, tb = np.load(a / "trajectory.npz"), np.load(b / "trajectory.npz")
    return sorted(ta.files) == sorted(tb.files) and all(np.array_equal(ta[k], tb[k]) for k in ta.files)


# --------------------------------------------------------------------------- capture (TLS check)


def capture(dev: str, seconds: float, out: Path) -> int:
    """Every frame seen on `dev` for `seconds` or until SIGTERM (a raw AF_PACKET socket; run inside the
    namespace), appended to `out`; returns the bytes captured."""
    stopped: list[int] = []
    signal.signal(signal.SIGTERM, lambda signum, _frame: stopped.append(signum))  # end now, keep what was seen
    s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(0x0003))
    s.bind((dev, 0))
    s.settimeout(0.2)
    total = 0
    deadline = time.monotonic() + seconds
    with open(out, "ab") as f:
        while time.monotonic() < deadline and not stopped:
            try:
                frame = s.recv(65535)
            except TimeoutError:
                continue
            f.write(frame)
            total += len(frame)
    return total


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m swarmsplit.tools.netlab.netfaults", description=__doc__.split("\n\n")[0]
    )
    sub = p.add_subparsers(dest="command")
    c = sub.add_parser("capture", help="(inside a namespace) capture a device's frames to a file")
    c.add_argument("--dev", required=True)
    c.add_argument("--seconds", type=float, required=True)
    c.add_argument("--out", type=Path, required=True)
    p.add_argument("--out", type=Path, default=Path("netfaults"), help="where the runs go (default: netfaults)")
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--duration", type=float, default=40.0, help="simulated seconds per run (default: 40)")
    args = p.parse_args(argv)
    if args.command == "capture":
        print(capture(args.dev, args.seconds, args.out))
        return 0
    reason = netns_unavailable()
    if reason:
        print(f"python -m swarmsplit.tools.netlab.netfaults: {reason}", file=sys.stderr)
        return 2
    rows = []
    with two_hosts() as h:
        for mode in ("lockstep", "realtime"):
            for timeouts in ("default", "wan"):
                wan = timeouts == "wan"
                cleans: dict[float, Path] = {}
                for fault in FAULTS:
                    # a lockstep run over a clean veth is fast: a partition needs a long one to fall inside it
                    duration = args.duration * (8 if mode == "lockstep" and fault.partition_s else 1)
                    base = dict(
                        mode=mode,
                        robots=args.robots,
                        duration_s=duration,
                        reply_timeout_s=10.0 if wan else 0.5,
                        world_timeout_s=15.0 if wan else 2.5,
                    )
                    where = args.out / mode / timeouts
                    if duration not in cleans:
                        cleans[duration] = where / f"clean-{duration:g}s"
                        r = run_case(h, Case(CLEAN, **base), cleans[duration])
                        rows.append(r | {"timeouts": timeouts, "identical": "-"})
                    d = where / fault.name.replace(" ", "_").replace("%", "pct").replace("+-", "pm")
                    r = run_case(h, Case(fault, **base), d) | {"timeouts": timeouts}
                    ok = (d / "run" / "trajectory.npz").exists() and same_trajectory(
                        cleans[duration] / "run", d / "run"
                    )
                    r["identical"] = ("yes" if ok else "no") if mode == "lockstep" else "-"
                    rows.append(r)
                    print(f"{mode} {timeouts} {fault.name}: {r['ticks']}/{r['ticks_planned']} ticks", file=sys.stderr)
    (args.out / "netfaults.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(format_rows(rows))
    return 0


def format_rows(rows: list[dict[str, Any]]) -> str:
    head = (
        "| mode | timeouts | fault | ticks | longest stall (s) | wall (s) | missed commands | watchdog stops | "
        "robots lost | robots ended | trajectory = clean |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        ended = "; ".join(r["agent_reasons"]) or f"exit {r['agents_exit']}"
        stall = (r["longest_tick_ms"] or 0) / 1000
        lines.append(
            f"| {r['mode']} | {r['timeouts']} | {r['fault']} | {r['ticks']}/{r['ticks_planned']} | "
            f"{stall:.2f} | {r['wall_s']:.1f} | {r['missed_commands']} | {r['watchdog_stops']} | "
            f"{len(r['robots_lost'] or [])} | {ended} | {r['identical']} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
