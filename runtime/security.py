"""Per-run credentials and the access control that lets robot i speak only for itself.

The world's zenoh session (router mode) authenticates every session with a user name and password
(`transport/auth/usrpwd`) and enforces an access-control list whose default is deny. Robot i (user
`robot-<i>`) may only:

    publish  on swarmsplit/<run>/robot/<i>/tx and .../view
    subscribe to swarmsplit/<run>/robot/<i>/rx and swarmsplit/<run>/control
    declare  its liveliness token swarmsplit/<run>/alive/robot/<i>, and watch the world's token

Everything else (other robots' keys, the world's keys) is denied. Secrets live only in files made
readable by their owner alone (0600); command lines, logs, recordings and summaries carry paths, never
passwords. TLS for real networks is a zenoh configuration matter (`--zenoh-config`, see
docs/architecture.md).
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmsplit.bus_schema.keys import Keys

WORLD_USER = "world"


def robot_user(robot_id: int) -> str:
    return f"robot-{int(robot_id)}"


@dataclass(frozen=True, slots=True)
class Credentials:
    user: str
    password: str

    def __repr__(self) -> str:  # never print a password by accident
        return f"Credentials(user={self.user!r}, password=<hidden>)"


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)


def credentials_path(directory: Path, user: str) -> Path:
    return Path(directory) / f"{user}.json"


def load_credentials(path: str | Path) -> Credentials:
    """A credentials file written by `ensure_credentials` (JSON with user and password)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
        return Credentials(str(data["user"]), str(data["password"]))
    except FileNotFoundError:
        raise ValueError(f"{p}: no such credentials file") from None
    except (ValueError, KeyError, TypeError):
        raise ValueError(f"{p}: not a credentials file (JSON with user and password)") from None


def ensure_credentials(directory: str | Path, robots: int) -> dict[str, Credentials]:
    """Credentials of the world and of robots 0..robots-1 in `directory`, generating the missing ones."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    out = {}
    for user in [WORLD_USER, *(robot_user(i) for i in range(robots))]:
        path = credentials_path(d, user)
        if not path.exists():
            _write_private(path, json.dumps({"user": user, "password": secrets.token_urlsafe(24)}))
        out[user] = load_credentials(path)
    return out


def acl(keys: Keys, robots: int) -> dict[str, Any]:
    """The access-control block of the world's zenoh configuration."""
    rules, subjects, policies = [], [], []
    for i in range(robots):
        user = robot_user(i)
        mine = [
            {
                "id": f"{user}-tx",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["put"],
                "key_exprs": [keys.tx(i), keys.view(i)],
            },
            # the world's subscriber on my tx key must reach my publisher, or zenoh never sends my puts
            {
                "id": f"{user}-tx-sub",
                "permission": "allow",
                "flows": ["egress"],
                "messages": ["declare_subscriber"],
                "key_exprs": [keys.tx(i), keys.view(i)],
            },
            {
                "id": f"{user}-sub",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["declare_subscriber"],
                "key_exprs": [keys.rx(i), keys.control],
            },
            {
                "id": f"{user}-rx",
                "permission": "allow",
                "flows": ["egress"],
                "messages": ["put"],
                "key_exprs": [keys.rx(i), keys.control],
            },
            {
                "id": f"{user}-token",
                "permission": "allow",
                "flows": ["ingress", "egress"],
                "messages": ["liveliness_token"],
                "key_exprs": [keys.alive_robot(i), keys.alive_world],
            },
            {
                "id": f"{user}-watch",
                "permission": "allow",
                "flows": ["ingress", "egress"],
                "messages": ["declare_liveliness_subscriber"],
                "key_exprs": [keys.alive_world],
            },
        ]
        rules.extend(mine)
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"rules": [r["id"] for r in mine], "subjects": [user]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def secure_world(conf: Any, *, keys: Keys, robots: int, directory: str | Path) -> Path:
    """Turn on authentication and access control in the world's zenoh config; returns the dictionary file."""
    creds = ensure_credentials(directory, robots)
    dictionary = Path(directory) / "dictionary.txt"
    _write_private(dictionary, "".join(f"{c.user}:{c.password}\n" for u, c in creds.items() if u != WORLD_USER))
    world = creds[WORLD_USER]
    conf.insert_json5(
        "transport/auth/usrpwd",
        json.dumps({"user": world.user, "password": world.password, "dictionary_file": str(dictionary)}),
    )
    conf.insert_json5("access_control", json.dumps(acl(keys, robots)))
    return dictionary


def authenticate(conf: Any, creds: Credentials) -> None:
    """Make a client session log in with these credentials."""
    conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": creds.user, "password": creds.password}))
