"""Zenoh transport: session configuration and raw-bytes publishers, subscribers, queryables.

Only bytes cross this module: encoding and decoding belong to the codecs
(:mod:`firmware_bridge.codecs`) and to the remote payloads (:mod:`firmware_bridge.remote`).

The session is configured through the eclipse-zenoh 1.x Python API:
``zenoh.Config()`` then ``insert_json5(key, json_text)`` for ``mode``,
``listen/endpoints``, ``connect/endpoints`` and ``scouting/multicast/enabled``
(``insert_json5`` takes JSON *text*: the mode is inserted as ``'"peer"'``).

Threads: zenoh runs subscriber and queryable callbacks on its own threads. The helpers
here catch and log every exception a user callback raises (a bad sample must never take
a bridge down) and count it in ``callback_errors``.
"""

from __future__ import annotations

import ipaddress
import json
import logging
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import zenoh

__all__ = [
    "ENDPOINT_PROTOCOLS",
    "BytesPublisher",
    "BytesQueryable",
    "BytesSubscriber",
    "PendingQuery",
    "ZenohConfig",
    "ZenohConfigError",
    "open_session",
    "wait_for_peers",
]

_log = logging.getLogger(__name__)

#: Locator protocols accepted in endpoints (``<protocol>/<address>``).
ENDPOINT_PROTOCOLS = frozenset(
    ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "unixpipe", "serial", "vsock")
)
_MODES = ("peer", "client")
_IP_PROTOCOLS = frozenset(("tcp", "udp", "tls", "quic", "ws"))


class ZenohConfigError(ValueError):
    """A :class:`ZenohConfig` value is invalid."""


def _check_endpoint(endpoint: Any, what: str) -> str:
    """``endpoint`` if it is ``<protocol>/<address>`` with a known protocol.

    For IP protocols the address must be ``host:port`` (IPv6 in brackets), port
    0..65535 (0: an ephemeral port, only meaningful for listening).
    """
    if not isinstance(endpoint, str) or "/" not in endpoint:
        raise ZenohConfigError(f"{what}: {endpoint!r} is not '<protocol>/<address>'")
    proto, address = endpoint.split("/", 1)
    if proto not in ENDPOINT_PROTOCOLS:
        raise ZenohConfigError(
            f"{what}: protocol {proto!r} of {endpoint!r} not in {sorted(ENDPOINT_PROTOCOLS)}"
        )
    if not address:
        raise ZenohConfigError(f"{what}: {endpoint!r} has no address")
    if proto in _IP_PROTOCOLS:
        host_port = address.split("#", 1)[0]  # zenoh allows '#<config>' suffixes
        host, sep, port = host_port.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ZenohConfigError(f"{what}: {endpoint!r} needs 'host:port', port 0..65535")
        if host.startswith("["):
            if not host.endswith("]"):
                raise ZenohConfigError(f"{what}: unbalanced IPv6 brackets in {endpoint!r}")
            try:
                ipaddress.IPv6Address(host[1:-1])
            except ValueError:
                raise ZenohConfigError(f"{what}: bad IPv6 address in {endpoint!r}") from None
    return endpoint


