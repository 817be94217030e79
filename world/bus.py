"""The world's side of a distributed run: its zenoh session, the robots joining, its event loop.

The world opens the session the robots connect to (router mode, listening on loopback by default: no separate
router is needed), with per-robot credentials and a default-deny access-control list (runtime/security.py);
or it joins an existing router (`connect`), whose own configuration then does both.
`swarmsplit run`, `swarmsplit world` and `swarmsplit bench` all stand their world up through here, then run
the world loop (world/loop.py) until the end of the run.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from swarmsplit.bus_schema.keys import Keys
from swarmsplit.runtime.security import credentials_path, robot_user, secure_world
from swarmsplit.runtime.zenoh_session import BusError, Declared, free_tcp_port, make_config, open_session
from swarmsplit.world.links import Codec, ZenohWorldLink


class WorldError(RuntimeError):
    """A world that could not start or complete; the message says why."""


@dataclass(slots=True)
class WorldBus:
    """The world's open session, its link to the robots, and where they connect."""

    bus: Declared
    link: ZenohWorldLink
    endpoint: str
    credentials_dir: Path | None  # robot i logs in with credentials_dir / robot-<i>.json
    _own_credentials: bool = False

    def robot_credentials(self, robot_id: int) -> Path | None:
        return credentials_path(self.credentials_dir, robot_user(robot_id)) if self.credentials_dir else None

    def close(self) -> None:
        """Undeclare everything, close the session, and delete credentials generated for this run alone."""
        self.bus.close()
        if self._own_credentials and self.credentials_dir is not None:
            shutil.rmtree(self.credentials_dir, ignore_errors=True)


def open_world_bus(
    keys: Keys,
    robots: int,
    *,
    listen: str | None = None,
    connect: str | None = None,
    secure: bool = True,
    credentials_dir: Path | None = None,
    zenoh_config: str | None = None,
    codec: Codec | None = None,
    tls_dir: str | Path | None = None,
) -> WorldBus:
    """The world's session: a router on `listen` (default: a free loopback port) with credentials and access
    control unless `secure` is off, or a client of the router at `connect`."""
    from swarmsplit.world.sim import warm_up

    warm_up()  # compile the world's kernels now, not in the first tick, while robots would time out waiting
    if connect:
        # an existing router carries the bus; its own configuration does authentication and access control
        # (runtime.security.acl gives the list to put there)
        endpoint = connect
        conf = make_config(mode="client", connect=[endpoint], config_file=zenoh_config, tls_dir=tls_dir)
    else:
        endpoint = listen or f"{'tls' if tls_dir else 'tcp'}/127.0.0.1:{free_tcp_port()}"
        conf = make_config(mode="router", listen=[endpoint], config_file=zenoh_config, tls_dir=tls_dir)
    own = False
    if secure and not connect:
        own = credentials_dir is None
        if own:
            credentials_dir = Path(tempfile.mkdtemp(prefix="swarmsplit-credentials-"))
        secure_world(conf, keys=keys, robots=robots, directory=credentials_dir)
    else:
        credentials_dir = None
    try:
        bus = open_session(conf)
    except BusError as exc:
        if own and credentials_dir is not None:
            shutil.rmtree(credentials_dir, ignore_errors=True)
        raise WorldError(f"cannot open the world's zenoh session on {endpoint}: {exc}") from None
    link = ZenohWorldLink(bus, keys, robots, codec=codec)
    return WorldBus(bus, link, endpoint, credentials_dir, own)


def wait_for_robots(
    link: ZenohWorldLink,
    timeout_s: float,
    *,
    should_stop: Callable[[], bool] | None = None,
    why_missing: Callable[[list[int]], str] = lambda _: "",
) -> None:
    """Wait for every robot's liveliness token; `WorldError` naming the missing ids when they do not come."""
    missing = link.wait_for_robots(timeout_s, should_stop=should_stop)
    if missing and not (should_stop is not None and should_stop()):
        raise WorldError(f"robots {missing} did not join within {timeout_s:g} s{why_missing(missing)}")
