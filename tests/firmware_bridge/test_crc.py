"""The Unitree SDK CRC-32 against an independent bit-by-bit transcription and hand vectors.

The hand vectors were produced once by compiling the SDK's ``crc32_core`` verbatim with
gcc 12 (x86-64, little endian) and running it on the inputs below.
"""

from __future__ import annotations

import random
import struct

import pytest

from firmware_bridge.codecs.crc import crc32_core, crc32_core_words

_POLY = 0x04C11DB7


def _crc32_core_bitwise(words: list[int]) -> int:
    """Line-by-line transcription of unitree_sdk2 ``crc32_core(uint32_t*, uint32_t)``."""
    crc = 0xFFFFFFFF
    for data in words:
        xbit = 1 << 31
        for _ in range(32):
            if crc & 0x80000000:  # noqa: SIM108 (kept as the SDK writes it)
                crc = ((crc << 1) & 0xFFFFFFFF) ^ _POLY
            else:
                crc = (crc << 1) & 0xFFFFFFFF
            if data & xbit:
                crc ^= _POLY
            xbit >>= 1
    return crc


def _image(words: list[int]) -> bytes:
    return struct.pack(f"<{len(words)}I", *words)


# (words, CRC) computed by the SDK's C code (gcc one-off check).
HAND_VECTORS = [
    ([], 0xFFFFFFFF),
    ([0x00000000], 0xC704DD7B),
    ([0x12345678, 0x9ABCDEF0, 0xFFFFFFFF], 0xD971EB44),
    ([0] * 202, 0x4B5A4880),  # an all-zero LowCmd_ (first 202 words)
]


@pytest.mark.parametrize(("words", "expected"), HAND_VECTORS)
def test_hand_vectors(words: list[int], expected: int) -> None:
    assert crc32_core(_image(words)) == expected
    assert crc32_core_words(words) == expected
    assert _crc32_core_bitwise(words) == expected


def test_matches_bitwise_reference_on_random_words() -> None:
    rng = random.Random(1234)
    for n in (1, 2, 3, 7, 64, 202, 294):
        for _ in range(3):
            words = [rng.getrandbits(32) for _ in range(n)]
            assert crc32_core(_image(words)) == _crc32_core_bitwise(words)


def test_single_bit_words() -> None:
    # Every bit position of a word is processed (MSB first, no reflection).
    for bit in range(32):
        words = [1 << bit, 0xA5A5A5A5]
        assert crc32_core(_image(words)) == _crc32_core_bitwise(words)


def test_n_words_prefix() -> None:
    rng = random.Random(7)
    words = [rng.getrandbits(32) for _ in range(10)]
    image = _image(words)
    for n in range(11):
        assert crc32_core(image, n) == _crc32_core_bitwise(words[:n])
    # trailing bytes past n words are ignored, even a partial word
    assert crc32_core(image + b"\x01\x02", 10) == _crc32_core_bitwise(words)
    # bytes-likes are accepted
    assert crc32_core(bytearray(image), 4) == crc32_core(memoryview(image), 4)


def test_bad_lengths_raise() -> None:
    with pytest.raises(ValueError):
        crc32_core(b"\x00" * 5)
    with pytest.raises(ValueError):
        crc32_core(b"\x00" * 8, 3)
    with pytest.raises(ValueError):
        crc32_core(b"\x00" * 8, -1)
    with pytest.raises(ValueError):
        crc32_core_words([1 << 32])
    with pytest.raises(ValueError):
        crc32_core_words([-1])
