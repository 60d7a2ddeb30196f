"""The Unitree SDK CRC-32 (``crc32_core`` of unitree_sdk2).

The SDK computes ``crc32_core((uint32_t*)&msg, sizeof(msg)/4 - 1)``: the CRC of the
message's C-struct memory image taken as little-endian 32-bit words, all but the last
(which is the ``crc`` field itself). Per word, bits are processed from bit 31 down to
bit 0 with polynomial 0x04C11DB7, register initialised to 0xFFFFFFFF, no reflection,
no final XOR.

That is exactly CRC-32/MPEG-2 over the stream of the words written big-endian. This
module evaluates it with :func:`zlib.crc32` (table-driven C code, reflected CRC-32 with
the same polynomial): feed zlib every word bit-reversed, then bit-reverse and
complement its result. ``zlib.crc32`` with start value 0 starts from an all-ones
register, like the SDK, and complements at the end, which the final ``~`` undoes.
Cost: a few microseconds for the 202 words of ``LowCmd_`` (see the tests).
"""

from __future__ import annotations

import array
import zlib
from collections.abc import Iterable

__all__ = ["crc32_core", "crc32_core_words"]

if array.array("I").itemsize != 4:  # the word swap below needs 32-bit items
    raise ImportError("firmware_bridge.codecs.crc: array('I') is not 32 bits on this platform")

#: Byte with its 8 bits in reverse order, as a ``bytes.translate`` table.
_REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def _bitrev32(x: int) -> int:
    """Reverse the 32 bits of ``x`` (bit i -> bit 31 - i)."""
    return int.from_bytes(x.to_bytes(4, "little").translate(_REV8), "big")


def crc32_core(data: bytes | bytearray | memoryview, n_words: int | None = None) -> int:
    """CRC-32 of the first ``n_words`` little-endian uint32 words of ``data``.

    Args:
        data: byte image (e.g. a C-struct memory image), little-endian words.
        n_words: number of 32-bit words to cover; ``None``: all of ``data``, whose
            length must then be a multiple of 4.

    Returns:
        The CRC as an unsigned 32-bit int, identical to the SDK's
        ``crc32_core((uint32_t*)data, n_words)`` on a little-endian machine.

    Raises:
        ValueError: ``n_words`` negative or larger than ``data`` holds, or ``data``
            not a whole number of words when ``n_words`` is None.
    """
    view = memoryview(data).cast("B")
    if n_words is None:
        if len(view) % 4:
            raise ValueError(f"crc32_core: {len(view)} bytes is not a whole number of words")
        n_words = len(view) // 4
    if n_words < 0 or 4 * n_words > len(view):
        raise ValueError(f"crc32_core: {n_words} words requested, {len(view)} bytes given")
    # Word-wise byte swap (little-endian word -> big-endian byte stream): byteswap reverses
    # every 4-byte item in memory whatever the host's byte order ...
    words = array.array("I")
    words.frombytes(view[: 4 * n_words])
    words.byteswap()
    # ... then bit-reverse every byte, so zlib's LSB-first walk visits bit 31 first.
    reflected = zlib.crc32(words.tobytes().translate(_REV8))
    return _bitrev32(reflected ^ 0xFFFFFFFF)


def crc32_core_words(words: Iterable[int]) -> int:
    """CRC-32 of a sequence of unsigned 32-bit words (the SDK's ``uint32_t*`` view).

    Args:
        words: unsigned 32-bit integers, in memory order.

    Raises:
        ValueError: a word outside [0, 2**32).
    """
    try:
        image = b"".join(int(w).to_bytes(4, "little") for w in words)
    except OverflowError as exc:
        raise ValueError(f"crc32_core_words: word out of uint32 range ({exc})") from None
    return crc32_core(image)
