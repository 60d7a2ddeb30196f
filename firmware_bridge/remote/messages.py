"""Remote-command payloads under ``ctcs/<robot>/…``: JSON envelopes, schema ``ctcs.remote/1``.

Keys (``<robot>`` is one key chunk: letters, digits, ``_``, ``-``, ``.``; 1..64 chars):

=========================  ==================  ==========================================
key                        zenoh primitive     payload
=========================  ==================  ==========================================
``ctcs/<robot>/select``    queryable (get)     ``select`` request -> ``select_result`` /
                                               ``error`` reply
``ctcs/<robot>/task``      subscriber (put)    ``task``; outcome published on ``ack``
``ctcs/<robot>/estop``     subscriber (put)    ``estop``; outcome published on ``ack``
``ctcs/<robot>/status``    publisher           ``status`` (the server owner publishes
                                               at >= 10 Hz)
``ctcs/<robot>/ack``       publisher           ``ack`` / ``error`` for each put
=========================  ==================  ==========================================

Every payload is one UTF-8 JSON object of at most :data:`MAX_PAYLOAD_BYTES` bytes with
``"schema": "ctcs.remote/1"`` and a ``"kind"``. Numbers must be finite (the JSON
tokens ``NaN``/``Infinity`` and literals that overflow a double are rejected),
nesting is at most :data:`MAX_NESTING` deep, keys are unique, unknown top-level
fields are rejected. Each failure raises a :class:`RemoteError` subclass whose
``code`` goes into the error reply ``{"schema", "kind": "error", "ok": false,
"error": {"code", "message"}}``. The codes are listed in :data:`ERROR_CODES` and
docs/protocols.md §6.

The task document inside ``select`` and ``task`` is only checked to be a JSON object
here; its own validation (``ctcs.task``, schema ``ctcs.task/1``) is the handler's.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    "ERROR_CODES",
    "KIND_ACK",
    "KIND_ERROR",
    "KIND_ESTOP",
    "KIND_SELECT",
    "KIND_SELECT_RESULT",
    "KIND_STATUS",
    "KIND_TASK",
    "MAX_MESSAGE_CHARS",
    "MAX_NESTING",
    "MAX_PAYLOAD_BYTES",
    "MAX_REASON_CHARS",
    "MAX_REQUEST_ID_CHARS",
    "SCHEMA",
    "BadReply",
    "BadResult",
    "BadSchema",
    "Busy",
    "EmptyPayload",
    "HandlerFailed",
    "InvalidRemoteField",
    "MalformedJson",
    "MissingField",
    "NoReply",
    "NonFiniteNumber",
    "NotAnObject",
    "NotUtf8",
    "PayloadTooLarge",
    "RemoteError",
    "RemoteKeys",
    "StatusMessage",
    "TooDeep",
    "UnknownField",
    "WrongKind",
    "check_robot_id",
    "encode_document",
    "make_ack",
    "make_error",
    "make_estop",
    "make_select_request",
    "make_select_result",
    "make_status",
    "make_task_put",
    "parse_document",
    "parse_request",
    "parse_status",
    "remote_keys",
]

#: Schema (and version) of every remote payload.
SCHEMA = "ctcs.remote/1"
#: Largest payload accepted or produced [bytes] (UTF-8 JSON text).
MAX_PAYLOAD_BYTES = 64 * 1024
#: Deepest nesting of JSON arrays/objects accepted (the envelope itself is depth 1).
MAX_NESTING = 32
#: Longest ``request_id`` [characters].
MAX_REQUEST_ID_CHARS = 64
#: Longest e-stop ``reason`` [characters].
MAX_REASON_CHARS = 256
#: Error messages are cut to this length [characters].
MAX_MESSAGE_CHARS = 512

KIND_SELECT = "select"
KIND_SELECT_RESULT = "select_result"
KIND_TASK = "task"
KIND_ESTOP = "estop"
KIND_STATUS = "status"
KIND_ACK = "ack"
KIND_ERROR = "error"

_ROBOT_ID = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")


# --- errors -------------------------------------------------------------------------


class RemoteError(ValueError):
    """A remote payload failed validation, or a request failed; ``code`` names why.

    Attributes:
        code: machine-readable error code (one of :data:`ERROR_CODES`, or the code of
            an error reply received from a server).
        request_id: the request's id when it could be read, else None.
    """

    code = "error"

    def __init__(self, message: str, *, code: str | None = None, request_id: str | None = None):
        super().__init__(message)
        if code is not None:
            self.code = code
        self.request_id = request_id


class EmptyPayload(RemoteError):
    """No payload (a query without one, or zero bytes)."""

    code = "empty_payload"


class PayloadTooLarge(RemoteError):
    """More than :data:`MAX_PAYLOAD_BYTES` bytes."""

    code = "too_large"


class NotUtf8(RemoteError):
    """The bytes are not valid UTF-8."""

    code = "bad_encoding"


class MalformedJson(RemoteError):
    """Not JSON text (syntax error, duplicate key, unparseable number)."""

    code = "malformed_json"


class TooDeep(RemoteError):
    """Arrays/objects nested deeper than :data:`MAX_NESTING`."""

    code = "too_deep"


class NonFiniteNumber(RemoteError):
    """A NaN or infinite number (``NaN``, ``Infinity``, ``1e999``)."""

    code = "non_finite"


class NotAnObject(RemoteError):
    """The JSON value is not an object."""

    code = "not_an_object"


class BadSchema(RemoteError):
    """``schema`` missing, not a string, or not ``ctcs.remote/1``."""

    code = "bad_schema"


class MissingField(RemoteError):
    """A required field is absent."""

    code = "missing_field"


class UnknownField(RemoteError):
    """A top-level field this schema version does not define."""

    code = "unknown_field"


class WrongKind(RemoteError):
    """``kind`` is not the kind this key carries."""

    code = "wrong_kind"


class InvalidRemoteField(RemoteError):
    """A field has the wrong type or an out-of-range value."""

    code = "invalid_field"


class Busy(RemoteError):
    """The server's request queue is full; retry later."""

    code = "busy"


