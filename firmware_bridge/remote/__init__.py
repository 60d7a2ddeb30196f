"""Remote commands over zenoh under ``ctcs/<robot>/…`` (SPEC §8), schema ``ctcs.remote/1``.

* :mod:`~firmware_bridge.remote.messages` — keys, envelopes, validation, typed errors.
* :mod:`~firmware_bridge.remote.server` — :class:`RemoteServer` (robot side).
* :mod:`~firmware_bridge.remote.client` — :class:`RemoteClient` (user side).
"""

from __future__ import annotations

from firmware_bridge.remote.client import RemoteClient, RemoteReply
from firmware_bridge.remote.messages import (
    ERROR_CODES,
    MAX_PAYLOAD_BYTES,
    SCHEMA,
    RemoteError,
    RemoteKeys,
    StatusMessage,
    remote_keys,
)
from firmware_bridge.remote.server import RemoteServer, RemoteServerCounters, Response

__all__ = [
    "ERROR_CODES",
    "MAX_PAYLOAD_BYTES",
    "SCHEMA",
    "RemoteClient",
    "RemoteError",
    "RemoteKeys",
    "RemoteReply",
    "RemoteServer",
    "RemoteServerCounters",
    "Response",
    "StatusMessage",
    "remote_keys",
]
