"""CAN transport: python-can bus configuration and a standard-id frame port.

Interfaces (SPEC §8):

* ``socketcan`` — the robot (``can0``). The kernel sets the bit rate
  (``ip link set can0 type can bitrate 1000000``); python-can does not.
* ``virtual`` — python-can's in-process bus: every bus opened on the same channel
  name in one process sees the others' frames (not its own).
* ``udp_multicast`` — python-can's bus over UDP multicast, for several processes on
  one host (channel = multicast group, ``udp_port``); needs ``python-can[multicast]``
  (msgpack). Own-message receipt cannot be requested, yet the kernel's multicast
  loopback (on by default on Linux) delivers a bus's own frames back to it: the links
  count those as ``foreign``. Like any UDP, no delivery guarantee.

The NERO protocol uses CAN 2.0 standard 11-bit ids only: :class:`CanPort` sends
:class:`~firmware_bridge.codecs.nero_can.CanFrame` s, which cannot hold an extended id,
always as ``is_extended_id=False`` messages (python-can's default is extended), and
:func:`open_bus` installs a receive filter that passes standard ids only.
"""

from __future__ import annotations

import ipaddress
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import can

from firmware_bridge.codecs.nero_can import CAN_BITRATE, CanFrame, to_can_message

__all__ = [
    "INTERFACES",
    "STANDARD_ID_FILTERS",
    "CanConfig",
    "CanConfigError",
    "CanPort",
    "open_bus",
]

_log = logging.getLogger(__name__)

#: Supported python-can interfaces.
INTERFACES = ("socketcan", "virtual", "udp_multicast")
#: python-can filter list passing every standard (11-bit) id and no extended id.
STANDARD_ID_FILTERS: tuple[dict[str, Any], ...] = ({"can_id": 0, "can_mask": 0, "extended": False},)
_DEFAULT_CHANNELS = {"socketcan": "can0", "virtual": "nero", "udp_multicast": "239.74.163.2"}
#: Linux limit on network interface names (IFNAMSIZ - 1).
_IFNAME_MAX = 15


class CanConfigError(ValueError):
    """A :class:`CanConfig` value is invalid."""