class HandlerFailed(RemoteError):
    """The handler raised: ``rejected`` (ValueError, TypeError, KeyError: it refused the
    input) or ``handler_error`` (anything else)."""

    code = "handler_error"


class BadResult(RemoteError):
    """The handler returned something that is not a finite JSON object within the size."""

    code = "bad_result"


class NoReply(RemoteError):
    """(Client) no server answered within the timeout."""

    code = "no_reply"


class BadReply(RemoteError):
    """(Client) the server's answer is not a valid ``ctcs.remote/1`` document."""

    code = "bad_reply"


#: Every error code this schema version defines.
ERROR_CODES: tuple[str, ...] = (
    "empty_payload",
    "too_large",
    "bad_encoding",
    "malformed_json",
    "too_deep",
    "non_finite",
    "not_an_object",
    "bad_schema",
    "missing_field",
    "unknown_field",
    "wrong_kind",
    "invalid_field",
    "busy",
    "rejected",
    "handler_error",
    "bad_result",
    "internal_error",
    "no_reply",
    "bad_reply",
)


# --- keys ---------------------------------------------------------------------------


def check_robot_id(robot_id: Any) -> str:
    """``robot_id`` if it is one zenoh key chunk of 1..64 ``[A-Za-z0-9_.-]`` (no
    leading ``.`` or ``-``, no ``/`` or wildcard).

    Raises:
        InvalidRemoteField: otherwise.
    """
    if not isinstance(robot_id, str) or _ROBOT_ID.fullmatch(robot_id) is None:
        raise InvalidRemoteField(f"robot id {robot_id!r} is not 1..64 of [A-Za-z0-9_.-]")
    return robot_id


@dataclass(frozen=True, slots=True)
class RemoteKeys:
    """The remote keys of one robot (see the module docstring)."""

    select: str
    task: str
    estop: str
    status: str
    ack: str


def remote_keys(robot_id: str) -> RemoteKeys:
    """The keys ``ctcs/<robot_id>/{select,task,estop,status,ack}``."""
    base = f"ctcs/{check_robot_id(robot_id)}"
    leaves = ("select", "task", "estop", "status", "ack")
    return RemoteKeys(*(f"{base}/{leaf}" for leaf in leaves))


