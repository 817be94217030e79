"""TLS on the bus between hosts: a certificate authority for a run, and the zenoh configuration that uses it.

`--tls DIR` on `run`, `world` and `agent` turns every endpoint into TLS (`tls/HOST:PORT`): robots check the
world's certificate against DIR/ca.pem, and the world (the listener) presents DIR/world.pem with its key. A
robot's host needs only ca.pem. `swarmsplit certs DIR --host ADDRESS` makes the four files with openssl: the
authority and a world certificate for the addresses the robots will connect to (TLS checks the name).
Authentication and access control (runtime/security.py) stay as they are, now inside the encrypted link.
"""

from __future__ import annotations

import ipaddress
import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from swarmsplit.runtime.typed_toml import ConfigError, output_dir

CA, CA_KEY, CERT, KEY = "ca.pem", "ca-key.pem", "world.pem", "world-key.pem"
DAYS = 365


def _openssl() -> str:
    exe = shutil.which("openssl")
    if exe is None:
        raise ConfigError("swarmsplit certs needs the openssl command: apt-get install openssl")
    return exe


def make_certificates(directory: str | Path, hosts: Sequence[str], *, days: int = DAYS) -> list[Path]:
    """A new authority and a world certificate for `hosts` (IP addresses or names) in `directory`; keys 0600."""
    if not hosts:
        raise ConfigError("--host: give at least one address or name the robots will connect to")
    sans = []
    for h in hosts:
        try:
            sans.append(f"IP:{ipaddress.ip_address(h)}")
        except ValueError:
            if not h or any(c in h for c in ",= /\\"):
                raise ConfigError(f"--host {h!r}: not an IP address or a host name") from None
            sans.append(f"DNS:{h}")
    d = output_dir(directory, flag="DIR")
    exe = _openssl()
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    with tempfile.TemporaryDirectory(prefix="swarmsplit-certs-") as tmp:
        csr, ext = Path(tmp) / "world.csr", Path(tmp) / "ext.cnf"
        ext.write_text(
            f"subjectAltName={','.join(sans)}\nbasicConstraints=CA:FALSE\n"
            "keyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth\n"
        )
        steps = [
            [
                exe,
                "req",
                "-x509",
                *ec,
                "-keyout",
                str(d / CA_KEY),
                "-out",
                str(d / CA),
                "-days",
                str(days),
                "-subj",
                "/CN=swarmsplit run authority",
            ],
            [exe, "req", *ec, "-keyout", str(d / KEY), "-out", str(csr), "-subj", "/CN=swarmsplit world"],
            [
                exe,
                "x509",
                "-req",
                "-in",
                str(csr),
                "-CA",
                str(d / CA),
                "-CAkey",
                str(d / CA_KEY),
                "-CAcreateserial",
                "-CAserial",
                str(Path(tmp) / "ca.srl"),
                "-out",
                str(d / CERT),
                "-days",
                str(days),
                "-extfile",
                str(ext),
            ],
        ]
        for cmd in steps:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
            if r.returncode != 0:
                raise ConfigError(f"openssl {cmd[1]}: {r.stderr.strip().splitlines()[-1:]}")
    for key in (CA_KEY, KEY):
        os.chmod(d / key, 0o600)
    return [d / f for f in (CA, CA_KEY, CERT, KEY)]


def check_tls_dir(directory: str | Path, *, listening: bool) -> Path:
    """The directory, with the files this process needs (a listener: its certificate and key too)."""
    d = Path(directory)
    need = [CA, CERT, KEY] if listening else [CA]
    missing = [f for f in need if not (d / f).is_file()]
    if missing:
        raise ConfigError(f"--tls {d}: missing {', '.join(missing)} (swarmsplit certs {d} --host ADDRESS makes them)")
    return d


def check_endpoints(endpoints: Sequence[str], *, tls: bool) -> None:
    """With --tls every endpoint is tls/HOST:PORT: a plain tcp/ one would silently bypass the encryption."""
    if not tls:
        return
    plain = [e for e in endpoints if not e.startswith("tls/")]
    if plain:
        raise ConfigError(f"--tls: endpoint {plain[0]} is not encrypted; write it as tls/HOST:PORT")


def apply_tls(conf: Any, directory: str | Path, *, listening: bool) -> None:
    """Put the TLS files into a zenoh configuration (transport/link/tls)."""
    d = check_tls_dir(directory, listening=listening).resolve()
    tls: dict[str, Any] = {"root_ca_certificate": str(d / CA)}
    if listening:
        tls |= {"listen_certificate": str(d / CERT), "listen_private_key": str(d / KEY)}
    conf.insert_json5("transport/link/tls", json.dumps(tls))
