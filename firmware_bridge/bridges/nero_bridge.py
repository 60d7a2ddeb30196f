"""``ctcs bridge nero``: the NERO CAN link as a process (docs/protocols.md §7).

:class:`NeroBridge` owns the arm's CAN bus (socketcan ``can0`` at 1 Mbit/s on the robot,
``udp_multicast`` or ``virtual`` with the twin) through a
:class:`~firmware_bridge.bridges.nero_link.NeroLink` and talks to the onboard controller
on zenoh (:mod:`firmware_bridge.bridges.relay`):

* CAN feedback → ``NeroLink.on_frame`` (unknown / truncated / malformed / foreign frames
  counted, never raised) → ``ctcs/<robot>/nero/state`` (JSON ``nero_state``: ``q_rad``,
  ``dq_rad_s``, ``current_a``, ``age_s``, ``stale``, ``estop``) every
  ``state_period_s`` while feedback is complete.
* ``ctcs/<robot>/nero/cmd`` (JSON): ``targets`` (``q_rad``: 7 finite numbers → frames
  0x155–0x157, 0x170; beyond the wire range → ``cmd_rejected``), ``enable`` (0x151
  CAN / joint mode / position-speed at ``speed_percent``, then 0x471 enable all),
  ``estop`` (0x150 stop, latched by the firmware), ``resume`` (0x150 resume), ``rearm``.
  Malformed payloads are counted (``cmd_rejected``) and dropped.
* Watchdog (the link's): joint feedback ``stale_after_s`` (50 ms) old → the stale action
  (default 0x150 stop, repeated), joint targets refused. Latching as for the Go2 bridge:
  automatic re-arm until the controller first sends targets, then only on ``rearm``.
* ``ctcs/<robot>/bridge/nero/status`` (JSON ``bridge_status``) every ``status_period_s``.

Threads: :meth:`NeroBridge.run` reads the bus (blocking at most ``tick_period_s``) and
ticks on the caller's thread; zenoh callbacks send commands. Bus sends are serialised by
one lock.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Any

import zenoh

from firmware_bridge.bridges.nero_link import NeroLink, NeroLinkConfig
from firmware_bridge.bridges.relay import (
    NERO_CMD_KINDS,
    RelayPayloadError,
    encode_relay,
    float_list,
    parse_relay,
    relay_keys,
)
from firmware_bridge.bridges.watchdog import next_deadline
from firmware_bridge.codecs.errors import CodecError
from firmware_bridge.codecs.nero_can import CanFrame
from firmware_bridge.transports.can_transport import CanPort
from firmware_bridge.transports.zenoh_transport import BytesPublisher, BytesSubscriber

__all__ = ["NeroBridge", "NeroBridgeConfig"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class NeroBridgeConfig:
    """Settings of :class:`NeroBridge` (values from configs/onboard.yaml ``bridge.nero``).

    link: watchdog and stale action; speed_percent: position-speed mode speed sent with
    ``enable`` [%]; tick_period_s: longest bus read / watchdog tick [s]; state_period_s:
    ``nero_state`` period [s]; status_period_s: status period [s].
    """

    link: NeroLinkConfig = field(default_factory=NeroLinkConfig)
    speed_percent: int = 50
    tick_period_s: float = 0.002
    state_period_s: float = 0.005
    status_period_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("tick_period_s", "state_period_s", "status_period_s"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"NeroBridgeConfig.{name}={value} must be finite and > 0")
            object.__setattr__(self, name, value)
        if type(self.speed_percent) is not int or not 0 <= self.speed_percent <= 100:
            raise ValueError(f"NeroBridgeConfig.speed_percent={self.speed_percent!r} not in 0..100")


def _round(values: Any, digits: int = 7) -> list[float] | None:
    return None if values is None else [round(float(v), digits) for v in values]


class NeroBridge:
    """The NERO bridge on ``port`` (an open CAN port, closed by :meth:`close`) and an open
    zenoh ``session`` (owned by the caller) for robot ``robot_id``."""

    def __init__(self, session: zenoh.Session, port: CanPort, robot_id: str,
                 config: NeroBridgeConfig) -> None:
        self.config = config
        self.robot_id = robot_id
        self.keys = relay_keys(robot_id)
        self.port = port
        self._send_lock = threading.Lock()
        self._lock = threading.Lock()
        self._count: Counter[str] = Counter()
        self._commanded = False
        self._rearm_requested = False
        self._estop_requested = False
        self._last_cmd_s: float | None = None
        self.link = NeroLink(self._send, config=config.link)
        self._entities: list[Any] = []
        self._state_pub = BytesPublisher(session, self.keys.nero_state)
        self._status_pub = BytesPublisher(session, self.keys.nero_status, express=False)
        self._entities += [self._state_pub, self._status_pub]
        self._entities.append(BytesSubscriber(session, self.keys.nero_cmd, self._on_cmd))

    def _send(self, frame: CanFrame) -> None:
        with self._send_lock:
            self.port.send(frame, timeout_s=0.0)

    # -- commands (zenoh thread) -----------------------------------------------------------
    def _on_cmd(self, payload: bytes) -> None:
        try:
            doc = parse_relay(payload, NERO_CMD_KINDS)
            kind = doc["kind"]
            if kind == "targets":
                q = float_list(doc, "q_rad", 7)
        except RelayPayloadError as exc:
            with self._lock:
                self._count["cmd_rejected"] += 1
            _log.warning("nero bridge: command rejected: %s", exc)
            return
        with self._lock:
            self._count[f"cmd_{kind}"] += 1
            self._last_cmd_s = time.monotonic()
        if kind == "targets":
            try:
                sent = self.link.send_joint_targets(q)
            except CodecError as exc:  # beyond the wire range
                with self._lock:
                    self._count["cmd_rejected"] += 1
                _log.warning("nero bridge: targets rejected: %s", exc)
                return
            if sent:
                with self._lock:
                    self._commanded = True
        elif kind == "enable":
            self.link.set_mode(self.config.speed_percent)
            self.link.enable()
        elif kind == "estop":
            self.link.estop()
        elif kind == "resume":
            self.link.resume()
        else:  # rearm
            with self._lock:
                self._rearm_requested = True

    # -- loop -------------------------------------------------------------------------------
    def tick(self, now_s: float | None = None) -> None:
        """Watchdog and re-arming."""
        now = time.monotonic() if now_s is None else now_s
        with self._lock:
            rearm, self._rearm_requested = self._rearm_requested, False
            commanded = self._commanded
        if self.link.stale and (rearm or not commanded):
            if self.link.rearm(now):
                _log.info("nero bridge: re-armed (%s)", "requested" if rearm else "no command yet")
        self.link.tick(now)

    def state_payload(self, now_s: float | None = None) -> bytes | None:
        """The ``nero_state`` document, or None until the feedback is complete."""
        now = time.monotonic() if now_s is None else now_s
        fb = self.link.feedback()
        if fb is None:
            return None
        status = fb.status
        estop = None if status is None else status.arm_status == 0x01
        return encode_relay("nero_state", q_rad=_round(fb.q_rad), dq_rad_s=_round(fb.dq_rad_s),
                            current_a=_round(fb.current_a, 4), age_s=round(now - fb.stamp_s, 6),
                            stale=self.link.stale, estop=estop)

    def status(self) -> dict[str, Any]:
        """Counters and watchdog state (the ``bridge_status`` fields)."""
        now = time.monotonic()
        link = asdict(self.link.counters)
        fb = self.link.feedback()
        with self._lock:
            own = dict(self._count)
            last_cmd = self._last_cmd_s
        return {
            "bridge": "nero",
            "robot": self.robot_id,
            "stale": self.link.stale,
            "state_age_s": None if fb is None else round(now - fb.stamp_s, 6),
            "command_age_s": None if last_cmd is None else round(now - last_cmd, 6),
            "counters": {
                "frames_received": link["received"], "unknown": link["unknown"],
                "truncated": link["truncated"], "malformed": link["malformed"],
                "foreign": link["foreign"], "watchdog_trips": link["stale"],
                "targets_sent": link["commands_sent"],
                "targets_blocked": link["commands_blocked"], "stop_sent": link["stop_sent"],
                "frames_sent": link["frames_sent"], "bus_rejected": self.port.rejected,
                "bus_send_errors": self.port.send_errors,
                "cmd_rejected": own.get("cmd_rejected", 0),
                "commands": {k[4:]: v for k, v in own.items()
                             if k.startswith("cmd_") and k != "cmd_rejected"},
                "dropped": link["unknown"] + link["truncated"] + link["malformed"]
                + own.get("cmd_rejected", 0),
                "rejected_by_type": link["rejected_by_type"],
            },
        }

    def publish_status(self) -> None:
        """One ``bridge_status`` on ``ctcs/<robot>/bridge/nero/status``."""
        self._status_pub.put(encode_relay("bridge_status", **self.status()))

    def run(self, stop: threading.Event) -> dict[str, Any]:
        """Read the bus, tick, publish state and status until ``stop`` is set; returns the
        final status."""
        cfg = self.config
        next_state = next_status = next_tick = time.monotonic()
        while not stop.is_set():
            msg = self.port.recv(timeout_s=cfg.tick_period_s)
            # Drain the bus only until the next periodic duty is due: behind a backlog (a
            # starved host, the arm's 2250 frames/s arriving in bursts) an unbounded drain
            # published no state for over a second; the rest waits in the socket buffer.
            due = min(next_tick, next_state, next_status)
            while msg is not None:
                self.link.on_frame(msg)
                if time.monotonic() >= due:
                    break
                msg = self.port.recv(timeout_s=0.0)
            now = time.monotonic()
            if now >= next_tick:
                self.tick(now)
                next_tick = next_deadline(next_tick, cfg.tick_period_s, now)
            if now >= next_state:
                payload = self.state_payload(now)
                if payload is not None:
                    self._state_pub.put(payload)
                next_state = next_deadline(next_state, cfg.state_period_s, now)
            if now >= next_status:
                self.publish_status()
                next_status = next_deadline(next_status, cfg.status_period_s, now)
        return self.status()

    def close(self) -> None:
        """Undeclare the zenoh entities and shut the CAN bus down."""
        for entity in reversed(self._entities):
            try:
                entity.close()
            except Exception:
                _log.exception("nero bridge: closing %s failed", entity)
        self._entities.clear()
        try:
            self.port.close()
        except Exception:
            _log.exception("nero bridge: shutting the CAN bus down failed")
