"""Transports of the firmware bridge: zenoh sessions and CAN buses, bytes and frames only.

* :mod:`~firmware_bridge.transports.zenoh_transport` — :class:`ZenohConfig`,
  :func:`open_session`, raw-bytes publisher / subscriber / queryable.
* :mod:`~firmware_bridge.transports.can_transport` — :class:`CanConfig`,
  :func:`open_bus`, :class:`CanPort` (standard 11-bit ids only).
"""

from __future__ import annotations

from firmware_bridge.transports.can_transport import (
    STANDARD_ID_FILTERS,
    CanConfig,
    CanConfigError,
    CanPort,
    open_bus,
)
from firmware_bridge.transports.zenoh_transport import (
    CLOSE_TIMEOUT_S,
    BytesPublisher,
    BytesQueryable,
    BytesSubscriber,
    PendingQuery,
    ZenohConfig,
    ZenohConfigError,
    close_within,
    open_session,
    wait_for_peers,
)

__all__ = [
    "CLOSE_TIMEOUT_S",
    "STANDARD_ID_FILTERS",
    "BytesPublisher",
    "BytesQueryable",
    "BytesSubscriber",
    "CanConfig",
    "CanConfigError",
    "CanPort",
    "PendingQuery",
    "ZenohConfig",
    "ZenohConfigError",
    "close_within",
    "open_bus",
    "open_session",
    "wait_for_peers",
]
