"""The robot side of the remote API: :class:`RemoteServer` on ``ctcs/<robot>/…``.

Handlers (all return a JSON-able mapping; numpy arrays and scalars are converted):

* ``select(task: dict) -> dict`` — a selection for the task document;
* ``task(task: dict) -> dict`` — online reselection and controller update;
* ``estop() -> dict`` — stop now;
* ``status() -> dict`` — controller state and tracking errors.

Threads. ``select`` and ``task`` requests are queued (at most ``queue_size``; beyond
that a query gets a ``busy`` error reply and a put a ``busy`` error on ``ack``) and
served one at a time by the server's worker thread, so a long selection never blocks
zenoh's threads. ``select`` and ``task`` never run concurrently (one lock). ``status``
does not take that lock, so status keeps flowing during a long selection: the status
handler must be thread-safe (read a snapshot).
``estop`` does not wait for them: it runs at once on the zenoh thread that received the
put, so it must be thread-safe and quick (set a flag).

Fail-safe e-stop: a put on ``ctcs/<robot>/estop`` triggers ``estop()`` even when its
payload fails validation; the validation error is still reported on ``ack``.

A handler exception becomes an error reply (``rejected`` for ValueError, TypeError and
KeyError — the handler refused the input —, ``handler_error`` otherwise, or the
handler's own code if it raised a :class:`RemoteError`); a result that cannot be encoded
becomes ``bad_result``. Nothing a remote sends can stop the server.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import zenoh

from firmware_bridge.remote.messages import (
    KIND_ESTOP,
    KIND_SELECT,
    KIND_STATUS,
    KIND_TASK,
    Busy,
    RemoteError,
    check_robot_id,
    make_ack,
    make_error,
    make_select_result,
    make_status,
    parse_request,
    remote_keys,
)
from firmware_bridge.transports.zenoh_transport import (
    BytesPublisher,
    BytesQueryable,
    BytesSubscriber,
    PendingQuery,
)

__all__ = ["RemoteServer", "RemoteServerCounters", "Response"]

_log = logging.getLogger(__name__)

Handler = Callable[..., Mapping[str, Any]]


@dataclass(frozen=True, slots=True)
class Response:
    """The outcome of one request: ``ok`` and the payload to send (reply or ack)."""

    ok: bool
    payload: bytes


@dataclass(frozen=True, slots=True)
class RemoteServerCounters:
    """Counters since the server was created.

    Attributes:
        queries: select queries received.
        tasks: task puts received.
        estops: estop puts received (each one triggered ``estop()``).
        status_published: status publications (including error documents).
        ok: requests answered successfully.
        errors: error replies / error acks by code.
    """

    queries: int = 0
    tasks: int = 0
    estops: int = 0
    status_published: int = 0
    ok: int = 0
    errors: dict[str, int] = field(default_factory=dict)


def _handler_error(exc: Exception) -> RemoteError:
    if isinstance(exc, RemoteError):
        return exc
    code = "rejected" if isinstance(exc, (ValueError, TypeError, KeyError)) else "handler_error"
    return RemoteError(f"{type(exc).__name__}: {exc}", code=code)


class RemoteServer:
    """Serve the remote API of robot ``robot_id`` on ``session`` (see the module docstring).

    Args:
        session: an open zenoh session (owned by the caller).
        robot_id: the ``<robot>`` key chunk.
        select, task, estop, status: the handlers.
        queue_size: pending select/task requests held before answering ``busy``.

    Raises:
        InvalidRemoteField: ``robot_id`` is not a valid key chunk.
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str,
        *,
        select: Callable[[dict[str, Any]], Mapping[str, Any]],
        task: Callable[[dict[str, Any]], Mapping[str, Any]],
        estop: Callable[[], Mapping[str, Any]],
        status: Callable[[], Mapping[str, Any]],
        queue_size: int = 16,
    ) -> None:
        self.robot_id = check_robot_id(robot_id)
        self.keys = remote_keys(robot_id)
        self._select = select
        self._task = task
        self._estop = estop
        self._status = status
        self._handler_lock = threading.Lock()
        self._count_lock = threading.Lock()
        self._count: Counter[str] = Counter()
        self._errors: Counter[str] = Counter()
        self._seq = 0
        self._queue: queue.Queue[tuple[str, Any] | None] = queue.Queue(maxsize=queue_size)
        self._closed = False
        internal = make_error("internal_error", "the server failed to handle the query")
        self._status_pub = BytesPublisher(session, self.keys.status, express=False)
        self._ack_pub = BytesPublisher(session, self.keys.ack)
        self._worker = threading.Thread(
            target=self._run, name=f"ctcs-remote-{robot_id}", daemon=True
        )
        self._worker.start()
        self._queryable = BytesQueryable(
            session, self.keys.select, self._on_select_query, error_payload=internal
        )
        self._task_sub = BytesSubscriber(session, self.keys.task, self._on_task_sample)
        self._estop_sub = BytesSubscriber(session, self.keys.estop, self._on_estop_sample)

    # -- request handling (pure: no zenoh; used by the callbacks and by tests) ----------

    def _count_ok(self) -> None:
        with self._count_lock:
            self._count["ok"] += 1

    def _error(self, err: RemoteError, for_kind: str | None = None) -> Response:
        with self._count_lock:
            self._errors[err.code] += 1
        return Response(
            False, make_error(err.code, str(err), request_id=err.request_id, for_kind=for_kind)
        )

    def _call(self, handler: Handler, *args: Any) -> Mapping[str, Any]:
        with self._handler_lock:
            return handler(*args)

    def respond_select(self, payload: bytes | None) -> Response:
        """Validate a ``select`` request, run the handler, build the reply."""
        with self._count_lock:
            self._count["queries"] += 1
        try:
            request = parse_request(payload, KIND_SELECT)
        except RemoteError as err:
            return self._error(err)
        rid = request.get("request_id")
        try:
            result = self._call(self._select, request["task"])
        except Exception as exc:
            _log.warning("select handler failed", exc_info=True)
            err = _handler_error(exc)
            err.request_id = rid
            return self._error(err)
        try:
            out = make_select_result(result, rid)
        except RemoteError as err:
            err.request_id = rid
            return self._error(err)
        self._count_ok()
        return Response(True, out)

    def respond_task(self, payload: bytes | None) -> Response:
        """Validate a ``task`` put, run the handler, build the ack."""
        with self._count_lock:
            self._count["tasks"] += 1
        try:
            request = parse_request(payload, KIND_TASK)
        except RemoteError as err:
            return self._error(err, KIND_TASK)
        rid = request.get("request_id")
        try:
            result = self._call(self._task, request["task"])
            out = make_ack(KIND_TASK, result, rid)
        except Exception as exc:
            _log.warning("task handler failed", exc_info=True)
            err = _handler_error(exc)
            err.request_id = rid
            return self._error(err, KIND_TASK)
        self._count_ok()
        return Response(True, out)

    def respond_estop(self, payload: bytes | None) -> Response:
        """Run the ``estop`` handler (always first: fail-safe), then validate the put."""
        with self._count_lock:
            self._count["estops"] += 1
        try:
            result: Mapping[str, Any] | None = self._estop()
            handler_exc: Exception | None = None
        except Exception as exc:
            _log.error("estop handler failed", exc_info=True)
            result, handler_exc = None, exc
        try:
            request = parse_request(payload, KIND_ESTOP)
        except RemoteError as err:
            return self._error(err, KIND_ESTOP)
        rid = request.get("request_id")
        try:
            if handler_exc is not None:
                raise handler_exc
            out = make_ack(KIND_ESTOP, result if result is not None else {}, rid)
        except Exception as exc:
            err = _handler_error(exc)
            err.request_id = rid
            return self._error(err, KIND_ESTOP)
        self._count_ok()
        return Response(True, out)

    def status_payload(self) -> bytes:
        """The next ``status`` publication (an error document if the handler fails)."""
        with self._count_lock:
            seq = self._seq
            self._seq += 1
            remote = {
                "queries": self._count["queries"],
                "tasks": self._count["tasks"],
                "estops": self._count["estops"],
                "errors": sum(self._errors.values()),
            }
        try:
            return make_status(self.robot_id, seq, self._status(), remote)
        except Exception as exc:
            _log.warning("status handler failed", exc_info=True)
            err = _handler_error(exc)
            with self._count_lock:
                self._errors[err.code] += 1
            return make_error(err.code, str(err), for_kind=KIND_STATUS)

    # -- zenoh side ---------------------------------------------------------------------

    def publish_status(self) -> None:
        """Publish one status document on ``ctcs/<robot>/status`` (call at >= 10 Hz)."""
        payload = self.status_payload()
        self._status_pub.put(payload)
        with self._count_lock:
            self._count["status_published"] += 1

    def _on_select_query(self, pending: PendingQuery) -> None:
        try:
            self._queue.put_nowait((KIND_SELECT, pending))
        except queue.Full:
            pending.reply_err(self._error(Busy("request queue full, retry later")).payload)

    def _on_task_sample(self, payload: bytes) -> None:
        try:
            self._queue.put_nowait((KIND_TASK, payload))
        except queue.Full:
            busy = self._error(Busy("request queue full, retry later"), KIND_TASK)
            self._ack_pub.put(busy.payload)

    def _on_estop_sample(self, payload: bytes) -> None:
        self._ack_pub.put(self.respond_estop(payload).payload)

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            kind, arg = item
            try:
                if kind == KIND_SELECT:
                    response = self.respond_select(arg.payload)
                    if response.ok:
                        arg.reply(response.payload)
                    else:
                        arg.reply_err(response.payload)
                else:
                    self._ack_pub.put(self.respond_task(arg).payload)
            except Exception:
                # Reached only if zenoh itself fails (e.g. the session was closed).
                _log.exception("remote server: could not answer a %s request", kind)

    @property
    def counters(self) -> RemoteServerCounters:
        """Snapshot of the counters."""
        with self._count_lock:
            return RemoteServerCounters(**self._count, errors=dict(self._errors))

    def close(self) -> None:
        """Undeclare everything and stop the worker (pending requests are dropped)."""
        if self._closed:
            return
        self._closed = True
        for entity in (self._queryable, self._task_sub, self._estop_sub):
            entity.close()
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                break
        self._queue.put(None)
        self._worker.join(timeout=5.0)
        self._status_pub.close()
        self._ack_pub.close()

    def __enter__(self) -> RemoteServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
