"""Emulated NERO arm firmware: the CAN-side state machine, no physics.

:class:`NeroEmulator` consumes the frames a controller sends (0x150 e-stop, 0x151 mode,
0x471 enable/disable, 0x155-0x157 and 0x170 joint targets), keeps what the firmware
keeps (per-joint enable, control and move mode, the latched e-stop, the joint position
targets) and produces the arm's feedback frames at fixed rates in the caller's
(simulated or real) time: 0x2A5-0x2A7 and 0x2A9 joint positions, 0x251-0x257 motor
data, 0x2A1 status. Joint positions, velocities and currents come from a physics
backend (the MuJoCo twin) through :meth:`NeroEmulator.set_measurement` or a
``measure`` callback; the backend in turn asks :meth:`NeroEmulator.targets` what to
track (``None``: no position loop, the joints are only damped).

Rules (this project's reading of the Piper-family firmware; docs/protocols.md §5):

* Start: all joints disabled, control mode standby (0x00), move mode J, no e-stop.
* 0x471 enable of a joint: ignored while e-stopped; otherwise the joint's target
  becomes its measured position (it holds where it is, no jump). Disable is always
  accepted (a safety command) and drops the joint's target.
* 0x151 mode: ignored while e-stopped; otherwise stored.
* Joint targets: accepted for enabled joints when not e-stopped, control mode CAN
  (0x01) and move mode J (0x01); a frame for disabled joints is ignored and counted
  (``ignored_disabled``), one while e-stopped ``ignored_estop``, in another mode
  ``ignored_mode``. Targets beyond optional joint limits are clamped (``clamped``).
* 0x150 stop latches the e-stop: :meth:`targets` is None and commands are ignored until
  0x150 resume, which resets every enabled joint's target to its measured position.
* Undecodable frames never raise: ``unknown`` (id not in the protocol), ``truncated``
  (DLC not 8), ``malformed`` (any other codec error: extended id, remote/FD frame, bad
  enable/mode/e-stop byte); arm-to-controller frames seen on the bus count as ``foreign``.

Not thread-safe: one thread feeds frames and calls :meth:`NeroEmulator.step`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import can

from firmware_bridge.codecs.errors import BadDlc, CodecError, UnknownFrame
from firmware_bridge.codecs.nero_can import (
    ARM_OUTPUT_IDS,
    ALL_JOINTS,
    NUM_JOINTS,
    ArmStatus,
    CanFrame,
    CtrlMode,
    EmergencyStop,
    EnableCommand,
    EstopAction,
    JointCommand,
    MitMode,
    ModeCommand,
    MotorHighSpeed,
    MoveMode,
    decode_frame,
    encode_joint_feedback,
)

__all__ = [
    "JointMeasurement",
    "NeroEmulator",
    "NeroEmulatorConfig",
    "NeroEmulatorCounters",
    "NeroEmulatorState",
]

#: Largest joint position the 0.001 deg int32 wire field holds [rad].
_Q_WIRE_MAX_RAD = (2**31 - 1) * math.pi / 180_000.0
#: Motor data ranges: int16 0.001 rad/s, uint16 0.001 A, int32 0.001 rad.
_SPEED_MAX = 32.767
_SPEED_MIN = -32.768
_CURRENT_MAX = 65.535
_MOTOR_Q_MAX = (2**31 - 1) / 1000.0
_MOTOR_Q_MIN = -(2**31) / 1000.0
#: Slack on the frame schedule so that k/rate [s] computed in floating point is on time.
_SCHEDULE_EPS = 1e-9
_MAX_RATE_HZ = 1000.0


def _seven(values: Sequence[float] | None, what: str) -> tuple[float, ...]:
    if values is None:
        return (0.0,) * NUM_JOINTS
    out = tuple(float(v) for v in values)
    if len(out) != NUM_JOINTS:
        raise ValueError(f"{what}: {len(out)} values, NERO has {NUM_JOINTS} joints")
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what}: non-finite value in {out}")
    return out


@dataclass(frozen=True, slots=True)
class JointMeasurement:
    """What the physics backend measures on the seven joints.

    Attributes:
        q_rad: joint positions J1..J7 [rad], shape (7,).
        dq_rad_s: joint velocities [rad/s], shape (7,) (default zeros).
        current_a: motor currents [A], shape (7,) (default zeros; the wire carries the
            magnitude only).

    Raises:
        ValueError: not 7 values or a non-finite value.
    """

    q_rad: tuple[float, ...] = (0.0,) * NUM_JOINTS
    dq_rad_s: tuple[float, ...] = (0.0,) * NUM_JOINTS
    current_a: tuple[float, ...] = (0.0,) * NUM_JOINTS

    def __post_init__(self) -> None:
        for name in ("q_rad", "dq_rad_s", "current_a"):
            object.__setattr__(self, name, _seven(getattr(self, name), name))


def _rate(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"NeroEmulatorConfig.{name}: expected a number, got {value!r}") from None
    if not (math.isfinite(v) and 0.0 < v <= _MAX_RATE_HZ):
        raise ValueError(f"NeroEmulatorConfig.{name}={v} outside (0, {_MAX_RATE_HZ}] Hz")
    return v


@dataclass(frozen=True, slots=True)
class NeroEmulatorConfig:
    """Settings of the emulated firmware.

    Attributes:
        joint_feedback_rate_Hz: rate of the four joint position frames [Hz].
        motor_feedback_rate_Hz: rate of the seven motor data frames [Hz].
        status_rate_Hz: rate of the 0x2A1 status frame [Hz].
        reached_tolerance_rad: 0x2A1 motion status reports "reached" when every enabled
            joint is within this distance of its target [rad].
        joint_limits_rad: optional ((lower, upper), ...) per joint [rad]; targets are
            clamped into them and 0x2A1 sets the angle-limit bit of a joint measured
            outside them. ``None``: no limits.

    Raises:
        ValueError: a rate outside (0, 1000] Hz, a negative tolerance, or limits that
            are not 7 finite (lower < upper) pairs.
    """

    joint_feedback_rate_Hz: float = 200.0
    motor_feedback_rate_Hz: float = 200.0
    status_rate_Hz: float = 50.0
    reached_tolerance_rad: float = math.radians(0.5)
    joint_limits_rad: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        for name in ("joint_feedback_rate_Hz", "motor_feedback_rate_Hz", "status_rate_Hz"):
            object.__setattr__(self, name, _rate(name, getattr(self, name)))
        tol = float(self.reached_tolerance_rad)
        if not (math.isfinite(tol) and tol >= 0.0):
            raise ValueError(f"NeroEmulatorConfig.reached_tolerance_rad={tol} must be >= 0")
        object.__setattr__(self, "reached_tolerance_rad", tol)
        if self.joint_limits_rad is not None:
            try:
                limits = tuple((float(lo), float(hi)) for lo, hi in self.joint_limits_rad)
            except (TypeError, ValueError):
                raise ValueError("NeroEmulatorConfig.joint_limits_rad: expected 7 pairs") from None
            ok = len(limits) == NUM_JOINTS and all(
                math.isfinite(lo) and math.isfinite(hi) and lo < hi for lo, hi in limits
            )
            if not ok:
                raise ValueError(
                    "NeroEmulatorConfig.joint_limits_rad: expected 7 finite (lower < upper) pairs"
                )
            object.__setattr__(self, "joint_limits_rad", limits)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> NeroEmulatorConfig:
        """From a mapping with the attribute names as keys (all optional).

        Raises:
            ValueError: an unknown key or an invalid value.
        """
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"NeroEmulatorConfig.from_dict: unknown keys {unknown}")
        return cls(**dict(data))


@dataclass(frozen=True, slots=True)
class NeroEmulatorState:
    """Snapshot of the firmware state.

    Attributes:
        enabled: per joint J1..J7.
        ctrl_mode: 0x151 byte 0 in force (0x00 standby, 0x01 CAN).
        move_mode: 0x151 byte 1 in force (0x01 J).
        speed_percent: 0x151 byte 2 [%].
        mit_mode: 0x151 byte 3 (0x00 position-speed, 0xAD MIT; stored only).
        estop: e-stop latched.
    """

    enabled: tuple[bool, ...]
    ctrl_mode: int
    move_mode: int
    speed_percent: int
    mit_mode: int
    estop: bool


@dataclass(frozen=True, slots=True)
class NeroEmulatorCounters:
    """Counters since construction (see the module docstring for the rules).

    Attributes:
        frames: frames handed to :meth:`NeroEmulator.on_frame`.
        accepted: commands applied (a joint frame counts once if it moved any target).
        ignored_disabled, ignored_estop, ignored_mode: commands ignored, by reason.
        unknown, truncated, malformed: frames that did not decode.
        foreign: valid arm-to-controller frames seen on the bus (not for the firmware).
        clamped: joint targets clamped to the joint limits.
        saturated: measured values clipped to what a feedback field can hold.
        joint_feedback_sent, motor_feedback_sent, status_sent: frames produced.
        rejected_by_type: undecodable frames by codec error class name.
    """

    frames: int = 0
    accepted: int = 0
    ignored_disabled: int = 0
    ignored_estop: int = 0
    ignored_mode: int = 0
    unknown: int = 0
    truncated: int = 0
    malformed: int = 0
    foreign: int = 0
    clamped: int = 0
    saturated: int = 0
    joint_feedback_sent: int = 0
    motor_feedback_sent: int = 0
    status_sent: int = 0
    rejected_by_type: dict[str, int] = field(default_factory=dict)


class _Schedule:
    """Fires at t0 + k/rate, k = 0, 1, ... (t0: first call); at most once per call.

    A late call fires once and skips the missed slots, like firmware that is not
    called back for the frames it could not send.
    """

    __slots__ = ("_last", "_rate", "_t0")

    def __init__(self, rate_Hz: float) -> None:
        self._rate = rate_Hz
        self._t0: float | None = None
        self._last = -1

    def due(self, now_s: float) -> bool:
        if self._t0 is None:
            self._t0 = now_s
        slot = math.floor((now_s - self._t0) * self._rate + _SCHEDULE_EPS)
        if slot > self._last:
            self._last = slot
            return True
        return False


def _clip(value: float, lo: float, hi: float) -> tuple[float, bool]:
    if value < lo:
        return lo, True
    if value > hi:
        return hi, True
    return value, False


class NeroEmulator:
    """The emulated NERO firmware (see the module docstring for its rules).

    Args:
        config: rates, tolerance and limits (default :class:`NeroEmulatorConfig`).
        measure: optional physics callback returning a :class:`JointMeasurement`; called
            on every :meth:`step` and on enable/resume. Without it the last value given
            to :meth:`set_measurement` is used (initially all zeros).
    """

    def __init__(
        self,
        config: NeroEmulatorConfig | None = None,
        *,
        measure: Callable[[], JointMeasurement] | None = None,
    ) -> None:
        self.config = config if config is not None else NeroEmulatorConfig()
        self._measure = measure
        self._measurement = JointMeasurement()
        self._enabled = [False] * NUM_JOINTS
        self._targets: list[float | None] = [None] * NUM_JOINTS
        self._ctrl_mode = int(CtrlMode.STANDBY)
        self._move_mode = int(MoveMode.J)
        self._speed_percent = 0
        self._mit_mode = int(MitMode.POSITION_SPEED)
        self._estop = False
        self._count: Counter[str] = Counter()
        self._rejected: Counter[str] = Counter()
        cfg = self.config
        self._joint_schedule = _Schedule(cfg.joint_feedback_rate_Hz)
        self._motor_schedule = _Schedule(cfg.motor_feedback_rate_Hz)
        self._status_schedule = _Schedule(cfg.status_rate_Hz)

    # -- physics side -------------------------------------------------------------------

    def set_measurement(
        self,
        q_rad: Sequence[float],
        dq_rad_s: Sequence[float] | None = None,
        current_a: Sequence[float] | None = None,
    ) -> None:
        """Store the physics backend's latest measurement (used when no ``measure`` callback).

        Args:
            q_rad: joint positions J1..J7 [rad], shape (7,).
            dq_rad_s: joint velocities [rad/s], shape (7,) (None: zeros).
            current_a: motor currents [A], shape (7,) (None: zeros).

        Raises:
            ValueError: wrong length or a non-finite value.
        """
        self._measurement = JointMeasurement(
            tuple(q_rad),
            _seven(dq_rad_s, "dq_rad_s"),
            _seven(current_a, "current_a"),
        )

    def measurement(self) -> JointMeasurement:
        """The measurement in force (from the callback if one was given)."""
        if self._measure is not None:
            m = self._measure()
            if not isinstance(m, JointMeasurement):
                raise TypeError(f"measure() returned {type(m).__name__}, not JointMeasurement")
            self._measurement = m
        return self._measurement

    def targets(self) -> tuple[float, ...] | None:
        """Joint position targets J1..J7 [rad] the physics should track, shape (7,).

        Returns:
            None when e-stopped or when any joint is disabled: the physics then applies
            only damping (per joint: see :meth:`joint_targets`).
        """
        if self._estop or not all(self._enabled):
            return None
        return tuple(t for t in self._targets if t is not None)

    def hold_position(self) -> None:
        """Every enabled joint's target := its measured position (a twin that moves the arm
        outside the firmware's control, e.g. a placement, leaves it holding where it now is).
        Nothing changes while e-stopped or for disabled joints."""
        if self._estop:
            return
        q = self.measurement().q_rad
        for j in range(1, NUM_JOINTS + 1):
            if self._enabled[j - 1]:
                self._targets[j - 1] = self._limit(j, q[j - 1])

    def joint_targets(self) -> tuple[float | None, ...]:
        """Per-joint targets [rad] (None: disabled joint, or every joint while e-stopped)."""
        if self._estop:
            return (None,) * NUM_JOINTS
        return tuple(self._targets)

    @property
    def state(self) -> NeroEmulatorState:
        """Snapshot of the firmware state."""
        return NeroEmulatorState(
            enabled=tuple(self._enabled),
            ctrl_mode=self._ctrl_mode,
            move_mode=self._move_mode,
            speed_percent=self._speed_percent,
            mit_mode=self._mit_mode,
            estop=self._estop,
        )

    @property
    def counters(self) -> NeroEmulatorCounters:
        """Snapshot of the counters."""
        return NeroEmulatorCounters(**self._count, rejected_by_type=dict(self._rejected))

    # -- CAN side -----------------------------------------------------------------------

    def on_frame(self, frame: CanFrame | can.Message) -> None:
        """Consume one received frame (never raises on bad frames: they are counted). A
        standard frame with an id the arm sends (feedback, status; on a shared bus the
        emulator receives its own output) is counted as foreign without being decoded."""
        self._count["frames"] += 1
        if frame.arbitration_id in ARM_OUTPUT_IDS and not getattr(frame, "is_extended_id", False):
            self._count["foreign"] += 1
            return
        try:
            msg = decode_frame(frame)
        except CodecError as exc:
            self._rejected[type(exc).__name__] += 1
            if isinstance(exc, UnknownFrame):
                self._count["unknown"] += 1
            elif isinstance(exc, BadDlc):
                self._count["truncated"] += 1
            else:
                self._count["malformed"] += 1
            return
        if isinstance(msg, JointCommand):
            self._on_joint_command(msg)
        elif isinstance(msg, EnableCommand):
            self._on_enable(msg)
        elif isinstance(msg, ModeCommand):
            self._on_mode(msg)
        elif isinstance(msg, EmergencyStop):
            self._on_estop(msg)
        else:  # JointFeedback, MotorHighSpeed, ArmStatus: the arm's own output
            self._count["foreign"] += 1

    def _limit(self, joint: int, q: float) -> float:
        limits = self.config.joint_limits_rad
        if limits is None:
            return q
        lo, hi = limits[joint - 1]
        value, clipped = _clip(q, lo, hi)
        if clipped:
            self._count["clamped"] += 1
        return value

    def _on_joint_command(self, msg: JointCommand) -> None:
        if self._estop:
            self._count["ignored_estop"] += 1
            return
        if self._ctrl_mode != CtrlMode.CAN or self._move_mode != MoveMode.J:
            self._count["ignored_mode"] += 1
            return
        applied = skipped = False
        for joint, q in zip(msg.joints, msg.positions_rad, strict=True):
            if self._enabled[joint - 1]:
                self._targets[joint - 1] = self._limit(joint, q)
                applied = True
            else:
                skipped = True
        if applied:
            self._count["accepted"] += 1
        if skipped:
            self._count["ignored_disabled"] += 1

    def _joints(self, joint: int) -> range:
        return range(1, NUM_JOINTS + 1) if joint == ALL_JOINTS else range(joint, joint + 1)

    def _on_enable(self, msg: EnableCommand) -> None:
        if not msg.enable:
            for j in self._joints(msg.joint):
                self._enabled[j - 1] = False
                self._targets[j - 1] = None
            self._count["accepted"] += 1
            return
        if self._estop:
            self._count["ignored_estop"] += 1
            return
        q = self.measurement().q_rad
        for j in self._joints(msg.joint):
            if not self._enabled[j - 1]:
                self._enabled[j - 1] = True
                self._targets[j - 1] = self._limit(j, q[j - 1])
        self._count["accepted"] += 1

    def _on_mode(self, msg: ModeCommand) -> None:
        if self._estop:
            self._count["ignored_estop"] += 1
            return
        self._ctrl_mode = msg.ctrl_mode
        self._move_mode = msg.move_mode
        self._speed_percent = msg.speed_percent
        self._mit_mode = msg.mit_mode
        self._count["accepted"] += 1

    def _on_estop(self, msg: EmergencyStop) -> None:
        if msg.action == EstopAction.STOP:
            self._estop = True
        elif self._estop:
            self._estop = False
            q = self.measurement().q_rad
            for j in range(1, NUM_JOINTS + 1):
                if self._enabled[j - 1]:
                    self._targets[j - 1] = self._limit(j, q[j - 1])
        self._count["accepted"] += 1

    # -- feedback -----------------------------------------------------------------------

    def step(self, now_s: float) -> list[CanFrame]:
        """The feedback frames due at ``now_s`` (the caller puts them on the bus).

        Each stream fires at t0 + k / rate (t0: the first call), at most once per call,
        in the order joint positions (4 frames), motor data (7 frames), status (1 frame).

        Args:
            now_s: current time [s] (monotonic; simulated or real).
        """
        frames: list[CanFrame] = []
        joint_due = self._joint_schedule.due(now_s)
        motor_due = self._motor_schedule.due(now_s)
        status_due = self._status_schedule.due(now_s)
        if not (joint_due or motor_due or status_due):
            return frames
        m = self.measurement()
        if joint_due:
            q = []
            for v in m.q_rad:
                value, clipped = _clip(v, -_Q_WIRE_MAX_RAD, _Q_WIRE_MAX_RAD)
                self._count["saturated"] += clipped
                q.append(value)
            frames.extend(encode_joint_feedback(q))
            self._count["joint_feedback_sent"] += 4
        if motor_due:
            for j in range(NUM_JOINTS):
                speed, c1 = _clip(m.dq_rad_s[j], _SPEED_MIN, _SPEED_MAX)
                current, c2 = _clip(abs(m.current_a[j]), 0.0, _CURRENT_MAX)
                position, c3 = _clip(m.q_rad[j], _MOTOR_Q_MIN, _MOTOR_Q_MAX)
                self._count["saturated"] += c1 + c2 + c3
                frames.append(MotorHighSpeed.from_si(j + 1, speed, current, position).to_frame())
            self._count["motor_feedback_sent"] += NUM_JOINTS
        if status_due:
            frames.append(self._status(m).to_frame())
            self._count["status_sent"] += 1
        return frames

    def _status(self, m: JointMeasurement) -> ArmStatus:
        tol = self.config.reached_tolerance_rad
        reached = all(
            t is None or abs(q - t) <= tol for q, t in zip(m.q_rad, self._targets, strict=True)
        )
        error_code = 0
        limits = self.config.joint_limits_rad
        if limits is not None:
            for j, (q, (lo, hi)) in enumerate(zip(m.q_rad, limits, strict=True)):
                if not lo <= q <= hi:
                    error_code |= 1 << (8 + j)
        return ArmStatus(
            ctrl_mode=self._ctrl_mode,
            arm_status=0x01 if self._estop else 0x00,
            mode_feed=self._move_mode,
            teach_status=0,
            motion_status=0x00 if (self._estop or reached) else 0x01,
            trajectory_num=0,
            error_code=error_code,
        )

