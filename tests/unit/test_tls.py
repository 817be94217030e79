"""TLS on the bus: the certificates `swarmsplit certs` makes, and the configuration --tls builds."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from swarmsplit.runtime.tls import CA, CERT, KEY, check_endpoints, make_certificates
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.runtime.zenoh_session import make_config

needs_openssl = pytest.mark.skipif(shutil.which("openssl") is None, reason="no openssl command here")


@needs_openssl
def test_the_world_certificate_names_the_hosts_and_comes_from_the_authority(tmp_path):
    files = make_certificates(tmp_path, ["10.0.0.1", "world.local"])
    assert [f.name for f in files] == ["ca.pem", "ca-key.pem", "world.pem", "world-key.pem"]
    text = subprocess.run(
        ["openssl", "x509", "-in", str(tmp_path / CERT), "-noout", "-text"], capture_output=True, text=True, check=True
    ).stdout
    assert "IP Address:10.0.0.1" in text and "DNS:world.local" in text
    ok = subprocess.run(["openssl", "verify", "-CAfile", str(tmp_path / CA), str(tmp_path / CERT)], capture_output=True)
    assert ok.returncode == 0
    assert (tmp_path / KEY).stat().st_mode & 0o777 == 0o600


@needs_openssl
def test_tls_sets_the_authority_for_a_client_and_the_certificate_for_a_listener(tmp_path):
    make_certificates(tmp_path, ["127.0.0.1"])
    client = make_config(mode="client", connect=["tls/127.0.0.1:7447"], tls_dir=tmp_path)
    router = make_config(mode="router", listen=["tls/127.0.0.1:7447"], tls_dir=tmp_path)
    assert str(tmp_path / CA) in client.get_json("transport/link/tls/root_ca_certificate")
    assert client.get_json("transport/link/tls/listen_certificate") == "null"
    assert str(tmp_path / CERT) in router.get_json("transport/link/tls/listen_certificate")


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda d: make_certificates(d, []), "--host: give at least one"),
        (lambda d: make_certificates(d, ["a b"]), "not an IP address or a host name"),
        (lambda d: check_endpoints(["tcp/1.2.3.4:7447"], tls=True), "is not encrypted"),
        (lambda d: make_config(mode="client", connect=["tls/1.2.3.4:7447"], tls_dir=d), "missing ca.pem"),
        (lambda d: make_config(mode="router", listen=["tcp/1.2.3.4:7447"], tls_dir=d), "is not encrypted"),
    ],
)
def test_a_bad_tls_setting_is_a_clear_error(tmp_path, call, message):
    with pytest.raises(ConfigError, match=message):
        call(tmp_path)
