"""Firmware bridge: the controller's link to the Go2 (unitree_go over zenoh) and the NERO arm (CAN).

Transports (zenoh, CAN buses) are kept apart from the message codecs in
:mod:`firmware_bridge.codecs`; nothing here does control maths.

* :mod:`firmware_bridge.codecs` — bytes <-> typed messages (re-exported below).
* :mod:`firmware_bridge.transports` — zenoh sessions, CAN buses (bytes and frames only).
* :mod:`firmware_bridge.bridges` — ``Go2Link`` / ``NeroLink``: watchdogs, counters.
* :mod:`firmware_bridge.nero_emulator` — the emulated NERO firmware for the twin.
* :mod:`firmware_bridge.remote` — ``ctcs/<robot>/…`` remote commands (server, client).

Only the codecs are imported here, so ``import firmware_bridge`` stays free of zenoh.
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