def _endpoints(value: Any, what: str) -> tuple[str, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ZenohConfigError(f"{what}: expected a list of endpoints, got {value!r}")
    return tuple(_check_endpoint(e, what) for e in value)


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    """Validated zenoh session settings (the few this project uses).

    Attributes:
        mode: ``"peer"`` (default; peers connect to each other directly) or
            ``"client"`` (talks to a zenoh router only).
        listen_endpoints: locators this session listens on, e.g.
            ``("tcp/127.0.0.1:7447",)``; must be empty in client mode.
        connect_endpoints: locators this session connects to; at least one in client
            mode (without multicast scouting a client finds no router otherwise).
        multicast_scouting: UDP multicast discovery; off by default (explicit
            endpoints only, nothing leaves the configured links).
        scouting_delay_s: longest time :func:`open_session` waits for the connections
            to come up before returning [s] (zenoh's ``scouting/delay``); ``None``
            keeps zenoh's default (0.5 s). 0 returns at once; connections then come up
            in the background (see :func:`wait_for_peers`).

    Raises:
        ZenohConfigError: unknown mode, malformed endpoint, or an inconsistent
            combination (client with listen endpoints, client with nothing to
            connect to). A peer with no endpoints and no scouting is valid: it only
            talks to entities of its own session (in-process use).
    """

    mode: str = "peer"
    listen_endpoints: tuple[str, ...] = ()
    connect_endpoints: tuple[str, ...] = ()
    multicast_scouting: bool = False
    scouting_delay_s: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in _MODES:
            raise ZenohConfigError(f"ZenohConfig.mode={self.mode!r}, expected one of {_MODES}")
        object.__setattr__(
            self, "listen_endpoints", _endpoints(self.listen_endpoints, "listen_endpoints")
        )
        object.__setattr__(
            self, "connect_endpoints", _endpoints(self.connect_endpoints, "connect_endpoints")
        )
        if type(self.multicast_scouting) is not bool:
            raise ZenohConfigError(
                f"ZenohConfig.multicast_scouting must be a bool, got {self.multicast_scouting!r}"
            )
        if self.scouting_delay_s is not None:
            delay = self.scouting_delay_s
            if isinstance(delay, bool) or not isinstance(delay, (int, float)) or not (
                0.0 <= delay <= 60.0
            ):
                raise ZenohConfigError(
                    f"ZenohConfig.scouting_delay_s={delay!r} outside [0, 60] s (or None)"
                )
            object.__setattr__(self, "scouting_delay_s", float(delay))
        if self.mode == "client":
            if self.listen_endpoints:
                raise ZenohConfigError("ZenohConfig: a client session cannot listen")
            if not self.connect_endpoints and not self.multicast_scouting:
                raise ZenohConfigError(
                    "ZenohConfig: a client needs connect_endpoints (or multicast scouting)"
                )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ZenohConfig:
        """From a mapping with keys ``mode``, ``listen_endpoints``, ``connect_endpoints``,
        ``multicast_scouting``, ``scouting_delay_s`` (all optional; defaults as in the
        class).

        Raises:
            ZenohConfigError: not a mapping, an unknown key, or an invalid value.
        """
        if not isinstance(data, Mapping):
            raise ZenohConfigError(f"ZenohConfig.from_dict: expected a mapping, got {data!r}")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ZenohConfigError(f"ZenohConfig.from_dict: unknown keys {unknown}")
        return cls(**dict(data))

    def to_zenoh(self) -> zenoh.Config:
        """The equivalent :class:`zenoh.Config` (all other zenoh settings at their defaults)."""
        config = zenoh.Config()
        config.insert_json5("mode", json.dumps(self.mode))
        if self.mode == "peer":
            # An explicit (possibly empty) list: zenoh's peer default listens on a random
            # port of every interface.
            config.insert_json5("listen/endpoints", json.dumps(list(self.listen_endpoints)))
        config.insert_json5("connect/endpoints", json.dumps(list(self.connect_endpoints)))
        config.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        if self.scouting_delay_s is not None:
            config.insert_json5("scouting/delay", json.dumps(round(self.scouting_delay_s * 1000)))
        return config


def open_session(cfg: ZenohConfig) -> zenoh.Session:
    """Open a zenoh session with ``cfg``; the caller closes it (``session.close()``).

    Raises:
        zenoh.ZError: zenoh refused the configuration or could not bind a listen endpoint.
    """
    return zenoh.open(cfg.to_zenoh())


def wait_for_peers(session: zenoh.Session, count: int = 1, timeout_s: float = 2.0) -> bool:
    """Wait until ``session`` is connected to at least ``count`` peers or routers.

    Args:
        session: an open session.
        count: number of remote zenoh nodes to wait for.
        timeout_s: give up after this long [s].

    Returns:
        True if connected within ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        info = session.info
        if len(list(info.peers_zid())) + len(list(info.routers_zid())) >= count:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.001)


#: The longest a process waits on shutdown for its zenoh entities and session to close [s]
#: (:func:`close_within`); below ``ctcs up``'s SIGTERM → SIGKILL grace (configs/onboard.yaml).
CLOSE_TIMEOUT_S = 5.0


def close_within(timeout_s: float, *closers: Callable[[], None]) -> bool:
    """Call ``closers`` in order on a daemon thread and wait at most ``timeout_s`` [s] for
    them; True if all returned (an exception is logged and the next closer still runs).

    zenoh ≥ 1.8 makes ``undeclare()`` and ``Session.close()`` wait for callbacks in flight;
    a teardown that never finishes must not keep a robot process alive after SIGTERM (the
    caller then logs it and exits without waiting, e.g. ``os._exit``)."""
    def run() -> None:
        for close in closers:
            try:
                close()
            except Exception:  # one failing closer must not skip the others
                _log.exception("closing %r failed", close)

    t = threading.Thread(target=run, name="zenoh-close", daemon=True)
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        _log.error("zenoh teardown did not finish within %.1f s; exiting without it", timeout_s)
        return False
    return True


def _wait(predicate: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.001)
    return True


class BytesPublisher:
    """A zenoh publisher of raw byte payloads on one key.

    Args:
        session: an open session.
        key: key expression, e.g. ``"rt/lowcmd"`` (no wildcards).
        express: send each sample at once instead of batching (lower latency; the
            default for the real-time keys).

    Thread-safe: zenoh-python's publisher refuses concurrent use ("Already mutably
    borrowed", seen when a bridge's watchdog tick and a zenoh callback thread both
    published), so :meth:`put` holds a lock. A put after :meth:`close` (a callback still in
    flight during shutdown) is dropped and counted in ``dropped_after_close``.
    """

    def __init__(self, session: zenoh.Session, key: str, *, express: bool = True) -> None:
        self._key = key
        self._publisher = session.declare_publisher(key, express=express)
        self._lock = threading.Lock()
        self._closed = False
        self.sent = 0
        self.dropped_after_close = 0

    @property
    def key(self) -> str:
        """The key expression published on."""
        return self._key

    def put(self, payload: bytes | bytearray | memoryview) -> None:
        """Publish one sample."""
        data = bytes(payload)
        with self._lock:
            if self._closed:
                self.dropped_after_close += 1
                return
            self._publisher.put(data)
            self.sent += 1

    def has_subscribers(self) -> bool:
        """True if some subscriber currently matches the key."""
        return bool(self._publisher.matching_status.matching)

    def wait_for_subscribers(self, timeout_s: float = 2.0) -> bool:
        """Wait until a subscriber matches (declarations propagate asynchronously)."""
        return _wait(self.has_subscribers, timeout_s)

    def close(self) -> None:
        """Undeclare the publisher."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._publisher.undeclare()


