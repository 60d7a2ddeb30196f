"""Message codecs of the firmware bridge: bytes <-> typed messages, no transport, no maths.

* :mod:`~firmware_bridge.codecs.crc` — the Unitree SDK CRC-32.
* :mod:`~firmware_bridge.codecs.cdr` — fixed-size IDL structs: C image and XCDR1.
* :mod:`~firmware_bridge.codecs.unitree_go` — Go2 ``LowCmd_`` / ``LowState_``.
* :mod:`~firmware_bridge.codecs.nero_can` — NERO arm CAN frames.
* :mod:`~firmware_bridge.codecs.errors` — the typed errors (all :class:`CodecError`).
"""

from __future__ import annotations

from firmware_bridge.codecs.crc import crc32_core, crc32_core_words
from firmware_bridge.codecs.errors import (
    BadDlc,
    BadEncapsulation,
    BadFrameId,
    CodecError,
    CrcMismatch,
    ExtendedIdRejected,
    InvalidField,
    NotADataFrame,
    TrailingBytes,
    TruncatedMessage,
    UnknownFrame,
    ValueOutOfRange,
)
from firmware_bridge.codecs.nero_can import (
    ArmStatus,
    CanFrame,
    EmergencyStop,
    EnableCommand,
    FrameId,
    JointCommand,
    JointFeedback,
    ModeCommand,
    MotorHighSpeed,
    NeroFrame,
    decode_frame,
    encode_joint_commands,
    encode_joint_feedback,
    from_can_message,
    to_can_message,
)
from firmware_bridge.codecs.unitree_go import (
    GO2_MOTOR_SLOTS,
    LOWCMD_CRC_WORDS,
    LOWSTATE_CRC_WORDS,
    BmsCmd_,
    BmsState_,
    IMUState_,
    LowCmd_,
    LowState_,
    MotorCmd_,
    MotorState_,
    decode_lowcmd,
    decode_lowstate,
    encode_lowcmd,
    encode_lowstate,
    make_lowcmd,
    make_lowstate,
)

__all__ = [
    "GO2_MOTOR_SLOTS",
    "LOWCMD_CRC_WORDS",
    "LOWSTATE_CRC_WORDS",
    "ArmStatus",
    "BadDlc",
    "BadEncapsulation",
    "BadFrameId",
    "BmsCmd_",
    "BmsState_",
    "CanFrame",
    "CodecError",
    "CrcMismatch",
    "EmergencyStop",
    "EnableCommand",
    "ExtendedIdRejected",
    "FrameId",
    "IMUState_",
    "InvalidField",
    "JointCommand",
    "JointFeedback",
    "LowCmd_",
    "LowState_",
    "ModeCommand",
    "MotorCmd_",
    "MotorHighSpeed",
    "MotorState_",
    "NeroFrame",
    "NotADataFrame",
    "TrailingBytes",
    "TruncatedMessage",
    "UnknownFrame",
    "ValueOutOfRange",
    "crc32_core",
    "crc32_core_words",
    "decode_frame",
    "decode_lowcmd",
    "decode_lowstate",
    "encode_joint_commands",
    "encode_joint_feedback",
    "encode_lowcmd",
    "encode_lowstate",
    "from_can_message",
    "make_lowcmd",
    "make_lowstate",
    "to_can_message",
]
