"""NERO link: joint targets out as CAN frames, joint feedback in.

:class:`NeroLink` is transport-agnostic: it sends :class:`CanFrame` s through a
``send(frame)`` callable (e.g. :meth:`firmware_bridge.transports.CanPort.send`) and is
fed received frames through :meth:`NeroLink.on_frame` (e.g. by
``port.pump(link.on_frame)`` in the control loop). Joints J1..J7, SI units.

Rules (docs/protocols.md §4):

* Feedback: 0x2A5-0x2A7 and 0x2A9 give the joint positions, 0x251-0x257 motor speed and
  current, 0x2A1 the arm status. Undecodable frames never raise: ``unknown`` (id not in
  the protocol), ``truncated`` (DLC not 8), ``malformed`` (other codec errors: extended
  id, remote/FD frame, bad field); controller-to-arm frames seen on the bus (another
  controller, or our own echo) are ``foreign``.
* Watchdog: the feedback is stale when the *oldest* of the four joint position frames
  is ``stale_after_s`` (50 ms) old or older (or none came within 50 ms of creation).
  The link then trips (latched, ``counters.stale``), refuses joint targets
  (``commands_blocked``) and applies ``on_stale``:

  - ``ESTOP`` (default): sends 0x150 stop — the firmware stops tracking and only damps
    the joints, as the Go2 link does for the legs — and repeats it every
    ``stop_resend_period_s`` while tripped (CAN in tests has no delivery guarantee);
  - ``DISABLE``: sends 0x471 disable-all the same way (the arm goes limp; only
    for an arm that is supported or braked);
  - ``HOLD``: sends nothing; the firmware keeps holding the last target.

  :meth:`NeroLink.rearm` clears the trip once feedback is fresh again and, if the
  watchdog had sent the e-stop, sends 0x150 resume. Re-enabling after ``DISABLE`` is
  the caller's decision.

Thread-safe: ``on_frame`` may run on a receive thread while the control loop calls
``send_joint_targets`` / ``tick``. ``send`` is never called with the internal lock held.
"""

from __future__ import annotations

import enum
import math
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import can

from firmware_bridge.bridges.watchdog import TIME_EPS_S, Watchdog
from firmware_bridge.codecs.errors import BadDlc, CodecError, UnknownFrame
from firmware_bridge.codecs.nero_can import (
    ARM_INPUT_IDS,
    ALL_JOINTS,
    NUM_JOINTS,
    ArmStatus,
    CanFrame,
    CtrlMode,
    EmergencyStop,
    EnableCommand,
    EstopAction,
    JointFeedback,
    MitMode,
    ModeCommand,
    MotorHighSpeed,
    MoveMode,
    decode_frame,
    encode_joint_commands,
)

__all__ = [
    "NeroFeedback",
    "NeroLink",
    "NeroLinkConfig",
    "NeroLinkCounters",
    "NeroStaleAction",
]

_FIRST_JOINTS = (1, 3, 5, 7)


class NeroStaleAction(enum.Enum):
    """What :class:`NeroLink` sends when its feedback goes stale."""

    ESTOP = "estop"
    DISABLE = "disable"
    HOLD = "hold"


@dataclass(frozen=True, slots=True)
class NeroLinkConfig:
    """Settings of :class:`NeroLink`.

    Attributes:
        stale_after_s: watchdog limit on the age of the joint feedback [s] (SPEC §8: 50 ms).
        on_stale: :class:`NeroStaleAction` (or its value ``"estop"``, ``"disable"``,
            ``"hold"``).
        stop_resend_period_s: period of the stop/disable repeats while tripped [s].

    Raises:
        ValueError: non-positive or non-finite times, unknown action.
    """

    stale_after_s: float = 0.050
    on_stale: NeroStaleAction = NeroStaleAction.ESTOP
    stop_resend_period_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("stale_after_s", "stop_resend_period_s"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"NeroLinkConfig.{name}={value} must be finite and > 0")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "on_stale", NeroStaleAction(self.on_stale))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> NeroLinkConfig:
        """From a mapping with the attribute names as keys (all optional).

        Raises:
            ValueError: an unknown key or an invalid value.
        """
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"NeroLinkConfig.from_dict: unknown keys {unknown}")
        return cls(**dict(data))