# --- parsing ------------------------------------------------------------------------


def _reject_constant(token: str) -> Any:
    raise NonFiniteNumber(f"non-finite number {token}")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise NonFiniteNumber(f"number {text[:40]} overflows a double")
    return value


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise MalformedJson(f"duplicate key {key[:40]!r}")
        out[key] = value
    return out


def _depth(value: Any) -> int:
    """Nesting depth of a parsed JSON value (scalars 0), without recursion."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        depth += 1
        deepest = max(deepest, depth)
        if deepest > MAX_NESTING:
            return deepest
        stack.extend((child, depth) for child in children)
    return deepest


def parse_document(payload: bytes | bytearray | memoryview | None) -> dict[str, Any]:
    """Decode and check one ``ctcs.remote/1`` envelope (any kind).

    Args:
        payload: the raw payload (None: a query without payload).

    Returns:
        The JSON object (``schema`` checked; other fields not).

    Raises:
        EmptyPayload, PayloadTooLarge, NotUtf8, MalformedJson, TooDeep,
        NonFiniteNumber, NotAnObject, BadSchema.
    """
    if payload is None or len(payload) == 0:
        raise EmptyPayload("empty payload: expected a ctcs.remote/1 JSON object")
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise PayloadTooLarge(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    try:
        text = bytes(payload).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise NotUtf8(f"payload is not UTF-8 ({exc.reason} at byte {exc.start})") from None
    try:
        doc = json.loads(
            text,
            parse_constant=_reject_constant,
            parse_float=_finite_float,
            object_pairs_hook=_unique_keys,
        )
    except RemoteError:
        raise
    except RecursionError:
        raise TooDeep(f"JSON nested deeper than {MAX_NESTING}") from None
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno}, column {exc.colno}"
        raise MalformedJson(f"invalid JSON: {exc.msg} ({where})") from None
    except ValueError as exc:  # e.g. an integer literal beyond Python's digit limit
        raise MalformedJson(f"invalid JSON: {str(exc)[:200]}") from None
    if not isinstance(doc, dict):
        raise NotAnObject(f"payload is a JSON {type(doc).__name__}, expected an object")
    if _depth(doc) > MAX_NESTING:
        raise TooDeep(f"JSON nested deeper than {MAX_NESTING}")
    schema = doc.get("schema")
    if schema is None:
        raise BadSchema(f"missing 'schema' (expected {SCHEMA!r})")
    if schema != SCHEMA:
        raise BadSchema(f"schema {str(schema)[:80]!r} not supported (expected {SCHEMA!r})")
    return doc


def _request_id(doc: Mapping[str, Any]) -> str | None:
    """The document's ``request_id`` if present and valid (raises if present and invalid)."""
    if "request_id" not in doc:
        return None
    rid = doc["request_id"]
    if not isinstance(rid, str) or not 1 <= len(rid) <= MAX_REQUEST_ID_CHARS:
        raise InvalidRemoteField(f"request_id must be a string of 1..{MAX_REQUEST_ID_CHARS} chars")
    return rid


_REQUEST_FIELDS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    # kind: (required fields besides schema/kind, optional fields)
    KIND_SELECT: (frozenset({"task"}), frozenset({"request_id"})),
    KIND_TASK: (frozenset({"task"}), frozenset({"request_id"})),
    KIND_ESTOP: (frozenset(), frozenset({"request_id", "reason"})),
}


