"""What the system tests share: two hosts made of network namespaces the test creates (tools/netlab/netfaults.py)."""

from __future__ import annotations

import pytest

from swarmsplit.tools.netlab.netfaults import netns_unavailable, two_hosts
from tests.conftest import require


@pytest.fixture
def hosts():
    """The world's host and the robots' host, joined by a veth pair; skipped with the reason where namespaces
    cannot be made (failing instead under SWARMSPLIT_REQUIRE_SYSTEM=1)."""
    reason = netns_unavailable()
    require(reason is None, str(reason))
    with two_hosts() as h:
        yield h
