"""Go2 link: ``LowCmd_`` out on ``rt/lowcmd``, ``LowState_`` in from ``rt/lowstate``.

:class:`Go2Link` is transport-agnostic: it sends encoded commands through a
``send(bytes)`` callable and is fed received samples through :meth:`Go2Link.on_lowstate`.
:class:`Go2ZenohLink` wires it to a zenoh session.

Units SI; motor slots in the Go2 **wire** order 0..11 = FR, FL, RR, RL × (hip, thigh,
calf) (``GO2_MOTOR_SLOTS``). Conversion to the model's tree order is the controller's
job (``ctcs.model.JointOrder``), not this module's.

Rules (docs/protocols.md §4):

* A sample is accepted if it decodes (length, CDR header, SDK CRC) and every value the
  controller reads is finite (motor 0..11 ``q``, ``dq``, ``tau_est``; IMU quaternion,
  gyroscope, accelerometer). A CRC failure is dropped and counted in ``bad_crc``; any
  other failure in ``malformed``. A dropped sample never replaces the accepted state.
* Watchdog: when the last accepted state is ``stale_after_s`` (50 ms) old or older —
  or no state came within 50 ms of the link's creation — the link trips: ``stale``
  becomes True, ``counters.stale`` counts the trip, the damping command (all 12
  motors mode 0x01, q = dq = 0, kp = 0, kd = ``damping_kd_Nms_per_rad``, tau = 0) is
  sent at once and again on every :meth:`Go2Link.tick`, and controller commands are
  refused (``commands_blocked``). The trip is latched: :meth:`Go2Link.rearm` clears
  it once state is fresh again.

Thread-safe: ``on_lowstate`` may run on a transport thread while the control loop calls
``send_command`` / ``tick``. ``send`` is never called with the internal lock held.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import zenoh

from firmware_bridge.bridges.watchdog import Watchdog
from firmware_bridge.codecs.errors import CodecError, CrcMismatch, InvalidField
from firmware_bridge.codecs.unitree_go import (
    LOWSTATE_LAYOUT,
    LowCmd_,
    LowState_,
    decode_lowstate_values,
    encode_lowcmd,
    make_lowcmd,
)
from firmware_bridge.transports.zenoh_transport import BytesPublisher, BytesSubscriber

__all__ = [
    "GO2_NUM_MOTORS",
    "LOWCMD_KEY",
    "LOWSTATE_KEY",
    "Go2Link",
    "Go2LinkConfig",
    "Go2LinkCounters",
    "Go2State",
    "Go2ZenohLink",
]

#: Zenoh key of the command (controller -> robot).
LOWCMD_KEY = "rt/lowcmd"
#: Zenoh key of the state (robot -> controller).
LOWSTATE_KEY = "rt/lowstate"
#: Motor slots used by the Go2 (0..11); slots 12..19 of the messages are unused.
GO2_NUM_MOTORS = 12


@dataclass(frozen=True, slots=True)
class Go2LinkConfig:
    """Settings of :class:`Go2Link`.

    Attributes:
        stale_after_s: watchdog limit on the age of the last accepted state [s]
            (SPEC §8: 50 ms).
        damping_kd_Nms_per_rad: velocity gain of the damping command [N·m·s/rad]. 3.0 is
            the order of the passive/damping gains in Unitree's low-level examples: the
            legs fold slowly under the body's weight instead of collapsing; confirm on
            the robot.

    Raises:
        ValueError: non-positive or non-finite values.
    """

    stale_after_s: float = 0.050
    damping_kd_Nms_per_rad: float = 3.0

    def __post_init__(self) -> None:
        for name in ("stale_after_s", "damping_kd_Nms_per_rad"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"Go2LinkConfig.{name}={value} must be finite and > 0")
            object.__setattr__(self, name, value)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Go2LinkConfig:
        """From a mapping with the attribute names as keys (all optional).

        Raises:
            ValueError: an unknown key or an invalid value.
        """
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"Go2LinkConfig.from_dict: unknown keys {unknown}")
        return cls(**dict(data))


@dataclass(frozen=True, slots=True)
class Go2LinkCounters:
    """Counters since the link was created.

    Attributes:
        received: state samples accepted.
        bad_crc: samples dropped for a CRC mismatch.
        malformed: samples dropped for any other reason (length, header, non-finite).
        stale: watchdog trips.
        commands_sent: controller commands sent.
        commands_blocked: controller commands refused while tripped.
        damping_sent: damping commands sent.
        rejected_by_type: dropped samples by error class name.
    """

    received: int = 0
    bad_crc: int = 0
    malformed: int = 0
    stale: int = 0
    commands_sent: int = 0
    commands_blocked: int = 0
    damping_sent: int = 0
    rejected_by_type: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Go2State:
    """An accepted ``LowState_`` and when it arrived.

    Attributes:
        msg: the decoded message (motor slots in wire order).
        stamp_s: receipt time on the link's clock [s].
    """

    msg: LowState_
    stamp_s: float


#: Positions (in the flat ``LowState_`` values) of what the controller reads: the IMU's
#: quaternion, gyroscope and accelerometer, and q, dq, tau_est of motors 0..11.
_READ_BY_CONTROLLER: tuple[int, ...] = tuple(
    [LOWSTATE_LAYOUT.value_index(f"imu_state.{m}") + k
     for m, n in (("quaternion", 4), ("gyroscope", 3), ("accelerometer", 3)) for k in range(n)]
    + [LOWSTATE_LAYOUT.value_index(f"motor_state[{i}].{m}")
       for i in range(GO2_NUM_MOTORS) for m in ("q", "dq", "tau_est")])


def _check_finite(values: tuple[Any, ...]) -> None:
    """Raise InvalidField if a value the controller reads is NaN or infinite."""
    if not all(map(math.isfinite, map(values.__getitem__, _READ_BY_CONTROLLER))):
        raise InvalidField("LowState_: non-finite IMU or motor 0..11 value")


def _twelve(name: str, values: Sequence[float]) -> list[float]:
    out = list(values)
    if len(out) != GO2_NUM_MOTORS:
        raise ValueError(f"Go2Link: {name} has {len(out)} values, expected {GO2_NUM_MOTORS}")
    return out


class Go2Link:
    """The controller's end of the Go2 low-level link (see the module docstring).

    Args:
        send: called with the CDR bytes of each ``LowCmd_`` to publish on ``rt/lowcmd``.
        config: watchdog and damping settings.
        clock: monotonic time source [s] (injected in tests).
    """

    def __init__(
        self,
        send: Callable[[bytes], Any],
        *,
        config: Go2LinkConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config if config is not None else Go2LinkConfig()
        self._send = send
        self._clock = clock
        self._lock = threading.Lock()
        self._watchdog = Watchdog(self.config.stale_after_s, clock())
        # the last accepted state as checked values and stamp; the message is built when
        # latest() asks (a forwarding bridge never does)
        self._latest_values: tuple[Any, ...] | None = None
        self._latest_stamp_s: float | None = None
        self._latest: Go2State | None = None
        self._count: Counter[str] = Counter()
        self._rejected: Counter[str] = Counter()
        self._damping = self.damping_command(self.config.damping_kd_Nms_per_rad)
        self._damping_bytes = encode_lowcmd(self._damping)

    @staticmethod
    def damping_command(kd_Nms_per_rad: float) -> LowCmd_:
        """The damping ``LowCmd_``: all motors mode 0x01, q = dq = kp = tau = 0, slots
        0..11 kd = ``kd_Nms_per_rad`` [N·m·s/rad] (slots 12..19 kd = 0)."""
        kd = [float(kd_Nms_per_rad)] * GO2_NUM_MOTORS
        return make_lowcmd(kp=[0.0] * GO2_NUM_MOTORS, kd=kd)

    # -- input ---------------------------------------------------------------------------

    def on_lowstate(self, data: bytes | bytearray | memoryview, now_s: float | None = None) -> bool:
        """Handle one ``rt/lowstate`` sample.

        Args:
            data: the sample's CDR bytes.
            now_s: receipt time [s] (default: the link's clock).

        Returns:
            True if accepted; False if dropped (counted, never raised).
        """
        now = self._clock() if now_s is None else now_s
        try:
            values = decode_lowstate_values(data)
            _check_finite(values)
        except CodecError as exc:
            with self._lock:
                self._rejected[type(exc).__name__] += 1
                self._count["bad_crc" if isinstance(exc, CrcMismatch) else "malformed"] += 1
            return False
        with self._lock:
            self._latest_values, self._latest_stamp_s, self._latest = values, now, None
            self._count["received"] += 1
        return True

    def latest(self) -> Go2State | None:
        """The last accepted state (None before the first one)."""
        with self._lock:
            if self._latest is None and self._latest_values is not None:
                assert self._latest_stamp_s is not None
                self._latest = Go2State(LOWSTATE_LAYOUT.build(self._latest_values),
                                        self._latest_stamp_s)
            return self._latest

    def state_age_s(self, now_s: float | None = None) -> float | None:
        """Age of the last accepted state [s] (None before the first one)."""
        now = self._clock() if now_s is None else now_s
        with self._lock:
            stamp = self._latest_stamp_s
        return None if stamp is None else now - stamp

    # -- watchdog ------------------------------------------------------------------------

    @property
    def stale(self) -> bool:
        """True while the watchdog is tripped (damping in force)."""
        with self._lock:
            return self._watchdog.latched

    def _check(self, now: float) -> bool:
        """Update the watchdog; must hold the lock. True if it is latched."""
        last = self._latest_stamp_s
        if self._watchdog.update(now, last):
            self._count["stale"] += 1
        return self._watchdog.latched

    def tick(self, now_s: float | None = None) -> bool:
        """Run the watchdog; while tripped, send the damping command.

        Args:
            now_s: current time [s] (default: the link's clock).

        Returns:
            True if the damping command was sent.
        """
        now = self._clock() if now_s is None else now_s
        with self._lock:
            latched = self._check(now)
        if latched:
            self._send_damping()
        return latched

    def rearm(self, now_s: float | None = None) -> bool:
        """Leave damping if the state is fresh again.

        Returns:
            True if the link accepts commands again.
        """
        now = self._clock() if now_s is None else now_s
        with self._lock:
            last = self._latest_stamp_s
            return self._watchdog.rearm(now, last)

    def _send_damping(self) -> None:
        self._send(self._damping_bytes)
        with self._lock:
            self._count["damping_sent"] += 1

    # -- output --------------------------------------------------------------------------

    def send_command(
        self,
        q: Sequence[float],
        dq: Sequence[float],
        kp: Sequence[float],
        kd: Sequence[float],
        tau: Sequence[float],
        now_s: float | None = None,
    ) -> bool:
        """Send one joint-level command (all 12 motors mode 0x01).

        Args:
            q: position targets [rad], (12,), wire order.
            dq: velocity targets [rad/s], (12,).
            kp: position gains [N·m/rad], (12,), >= 0.
            kd: velocity gains [N·m·s/rad], (12,), >= 0.
            tau: feed-forward torques [N·m], (12,).
            now_s: current time [s] (default: the link's clock).

        Returns:
            True if sent; False if the watchdog is tripped (then the damping command is
            sent instead and the command counted in ``commands_blocked``).

        Raises:
            ValueError: a length other than 12, a negative gain, or a non-finite value
                (``InvalidField``).
        """
        kp_, kd_ = _twelve("kp", kp), _twelve("kd", kd)
        if any(g < 0.0 for g in kp_ + kd_):
            raise ValueError("Go2Link.send_command: gains must be >= 0")
        msg = make_lowcmd(_twelve("q", q), _twelve("dq", dq), kp_, kd_, _twelve("tau", tau))
        return self.send_lowcmd(msg, now_s)

    def send_lowcmd(self, msg: LowCmd_, now_s: float | None = None) -> bool:
        """Send a prepared ``LowCmd_`` (its CRC is filled in here); see :meth:`send_command`."""
        now = self._clock() if now_s is None else now_s
        data = encode_lowcmd(msg)
        with self._lock:
            latched = self._check(now)
            self._count["commands_blocked" if latched else "commands_sent"] += 1
        if latched:
            self._send_damping()
            return False
        self._send(data)
        return True

    def send_encoded(self, data: bytes | bytearray | memoryview,
                     now_s: float | None = None) -> bool:
        """Forward the CDR bytes of a ``LowCmd_`` the caller has already decoded and checked
        (CRC included) without re-encoding it; otherwise as :meth:`send_lowcmd`."""
        now = self._clock() if now_s is None else now_s
        with self._lock:
            latched = self._check(now)
            self._count["commands_blocked" if latched else "commands_sent"] += 1
        if latched:
            self._send_damping()
            return False
        self._send(bytes(data))
        return True

    @property
    def counters(self) -> Go2LinkCounters:
        """Snapshot of the counters."""
        with self._lock:
            return Go2LinkCounters(**self._count, rejected_by_type=dict(self._rejected))


class Go2ZenohLink:
    """A :class:`Go2Link` on a zenoh session: publisher on ``rt/lowcmd``, subscriber on
    ``rt/lowstate`` (received samples are stamped with the link's clock on arrival).

    Args:
        session: an open zenoh session.
        config, clock: as for :class:`Go2Link`.
        lowcmd_key, lowstate_key: the keys (defaults ``rt/lowcmd``, ``rt/lowstate``).
    """

    def __init__(
        self,
        session: zenoh.Session,
        *,
        config: Go2LinkConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
        lowcmd_key: str = LOWCMD_KEY,
        lowstate_key: str = LOWSTATE_KEY,
    ) -> None:
        self.publisher = BytesPublisher(session, lowcmd_key)
        self.link = Go2Link(self.publisher.put, config=config, clock=clock)
        self.subscriber = BytesSubscriber(session, lowstate_key, self.link.on_lowstate)

    def close(self) -> None:
        """Undeclare the subscriber and the publisher."""
        self.subscriber.close()
        self.publisher.close()
