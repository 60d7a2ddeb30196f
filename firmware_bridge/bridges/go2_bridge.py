"""``ctcs bridge go2``: the Go2 driver link as a process (docs/protocols.md §7).

:class:`Go2Bridge` sits between the robot's ``rt/lowcmd`` / ``rt/lowstate`` (the Go2's
zenoh–DDS bridge, or the twin) and the onboard controller's relay keys
(:mod:`firmware_bridge.bridges.relay`):

* ``rt/lowstate`` → :class:`~firmware_bridge.bridges.go2_link.Go2Link` (length, CDR
  header, SDK CRC, finite values; drops counted) → accepted samples forwarded verbatim on
  ``ctcs/<robot>/go2/lowstate``.
* ``ctcs/<robot>/go2/lowcmd`` → decoded with the CRC check (drops counted as
  ``cmd_bad_crc`` / ``cmd_malformed``) → ``Go2Link.send_lowcmd`` → ``rt/lowcmd``.
* State watchdog (the link's): no accepted state for ``stale_after_s`` (50 ms) → the
  damping command on ``rt/lowcmd`` at once and every tick; controller commands refused.
* Command watchdog: once the controller has commanded, a gap of ``command_timeout_s``
  (50 ms) without a valid command also sends the damping command every tick
  (``command_timeouts`` counts the gaps) until commands come back.
* Latching: a state-watchdog trip latches. Until the first controller command the bridge
  re-arms by itself as soon as state is fresh (nothing was being controlled); after that
  only a ``rearm`` on ``ctcs/<robot>/go2/ctl`` (sent by the controller when an operator
  resumes) clears it.
* ``ctcs/<robot>/bridge/go2/status`` (JSON ``bridge_status``) every ``status_period_s``.

Threads: zenoh callbacks feed the link; :meth:`Go2Bridge.run` ticks on the caller's thread.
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

from firmware_bridge.bridges.go2_link import LOWCMD_KEY, LOWSTATE_KEY, Go2Link, Go2LinkConfig
from firmware_bridge.bridges.relay import (
    RelayPayloadError,
    encode_relay,
    parse_relay,
    relay_keys,
)
from firmware_bridge.bridges.watchdog import next_deadline
from firmware_bridge.codecs.errors import CodecError, CrcMismatch
from firmware_bridge.codecs.unitree_go import check_lowcmd, encode_lowcmd
from firmware_bridge.transports.zenoh_transport import BytesPublisher, BytesSubscriber

__all__ = ["Go2Bridge", "Go2BridgeConfig"]

_log = logging.getLogger(__name__)


def _positive(owner: str, name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{owner}.{name}={value} must be finite and > 0")
    return value


@dataclass(frozen=True)
class Go2BridgeConfig:
    """Settings of :class:`Go2Bridge` (values from configs/onboard.yaml ``bridge.go2``).

    link: the state watchdog and damping gain; command_timeout_s: controller silence that
    sends damping [s]; tick_period_s: watchdog tick [s]; status_period_s: status period [s].
    """

    link: Go2LinkConfig = field(default_factory=Go2LinkConfig)
    command_timeout_s: float = 0.050
    tick_period_s: float = 0.005
    status_period_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("command_timeout_s", "tick_period_s", "status_period_s"):
            object.__setattr__(self, name, _positive("Go2BridgeConfig", name, getattr(self, name)))


class Go2Bridge:
    """The Go2 bridge on an open zenoh ``session`` for robot ``robot_id``.

    Args:
        session: an open zenoh session (owned by the caller).
        robot_id: the ``<robot>`` key chunk.
        config: settings.
        lowcmd_key, lowstate_key: the robot-side keys.
    """

    def __init__(self, session: zenoh.Session, robot_id: str, config: Go2BridgeConfig,
                 *, lowcmd_key: str = LOWCMD_KEY, lowstate_key: str = LOWSTATE_KEY) -> None:
        self.config = config
        self.robot_id = robot_id
        self.keys = relay_keys(robot_id)
        self._lock = threading.Lock()
        self._count: Counter[str] = Counter()
        self._last_cmd_s: float | None = None
        self._commanded = False       # a controller command was ever forwarded
        self._timed_out = False
        self._rearm_requested = False
        self._entities: list[Any] = []
        self._robot_pub = BytesPublisher(session, lowcmd_key)
        self.link = Go2Link(self._robot_pub.put, config=config.link)
        self._damping_bytes = encode_lowcmd(
            Go2Link.damping_command(config.link.damping_kd_Nms_per_rad))
        self._state_pub = BytesPublisher(session, self.keys.go2_lowstate)
        self._status_pub = BytesPublisher(session, self.keys.go2_status, express=False)
        self._entities += [self._robot_pub, self._state_pub, self._status_pub]
        self._entities.append(BytesSubscriber(session, lowstate_key, self._on_lowstate))
        self._entities.append(BytesSubscriber(session, self.keys.go2_lowcmd, self._on_cmd))
        self._entities.append(BytesSubscriber(session, self.keys.go2_ctl, self._on_ctl))

    # -- callbacks (zenoh threads) ---------------------------------------------------------
    def _on_lowstate(self, payload: bytes) -> None:
        if self.link.on_lowstate(payload):
            self._state_pub.put(payload)

    def _on_cmd(self, payload: bytes) -> None:
        try:
            check_lowcmd(payload)   # length, header, SDK CRC, finite values
        except CodecError as exc:
            with self._lock:
                self._count["cmd_bad_crc" if isinstance(exc, CrcMismatch) else "cmd_malformed"] += 1
            return
        with self._lock:
            self._last_cmd_s = time.monotonic()
            self._commanded = True
            self._count["cmd_received"] += 1
        self.link.send_encoded(payload)  # refused (damping sent instead) while tripped

    def _on_ctl(self, payload: bytes) -> None:
        try:
            parse_relay(payload, ("rearm",))
        except RelayPayloadError as exc:
            with self._lock:
                self._count["ctl_rejected"] += 1
            _log.warning("go2 bridge: control payload rejected: %s", exc)
            return
        with self._lock:
            self._rearm_requested = True

    # -- loop -------------------------------------------------------------------------------
    def tick(self, now_s: float | None = None) -> None:
        """Watchdogs: state (link), command silence, re-arming."""
        now = time.monotonic() if now_s is None else now_s
        with self._lock:
            rearm, self._rearm_requested = self._rearm_requested, False
            commanded = self._commanded
            last_cmd = self._last_cmd_s
        if self.link.stale and (rearm or not commanded):
            if self.link.rearm(now):
                _log.info("go2 bridge: re-armed (%s)", "requested" if rearm else "no command yet")
        tripped = self.link.tick(now)
        timed_out = (not tripped and last_cmd is not None
                     and now - last_cmd >= self.config.command_timeout_s)
        with self._lock:
            if timed_out and not self._timed_out:
                self._count["command_timeouts"] += 1
                _log.warning("go2 bridge: no controller command for %.0f ms: damping",
                             1e3 * self.config.command_timeout_s)
            self._timed_out = timed_out
        if timed_out:
            self._robot_pub.put(self._damping_bytes)

    def status(self) -> dict[str, Any]:
        """The bridge's counters and watchdog state (the ``bridge_status`` fields)."""
        now = time.monotonic()
        link = asdict(self.link.counters)
        with self._lock:
            own = dict(self._count)
            last_cmd = self._last_cmd_s
            timed_out = self._timed_out
        age = self.link.state_age_s(now)
        return {
            "bridge": "go2",
            "robot": self.robot_id,
            "stale": self.link.stale,
            "command_timeout": timed_out,
            "state_age_s": None if age is None else round(age, 6),
            "command_age_s": None if last_cmd is None else round(now - last_cmd, 6),
            "counters": {
                "state_received": link["received"], "state_bad_crc": link["bad_crc"],
                "state_malformed": link["malformed"], "watchdog_trips": link["stale"],
                "commands_forwarded": link["commands_sent"],
                "commands_blocked": link["commands_blocked"],
                "damping_sent": link["damping_sent"],
                "cmd_received": own.get("cmd_received", 0),
                "cmd_bad_crc": own.get("cmd_bad_crc", 0),
                "cmd_malformed": own.get("cmd_malformed", 0),
                "ctl_rejected": own.get("ctl_rejected", 0),
                "command_timeouts": own.get("command_timeouts", 0),
                "dropped": link["bad_crc"] + link["malformed"] + own.get("cmd_bad_crc", 0)
                + own.get("cmd_malformed", 0),
                "rejected_by_type": link["rejected_by_type"],
            },
        }

    def publish_status(self) -> None:
        """One ``bridge_status`` on ``ctcs/<robot>/bridge/go2/status``."""
        self._status_pub.put(encode_relay("bridge_status", **self.status()))

    def run(self, stop: threading.Event) -> dict[str, Any]:
        """Tick and publish status until ``stop`` is set; returns the final status."""
        cfg = self.config
        next_tick = next_status = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            if now >= next_tick:
                self.tick(now)
                next_tick = next_deadline(next_tick, cfg.tick_period_s, now)
            if now >= next_status:
                self.publish_status()
                next_status = next_deadline(next_status, cfg.status_period_s, now)
            stop.wait(max(0.0, min(next_tick, next_status) - time.monotonic()))
        return self.status()

    def close(self) -> None:
        """Undeclare every zenoh entity."""
        for entity in reversed(self._entities):
            try:
                entity.close()
            except Exception:  # a half-closed session must not stop the shutdown
                _log.exception("go2 bridge: closing %s failed", entity)
        self._entities.clear()
