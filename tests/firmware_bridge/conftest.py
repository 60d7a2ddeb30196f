"""Fixtures of the firmware-bridge tests: zenoh sessions on loopback at a test-chosen port."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest
import zenoh

from firmware_bridge.transports.zenoh_transport import ZenohConfig, open_session, wait_for_peers


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bound to port 0, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_port() -> int:
    """A UDP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return int(s.getsockname()[1])


def open_pair() -> tuple[zenoh.Session, zenoh.Session]:
    """Two connected peer sessions: ``a`` listens on tcp/127.0.0.1:<free port>, ``b``
    connects to it; multicast scouting off. ``open`` returns at once (scouting delay 0)
    and the pair is handed over once both ends see the connection."""
    last: Exception | None = None
    for _ in range(3):  # the port may be taken between choosing and binding it
        endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        try:
            a = open_session(ZenohConfig(listen_endpoints=(endpoint,), scouting_delay_s=0.0))
        except zenoh.ZError as exc:
            last = exc
            continue
        b = open_session(ZenohConfig(connect_endpoints=(endpoint,), scouting_delay_s=0.0))
        if not (wait_for_peers(b) and wait_for_peers(a)):
            b.close()
            a.close()
            raise RuntimeError(f"zenoh peers did not connect on {endpoint}")
        return a, b
    raise RuntimeError(f"could not open a zenoh listener: {last}")


@pytest.fixture()
def zenoh_pair() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    """(listening session, connecting session), closed after the test."""
    a, b = open_pair()
    try:
        yield a, b
    finally:
        b.close()
        a.close()


@pytest.fixture()
def udp_port() -> int:
    """A UDP port chosen for this test."""
    return free_udp_port()