@dataclass(frozen=True, slots=True)
class NeroLinkCounters:
    """Counters since the link was created.

    Attributes:
        received: feedback frames accepted (joint, motor, status).
        unknown, truncated, malformed: frames that did not decode.
        foreign: valid controller-to-arm frames seen on the bus.
        stale: watchdog trips.
        commands_sent: joint target sets sent (4 frames each).
        commands_blocked: joint target sets refused while tripped.
        stop_sent: stop/disable frames sent by the watchdog.
        frames_sent: every frame handed to ``send``.
        rejected_by_type: undecodable frames by codec error class name.
    """

    received: int = 0
    unknown: int = 0
    truncated: int = 0
    malformed: int = 0
    foreign: int = 0
    stale: int = 0
    commands_sent: int = 0
    commands_blocked: int = 0
    stop_sent: int = 0
    frames_sent: int = 0
    rejected_by_type: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class NeroFeedback:
    """The arm's latest feedback.

    Attributes:
        q_rad: joint positions J1..J7 [rad], (7,).
        stamp_s: receipt time of the oldest of the four position frames [s].
        dq_rad_s: motor speeds [rad/s], (7,), or None until all seven 0x25x frames came.
        current_a: motor current magnitudes [A], (7,), or None likewise.
        status: the last 0x2A1 status, or None.
    """

    q_rad: tuple[float, ...]
    stamp_s: float
    dq_rad_s: tuple[float, ...] | None
    current_a: tuple[float, ...] | None
    status: ArmStatus | None