def parse_request(payload: bytes | bytearray | memoryview | None, kind: str) -> dict[str, Any]:
    """Decode and validate a request of ``kind`` (``select``, ``task`` or ``estop``).

    Returns:
        The validated document; ``task`` (select, task) is a dict, ``reason`` (estop,
        optional) a string, ``request_id`` (optional) a string.

    Raises:
        Any :func:`parse_document` error, and MissingField, WrongKind, UnknownField,
        InvalidRemoteField (each with ``request_id`` set when it could be read).
    """
    required, optional = _REQUEST_FIELDS[kind]
    doc = parse_document(payload)
    rid: str | None = None
    try:
        rid = _request_id(doc)
        if "kind" not in doc:
            raise MissingField(f"missing 'kind' (expected {kind!r})")
        if doc["kind"] != kind:
            raise WrongKind(f"kind {str(doc['kind'])[:40]!r} on the {kind!r} key")
        fields = set(doc) - {"schema", "kind"}
        missing = sorted(required - fields)
        if missing:
            raise MissingField(f"{kind}: missing {missing}")
        unknown = sorted(fields - required - optional)
        if unknown:
            raise UnknownField(f"{kind}: unknown fields {[u[:40] for u in unknown]}")
        if "task" in required and not isinstance(doc["task"], dict):
            raise InvalidRemoteField(f"{kind}: 'task' must be a JSON object (a task document)")
        if "reason" in doc:
            reason = doc["reason"]
            if not isinstance(reason, str) or len(reason) > MAX_REASON_CHARS:
                raise InvalidRemoteField(f"reason must be a string of at most {MAX_REASON_CHARS}")
    except RemoteError as exc:
        exc.request_id = rid
        raise
    return doc


@dataclass(frozen=True, slots=True)
class StatusMessage:
    """A decoded ``status`` publication.

    Attributes:
        robot: robot id.
        seq: publication counter (starts at 0).
        status: the status handler's document (controller state, tracking errors).
        remote: the server's counters.
    """

    robot: str
    seq: int
    status: dict[str, Any]
    remote: dict[str, Any]


def parse_status(payload: bytes | bytearray | memoryview | None) -> StatusMessage:
    """Decode a ``status`` publication.

    Raises:
        Any :func:`parse_document` error; WrongKind (e.g. an ``error`` document),
        MissingField, InvalidRemoteField.
    """
    doc = parse_document(payload)
    if doc.get("kind") != KIND_STATUS:
        raise WrongKind(f"kind {str(doc.get('kind'))[:40]!r}, expected 'status'")
    for name in ("robot", "seq", "status", "remote"):
        if name not in doc:
            raise MissingField(f"status: missing {name!r}")
    seq = doc["seq"]
    if not isinstance(doc["robot"], str) or type(seq) is not int or seq < 0:
        raise InvalidRemoteField("status: 'robot' must be a string, 'seq' an int >= 0")
    if not isinstance(doc["status"], dict) or not isinstance(doc["remote"], dict):
        raise InvalidRemoteField("status: 'status' and 'remote' must be objects")
    return StatusMessage(doc["robot"], seq, doc["status"], doc["remote"])


# --- building -----------------------------------------------------------------------


