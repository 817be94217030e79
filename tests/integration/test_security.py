"""Per-robot credentials and access control on the world's zenoh session."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest

from swarmsplit.bus_schema.keys import Keys
from swarmsplit.bus_schema.messages import SCHEMA_VERSION
from swarmsplit.runtime.security import Credentials, authenticate, load_credentials
from swarmsplit.runtime.zenoh_session import free_tcp_port, make_config
from tests.conftest import descendants, wait_until

pytestmark = pytest.mark.timeout(180)


def _client(endpoint: str, creds: Credentials | None):
    import zenoh

    conf = make_config(mode="client", connect=[endpoint])
    if creds is not None:
        authenticate(conf, creds)
    return zenoh.open(conf)


@pytest.fixture
def secure_run(cli, tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    creds = tmp_path / "credentials"
    out = tmp_path / "run"
    world = cli.start(
        "world",
        "--listen",
        endpoint,
        "--robots",
        "6",
        "--duration",
        "120",
        "--run-id",
        "sec",
        "--out",
        str(out),
        "--quiet",
        "--credentials-dir",
        str(creds),
    )
    assert wait_until(lambda: (creds / "robot-5.json").exists(), timeout=30)
    agents = cli.start("agent", "--ids", "0-5", "--run", "sec", "--connect", endpoint, "--credentials-dir", str(creds))
    # once the recording has grown the run is under way: every process of it is up
    assert wait_until(lambda: (out / "run.rrd").exists() and (out / "run.rrd").stat().st_size > 50_000, timeout=30)
    cmdlines = process_texts([world.pid, agents.pid, *descendants(agents.pid)])
    assert len(cmdlines) == 16  # the world, the launcher of the robots and the six robots: command line, environment
    return endpoint, creds, out, world, agents, cmdlines


def process_texts(pids: list[int]) -> list[bytes]:
    """Every process's command line and environment, as the kernel shows them to anyone who may look."""
    return [Path(f"/proc/{pid}/{what}").read_bytes() for pid in pids for what in ("cmdline", "environ")]