class NeroLink:
    """The controller's end of the NERO CAN link (see the module docstring).

    Args:
        send: called with each frame to put on the bus.
        config: watchdog settings.
        clock: monotonic time source [s] (injected in tests).
    """

    def __init__(
        self,
        send: Callable[[CanFrame], Any],
        *,
        config: NeroLinkConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config if config is not None else NeroLinkConfig()
        self._send = send
        self._clock = clock
        self._lock = threading.Lock()
        self._watchdog = Watchdog(self.config.stale_after_s, clock())
        self._positions: dict[int, tuple[tuple[float, ...], float]] = {}
        self._motors: dict[int, MotorHighSpeed] = {}
        self._status: ArmStatus | None = None
        self._last_stop_s: float | None = None
        self._watchdog_estop = False
        self._count: Counter[str] = Counter()
        self._rejected: Counter[str] = Counter()

    # -- input ---------------------------------------------------------------------------

    def on_frame(self, frame: CanFrame | can.Message, now_s: float | None = None) -> bool:
        """Handle one received frame.

        Args:
            frame: a :class:`CanFrame` or a received :class:`can.Message`.
            now_s: receipt time [s] (default: the link's clock).

        Returns:
            True if it was accepted feedback; False otherwise (counted, never raised). A
            standard frame with a command id (on a shared bus the link's own commands come
            back) is counted as foreign without being decoded.
        """
        now = self._clock() if now_s is None else now_s
        if frame.arbitration_id in ARM_INPUT_IDS and not getattr(frame, "is_extended_id", False):
            with self._lock:
                self._count["foreign"] += 1
            return False
        try:
            msg = decode_frame(frame)
        except CodecError as exc:
            with self._lock:
                self._rejected[type(exc).__name__] += 1
                if isinstance(exc, UnknownFrame):
                    self._count["unknown"] += 1
                elif isinstance(exc, BadDlc):
                    self._count["truncated"] += 1
                else:
                    self._count["malformed"] += 1
            return False
        with self._lock:
            if isinstance(msg, JointFeedback):
                self._positions[msg.first_joint] = (msg.positions_rad, now)
            elif isinstance(msg, MotorHighSpeed):
                self._motors[msg.joint] = msg
            elif isinstance(msg, ArmStatus):
                self._status = msg
            else:
                self._count["foreign"] += 1
                return False
            self._count["received"] += 1
        return True

    def _last_valid(self) -> float | None:
        """Receipt time of the oldest position frame (None unless all four came)."""
        if len(self._positions) < len(_FIRST_JOINTS):
            return None
        return min(stamp for _, stamp in self._positions.values())

    def feedback(self) -> NeroFeedback | None:
        """The latest feedback (None until all four joint position frames came)."""
        with self._lock:
            stamp = self._last_valid()
            if stamp is None:
                return None
            q = tuple(v for first in _FIRST_JOINTS for v in self._positions[first][0])
            dq = current = None
            if len(self._motors) == NUM_JOINTS:
                motors = [self._motors[j] for j in range(1, NUM_JOINTS + 1)]
                dq = tuple(m.speed_rad_s for m in motors)
                current = tuple(m.current_a for m in motors)
            return NeroFeedback(q, stamp, dq, current, self._status)

    # -- watchdog ------------------------------------------------------------------------

    @property
    def stale(self) -> bool:
        """True while the watchdog is tripped."""
        with self._lock:
            return self._watchdog.latched

    def _stop_frame(self) -> CanFrame | None:
        action = self.config.on_stale
        if action is NeroStaleAction.ESTOP:
            return EmergencyStop(EstopAction.STOP).to_frame()
        if action is NeroStaleAction.DISABLE:
            return EnableCommand(ALL_JOINTS, enable=False).to_frame()
        return None

    def _check(self, now: float) -> tuple[bool, CanFrame | None]:
        """Update the watchdog (lock held): (latched, stop frame due now or None)."""
        if self._watchdog.update(now, self._last_valid()):
            self._count["stale"] += 1
            self._last_stop_s = None
        if not self._watchdog.latched:
            return False, None
        frame = self._stop_frame()
        if frame is None:
            return True, None
        last = self._last_stop_s
        if last is not None and now - last < self.config.stop_resend_period_s - TIME_EPS_S:
            return True, None
        self._last_stop_s = now
        self._count["stop_sent"] += 1
        if self.config.on_stale is NeroStaleAction.ESTOP:
            self._watchdog_estop = True
        return True, frame

    def tick(self, now_s: float | None = None) -> bool:
        """Run the watchdog and send the stale action's frame when due.

        Returns:
            True if the watchdog is tripped.
        """
        now = self._clock() if now_s is None else now_s
        with self._lock:
            latched, frame = self._check(now)
        if frame is not None:
            self._emit([frame])
        return latched

    def rearm(self, now_s: float | None = None) -> bool:
        """Clear the trip if the feedback is fresh; send 0x150 resume if the watchdog
        had sent the e-stop.

        Returns:
            True if the link accepts joint targets again.
        """
        now = self._clock() if now_s is None else now_s
        with self._lock:
            ok = self._watchdog.rearm(now, self._last_valid())
            resume = ok and self._watchdog_estop
            if resume:
                self._watchdog_estop = False
        if resume:
            self._emit([EmergencyStop(EstopAction.RESUME).to_frame()])
        return ok

    # -- output --------------------------------------------------------------------------

    def _emit(self, frames: Sequence[CanFrame]) -> None:
        for frame in frames:
            self._send(frame)
        with self._lock:
            self._count["frames_sent"] += len(frames)

    def send_joint_targets(self, q_rad: Sequence[float], now_s: float | None = None) -> bool:
        """Send joint position targets (frames 0x155, 0x156, 0x157, 0x170).

        Args:
            q_rad: targets J1..J7 [rad], (7,).
            now_s: current time [s] (default: the link's clock).

        Returns:
            True if sent; False if the watchdog is tripped (counted in
            ``commands_blocked``; the stale action's frame is sent if due).

        Raises:
            ValueOutOfRange: not 7 values, or a value NaN, infinite or beyond the wire range.
        """
        frames = encode_joint_commands(q_rad)
        now = self._clock() if now_s is None else now_s
        with self._lock:
            latched, stop = self._check(now)
            self._count["commands_blocked" if latched else "commands_sent"] += 1
        if latched:
            if stop is not None:
                self._emit([stop])
            return False
        self._emit(frames)
        return True

    def enable(self, joint: int = ALL_JOINTS) -> None:
        """Send 0x471 enable for ``joint`` (1..7, default all)."""
        self._emit([EnableCommand(joint, enable=True).to_frame()])

    def disable(self, joint: int = ALL_JOINTS) -> None:
        """Send 0x471 disable for ``joint`` (1..7, default all)."""
        self._emit([EnableCommand(joint, enable=False).to_frame()])

    def set_mode(
        self,
        speed_percent: int = 50,
        *,
        ctrl_mode: int = CtrlMode.CAN,
        move_mode: int = MoveMode.J,
        mit_mode: int = MitMode.POSITION_SPEED,
    ) -> None:
        """Send 0x151 (default: CAN control, joint move mode, position-speed loop)."""
        self._emit([ModeCommand(ctrl_mode, move_mode, speed_percent, mit_mode).to_frame()])

    def estop(self) -> None:
        """Send 0x150 stop."""
        self._emit([EmergencyStop(EstopAction.STOP).to_frame()])

    def resume(self) -> None:
        """Send 0x150 resume."""
        with self._lock:
            self._watchdog_estop = False
        self._emit([EmergencyStop(EstopAction.RESUME).to_frame()])

    @property
    def counters(self) -> NeroLinkCounters:
        """Snapshot of the counters."""
        with self._lock:
            return NeroLinkCounters(**self._count, rejected_by_type=dict(self._rejected))