@dataclass(frozen=True, slots=True)
class CanConfig:
    """Validated CAN bus settings.

    Attributes:
        interface: ``"socketcan"``, ``"virtual"`` or ``"udp_multicast"``.
        channel: interface name (socketcan, e.g. ``"can0"``), bus name (virtual) or
            multicast group address (udp_multicast, IPv4 224.0.0.0/4 or IPv6 ff00::/8).
            ``None`` picks the interface's default (``can0``, ``nero``, ``239.74.163.2``).
        bitrate: bus bit rate [bit/s], 1 Mbit/s for the NERO (CAN 2.0 allows at most
            1 Mbit/s). Informative for socketcan (the kernel owns it) and the emulated
            buses.
        udp_port: UDP port of the udp_multicast bus (1..65535; ignored otherwise).
        receive_own_messages: deliver this bus's own frames back to it (socketcan and
            virtual only; udp_multicast cannot be asked to, but multicast loopback
            usually echoes them anyway).

    Raises:
        CanConfigError: unknown interface, bad channel, bit rate or port.
    """

    interface: str = "socketcan"
    channel: str | None = None
    bitrate: int = CAN_BITRATE
    udp_port: int = 43113
    receive_own_messages: bool = False

    def __post_init__(self) -> None:
        if self.interface not in INTERFACES:
            raise CanConfigError(f"CanConfig.interface={self.interface!r}, expected {INTERFACES}")
        channel = self.channel if self.channel is not None else _DEFAULT_CHANNELS[self.interface]
        if not isinstance(channel, str) or not channel:
            raise CanConfigError(f"CanConfig.channel must be a non-empty string, got {channel!r}")
        if self.interface == "socketcan" and (len(channel) > _IFNAME_MAX or "/" in channel):
            raise CanConfigError(f"CanConfig.channel={channel!r} is not a network interface name")
        if self.interface == "udp_multicast":
            try:
                group = ipaddress.ip_address(channel)
            except ValueError:
                raise CanConfigError(
                    f"CanConfig.channel={channel!r}: udp_multicast needs a multicast group address"
                ) from None
            if not group.is_multicast:
                raise CanConfigError(f"CanConfig.channel={channel!r} is not a multicast address")
            if self.receive_own_messages:
                raise CanConfigError("CanConfig: udp_multicast cannot receive its own messages")
        object.__setattr__(self, "channel", channel)
        for name, lo, hi in (("bitrate", 1, CAN_BITRATE), ("udp_port", 1, 65535)):
            value = getattr(self, name)
            if type(value) is not int or not lo <= value <= hi:
                raise CanConfigError(f"CanConfig.{name}={value!r} outside [{lo}, {hi}]")
        if type(self.receive_own_messages) is not bool:
            raise CanConfigError("CanConfig.receive_own_messages must be a bool")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CanConfig:
        """From a mapping with the attribute names as keys (all optional).

        Raises:
            CanConfigError: not a mapping, an unknown key, or an invalid value.
        """
        if not isinstance(data, Mapping):
            raise CanConfigError(f"CanConfig.from_dict: expected a mapping, got {data!r}")
        known = {"interface", "channel", "bitrate", "udp_port", "receive_own_messages"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise CanConfigError(f"CanConfig.from_dict: unknown keys {unknown}")
        return cls(**dict(data))


def open_bus(cfg: CanConfig) -> can.BusABC:
    """Open the python-can bus of ``cfg`` with the standard-id receive filter.

    The caller shuts it down (``bus.shutdown()``, or :meth:`CanPort.close`).

    Raises:
        can.CanError: python-can could not open the bus (e.g. no such socketcan
            interface, or socketcan unsupported by the kernel).
        ImportError: udp_multicast without msgpack (``python-can[multicast]``).
    """
    filters = [dict(f) for f in STANDARD_ID_FILTERS]
    if cfg.interface == "udp_multicast":
        return can.Bus(
            interface="udp_multicast",
            channel=cfg.channel,
            port=cfg.udp_port,
            receive_own_messages=False,
            fd=False,
            can_filters=filters,
        )
    return can.Bus(
        interface=cfg.interface,
        channel=cfg.channel,
        receive_own_messages=cfg.receive_own_messages,
        can_filters=filters,
    )


class CanPort:
    """Standard-id frame I/O on an open python-can bus, without threads.

    The owner polls: :meth:`poll` / :meth:`pump` never block, so a control loop (or a
    lockstep simulation) decides when frames are read. Counters: ``sent``,
    ``send_errors``, ``received``, ``rejected`` (extended-id, remote, error or FD
    frames that slipped past the filter; dropped here).

    Args:
        bus: an open bus (from :func:`open_bus`); :meth:`close` shuts it down.
    """

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.sent = 0
        self.send_errors = 0
        self.received = 0
        self.rejected = 0

    @classmethod
    def open(cls, cfg: CanConfig) -> CanPort:
        """A port on a new bus opened with :func:`open_bus`."""
        return cls(open_bus(cfg))

    def send(self, frame: CanFrame, timeout_s: float | None = None) -> bool:
        """Send one frame as a classic data frame with a standard id.

        Args:
            frame: the frame (11-bit id by construction).
            timeout_s: python-can send timeout [s] (None: the interface's default).

        Returns:
            True if the bus accepted it; False (logged, counted in ``send_errors``) on a
            :class:`can.CanError` — a full transmit queue must not stop a control loop.
        """
        if not isinstance(frame, CanFrame):
            raise TypeError(f"CanPort.send: expected a CanFrame, got {type(frame).__name__}")
        try:
            self.bus.send(to_can_message(frame), timeout=timeout_s)
        except can.CanError as exc:
            self.send_errors += 1
            _log.warning("CAN send of 0x%03X failed: %s", frame.arbitration_id, exc)
            return False
        self.sent += 1
        return True

    def recv(self, timeout_s: float | None = 0.0) -> can.Message | None:
        """The next received standard data frame, or None after ``timeout_s`` [s]
        (0: do not wait; None: wait forever). Non-standard frames are dropped and counted."""
        while True:
            msg = self.bus.recv(timeout=timeout_s)
            if msg is None:
                return None
            if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd:
                self.rejected += 1
                continue
            self.received += 1
            return msg

    def poll(self, max_frames: int = 256) -> list[can.Message]:
        """Every frame already received, up to ``max_frames``, without waiting."""
        out: list[can.Message] = []
        while len(out) < max_frames:
            msg = self.recv(0.0)
            if msg is None:
                break
            out.append(msg)
        return out

    def pump(self, handler: Callable[[can.Message], None], max_frames: int = 256) -> int:
        """Hand every frame already received (up to ``max_frames``) to ``handler``.

        Returns:
            Number of frames handed over.
        """
        frames = self.poll(max_frames)
        for msg in frames:
            handler(msg)
        return len(frames)

    def close(self) -> None:
        """Shut the bus down."""
        self.bus.shutdown()