def recording_data(rrd: Path) -> bytes:
    """Every chunk of a recording read back with the rerun SDK, each column's data whole: the Arrow IPC bytes of
    each chunk's record batch (no printer shortening long values)."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    out, rows = [], 0
    for chunk in RrdReader(rrd).stream():
        batch = chunk.to_record_batch()
        rows += batch.num_rows
        sink = pa.BufferOutputStream()
        with pa.ipc.new_stream(sink, batch.schema) as writer:
            writer.write_batch(batch)
        out.append(sink.getvalue().to_pybytes())
    assert rows > 1000, f"{rrd}: {rows} rows read back"
    return b"".join(out)


def test_robot_3_cannot_read_robot_5s_rx_nor_publish_on_robot_5s_tx(secure_run):
    endpoint, creds, out, world, agents, _cmdlines = secure_run
    keys = Keys("sec")
    session = _client(endpoint, load_credentials(creds / "robot-3.json"))
    got_5, got_3 = [], []
    try:
        subs = [
            session.declare_subscriber(keys.rx(5), lambda s: got_5.append(1)),
            session.declare_subscriber(keys.rx(3), lambda s: got_3.append(1)),
        ]
        spoof = msgpack.packb(
            {
                "v": SCHEMA_VERSION,
                "k": "tx",
                "id": 5,
                "tick": 0,
                "wl": 60.0,
                "wr": -60.0,
                "p": {"c": 0.0, "w": 0.0, "a": [1.0, 0.0], "b": [], "l": -1},
            }
        )
        pub5 = session.declare_publisher(keys.tx(5))
        pub3 = session.declare_publisher(keys.tx(3))
        for _ in range(200):
            pub5.put(spoof)
            time.sleep(0.005)
        pub3.put(b"not a message")  # its own key: allowed through, and rejected by the decoder
        time.sleep(1.0)
        for d in (*subs, pub5, pub3):
            d.undeclare()
    finally:
        session.close()
    assert got_5 == []  # robot 5's rx never reached robot 3's credentials
    assert got_3  # while its own did: the session itself worked
    world.wait(timeout=120)
    agents.wait(timeout=20)
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["missed_commands"] == 0
    assert s["rejected_messages"] == 1  # only the garbage on robot 3's own key reached the world


def test_wrong_or_missing_credentials_cannot_connect(secure_run):
    endpoint, creds, _out, _world, _agents, _cmdlines = secure_run
    good = load_credentials(creds / "robot-3.json")
    with pytest.raises(Exception, match=r"(?i)unable to connect"):
        _client(endpoint, Credentials(good.user, good.password + "x"))
    with pytest.raises(Exception, match=r"(?i)unable to connect"):
        _client(endpoint, None)


def test_an_agent_without_credentials_cannot_join(cli, secure_run):
    endpoint, _creds, _out, _world, _agents, _cmdlines = secure_run
    r = cli.run("agent", "--id", "2", "--run", "sec", "--connect", endpoint, timeout=60)
    assert r.returncode == 5
    assert "cannot join the world" in r.stderr


def test_secrets_never_appear_in_outputs_logs_recordings_command_lines_or_environments(secure_run):
    _endpoint, creds, out, world, agents, cmdlines = secure_run
    world.wait(timeout=120)
    agents.wait(timeout=20)
    secrets = [load_credentials(p).password for p in creds.glob("*.json")]
    assert len(secrets) == 7
    blobs = [p.read_bytes() for p in out.iterdir() if p.is_file()]
    blobs += [world.stdout.read(), world.stderr.read(), agents.stdout.read(), agents.stderr.read(), *cmdlines]
    traj = np.load(out / "trajectory.npz")  # compressed on disk: read every array decompressed
    blobs += [traj[k].tobytes() for k in traj.files]
    data = recording_data(out / "run.rrd")
    assert b"sim_time" in data  # the recording's columns, decoded
    blobs.append(data)
    for secret in secrets:
        assert all(secret.encode() not in b for b in blobs)
    assert all((p.stat().st_mode & 0o077) == 0 for p in creds.iterdir())


def test_a_runs_own_credentials_stay_in_a_private_directory_that_goes_with_the_run(cli, tmp_path):
    out = tmp_path / "run"
    run = cli.start("run", "--robots", "3", "--duration", "200", "--out", str(out), "--quiet")

    def started() -> bool:  # three robots, each past its exec (until then a child shows its parent's command line)
        kids = descendants(run.pid)
        return len(kids) == 3 and all(b"--credentials" in _cmdline(pid) for pid in kids)

    assert wait_until(started, timeout=60)
    robots = descendants(run.pid)
    cli.extra_pids.extend(robots)
    args = [_cmdline(pid).split(b"\0") for pid in robots]
    files = [Path(a[a.index(b"--credentials") + 1].decode()) for a in args]  # a path, never the password
    where = files[0].parent
    assert {f.parent for f in files} == {where} and where.name.startswith("swarmsplit-credentials-")
    assert (where.stat().st_mode & 0o077) == 0 and all((f.stat().st_mode & 0o077) == 0 for f in where.iterdir())
    secrets = [load_credentials(f).password for f in where.glob("*.json")]
    assert len(secrets) == 4  # the world's and each robot's
    texts = process_texts([run.pid, *robots])
    assert wait_until(lambda: (out / "run.rrd").exists() and (out / "run.rrd").stat().st_size > 200_000, timeout=60)
    os.kill(run.pid, signal.SIGINT)  # the run ends early; what it leaves is checked all the same
    assert run.wait(timeout=60) == 130
    assert not where.exists()  # the credentials went with the run
    blobs = [*texts, run.stdout.read(), run.stderr.read(), recording_data(out / "run.rrd")]
    blobs += [p.read_bytes() for p in out.iterdir() if p.is_file()]
    for secret in secrets:
        assert all(secret.encode() not in b for b in blobs)


def _cmdline(pid: int) -> bytes:
    """A process's command line (Linux: /proc/PID/cmdline), empty once it is gone."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""
