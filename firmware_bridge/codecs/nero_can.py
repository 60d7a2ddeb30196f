"""AgileX NERO 7-DoF arm CAN frames (same family as the AgileX Piper protocol).

CAN 2.0 at 1 Mbit/s, standard 11-bit ids, classic data frames of DLC 8, multi-byte
integers big endian and signed unless stated. A frame is a :class:`CanFrame`
``(arbitration_id, data)`` pair; :func:`to_can_message` / :func:`from_can_message`
convert to and from :class:`can.Message` (always ``is_extended_id=False``: python-can
defaults to extended ids).

Joints are numbered 1..7 as on the wire. Every typed frame stores the exact wire
integers (``*_mdeg``, ``*_raw``) and offers SI properties; SI constructors
(``from_rad``, ``from_si``) round to the nearest count and raise
:class:`ValueOutOfRange` (a ``ValueError``) on NaN, infinity or overflow — never wrap.

Frames (all DLC 8; "->" to the arm, "<-" from it; full byte tables in docs/protocols.md):

* 0x150 -> :class:`EmergencyStop`: byte 0 0x01 stop / 0x02 resume.
* 0x151 -> :class:`ModeCommand`: ctrl mode, move mode, speed [%], 0x00 / 0xAD MIT.
* 0x155, 0x156, 0x157 -> :class:`JointCommand`: J1,J2 / J3,J4 / J5,J6, int32 [0.001 deg].
* 0x170 -> :class:`JointCommand`: J7 int32 [0.001 deg], then 4 zero bytes.
* 0x471 -> :class:`EnableCommand`: joint 1..7 or 0xFF, 0x01 disable / 0x02 enable.
* 0x2A1 <- :class:`ArmStatus`: six uint8 status bytes, uint16 error code.
* 0x2A5, 0x2A6, 0x2A7, 0x2A9 <- :class:`JointFeedback`: as 0x155..0x157 and 0x170.
* 0x251..0x257 <- :class:`MotorHighSpeed`: int16 [0.001 rad/s], uint16 [0.001 A],
  int32 [0.001 rad].

Decoders ignore the reserved (zero) bytes; encoders write zeros there.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, ClassVar, TypeAlias

import can

from firmware_bridge.codecs.errors import (
    BadDlc,
    BadFrameId,
    ExtendedIdRejected,
    InvalidField,
    NotADataFrame,
    UnknownFrame,
    ValueOutOfRange,
)

__all__ = [
    "ALL_JOINTS",
    "CAN_BITRATE",
    "DLC",
    "ARM_INPUT_IDS",
    "ARM_OUTPUT_IDS",
    "NUM_JOINTS",
    "ArmStatus",
    "CanFrame",
    "CtrlMode",
    "EmergencyStop",
    "EnableCommand",
    "EstopAction",
    "FrameId",
    "JointCommand",
    "JointFeedback",
    "MitMode",
    "ModeCommand",
    "MotorHighSpeed",
    "MoveMode",
    "NeroFrame",
    "decode_frame",
    "encode_joint_commands",
    "encode_joint_feedback",
    "from_can_message",
    "mdeg_to_rad",
    "rad_to_mdeg",
    "to_can_message",
]

#: Bus bit rate [bit/s].
CAN_BITRATE = 1_000_000
#: Number of arm joints.
NUM_JOINTS = 7
#: ``EnableCommand.joint`` value addressing all joints.
ALL_JOINTS = 0xFF
#: Data length of every NERO frame [bytes].
DLC = 8
_STANDARD_ID_MAX = 0x7FF
_INT16 = (-0x8000, 0x7FFF)
_UINT16 = (0, 0xFFFF)
_INT32 = (-0x80000000, 0x7FFFFFFF)
#: 0.001 degree per radian.
_MDEG_PER_RAD = 180_000.0 / math.pi
_RAD_PER_MDEG = math.pi / 180_000.0


class FrameId(IntEnum):
    """Arbitration ids (11-bit) of the NERO protocol."""

    EMERGENCY_STOP = 0x150
    MODE = 0x151
    JOINT_CMD_12 = 0x155
    JOINT_CMD_34 = 0x156
    JOINT_CMD_56 = 0x157
    JOINT_CMD_7 = 0x170
    ARM_STATUS = 0x2A1
    JOINT_FB_12 = 0x2A5
    JOINT_FB_34 = 0x2A6
    JOINT_FB_56 = 0x2A7
    JOINT_FB_7 = 0x2A9
    MOTOR_HS_1 = 0x251
    MOTOR_HS_2 = 0x252
    MOTOR_HS_3 = 0x253
    MOTOR_HS_4 = 0x254
    MOTOR_HS_5 = 0x255
    MOTOR_HS_6 = 0x256
    MOTOR_HS_7 = 0x257
    ENABLE = 0x471


class CtrlMode(IntEnum):
    """Control mode (0x151 byte 0, 0x2A1 byte 0)."""

    STANDBY = 0x00
    CAN = 0x01


class MoveMode(IntEnum):
    """Move mode (0x151 byte 1, 0x2A1 ``mode_feed``): only joint mode is used here."""

    J = 0x01


class MitMode(IntEnum):
    """0x151 byte 3: position-speed loop or MIT (impedance) mode."""

    POSITION_SPEED = 0x00
    MIT = 0xAD


class EstopAction(IntEnum):
    """0x150 byte 0."""

    STOP = 0x01
    RESUME = 0x02


# --- frames and python-can ----------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CanFrame:
    """A classic CAN data frame with a standard id: an ``(arbitration_id, data)`` pair.

    Attributes:
        arbitration_id: 11-bit id, 0..0x7FF.
        data: payload, 0..8 bytes (DLC = ``len(data)``).

    Raises:
        BadFrameId: id outside 0..0x7FF (the NERO protocol has no extended ids).
        BadDlc: more than 8 data bytes.
    """

    arbitration_id: int
    data: bytes

    def __post_init__(self) -> None:
        aid = self.arbitration_id
        if type(aid) is not int:
            try:
                aid = aid.__index__()
            except AttributeError:
                raise BadFrameId(f"arbitration id must be an int, got {aid!r}") from None
            object.__setattr__(self, "arbitration_id", aid)
        if not 0 <= aid <= _STANDARD_ID_MAX:
            raise BadFrameId(f"arbitration id 0x{aid:X} is not a standard 11-bit id")
        if type(self.data) is not bytes:
            object.__setattr__(self, "data", bytes(self.data))
        if len(self.data) > 8:
            raise BadDlc(f"0x{aid:03X}: {len(self.data)} data bytes, CAN 2.0 allows 8")

    def __iter__(self) -> Iterator[Any]:
        """Unpack as ``arbitration_id, data = frame``."""
        yield self.arbitration_id
        yield self.data

    @property
    def dlc(self) -> int:
        """Data length code [bytes]."""
        return len(self.data)


def to_can_message(frame: CanFrame, timestamp: float = 0.0) -> can.Message:
    """A python-can message for ``frame``: standard id (``is_extended_id=False``), classic CAN.

    Args:
        frame: the frame.
        timestamp: message timestamp [s] (python-can convention; 0 lets the bus set it).
    """
    return can.Message(
        timestamp=timestamp,
        arbitration_id=frame.arbitration_id,
        is_extended_id=False,
        is_remote_frame=False,
        is_error_frame=False,
        is_fd=False,
        dlc=len(frame.data),
        data=frame.data,
    )


def from_can_message(msg: can.Message) -> CanFrame:
    """The :class:`CanFrame` of a received python-can message.

    Raises:
        ExtendedIdRejected: ``msg.is_extended_id`` (even for an id below 0x800).
        NotADataFrame: remote, error or CAN-FD frame.
        BadDlc: ``msg.dlc`` disagrees with the data length.
        BadFrameId: id above 0x7FF.
    """
    if msg.is_extended_id:
        raise ExtendedIdRejected(f"extended id 0x{msg.arbitration_id:08X} rejected")
    if msg.is_remote_frame or msg.is_error_frame or msg.is_fd:
        raise NotADataFrame(f"0x{msg.arbitration_id:03X}: not a classic CAN data frame")
    data = bytes(msg.data)
    if msg.dlc != len(data):
        raise BadDlc(f"0x{msg.arbitration_id:03X}: dlc {msg.dlc} but {len(data)} data bytes")
    return CanFrame(msg.arbitration_id, data)


# --- SI conversions -----------------------------------------------------------------


def _to_count(value: float, scale: float, bounds: tuple[int, int], what: str) -> int:
    """``round(value * scale)`` as an int within ``bounds``; ValueOutOfRange otherwise.

    Raises:
        TypeError: ``value`` is not a real number (strings are not parsed).
    """
    if isinstance(value, (str, bytes, bytearray)):
        raise TypeError(f"{what}: expected a real number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueOutOfRange(f"{what}={x} is not finite")
    count = round(x * scale)
    lo, hi = bounds
    if not lo <= count <= hi:
        raise ValueOutOfRange(f"{what}={x} gives {count} counts, outside [{lo}, {hi}]")
    return count


def rad_to_mdeg(q_rad: float, what: str = "position") -> int:
    """Angle [rad] -> wire count [0.001 deg], rounded to nearest, checked against int32.

    Raises:
        ValueOutOfRange: NaN, infinite, or beyond ±2147483.647 deg (±37480 rad).
    """
    return _to_count(q_rad, _MDEG_PER_RAD, _INT32, what)


def mdeg_to_rad(count: int) -> float:
    """Wire count [0.001 deg] -> angle [rad]."""
    return count * _RAD_PER_MDEG


def _check_range(owner: str, name: str, value: Any, bounds: tuple[int, int]) -> int:
    if type(value) is not int:
        try:
            value = value.__index__()
        except AttributeError:
            raise InvalidField(f"{owner}.{name}: expected an integer, got {value!r}") from None
    lo, hi = bounds
    if not lo <= value <= hi:
        raise InvalidField(f"{owner}.{name}={value} outside [{lo}, {hi}]")
    return int(value)


def _expect(frame: CanFrame, ids: Sequence[int], owner: str) -> None:
    if frame.arbitration_id not in ids:
        raise BadFrameId(
            f"{owner}: frame id 0x{frame.arbitration_id:03X} not in "
            + ", ".join(f"0x{i:03X}" for i in ids)
        )
    if len(frame.data) != DLC:
        raise BadDlc(
            f"{owner}: 0x{frame.arbitration_id:03X} with dlc {len(frame.data)}, expected {DLC}"
        )


_PAIR = struct.Struct(">ii")
_SINGLE = struct.Struct(">i4x")
_STATUS = struct.Struct(">6BH")
_MODE = struct.Struct(">4B4x")
_TWO_BYTES = struct.Struct(">2B6x")
_ONE_BYTE = struct.Struct(">B7x")
_HIGH_SPEED = struct.Struct(">hHi")


# --- joint positions (commands and feedback) ----------------------------------------

_FIRST_JOINTS = (1, 3, 5, 7)


def _check_joint_frame(obj: Any) -> None:
    owner = type(obj).__name__
    if obj.first_joint not in _FIRST_JOINTS:
        raise InvalidField(f"{owner}.first_joint={obj.first_joint!r}, expected 1, 3, 5 or 7")
    n = 1 if obj.first_joint == 7 else 2
    try:
        counts = tuple(_check_range(owner, "positions_mdeg", v, _INT32) for v in obj.positions_mdeg)
    except TypeError:
        raise InvalidField(f"{owner}.positions_mdeg must be a sequence of ints") from None
    if len(counts) != n:
        raise InvalidField(f"{owner}: joint {obj.first_joint} frame carries {n} positions")
    object.__setattr__(obj, "positions_mdeg", counts)


def _joint_frame_bytes(counts: tuple[int, ...]) -> bytes:
    return _PAIR.pack(*counts) if len(counts) == 2 else _SINGLE.pack(counts[0])


def _joint_frame_counts(frame: CanFrame, first_joint: int) -> tuple[int, ...]:
    return _PAIR.unpack(frame.data) if first_joint != 7 else _SINGLE.unpack(frame.data)


@dataclass(frozen=True, slots=True)
class JointCommand:
    """Joint position targets: J1,J2 (0x155), J3,J4 (0x156), J5,J6 (0x157) or J7 (0x170).

    Attributes:
        first_joint: 1, 3, 5 or 7.
        positions_mdeg: targets [0.001 deg], int32; two values (one for J7).
    """

    IDS: ClassVar[dict[int, int]] = {1: 0x155, 3: 0x156, 5: 0x157, 7: 0x170}

    first_joint: int
    positions_mdeg: tuple[int, ...]

    def __post_init__(self) -> None:
        _check_joint_frame(self)

    @classmethod
    def from_rad(cls, first_joint: int, positions_rad: Sequence[float]) -> JointCommand:
        """From targets [rad] (rounded to the nearest 0.001 deg).

        Raises:
            ValueOutOfRange: NaN, infinite or beyond int32 counts.
        """
        counts = tuple(rad_to_mdeg(q, f"J{first_joint + i}") for i, q in enumerate(positions_rad))
        return cls(first_joint, counts)

    @property
    def joints(self) -> tuple[int, ...]:
        """Joint numbers carried, e.g. ``(1, 2)`` or ``(7,)``."""
        return tuple(range(self.first_joint, self.first_joint + len(self.positions_mdeg)))

    @property
    def positions_rad(self) -> tuple[float, ...]:
        """Targets [rad]."""
        return tuple(mdeg_to_rad(c) for c in self.positions_mdeg)

    @property
    def arbitration_id(self) -> int:
        """Frame id of this command."""
        return self.IDS[self.first_joint]

    def to_frame(self) -> CanFrame:
        """The CAN frame (DLC 8)."""
        return CanFrame(self.arbitration_id, _joint_frame_bytes(self.positions_mdeg))

    @classmethod
    def from_frame(cls, frame: CanFrame) -> JointCommand:
        """Decode; raises BadFrameId / BadDlc."""
        _expect(frame, tuple(cls.IDS.values()), cls.__name__)
        first = _JOINT_CMD_FIRST[frame.arbitration_id]
        return cls(first, _joint_frame_counts(frame, first))


@dataclass(frozen=True, slots=True)
class JointFeedback:
    """Measured joint positions: J1,J2 (0x2A5), J3,J4 (0x2A6), J5,J6 (0x2A7) or J7 (0x2A9).

    Attributes:
        first_joint: 1, 3, 5 or 7.
        positions_mdeg: positions [0.001 deg], int32; two values (one for J7).
    """

    IDS: ClassVar[dict[int, int]] = {1: 0x2A5, 3: 0x2A6, 5: 0x2A7, 7: 0x2A9}

    first_joint: int
    positions_mdeg: tuple[int, ...]

    def __post_init__(self) -> None:
        _check_joint_frame(self)

    @classmethod
    def from_rad(cls, first_joint: int, positions_rad: Sequence[float]) -> JointFeedback:
        """From positions [rad] (rounded to the nearest 0.001 deg).

        Raises:
            ValueOutOfRange: NaN, infinite or beyond int32 counts.
        """
        counts = tuple(rad_to_mdeg(q, f"J{first_joint + i}") for i, q in enumerate(positions_rad))
        return cls(first_joint, counts)

    @property
    def joints(self) -> tuple[int, ...]:
        """Joint numbers carried, e.g. ``(1, 2)`` or ``(7,)``."""
        return tuple(range(self.first_joint, self.first_joint + len(self.positions_mdeg)))

    @property
    def positions_rad(self) -> tuple[float, ...]:
        """Positions [rad]."""
        return tuple(mdeg_to_rad(c) for c in self.positions_mdeg)

    @property
    def arbitration_id(self) -> int:
        """Frame id of this feedback."""
        return self.IDS[self.first_joint]

    def to_frame(self) -> CanFrame:
        """The CAN frame (DLC 8)."""
        return CanFrame(self.arbitration_id, _joint_frame_bytes(self.positions_mdeg))

    @classmethod
    def from_frame(cls, frame: CanFrame) -> JointFeedback:
        """Decode; raises BadFrameId / BadDlc."""
        _expect(frame, tuple(cls.IDS.values()), cls.__name__)
        first = _JOINT_FB_FIRST[frame.arbitration_id]
        return cls(first, _joint_frame_counts(frame, first))


_JOINT_CMD_FIRST = {v: k for k, v in JointCommand.IDS.items()}
_JOINT_FB_FIRST = {v: k for k, v in JointFeedback.IDS.items()}


def _joint_frames(
    cls: type[JointCommand] | type[JointFeedback], q_rad: Sequence[float]
) -> tuple[CanFrame, ...]:
    q = [float(v) for v in q_rad]
    if len(q) != NUM_JOINTS:
        raise ValueOutOfRange(f"{len(q)} joint positions given, NERO has {NUM_JOINTS}")
    return tuple(
        cls.from_rad(first, q[first - 1 : first + 1]).to_frame() for first in _FIRST_JOINTS
    )


def encode_joint_commands(q_rad: Sequence[float]) -> tuple[CanFrame, ...]:
    """The four command frames 0x155, 0x156, 0x157, 0x170 for targets ``q_rad``.

    Args:
        q_rad: joint targets J1..J7 [rad], shape (7,).

    Raises:
        ValueOutOfRange: not 7 values, or a value NaN, infinite or beyond int32 counts.
    """
    return _joint_frames(JointCommand, q_rad)


def encode_joint_feedback(q_rad: Sequence[float]) -> tuple[CanFrame, ...]:
    """The four feedback frames 0x2A5, 0x2A6, 0x2A7, 0x2A9 for positions ``q_rad``.

    Args:
        q_rad: joint positions J1..J7 [rad], shape (7,).

    Raises:
        ValueOutOfRange: not 7 values, or a value NaN, infinite or beyond int32 counts.
    """
    return _joint_frames(JointFeedback, q_rad)


# --- status -------------------------------------------------------------------------

_STATUS_BYTES = (
    "ctrl_mode",
    "arm_status",
    "mode_feed",
    "teach_status",
    "motion_status",
    "trajectory_num",
)


@dataclass(frozen=True, slots=True)
class ArmStatus:
    """Arm status 0x2A1 (layout of the AgileX Piper 0x2A1 frame).

    Attributes:
        ctrl_mode: byte 0, :class:`CtrlMode` value (0x00 standby, 0x01 CAN, ...).
        arm_status: byte 1, 0x00 normal, 0x01 emergency stop, other values faults.
        mode_feed: byte 2, move mode in force (0x01 MOVE J).
        teach_status: byte 3, 0x00 off.
        motion_status: byte 4, 0x00 target reached, 0x01 not reached.
        trajectory_num: byte 5, offline trajectory point index.
        error_code: bytes 6-7, uint16 big endian: bit (j-1) joint j communication
            fault, bit (8+j-1) joint j angle limit, j = 1..7 (bits 7 and 15 reserved).
    """

    ID: ClassVar[int] = FrameId.ARM_STATUS

    ctrl_mode: int = CtrlMode.CAN
    arm_status: int = 0
    mode_feed: int = MoveMode.J
    teach_status: int = 0
    motion_status: int = 0
    trajectory_num: int = 0
    error_code: int = 0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name in _STATUS_BYTES:
            value = _check_range(owner, name, getattr(self, name), (0, 0xFF))
            object.__setattr__(self, name, value)
        value = _check_range(owner, "error_code", self.error_code, _UINT16)
        object.__setattr__(self, "error_code", value)

    def comm_fault(self, joint: int) -> bool:
        """Joint ``joint`` (1..7) reports a communication fault."""
        _check_range(type(self).__name__, "joint", joint, (1, NUM_JOINTS))
        return bool(self.error_code >> (joint - 1) & 1)

    def angle_limit(self, joint: int) -> bool:
        """Joint ``joint`` (1..7) is beyond its angle limit."""
        _check_range(type(self).__name__, "joint", joint, (1, NUM_JOINTS))
        return bool(self.error_code >> (8 + joint - 1) & 1)

    def to_frame(self) -> CanFrame:
        """The CAN frame (DLC 8)."""
        return CanFrame(
            self.ID,
            _STATUS.pack(
                self.ctrl_mode,
                self.arm_status,
                self.mode_feed,
                self.teach_status,
                self.motion_status,
                self.trajectory_num,
                self.error_code,
            ),
        )

    @classmethod
    def from_frame(cls, frame: CanFrame) -> ArmStatus:
        """Decode; raises BadFrameId / BadDlc."""
        _expect(frame, (cls.ID,), cls.__name__)
        return cls(*_STATUS.unpack(frame.data))


# --- commands -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ModeCommand:
    """Mode command 0x151.

    Attributes:
        ctrl_mode: byte 0, 0x01 CAN control.
        move_mode: byte 1, 0x01 MOVE J (joint).
        speed_percent: byte 2, speed rate 0..100 [%].
        mit_mode: byte 3, 0x00 position-speed or 0xAD MIT.
    """

    ID: ClassVar[int] = FrameId.MODE

    ctrl_mode: int = CtrlMode.CAN
    move_mode: int = MoveMode.J
    speed_percent: int = 50
    mit_mode: int = MitMode.POSITION_SPEED

    def __post_init__(self) -> None:
        owner = type(self).__name__
        byte, percent = (0, 0xFF), (0, 100)
        for name, bounds in (("ctrl_mode", byte), ("move_mode", byte), ("speed_percent", percent)):
            object.__setattr__(self, name, _check_range(owner, name, getattr(self, name), bounds))
        mit = _check_range(owner, "mit_mode", self.mit_mode, (0, 0xFF))
        if mit not in (MitMode.POSITION_SPEED, MitMode.MIT):
            raise InvalidField(f"{owner}.mit_mode=0x{mit:02X}, expected 0x00 or 0xAD")
        object.__setattr__(self, "mit_mode", mit)

    def to_frame(self) -> CanFrame:
        """The CAN frame (DLC 8)."""
        return CanFrame(
            self.ID, _MODE.pack(self.ctrl_mode, self.move_mode, self.speed_percent, self.mit_mode)
        )

    @classmethod
    def from_frame(cls, frame: CanFrame) -> ModeCommand:
        """Decode; raises BadFrameId / BadDlc / InvalidField."""
        _expect(frame, (cls.ID,), cls.__name__)
        return cls(*_MODE.unpack(frame.data))


@dataclass(frozen=True, slots=True)
class EnableCommand:
    """Enable / disable 0x471.

    Attributes:
        joint: byte 0, joint 1..7 or ``ALL_JOINTS`` (0xFF).
        enable: byte 1, True -> 0x02 enable, False -> 0x01 disable.
    """

    ID: ClassVar[int] = FrameId.ENABLE

    joint: int = ALL_JOINTS
    enable: bool = True

    def __post_init__(self) -> None:
        owner = type(self).__name__
        joint = _check_range(owner, "joint", self.joint, (0, 0xFF))
        if not (1 <= joint <= NUM_JOINTS or joint == ALL_JOINTS):
            raise InvalidField(f"{owner}.joint={joint}, expected 1..7 or 0xFF")
        object.__setattr__(self, "joint", joint)
        if type(self.enable) is not bool:
            raise InvalidField(f"{owner}.enable must be a bool, got {self.enable!r}")

    def to_frame(self) -> CanFrame:
        """The CAN frame (DLC 8)."""
        return CanFrame(self.ID, _TWO_BYTES.pack(self.joint, 0x02 if self.enable else 0x01))

    @classmethod
    def from_frame(cls, frame: CanFrame) -> EnableCommand:
        """Decode; raises BadFrameId / BadDlc / InvalidField (byte 1 not 0x01/0x02)."""
        _expect(frame, (cls.ID,), cls.__name__)
        joint, action = _TWO_BYTES.unpack(frame.data)
        if action not in (0x01, 0x02):
            raise InvalidField(f"{cls.__name__}: byte 1 = 0x{action:02X}, expected 0x01 or 0x02")
        return cls(joint, action == 0x02)


@dataclass(frozen=True, slots=True)
class EmergencyStop:
    """Emergency stop 0x150.

    Attributes:
        action: byte 0, :class:`EstopAction` (0x01 stop, 0x02 resume).
    """

    ID: ClassVar[int] = FrameId.EMERGENCY_STOP

    action: int = EstopAction.STOP

    def __post_init__(self) -> None:
        action = _check_range(type(self).__name__, "action", self.action, (0, 0xFF))
        if action not in (EstopAction.STOP, EstopAction.RESUME):
            raise InvalidField(f"EmergencyStop.action=0x{action:02X}, expected 0x01 or 0x02")
        object.__setattr__(self, "action", EstopAction(action))

    def to_frame(self) -> CanFrame:
        """The CAN frame (DLC 8)."""
        return CanFrame(self.ID, _ONE_BYTE.pack(self.action))

    @classmethod
    def from_frame(cls, frame: CanFrame) -> EmergencyStop:
        """Decode; raises BadFrameId / BadDlc / InvalidField."""
        _expect(frame, (cls.ID,), cls.__name__)
        return cls(*_ONE_BYTE.unpack(frame.data))


# --- high-speed motor data ----------------------------------------------------------


@dataclass(frozen=True, slots=True)
class MotorHighSpeed:
    """High-speed driver feedback 0x251..0x257 (joint 1..7).

    Attributes:
        joint: 1..7 (id 0x250 + joint).
        speed_raw: bytes 0-1, int16 [0.001 rad/s].
        current_raw: bytes 2-3, uint16 [0.001 A] (magnitude; no sign on the wire).
        position_raw: bytes 4-7, int32 [0.001 rad] (unit chosen here, see docs/protocols.md).
    """

    joint: int
    speed_raw: int = 0
    current_raw: int = 0
    position_raw: int = 0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name, bounds in (
            ("joint", (1, NUM_JOINTS)),
            ("speed_raw", _INT16),
            ("current_raw", _UINT16),
            ("position_raw", _INT32),
        ):
            object.__setattr__(self, name, _check_range(owner, name, getattr(self, name), bounds))

    @classmethod
    def from_si(
        cls, joint: int, speed_rad_s: float, current_a: float, position_rad: float
    ) -> MotorHighSpeed:
        """From SI values, rounded to the nearest count.

        Args:
            joint: 1..7.
            speed_rad_s: motor speed [rad/s], |v| <= 32.767.
            current_a: motor current [A], 0 <= i <= 65.535.
            position_rad: motor position [rad], |q| <= 2147483.647.

        Raises:
            ValueOutOfRange: NaN, infinite or not representable.
        """
        return cls(
            joint,
            _to_count(speed_rad_s, 1000.0, _INT16, "speed_rad_s"),
            _to_count(current_a, 1000.0, _UINT16, "current_a"),
            _to_count(position_rad, 1000.0, _INT32, "position_rad"),
        )

    @property
    def arbitration_id(self) -> int:
        """Frame id, 0x250 + joint."""
        return 0x250 + self.joint

    @property
    def speed_rad_s(self) -> float:
        """Motor speed [rad/s]."""
        return self.speed_raw / 1000.0

    @property
    def current_a(self) -> float:
        """Motor current [A]."""
        return self.current_raw / 1000.0

    @property
    def position_rad(self) -> float:
        """Motor position [rad]."""
        return self.position_raw / 1000.0

    def to_frame(self) -> CanFrame:
        """The CAN frame (DLC 8)."""
        return CanFrame(
            self.arbitration_id,
            _HIGH_SPEED.pack(self.speed_raw, self.current_raw, self.position_raw),
        )

    @classmethod
    def from_frame(cls, frame: CanFrame) -> MotorHighSpeed:
        """Decode; raises BadFrameId / BadDlc."""
        _expect(frame, _HIGH_SPEED_IDS, cls.__name__)
        return cls(frame.arbitration_id - 0x250, *_HIGH_SPEED.unpack(frame.data))


_HIGH_SPEED_IDS = tuple(range(0x251, 0x251 + NUM_JOINTS))

#: Any typed NERO frame.
NeroFrame: TypeAlias = (
    JointCommand
    | JointFeedback
    | ArmStatus
    | ModeCommand
    | EnableCommand
    | EmergencyStop
    | MotorHighSpeed
)

_DECODERS: dict[int, Any] = {
    **{i: JointCommand.from_frame for i in JointCommand.IDS.values()},
    **{i: JointFeedback.from_frame for i in JointFeedback.IDS.values()},
    **{i: MotorHighSpeed.from_frame for i in _HIGH_SPEED_IDS},
    ArmStatus.ID: ArmStatus.from_frame,
    ModeCommand.ID: ModeCommand.from_frame,
    EnableCommand.ID: EnableCommand.from_frame,
    EmergencyStop.ID: EmergencyStop.from_frame,
}
if set(_DECODERS) != {int(f) for f in FrameId}:
    raise AssertionError("FrameId and the decoder table disagree")

#: Ids the arm sends (joint and motor feedback, status): what a bus listener of the arm's
#: own side (an emulator) sees of its own output.
ARM_OUTPUT_IDS: frozenset[int] = frozenset(
    [*JointFeedback.IDS.values(), *_HIGH_SPEED_IDS, ArmStatus.ID])
#: Ids the arm receives (joint targets, mode, enable, emergency stop).
ARM_INPUT_IDS: frozenset[int] = frozenset(int(f) for f in FrameId) - ARM_OUTPUT_IDS


def decode_frame(frame: CanFrame | can.Message) -> NeroFrame:
    """Decode any NERO frame, dispatching on its id.

    Args:
        frame: a :class:`CanFrame` or a received :class:`can.Message`.

    Returns:
        The typed frame (:data:`NeroFrame`).

    Raises:
        UnknownFrame: id not in :class:`FrameId`.
        ExtendedIdRejected, NotADataFrame: (``can.Message``) not a standard data frame.
        BadDlc: DLC not 8.
        InvalidField: a byte outside its defined values (mode, enable, e-stop frames).
    """
    if isinstance(frame, can.Message):
        frame = from_can_message(frame)
    elif not isinstance(frame, CanFrame):
        raise TypeError(f"expected CanFrame or can.Message, got {type(frame).__name__}")
    decoder = _DECODERS.get(frame.arbitration_id)
    if decoder is None:
        raise UnknownFrame(f"unknown NERO frame id 0x{frame.arbitration_id:03X}")
    result: NeroFrame = decoder(frame)
    return result
