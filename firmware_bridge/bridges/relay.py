"""The keys and payloads between the onboard controller and the bridge processes.

The bridges (``ctcs bridge go2`` / ``ctcs bridge nero``) own the robot-side links; the
controller talks to them on ``ctcs/<robot>/…`` keys (docs/protocols.md §7):

=================================  =========  =================================================
key                                direction  payload
=================================  =========  =================================================
``ctcs/<robot>/go2/lowstate``      bridge→    ``LowState_`` CDR, forwarded verbatim once the
                                              bridge accepted it (CRC, finite values)
``ctcs/<robot>/go2/lowcmd``        →bridge    ``LowCmd_`` CDR (the bridge checks its CRC and
                                              forwards it to ``rt/lowcmd`` unless tripped)
``ctcs/<robot>/go2/ctl``           →bridge    JSON ``ctcs.bridge/1`` ``{"kind": "rearm"}``
``ctcs/<robot>/nero/state``        bridge→    JSON ``ctcs.bridge/1`` ``nero_state``
``ctcs/<robot>/nero/cmd``          →bridge    JSON ``ctcs.bridge/1``: ``targets`` (``q_rad``,
                                              7 finite numbers), ``enable``, ``estop``,
                                              ``resume``, ``rearm``
``ctcs/<robot>/bridge/go2/status``  bridge→   JSON ``bridge_status`` (counters, watchdog)
``ctcs/<robot>/bridge/nero/status`` bridge→   idem
=================================  =========  =================================================

JSON payloads: one UTF-8 object of at most :data:`MAX_RELAY_PAYLOAD_BYTES`, ``"schema":
"ctcs.bridge/1"``, a ``"kind"``, finite numbers only; anything else raises
:class:`RelayPayloadError` (the receiver counts and drops it).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from firmware_bridge.remote.messages import check_robot_id

__all__ = [
    "MAX_RELAY_PAYLOAD_BYTES",
    "NERO_CMD_KINDS",
    "RELAY_SCHEMA",
    "RelayKeys",
    "RelayPayloadError",
    "encode_relay",
    "float_list",
    "parse_relay",
    "relay_keys",
]

#: Schema (and version) of the JSON relay payloads.
RELAY_SCHEMA = "ctcs.bridge/1"
#: Largest JSON relay payload accepted [bytes].
MAX_RELAY_PAYLOAD_BYTES = 16 * 1024
#: Kinds accepted on ``ctcs/<robot>/nero/cmd``.
NERO_CMD_KINDS = ("targets", "enable", "estop", "resume", "rearm")


class RelayPayloadError(ValueError):
    """A relay payload is not a valid ``ctcs.bridge/1`` document."""


@dataclass(frozen=True, slots=True)
class RelayKeys:
    """The controller↔bridge keys of one robot (see the module docstring)."""

    go2_lowstate: str
    go2_lowcmd: str
    go2_ctl: str
    nero_state: str
    nero_cmd: str
    go2_status: str
    nero_status: str


def relay_keys(robot_id: str) -> RelayKeys:
    """The keys under ``ctcs/<robot_id>/`` (robot id checked like the remote API's)."""
    b = f"ctcs/{check_robot_id(robot_id)}"
    return RelayKeys(f"{b}/go2/lowstate", f"{b}/go2/lowcmd", f"{b}/go2/ctl",
                     f"{b}/nero/state", f"{b}/nero/cmd",
                     f"{b}/bridge/go2/status", f"{b}/bridge/nero/status")


def _reject_constant(token: str) -> Any:
    raise RelayPayloadError(f"non-finite number {token}")


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise RelayPayloadError(f"number {text[:40]} overflows a double")
    return value


def encode_relay(kind: str, **fields: Any) -> bytes:
    """Compact JSON ``{"schema": "ctcs.bridge/1", "kind": kind, **fields}``.

    Raises:
        RelayPayloadError: a non-finite number or more than the size limit.
    """
    try:
        text = json.dumps({"schema": RELAY_SCHEMA, "kind": kind, **fields},
                          allow_nan=False, separators=(",", ":"))
    except ValueError as exc:
        raise RelayPayloadError(f"cannot encode {kind}: {exc}") from None
    data = text.encode("utf-8")
    if len(data) > MAX_RELAY_PAYLOAD_BYTES:
        raise RelayPayloadError(f"{kind}: {len(data)} bytes exceeds {MAX_RELAY_PAYLOAD_BYTES}")
    return data


def parse_relay(payload: bytes | bytearray | memoryview | None,
                kinds: Sequence[str] | None = None) -> dict[str, Any]:
    """Decode a relay document; ``kinds``: the kinds accepted (None: any).

    Raises:
        RelayPayloadError: empty, too large, not UTF-8 JSON, not an object, a non-finite
            number, wrong schema, a kind not in ``kinds``.
    """
    if payload is None or len(payload) == 0:
        raise RelayPayloadError("empty payload")
    if len(payload) > MAX_RELAY_PAYLOAD_BYTES:
        raise RelayPayloadError(f"{len(payload)} bytes exceeds {MAX_RELAY_PAYLOAD_BYTES}")
    try:
        doc = json.loads(bytes(payload).decode("utf-8"), parse_constant=_reject_constant,
                         parse_float=_finite)
    except RelayPayloadError:
        raise
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise RelayPayloadError(f"not UTF-8 JSON: {str(exc)[:200]}") from None
    if not isinstance(doc, dict):
        raise RelayPayloadError(f"expected a JSON object, got {type(doc).__name__}")
    if doc.get("schema") != RELAY_SCHEMA:
        raise RelayPayloadError(f"schema {str(doc.get('schema'))[:80]!r}, expected {RELAY_SCHEMA!r}")
    kind = doc.get("kind")
    if not isinstance(kind, str) or (kinds is not None and kind not in kinds):
        raise RelayPayloadError(f"kind {str(kind)[:40]!r} not in {list(kinds or [])}")
    return doc


def float_list(doc: Mapping[str, Any], key: str, n: int) -> list[float]:
    """``doc[key]`` as n finite floats.

    Raises:
        RelayPayloadError: missing, not a list of n numbers, or non-finite.
    """
    value = doc.get(key)
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
        raise RelayPayloadError(f"{key}: expected a list of {n} numbers")
    out = [float(x) for x in value]
    if not all(map(math.isfinite, out)):
        raise RelayPayloadError(f"{key}: non-finite number")
    return out
