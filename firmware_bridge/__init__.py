"""Firmware bridge: the controller's link to the Go2 (unitree_go over zenoh) and the NERO arm (CAN).

Transports (zenoh, CAN buses) are kept apart from the message codecs in
:mod:`firmware_bridge.codecs`; nothing here does control maths.
"""

from __future__ import annotations

from firmware_bridge.codecs import (
    CanFrame,
    CodecError,
    CrcMismatch,
    LowCmd_,
    LowState_,
    NeroFrame,
    decode_frame,
    decode_lowcmd,
    decode_lowstate,
    encode_lowcmd,
    encode_lowstate,
    make_lowcmd,
    make_lowstate,
)

__all__ = [
    "CanFrame",
    "CodecError",
    "CrcMismatch",
    "LowCmd_",
    "LowState_",
    "NeroFrame",
    "decode_frame",
    "decode_lowcmd",
    "decode_lowstate",
    "encode_lowcmd",
    "encode_lowstate",
    "make_lowcmd",
    "make_lowstate",
]