def _to_json(value: Any) -> Any:
    """``json.dumps`` fallback: numpy arrays and scalars become lists / numbers."""
    tolist = getattr(value, "tolist", None)
    if callable(tolist):
        return tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def encode_document(doc: Mapping[str, Any]) -> bytes:
    """Compact UTF-8 JSON of ``doc``, checked like a received payload.

    Raises:
        NonFiniteNumber: a NaN or infinite number.
        InvalidRemoteField: a value JSON cannot represent.
        PayloadTooLarge: more than :data:`MAX_PAYLOAD_BYTES` bytes.
        TooDeep: nested deeper than :data:`MAX_NESTING`.
    """
    try:
        text = json.dumps(
            doc, allow_nan=False, ensure_ascii=False, separators=(",", ":"), default=_to_json
        )
    except ValueError as exc:
        if "Circular" in str(exc):
            raise InvalidRemoteField(f"cannot encode: {exc}") from None
        raise NonFiniteNumber(f"cannot encode: {exc}") from None
    except (TypeError, RecursionError) as exc:
        raise InvalidRemoteField(f"cannot encode: {str(exc)[:200]}") from None
    data = text.encode("utf-8")
    if len(data) > MAX_PAYLOAD_BYTES:
        raise PayloadTooLarge(f"document of {len(data)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    if _depth(json.loads(text)) > MAX_NESTING:
        raise TooDeep(f"document nested deeper than {MAX_NESTING}")
    return data


def _envelope(kind: str, request_id: str | None, **fields: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {"schema": SCHEMA, "kind": kind}
    if request_id is not None:
        doc["request_id"] = request_id
    doc.update(fields)
    return doc


def _task(task: Any, what: str) -> dict[str, Any]:
    if not isinstance(task, Mapping):
        raise InvalidRemoteField(f"{what}: the task must be a mapping, got {type(task).__name__}")
    return dict(task)


def _check_rid(request_id: str | None) -> str | None:
    if request_id is None:
        return None
    return _request_id({"request_id": request_id})


def make_select_request(task: Mapping[str, Any], request_id: str | None = None) -> bytes:
    """A ``select`` request carrying the task document ``task``."""
    return encode_document(
        _envelope(KIND_SELECT, _check_rid(request_id), task=_task(task, KIND_SELECT))
    )


def make_task_put(task: Mapping[str, Any], request_id: str | None = None) -> bytes:
    """A ``task`` put carrying the task document ``task``."""
    return encode_document(
        _envelope(KIND_TASK, _check_rid(request_id), task=_task(task, KIND_TASK))
    )


def make_estop(reason: str | None = None, request_id: str | None = None) -> bytes:
    """An ``estop`` put (optional human-readable ``reason``, at most 256 characters)."""
    fields: dict[str, Any] = {}
    if reason is not None:
        if not isinstance(reason, str) or len(reason) > MAX_REASON_CHARS:
            raise InvalidRemoteField(f"reason must be a string of at most {MAX_REASON_CHARS}")
        fields["reason"] = reason
    return encode_document(_envelope(KIND_ESTOP, _check_rid(request_id), **fields))


def make_select_result(result: Mapping[str, Any], request_id: str | None = None) -> bytes:
    """The successful reply to a ``select`` request: ``{"ok": true, "result": result}``.

    Raises:
        BadResult: ``result`` is not a mapping, or not encodable (non-finite, too large).
    """
    if not isinstance(result, Mapping):
        raise BadResult(f"select handler returned {type(result).__name__}, expected a mapping")
    try:
        return encode_document(
            _envelope(KIND_SELECT_RESULT, request_id, ok=True, result=dict(result))
        )
    except RemoteError as exc:
        raise BadResult(f"select result: {exc}") from None


def make_ack(for_kind: str, result: Mapping[str, Any], request_id: str | None = None) -> bytes:
    """The positive outcome of a put: ``{"kind": "ack", "ok": true, "for": ..., "result"}``.

    Raises:
        BadResult: ``result`` is not a mapping, or not encodable.
    """
    if not isinstance(result, Mapping):
        raise BadResult(f"{for_kind} handler returned {type(result).__name__}, expected a mapping")
    try:
        return encode_document(
            _envelope(KIND_ACK, request_id, ok=True, result=dict(result), **{"for": for_kind})
        )
    except RemoteError as exc:
        raise BadResult(f"{for_kind} result: {exc}") from None


def make_error(
    code: str, message: str, *, request_id: str | None = None, for_kind: str | None = None
) -> bytes:
    """An error document ``{"schema", "kind": "error", "ok": false, "error": {code, message}}``
    (plus ``request_id`` and ``for`` when given). The message is cut to 512 characters."""
    fields: dict[str, Any] = {"ok": False}
    if for_kind is not None:
        fields["for"] = for_kind
    fields["error"] = {"code": str(code), "message": str(message)[:MAX_MESSAGE_CHARS]}
    return encode_document(_envelope(KIND_ERROR, request_id, **fields))


def make_status(
    robot: str, seq: int, status: Mapping[str, Any], remote: Mapping[str, Any]
) -> bytes:
    """A ``status`` publication.

    Raises:
        BadResult: ``status`` is not a mapping, or not encodable.
    """
    if not isinstance(status, Mapping):
        raise BadResult(f"status handler returned {type(status).__name__}, expected a mapping")
    try:
        fields = {"robot": robot, "seq": int(seq), "status": dict(status), "remote": dict(remote)}
        return encode_document(_envelope(KIND_STATUS, None, **fields))
    except RemoteError as exc:
        raise BadResult(f"status: {exc}") from None