class BytesSubscriber:
    """A zenoh subscriber handing each PUT sample's payload to ``callback(bytes)``.

    DELETE samples are ignored (counted in ``deletes``). The callback runs on a zenoh
    thread; exceptions are logged and counted in ``callback_errors``, never propagated.

    Args:
        session: an open session.
        key: key expression (wildcards allowed).
        callback: called with the payload bytes of every sample.
    """

    def __init__(
        self, session: zenoh.Session, key: str, callback: Callable[[bytes], None]
    ) -> None:
        self._key = key
        self._callback = callback
        self.received = 0
        self.deletes = 0
        self.callback_errors = 0
        self._lock = threading.Lock()
        self._subscriber = session.declare_subscriber(key, self._on_sample)

    @property
    def key(self) -> str:
        """The key expression subscribed to."""
        return self._key

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            with self._lock:
                self.deletes += 1
            return
        with self._lock:
            self.received += 1
        try:
            self._callback(sample.payload.to_bytes())
        except Exception:
            with self._lock:
                self.callback_errors += 1
            _log.exception("subscriber callback on %s failed", self._key)

    def close(self) -> None:
        """Undeclare the subscriber."""
        self._subscriber.undeclare()


class PendingQuery:
    """A received query awaiting its one reply (from any thread, at any later time).

    Attributes:
        payload: the query's payload bytes, or None if it carried none.
        parameters: the selector parameters (text after ``?``), possibly empty.
    """

    __slots__ = ("_done", "_key", "_query", "parameters", "payload")

    def __init__(self, query: zenoh.Query, reply_key: str) -> None:
        self._query = query
        self._key = reply_key
        raw = query.payload
        self.payload: bytes | None = None if raw is None else raw.to_bytes()
        self.parameters = str(query.parameters)
        self._done = False

    @property
    def done(self) -> bool:
        """True once replied."""
        return self._done

    def reply(self, payload: bytes) -> None:
        """Reply with a successful sample on the queryable's key, then finish the query."""
        self._finish(lambda: self._query.reply(self._key, payload))

    def reply_err(self, payload: bytes) -> None:
        """Reply with a zenoh error reply (``ReplyError``), then finish the query."""
        self._finish(lambda: self._query.reply_err(payload))

    def _finish(self, send: Callable[[], None]) -> None:
        if self._done:
            raise RuntimeError("PendingQuery: already replied")
        self._done = True
        try:
            send()
        finally:
            # Dropping the query sends zenoh's final message: the querier stops waiting.
            self._query.drop()


class BytesQueryable:
    """A zenoh queryable on one key handing each query to ``on_query(PendingQuery)``.

    ``on_query`` runs on a zenoh thread and may reply at once or keep the
    :class:`PendingQuery` and reply later from another thread. If it raises, the
    exception is logged, counted in ``callback_errors`` and, if the query is still
    open, answered with ``error_payload`` as an error reply.

    Args:
        session: an open session.
        key: key expression served (replies are sent on exactly this key).
        on_query: called for each query.
        error_payload: error reply sent when ``on_query`` raises before replying.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        on_query: Callable[[PendingQuery], None],
        *,
        error_payload: bytes = b"internal error",
    ) -> None:
        self._key = key
        self._on_query = on_query
        self._error_payload = error_payload
        self.received = 0
        self.callback_errors = 0
        self._lock = threading.Lock()
        self._queryable = session.declare_queryable(key, self._on_raw_query)

    @property
    def key(self) -> str:
        """The key expression served."""
        return self._key

    def _on_raw_query(self, query: zenoh.Query) -> None:
        pending = PendingQuery(query, self._key)
        with self._lock:
            self.received += 1
        try:
            self._on_query(pending)
        except Exception:
            with self._lock:
                self.callback_errors += 1
            _log.exception("queryable callback on %s failed", self._key)
            if not pending.done:
                pending.reply_err(self._error_payload)

    def close(self) -> None:
        """Undeclare the queryable."""
        self._queryable.undeclare()
