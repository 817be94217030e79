"""Where a run's robot processes run: here (one subprocess each), or on the workers of a Dask cluster
(`swarmsplit run --dask ADDRESS`).

On a cluster each worker gets one task that starts the robot processes assigned to it (contiguous blocks of
ids, one block a worker) and waits for them. The task carries only the credentials of its own robots (and the
bus's CA certificate with --tls), as text: they travel over the cluster's own comms, encrypted where the
cluster is (a `tls://` scheduler with Dask's TLS configuration), and the worker writes them into a private
temporary directory (0700, files 0600) that it deletes when its robots have exited. The robots connect to the
world's zenoh endpoint, which must be reachable from the workers (`--listen tcp/<address of this host>:PORT`
for workers on other hosts).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarmsplit.agents.process import agent_id, spawn_agent
from swarmsplit.runtime.processes import stop
from swarmsplit.runtime.typed_toml import ConfigError

AGENT_EXIT_GRACE_S = 3.0  # a robot exits by itself on the world's `end`; after this it is stopped
CLUSTER_GRACE_S = 10.0  # ... and, on a cluster, this much longer: its worker reports back over the network
LOG_TAIL_BYTES = 4000  # of each worker's robots' log, brought back with their exit codes


@dataclass
class LocalRobots:
    """One subprocess per robot on this machine, logging into `log`."""

    procs: list[subprocess.Popen] = field(default_factory=list)

    def start(self, ids: list[int], *, log: Any, credentials: dict[int, Path | None], **robot: Any) -> None:
        self.procs += [spawn_agent(i, log=log, credentials=credentials.get(i), **robot) for i in ids]

    def stop(self) -> None:
        """Wait for the robots to exit (they do on the world's `end`), then stop those that do not."""
        stop(self.procs, grace_s=AGENT_EXIT_GRACE_S)

    def agents(self) -> list[dict[str, Any]]:
        return [{"id": agent_id(p), "pid": p.pid, "exit_code": p.returncode} for p in self.procs]

    def why_missing(self, _missing: list[int], log_path: Path) -> str:
        dead = {agent_id(p): p.returncode for p in self.procs if p.poll() is not None}
        return (f"; exited early (id: code): {dead}" if dead else "") + f"; see {log_path}"


def run_robots_here(ids: list[int], robot: dict[str, Any], secrets: dict[int, str], ca_pem: str | None) -> dict:
    """A Dask worker's task: start robots `ids` with the credentials in `secrets` (id -> the file's text) and
    wait for them; their exit codes and pids, and the tail of their log."""
    import socket

    home = Path(tempfile.mkdtemp(prefix="swarmsplit-robots-"))  # 0700
    procs: list[subprocess.Popen] = []
    try:
        extra = list(robot.pop("extra", None) or [])
        if ca_pem is not None:
            (home / "tls").mkdir(mode=0o700)
            (home / "tls" / "ca.pem").write_text(ca_pem)
            extra += ["--tls", str(home / "tls")]
        with open(home / "robots.log", "ab") as log:
            for i in ids:
                cred = None
                if i in secrets:
                    cred = home / f"robot-{i}.json"
                    fd = os.open(cred, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
                    with os.fdopen(fd, "w") as f:
                        f.write(secrets[i])
                procs.append(spawn_agent(i, log=log, credentials=cred, extra=extra, **robot))
            codes = {agent_id(p): p.wait() for p in procs}  # each exits on the world's end, or when it goes
        tail = (home / "robots.log").read_bytes()[-LOG_TAIL_BYTES:].decode(errors="replace")
        return {
            "host": socket.gethostname(),
            "exit_codes": codes,
            "pids": {agent_id(p): p.pid for p in procs},
            "log_tail": tail,
        }
    finally:
        stop(procs)  # nothing is left behind on a worker, even when the task is cancelled
        shutil.rmtree(home, ignore_errors=True)


class DaskRobots:
    """The run's robots on the workers of the Dask cluster at `address`, a block of ids on each."""

    def __init__(self, address: str) -> None:
        try:
            from dask.distributed import Client
        except ImportError:
            raise ConfigError('--dask needs Dask distributed: pip install -e ".[dask]"') from None
        try:
            self.client = Client(address, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"--dask {address}: no Dask scheduler there ({exc})") from None
        self.address = address
        self.workers = sorted(self.client.scheduler_info()["workers"])
        if not self.workers:
            self.client.close()
            raise ConfigError(f"--dask {address}: the cluster has no workers")
        self.placed: dict[int, str] = {}  # robot id -> worker address
        self.futures: dict[str, Any] = {}
        self.results: dict[str, dict[str, Any]] = {}
        self.warnings: list[str] = []
        self.log: Any = None

    def encrypted(self) -> bool:
        return self.address.startswith("tls://")

    def start(self, ids: list[int], *, log: Any, credentials: dict[int, Path | None], **robot: Any) -> None:
        """Submit one task a worker for its block of ids; each carries only its robots' credentials."""
        self.log = log
        if any(credentials.values()) and not self.encrypted():
            self.warnings.append(
                f"the robots' credentials went to the workers over {self.address}, which is not "
                "encrypted (a tls:// scheduler keeps them private)"
            )
        ca_pem = None
        extra = list(robot.pop("extra", None) or [])
        if "--tls" in extra:  # the bus's CA goes with the task; the worker writes its own copy
            tls_dir = Path(extra[extra.index("--tls") + 1])
            ca_pem = (tls_dir / "ca.pem").read_text()
            del extra[extra.index("--tls") : extra.index("--tls") + 2]
        size = -(-len(ids) // len(self.workers))
        blocks = [ids[k : k + size] for k in range(0, len(ids), size)]
        for worker, block in zip(self.workers, blocks, strict=False):
            secrets = {i: credentials[i].read_text() for i in block if credentials.get(i)}
            self.placed.update(dict.fromkeys(block, worker))
            self.futures[worker] = self.client.submit(
                run_robots_here,
                block,
                {**robot, "extra": extra, "own_session": True},
                secrets,
                ca_pem,
                workers=[worker],
                allow_other_workers=False,
                pure=False,
                key=f"robots-{robot['run_id']}-{worker}",
            )

    def stop(self) -> None:
        """Wait for every worker's robots to exit (after the world's `end`), then cancel what is left."""
        import time

        deadline = time.monotonic() + AGENT_EXIT_GRACE_S + CLUSTER_GRACE_S
        for worker, fut in self.futures.items():
            try:
                self.results[worker] = fut.result(timeout=max(0.1, deadline - time.monotonic()))
            except TimeoutError:
                pass
            except Exception as exc:  # the task failed on its worker: said in the summary, not raised
                self.results[worker] = {"error": repr(exc)}
        self.client.cancel([f for f in self.futures.values() if not f.done()])
        self.client.close()
        for worker, res in self.results.items():  # what each worker's robots said, in the run's agents.log
            if self.log is not None:
                self.log.write(f"--- robots on worker {worker} ({res.get('host', '?')}):\n".encode())
                self.log.write((res.get("log_tail") or res.get("error", "")).encode() + b"\n")

    def agents(self) -> list[dict[str, Any]]:
        out = []
        for rid, worker in sorted(self.placed.items()):
            res = self.results.get(worker, {})
            out.append(
                {
                    "id": rid,
                    "worker": worker,
                    "host": res.get("host"),
                    "pid": res.get("pids", {}).get(rid),
                    "exit_code": res.get("exit_codes", {}).get(rid),
                }
            )
        return out

    def why_missing(self, missing: list[int], _log_path: Path) -> str:
        where: dict[str, list[int]] = {}
        for rid in missing:
            where.setdefault(self.placed.get(rid, "?"), []).append(rid)
        said = "; ".join(f"robots {ids} placed on worker {w}" for w, ids in where.items())
        failed = []
        for w in where:
            fut = self.futures.get(w)
            if fut is not None and fut.status == "error":
                failed.append(f"its task failed on {w}: {fut.exception()!r}")
            elif fut is not None and fut.status == "finished":
                tail = fut.result().get("log_tail", "").strip().splitlines()[-3:]
                failed.append(f"its robots on {w} exited: {' / '.join(tail)}")
        return f"; {said}" + (f"; {'; '.join(failed)}" if failed else "")
