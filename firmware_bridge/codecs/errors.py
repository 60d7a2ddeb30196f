"""Typed errors raised by the message codecs.

Every decoding or encoding failure is a :class:`CodecError`, so a bridge can catch one
type, drop the message and count it by ``type(err).__name__``. ``CodecError`` derives
from :class:`ValueError`: bad input is a bad value, never a crash of the caller.
"""

from __future__ import annotations

__all__ = [
    "BadDlc",
    "BadEncapsulation",
    "BadFrameId",
    "CodecError",
    "CrcMismatch",
    "ExtendedIdRejected",
    "InvalidField",
    "NotADataFrame",
    "TrailingBytes",
    "TruncatedMessage",
    "UnknownFrame",
    "ValueOutOfRange",
]


class CodecError(ValueError):
    """Base class of every codec failure (decode or encode)."""


# --- CDR / unitree_go ---------------------------------------------------------------


class TruncatedMessage(CodecError):
    """The buffer is shorter than the fixed-size message it should hold."""


class TrailingBytes(CodecError):
    """The buffer is longer than the fixed-size message it should hold."""


class BadEncapsulation(CodecError):
    """The 4-byte CDR encapsulation header is not ``00 01 00 00`` (XCDR1, little endian)."""


class CrcMismatch(CodecError):
    """The message's ``crc`` field disagrees with the CRC computed over its C image.

    Attributes:
        received: CRC carried by the message.
        computed: CRC computed over the message's C-struct image.
    """

    def __init__(self, type_name: str, received: int, computed: int) -> None:
        super().__init__(f"{type_name}: crc field 0x{received:08X} != computed 0x{computed:08X}")
        self.received = received
        self.computed = computed


class InvalidField(CodecError):
    """A field value is outside its IDL type (or not finite where finiteness is required)."""


# --- CAN / NERO ---------------------------------------------------------------------


class ValueOutOfRange(CodecError):
    """An SI value cannot be represented on the wire (overflow, NaN or infinity)."""


class UnknownFrame(CodecError):
    """The arbitration id is not part of the NERO protocol known to this codec."""


class BadFrameId(CodecError):
    """A frame was given to a decoder for a different id, or the id is not 11-bit."""


class BadDlc(CodecError):
    """The data length code does not match the frame's fixed length."""


class ExtendedIdRejected(CodecError):
    """A 29-bit (extended) id: NERO uses CAN 2.0 standard 11-bit ids only."""


class NotADataFrame(CodecError):
    """A remote, error or CAN-FD frame: NERO uses classic CAN 2.0 data frames only."""
