"""The user side of the remote API: :class:`RemoteClient` for ``ctcs/<robot>/…``."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import zenoh

from firmware_bridge.remote.messages import (
    KIND_ACK,
    KIND_ERROR,
    KIND_SELECT_RESULT,
    BadReply,
    NoReply,
    RemoteError,
    StatusMessage,
    make_estop,
    make_select_request,
    make_task_put,
    parse_document,
    parse_status,
    remote_keys,
)
from firmware_bridge.transports.zenoh_transport import BytesPublisher, BytesSubscriber

__all__ = ["RemoteClient", "RemoteReply"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class RemoteReply:
    """A server's answer (select reply, or an ack / error on ``ack``).

    Attributes:
        ok: True for ``select_result`` / ``ack`` documents with ``"ok": true``.
        document: the decoded document (for a reply that did not decode: a local
            ``bad_reply`` error document).
    """

    ok: bool
    document: dict[str, Any]

    @property
    def result(self) -> dict[str, Any] | None:
        """The handler's result (None for an error)."""
        value = self.document.get("result")
        return value if self.ok and isinstance(value, dict) else None

    @property
    def code(self) -> str | None:
        """The error code (None when ok)."""
        return None if self.ok else str(self._error().get("code", "bad_reply"))

    @property
    def message(self) -> str | None:
        """The error message (None when ok)."""
        return None if self.ok else str(self._error().get("message", ""))

    @property
    def request_id(self) -> str | None:
        """The echoed ``request_id``, if any."""
        rid = self.document.get("request_id")
        return rid if isinstance(rid, str) else None

    def _error(self) -> dict[str, Any]:
        err = self.document.get("error")
        return err if isinstance(err, dict) else {}

    def raise_for_error(self) -> None:
        """Raise :class:`RemoteError` (with the server's ``code``) if not ok."""
        if not self.ok:
            raise RemoteError(self.message or "", code=self.code, request_id=self.request_id)


def _reply_from_bytes(payload: bytes, success_kind: str) -> RemoteReply:
    try:
        doc = parse_document(payload)
    except RemoteError as err:
        bad = BadReply(f"undecodable reply ({err.code}: {err})")
        error = {"code": bad.code, "message": str(bad)}
        return RemoteReply(False, {"kind": KIND_ERROR, "ok": False, "error": error})
    ok = doc.get("kind") == success_kind and doc.get("ok") is True
    if not ok and not isinstance(doc.get("error"), dict):
        error = {"code": BadReply.code, "message": "reply is neither ok nor an error"}
        doc = {**doc, "error": error}
    return RemoteReply(ok, doc)


class RemoteClient:
    """Talk to the :class:`~firmware_bridge.remote.server.RemoteServer` of ``robot_id``.

    Args:
        session: an open zenoh session (owned by the caller).
        robot_id: the ``<robot>`` key chunk.
    """

    def __init__(self, session: zenoh.Session, robot_id: str) -> None:
        self.keys = remote_keys(robot_id)
        self._session = session
        self._querier = session.declare_querier(self.keys.select)
        self._task_pub = BytesPublisher(session, self.keys.task)
        self._estop_pub = BytesPublisher(session, self.keys.estop)
        self._subscriptions: list[BytesSubscriber] = []
        self._lock = threading.Lock()
        #: Status samples that failed to decode, or error documents on the status key.
        self.status_errors = 0

    def server_visible(self) -> bool:
        """True if the server's select queryable and task/estop subscribers are matched."""
        return bool(
            self._querier.matching_status.matching
            and self._task_pub.has_subscribers()
            and self._estop_pub.has_subscribers()
        )

    def wait_for_server(self, timeout_s: float = 2.0) -> bool:
        """Wait until :meth:`server_visible` (declarations propagate asynchronously)."""
        deadline = time.monotonic() + timeout_s
        while not self.server_visible():
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.001)
        return True

    # -- select ---------------------------------------------------------------------------

    def query_raw(self, payload: bytes | None, timeout_s: float = 5.0) -> RemoteReply:
        """Send ``payload`` (anything, even invalid) as a select query; return the first reply.

        Raises:
            NoReply: no server answered within ``timeout_s`` [s].
        """
        replies = self._session.get(self.keys.select, payload=payload, timeout=timeout_s)
        for reply in replies:
            if reply.ok is not None:
                return _reply_from_bytes(reply.ok.payload.to_bytes(), KIND_SELECT_RESULT)
            if reply.err is not None:
                return _reply_from_bytes(reply.err.payload.to_bytes(), KIND_SELECT_RESULT)
        raise NoReply(f"no reply on {self.keys.select} within {timeout_s} s")

    def select(
        self, task: Mapping[str, Any], timeout_s: float = 5.0, request_id: str | None = None
    ) -> dict[str, Any]:
        """Ask for a selection for the task document ``task``.

        Returns:
            The select handler's result.

        Raises:
            RemoteError: the server's error (``code`` as replied); NoReply on timeout;
                a local validation error (e.g. ``non_finite``) before anything is sent.
        """
        reply = self.query_raw(make_select_request(task, request_id), timeout_s)
        reply.raise_for_error()
        result = reply.result
        if result is None:
            raise BadReply("select reply without a result object")
        return result

    # -- puts -----------------------------------------------------------------------------

    def put_task(self, task: Mapping[str, Any], request_id: str | None = None) -> None:
        """Put a new task (outcome on ``ack``, see :meth:`subscribe_acks`)."""
        self._task_pub.put(make_task_put(task, request_id))

    def estop(self, reason: str | None = None, request_id: str | None = None) -> None:
        """Put an e-stop request."""
        self._estop_pub.put(make_estop(reason, request_id))

    def put_raw(self, key: str, payload: bytes) -> None:
        """Put arbitrary bytes on ``key`` (for tests and diagnostics)."""
        self._session.put(key, payload)

    # -- subscriptions --------------------------------------------------------------------

    def subscribe_status(
        self,
        callback: Callable[[StatusMessage], None],
        on_error: Callable[[RemoteError], None] | None = None,
    ) -> BytesSubscriber:
        """Call ``callback(StatusMessage)`` for each status publication (on a zenoh thread).

        Samples that do not decode, and error documents published when the server's
        status handler failed, go to ``on_error`` (if given) and count in
        ``status_errors``. Closed by :meth:`close` (or the returned subscriber's ``close``).
        """

        def on_sample(payload: bytes) -> None:
            try:
                message = parse_status(payload)
            except RemoteError as err:
                with self._lock:
                    self.status_errors += 1
                if on_error is not None:
                    on_error(err)
                return
            callback(message)

        sub = BytesSubscriber(self._session, self.keys.status, on_sample)
        self._subscriptions.append(sub)
        return sub

    def subscribe_acks(self, callback: Callable[[RemoteReply], None]) -> BytesSubscriber:
        """Call ``callback(RemoteReply)`` for each outcome the server publishes for a put."""
        sub = BytesSubscriber(
            self._session, self.keys.ack, lambda p: callback(_reply_from_bytes(p, KIND_ACK))
        )
        self._subscriptions.append(sub)
        return sub

    def close(self) -> None:
        """Undeclare the subscriptions, publishers and the querier."""
        for sub in self._subscriptions:
            sub.close()
        self._subscriptions.clear()
        self._task_pub.close()
        self._estop_pub.close()
        self._querier.undeclare()

    def __enter__(self) -> RemoteClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
