"""unitree_go LowCmd_ / LowState_: layouts, CRC, CDR round trips and typed failures.

Reference values were produced once, outside the tests:

* C layout and CRC: the IDL written as plain C structs, compiled with gcc 12 (x86-64),
  ``offsetof``/``sizeof`` printed and the SDK's ``crc32_core`` run over the memory image
  of the deterministic patterns below (``_pattern_cmd`` / ``_pattern_state`` mirror that
  C fill code). ``*_C_IMAGE_SHA256`` are the digests of those memory images.
* CDR: the same patterns serialised by Eclipse Cyclone DDS's Python binding (the IDL as
  generated in unitree_sdk2_python, ``@final``); ``*_CDR_SHA256`` are the digests.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import random

import numpy as np
import pytest

from firmware_bridge.codecs.cdr import CDR_LE_HEADER
from firmware_bridge.codecs.crc import crc32_core
from firmware_bridge.codecs.errors import (
    BadEncapsulation,
    CodecError,
    CrcMismatch,
    InvalidField,
    TrailingBytes,
    TruncatedMessage,
)
from firmware_bridge.codecs.unitree_go import (
    GO2_MOTOR_SLOTS,
    LOWCMD_CRC_WORDS,
    LOWCMD_LAYOUT,
    LOWSTATE_CRC_WORDS,
    LOWSTATE_LAYOUT,
    BmsCmd_,
    BmsState_,
    IMUState_,
    LowCmd_,
    LowState_,
    MotorCmd_,
    MotorState_,
    check_lowcmd,
    decode_lowcmd,
    decode_lowcmd_motors,
    decode_lowstate,
    decode_lowstate_motors,
    decode_lowstate_values,
    encode_lowcmd,
    encode_lowcmd_motors,
    encode_lowstate,
    encode_lowstate_fields,
    lowcmd_c_image,
    lowcmd_crc,
    lowstate_c_image,
    lowstate_crc,
    make_lowcmd,
    make_lowstate,
)

# --- reference values (gcc / Cyclone DDS one-off checks) ------------------------------

PATTERN_CMD_CRC = 0x2331235D
PATTERN_STATE_CRC = 0x96934B91
PATTERN_CMD_C_IMAGE_SHA256 = "4b87ec1725d1431d09929a154c6a59567772864d8f4fec7c2300d24e12e872ae"
PATTERN_STATE_C_IMAGE_SHA256 = "bf7167dcd197cb08e68eea0e64ba3fce84d323e3796a5be94e6a12da382ec579"
PATTERN_CMD_CDR_SHA256 = "980309055a6f41387515a0da356eac3ea6445bf6df48dac1d648fea2143eb52f"
PATTERN_STATE_CDR_SHA256 = "06a53d1f4d26985f92248d087c386b1e85058dcc0b039a7fce56a87f6ecfba72"
#: First 40 bytes of Cyclone DDS's serialisation of the LowCmd_ pattern.
PATTERN_CMD_CDR_PREFIX = bytes.fromhex(
    "00010000feefff1104030201d0c0b0a0070000000800000034120100000080bf0000000000000080"
)
ZERO_LOWCMD_CRC = 0x4B5A4880  # LowCmd_() all zero
DEFAULT_LOWCMD_CRC = 0x57ECF19D  # head FE EF, level_flag FF, 20 x mode 0x01, rest 0
HEAD_ONLY_LOWSTATE_CRC = 0xD0C34755  # head FE EF, level_flag FF, rest 0

# offsetof() from gcc
C_OFFSETS_LOWCMD = {
    "head": 0, "level_flag": 2, "frame_reserve": 3, "sn": 4, "version": 12, "bandwidth": 20,
    "motor_cmd": 24, "bms_cmd": 744, "wireless_remote": 748, "led": 788, "fan": 800,
    "gpio": 802, "reserve": 804, "crc": 808,
    "motor_cmd[0].mode": 24, "motor_cmd[0].q": 28, "motor_cmd[0].dq": 32,
    "motor_cmd[0].tau": 36, "motor_cmd[0].kp": 40, "motor_cmd[0].kd": 44,
    "motor_cmd[0].reserve": 48, "motor_cmd[1].mode": 60,
}  # fmt: skip
C_OFFSETS_LOWSTATE = {
    "head": 0, "level_flag": 2, "frame_reserve": 3, "sn": 4, "version": 12, "bandwidth": 20,
    "imu_state": 24, "motor_state": 80, "bms_state": 1040, "foot_force": 1084,
    "foot_force_est": 1092, "tick": 1100, "wireless_remote": 1104, "bit_flag": 1144,
    "adc_reel": 1148, "temperature_ntc1": 1152, "temperature_ntc2": 1153, "power_v": 1156,
    "power_a": 1160, "fan_frequency": 1164, "reserve": 1172, "crc": 1176,
    "imu_state.gyroscope": 40, "imu_state.accelerometer": 52, "imu_state.rpy": 64,
    "imu_state.temperature": 76,
    "motor_state[0].q": 84, "motor_state[0].ddq_raw": 108, "motor_state[0].temperature": 112,
    "motor_state[0].lost": 116, "motor_state[0].reserve": 120, "motor_state[1].mode": 128,
    "bms_state.current": 1044, "bms_state.cycle": 1048, "bms_state.bq_ntc": 1050,
    "bms_state.mcu_ntc": 1052, "bms_state.cell_vol": 1054,
}  # fmt: skip
# CDR offsets after the 4-byte header (consistent with the Cyclone DDS digests above)
CDR_OFFSETS_LOWCMD = {
    "motor_cmd[0].mode": 22, "motor_cmd[0].q": 24, "motor_cmd[1].mode": 56,
    "bms_cmd": 740, "wireless_remote": 744, "gpio": 798, "reserve": 800, "crc": 804,
}  # fmt: skip
CDR_OFFSETS_LOWSTATE = {
    "imu_state": 22, "imu_state.quaternion": 24, "imu_state.temperature": 76,
    "motor_state[0].mode": 77, "motor_state[0].q": 80, "motor_state[1].mode": 124,
    "bms_state": 1036, "bms_state.current": 1040, "tick": 1096, "adc_reel": 1144,
    "crc": 1172,
}  # fmt: skip


def _pattern_cmd() -> LowCmd_:
    motors = tuple(
        MotorCmd_(
            mode=1 if i < 12 else 0,
            q=0.1 * i - 1.0,
            dq=0.25 * i,
            tau=-0.5 * i,
            kp=20.0 + i,
            kd=0.5 + 0.01 * i,
            reserve=(i, 2 * i, 3 * i),
        )
        for i in range(20)
    )
    return LowCmd_(
        head=b"\xfe\xef",
        level_flag=0xFF,
        frame_reserve=0x11,
        sn=(0x01020304, 0xA0B0C0D0),
        version=(7, 8),
        bandwidth=0x1234,
        motor_cmd=motors,
        bms_cmd=BmsCmd_(1, b"\x02\x03\x04"),
        wireless_remote=bytes((k * 7) & 0xFF for k in range(40)),
        led=bytes(0x80 + k for k in range(12)),
        fan=b"\x55\xaa",
        gpio=0x5A,
        reserve=0xDEADBEEF,
    )


def _pattern_state() -> LowState_:
    imu = IMUState_(
        quaternion=(0.5, -0.5, 0.5, -0.5),
        gyroscope=tuple(0.01 * (k + 1) for k in range(3)),
        accelerometer=tuple(9.81 * (k == 2) + 0.1 * k for k in range(3)),
        rpy=tuple(-0.2 * k for k in range(3)),
        temperature=41,
    )
    motors = tuple(
        MotorState_(
            mode=1 if i < 12 else 0,
            q=0.05 * i - 0.3,
            dq=-0.125 * i,
            ddq=1.5 * i,
            tau_est=0.75 * i - 2.0,
            q_raw=0.05 * i - 0.29,
            dq_raw=-0.12 * i,
            ddq_raw=1.4 * i,
            temperature=30 + i,
            lost=1000 * i,
            reserve=(i, 0xFFFFFFFF - i),
        )
        for i in range(20)
    )
    cell_vol = tuple(3700 + k for k in range(15))
    bms = BmsState_(1, 2, 3, 87, -12345, 321, bytes((25, 26)), bytes((35, 36)), cell_vol)
    return LowState_(
        head=b"\xfe\xef",
        level_flag=0xFF,
        frame_reserve=0x22,
        sn=(11, 12),
        version=(13, 14),
        bandwidth=0xBEEF,
        imu_state=imu,
        motor_state=motors,
        bms_state=bms,
        foot_force=tuple(100 * k - 150 for k in range(4)),
        foot_force_est=tuple(-200 * k + 30 for k in range(4)),
        tick=0x89ABCDEF,
        wireless_remote=bytes(255 - k for k in range(40)),
        bit_flag=0x36,
        adc_reel=3.3,
        temperature_ntc1=44,
        temperature_ntc2=45,
        power_v=28.5,
        power_a=-3.25,
        fan_frequency=tuple(1000 + k for k in range(4)),
        reserve=0x01234567,
    )


def _sha(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()


def _f32(x: float) -> float:
    return float(np.float32(x))


def _random_lowcmd(rng: random.Random) -> LowCmd_:
    motors = tuple(
        MotorCmd_(
            mode=rng.randrange(256),
            q=_f32(rng.uniform(-10, 10)),
            dq=_f32(rng.uniform(-30, 30)),
            tau=_f32(rng.uniform(-50, 50)),
            kp=_f32(rng.uniform(0, 100)),
            kd=_f32(rng.uniform(0, 10)),
            reserve=tuple(rng.getrandbits(32) for _ in range(3)),
        )
        for _ in range(20)
    )
    return LowCmd_(
        head=rng.randbytes(2),
        level_flag=rng.randrange(256),
        frame_reserve=rng.randrange(256),
        sn=(rng.getrandbits(32), rng.getrandbits(32)),
        version=(rng.getrandbits(32), rng.getrandbits(32)),
        bandwidth=rng.getrandbits(16),
        motor_cmd=motors,
        bms_cmd=BmsCmd_(rng.randrange(256), rng.randbytes(3)),
        wireless_remote=rng.randbytes(40),
        led=rng.randbytes(12),
        fan=rng.randbytes(2),
        gpio=rng.randrange(256),
        reserve=rng.getrandbits(32),
    )


def _random_lowstate(rng: random.Random) -> LowState_:
    def floats(n: int, scale: float) -> tuple[float, ...]:
        return tuple(_f32(rng.uniform(-scale, scale)) for _ in range(n))

    imu = IMUState_(floats(4, 1), floats(3, 10), floats(3, 20), floats(3, 3.2), rng.randrange(256))
    motors = tuple(
        MotorState_(
            rng.randrange(256),
            *floats(7, 100),
            rng.randrange(256),
            rng.getrandbits(32),
            (rng.getrandbits(32), rng.getrandbits(32)),
        )
        for _ in range(20)
    )
    bms = BmsState_(
        *(rng.randrange(256) for _ in range(4)),
        current=rng.randint(-(2**31), 2**31 - 1),
        cycle=rng.getrandbits(16),
        bq_ntc=rng.randbytes(2),
        mcu_ntc=rng.randbytes(2),
        cell_vol=tuple(rng.getrandbits(16) for _ in range(15)),
    )
    return LowState_(
        head=rng.randbytes(2),
        level_flag=rng.randrange(256),
        frame_reserve=rng.randrange(256),
        sn=(rng.getrandbits(32), rng.getrandbits(32)),
        version=(rng.getrandbits(32), rng.getrandbits(32)),
        bandwidth=rng.getrandbits(16),
        imu_state=imu,
        motor_state=motors,
        bms_state=bms,
        foot_force=tuple(rng.randint(-32768, 32767) for _ in range(4)),
        foot_force_est=tuple(rng.randint(-32768, 32767) for _ in range(4)),
        tick=rng.getrandbits(32),
        wireless_remote=rng.randbytes(40),
        bit_flag=rng.randrange(256),
        adc_reel=floats(1, 5)[0],
        temperature_ntc1=rng.randrange(256),
        temperature_ntc2=rng.randrange(256),
        power_v=floats(1, 40)[0],
        power_a=floats(1, 40)[0],
        fan_frequency=tuple(rng.getrandbits(16) for _ in range(4)),
        reserve=rng.getrandbits(32),
    )


# --- layout ------------------------------------------------------------------------


def test_struct_sizes_and_crc_word_counts() -> None:
    assert LOWCMD_LAYOUT.c_size == 812
    assert LOWCMD_CRC_WORDS == 202
    assert LOWSTATE_LAYOUT.c_size == 1180
    assert LOWSTATE_CRC_WORDS == 294
    assert LOWCMD_LAYOUT.c_align == LOWSTATE_LAYOUT.c_align == 4
    assert LOWCMD_LAYOUT.cdr_size == 808
    assert LOWSTATE_LAYOUT.cdr_size == 1176
    assert len(encode_lowcmd(make_lowcmd())) == 4 + 808
    assert len(encode_lowstate(make_lowstate())) == 4 + 1176
    assert len(lowcmd_c_image(make_lowcmd())) == 812
    assert len(lowstate_c_image(make_lowstate())) == 1180
    # nested struct sizes as gcc reports them
    assert LOWCMD_LAYOUT.node("motor_cmd").c_size == 20 * 36
    assert LOWCMD_LAYOUT.node("bms_cmd").c_size == 4
    assert LOWSTATE_LAYOUT.node("imu_state").c_size == 56
    assert LOWSTATE_LAYOUT.node("motor_state").c_size == 20 * 48
    assert LOWSTATE_LAYOUT.node("bms_state").c_size == 44


@pytest.mark.parametrize(
    ("layout", "offsets"),
    [(LOWCMD_LAYOUT, C_OFFSETS_LOWCMD), (LOWSTATE_LAYOUT, C_OFFSETS_LOWSTATE)],
)
def test_c_offsets_match_gcc(layout: object, offsets: dict[str, int]) -> None:
    for path, offset in offsets.items():
        assert layout.node(path).c_offset == offset, path  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("layout", "offsets"),
    [(LOWCMD_LAYOUT, CDR_OFFSETS_LOWCMD), (LOWSTATE_LAYOUT, CDR_OFFSETS_LOWSTATE)],
)
def test_cdr_offsets(layout: object, offsets: dict[str, int]) -> None:
    for path, offset in offsets.items():
        assert layout.node(path).cdr_offset == offset, path  # type: ignore[attr-defined]


def test_cdr_alignment_rule() -> None:
    # every primitive is aligned to its size relative to the payload start
    for layout in (LOWCMD_LAYOUT, LOWSTATE_LAYOUT):
        for leaf in layout.leaves:
            assert leaf.cdr_offset % leaf.prim.size == 0, leaf.path
            assert leaf.c_offset % leaf.prim.size == 0, leaf.path


def test_motor_cmd_member_order_is_the_idl_order() -> None:
    # unitree_go MotorCmd_: mode, q, dq, tau, kp, kd, reserve[3]
    assert [m.name for m in MotorCmd_.__idl__] == ["mode", "q", "dq", "tau", "kp", "kd", "reserve"]


def test_go2_motor_slots() -> None:
    assert GO2_MOTOR_SLOTS == (
        "FR_hip", "FR_thigh", "FR_calf", "FL_hip", "FL_thigh", "FL_calf",
        "RR_hip", "RR_thigh", "RR_calf", "RL_hip", "RL_thigh", "RL_calf",
    )  # fmt: skip


# --- CRC and reference bytes ---------------------------------------------------------


def test_lowcmd_pattern_matches_gcc_and_cyclonedds() -> None:
    msg = _pattern_cmd()
    assert lowcmd_crc(msg) == PATTERN_CMD_CRC
    image = lowcmd_c_image(dataclasses.replace(msg, crc=PATTERN_CMD_CRC))
    assert _sha(image) == PATTERN_CMD_C_IMAGE_SHA256
    wire = encode_lowcmd(msg)
    assert wire[:40] == PATTERN_CMD_CDR_PREFIX
    assert _sha(wire) == PATTERN_CMD_CDR_SHA256
    assert decode_lowcmd(wire).crc == PATTERN_CMD_CRC


def test_lowstate_pattern_matches_gcc_and_cyclonedds() -> None:
    msg = _pattern_state()
    assert lowstate_crc(msg) == PATTERN_STATE_CRC
    image = lowstate_c_image(dataclasses.replace(msg, crc=PATTERN_STATE_CRC))
    assert _sha(image) == PATTERN_STATE_C_IMAGE_SHA256
    wire = encode_lowstate(msg)
    assert _sha(wire) == PATTERN_STATE_CDR_SHA256
    assert decode_lowstate(wire).crc == PATTERN_STATE_CRC


def test_simple_crc_vectors() -> None:
    assert lowcmd_crc(LowCmd_()) == ZERO_LOWCMD_CRC
    assert lowcmd_crc(make_lowcmd()) == DEFAULT_LOWCMD_CRC
    assert lowstate_crc(LowState_(head=b"\xfe\xef", level_flag=0xFF)) == HEAD_ONLY_LOWSTATE_CRC


def test_crc_ignores_the_crc_field() -> None:
    msg = make_lowcmd(q=[0.5] * 12)
    assert lowcmd_crc(msg) == lowcmd_crc(dataclasses.replace(msg, crc=0x12345678))


def test_padding_is_zero_in_both_images() -> None:
    msg = _random_lowstate(random.Random(5))
    for image, key in ((lowstate_c_image(msg), "c"), (encode_lowstate(msg)[4:], "cdr")):
        covered = bytearray(len(image))
        for leaf in LOWSTATE_LAYOUT.leaves:
            start = leaf.c_offset if key == "c" else leaf.cdr_offset
            covered[start : start + leaf.size] = b"\x01" * leaf.size
        assert all(b == 0 for b, c in zip(image, covered, strict=True) if not c)


# --- round trips ---------------------------------------------------------------------


def test_lowcmd_round_trip_random() -> None:
    rng = random.Random(42)
    for _ in range(20):
        msg = _random_lowcmd(rng)
        wire = encode_lowcmd(msg)
        assert wire[:4] == CDR_LE_HEADER == b"\x00\x01\x00\x00"
        back = decode_lowcmd(wire)
        assert back == dataclasses.replace(msg, crc=lowcmd_crc(msg))
        assert encode_lowcmd(back) == wire


def test_lowstate_round_trip_random() -> None:
    rng = random.Random(43)
    for _ in range(20):
        msg = _random_lowstate(rng)
        wire = encode_lowstate(msg)
        assert wire[:4] == b"\x00\x01\x00\x00"
        back = decode_lowstate(wire)
        assert back == dataclasses.replace(msg, crc=lowstate_crc(msg))
        assert encode_lowstate(back) == wire


def test_float32_rounding_is_exact_and_once() -> None:
    msg = make_lowcmd(q=[0.1], kp=[1 / 3])
    back = decode_lowcmd(encode_lowcmd(msg))
    assert back.motor_cmd[0].q == _f32(0.1)
    assert back.motor_cmd[0].kp == _f32(1 / 3)
    assert decode_lowcmd(encode_lowcmd(back)) == back


def test_decode_accepts_bytes_likes() -> None:
    wire = encode_lowstate(make_lowstate(q=[0.1] * 12))
    assert decode_lowstate(bytearray(wire)) == decode_lowstate(memoryview(wire))


def test_decoded_containers_are_immutable_types() -> None:
    back = decode_lowstate(encode_lowstate(_pattern_state()))
    assert type(back.head) is bytes and type(back.wireless_remote) is bytes
    assert type(back.motor_state) is tuple and type(back.motor_state[3]) is MotorState_
    assert type(back.foot_force) is tuple and type(back.imu_state.quaternion) is tuple
    with pytest.raises(dataclasses.FrozenInstanceError):
        back.tick = 1  # type: ignore[misc]


def test_lowstate_carries_nan_sensor_values() -> None:
    msg = make_lowstate(imu_state=IMUState_(gyroscope=(math.nan, 0.0, math.inf)))
    back = decode_lowstate(encode_lowstate(msg))
    assert math.isnan(back.imu_state.gyroscope[0])
    assert back.imu_state.gyroscope[2] == math.inf


# --- helpers -------------------------------------------------------------------------


def test_make_lowcmd_defaults() -> None:
    msg = make_lowcmd(q=np.arange(12) * 0.1, kp=[20] * 12, kd=np.full(12, 0.5, np.float32))
    assert msg.head == b"\xfe\xef" and msg.level_flag == 0xFF
    assert all(m.mode == 0x01 for m in msg.motor_cmd)
    assert [m.q for m in msg.motor_cmd[:12]] == pytest.approx(np.arange(12) * 0.1)
    assert all(m.kp == 20.0 and type(m.kp) is float for m in msg.motor_cmd[:12])
    assert all(m.q == m.kp == m.kd == m.dq == m.tau == 0.0 for m in msg.motor_cmd[12:])
    assert msg.crc == 0
    assert make_lowcmd(led=bytes(range(12))).led == bytes(range(12))


def test_make_lowstate_defaults() -> None:
    msg = make_lowstate(q=[0.3, -0.4], dq=[1.0], tau_est=[2.0] * 12, tick=7)
    assert msg.head == b"\xfe\xef" and msg.level_flag == 0xFF and msg.tick == 7
    assert msg.imu_state.quaternion == (1.0, 0.0, 0.0, 0.0)
    assert msg.motor_state[1].q == msg.motor_state[1].q_raw == -0.4
    assert msg.motor_state[0].dq == 1.0 and msg.motor_state[11].tau_est == 2.0


# --- typed failures ------------------------------------------------------------------


def test_truncated_and_trailing() -> None:
    wire = encode_lowcmd(make_lowcmd())
    for n in (0, 1, 3, 4, 5, len(wire) - 1):
        with pytest.raises(TruncatedMessage):
            decode_lowcmd(wire[:n])
    with pytest.raises(TrailingBytes):
        decode_lowcmd(wire + b"\x00")
    with pytest.raises(TruncatedMessage):
        decode_lowstate(wire)  # a LowCmd_ is shorter than a LowState_


@pytest.mark.parametrize(
    "header", [b"\x00\x00\x00\x00", b"\x00\x07\x00\x00", b"\x00\x06\x00\x00", b"\x00\x01\x00\x01",
               b"\x01\x00\x00\x00", b"\xff\xff\xff\xff"]
)  # fmt: skip
def test_bad_encapsulation(header: bytes) -> None:
    wire = encode_lowstate(make_lowstate())
    with pytest.raises(BadEncapsulation):
        decode_lowstate(header + wire[4:])


def test_crc_mismatch_is_reported_distinctly() -> None:
    msg = make_lowcmd(q=[0.2] * 12, kp=[30.0] * 12)
    wire = bytearray(encode_lowcmd(msg))
    q_at = 4 + LOWCMD_LAYOUT.node("motor_cmd[5].q").cdr_offset
    wire[q_at] ^= 0x01
    with pytest.raises(CrcMismatch) as info:
        decode_lowcmd(bytes(wire))
    assert info.value.received == lowcmd_crc(msg)
    assert info.value.computed != info.value.received
    assert isinstance(info.value, CodecError) and isinstance(info.value, ValueError)
    # with verification off the (corrupted) message still decodes, for diagnostics
    assert decode_lowcmd(bytes(wire), verify_crc=False).motor_cmd[5].q != msg.motor_cmd[5].q


def test_every_value_byte_is_covered_by_the_crc() -> None:
    wire = encode_lowstate(_pattern_state())
    rng = random.Random(9)
    leaves = [leaf for leaf in LOWSTATE_LAYOUT.leaves if leaf.path != "crc"]
    for leaf in rng.sample(leaves, 40):
        corrupted = bytearray(wire)
        corrupted[4 + leaf.cdr_offset + rng.randrange(leaf.size)] ^= 1 << rng.randrange(8)
        with pytest.raises(CrcMismatch):
            decode_lowstate(bytes(corrupted))


def test_garbage_always_raises_a_codec_error() -> None:
    rng = random.Random(11)
    for _ in range(100):
        blob = rng.randbytes(rng.randrange(0, 1400))
        with pytest.raises(CodecError):
            decode_lowstate(blob)
        with pytest.raises(CodecError):
            decode_lowcmd(blob)
    for _ in range(100):  # right header and length, random body
        with pytest.raises(CrcMismatch):
            decode_lowcmd(CDR_LE_HEADER + rng.randbytes(LOWCMD_LAYOUT.cdr_size))
        with pytest.raises(CrcMismatch):
            decode_lowstate(CDR_LE_HEADER + rng.randbytes(LOWSTATE_LAYOUT.cdr_size))


def test_non_finite_command_is_rejected_on_decode() -> None:
    # a well-formed frame (valid CRC) whose motor 2 torque is NaN
    values = LOWCMD_LAYOUT.flatten(make_lowcmd())
    values[LOWCMD_LAYOUT.value_index("motor_cmd[2].tau")] = math.nan
    values[-1] = crc32_core(LOWCMD_LAYOUT.c_struct.pack(*values), LOWCMD_CRC_WORDS)
    wire = CDR_LE_HEADER + LOWCMD_LAYOUT.cdr_struct.pack(*values)
    with pytest.raises(InvalidField, match=r"motor_cmd\[2\]\.tau"):
        decode_lowcmd(wire)


@pytest.mark.parametrize(
    "build",
    [
        lambda: MotorCmd_(mode=256),
        lambda: MotorCmd_(mode=-1),
        lambda: MotorCmd_(mode=1.0),
        lambda: MotorCmd_(q=math.nan),
        lambda: MotorCmd_(kp=math.inf),
        lambda: MotorCmd_(tau=1e39),
        lambda: MotorCmd_(q="0.1"),
        lambda: MotorCmd_(reserve=(0, 0)),
        lambda: MotorCmd_(reserve=(0, 0, 1 << 32)),
        lambda: LowCmd_(head=b"\xfe"),
        lambda: LowCmd_(head="ab"),
        lambda: LowCmd_(motor_cmd=(MotorCmd_(),) * 19),
        lambda: LowCmd_(bms_cmd=BmsState_()),
        lambda: LowState_(foot_force=(0, 0, 0, 40000)),
        lambda: BmsState_(current=2**31),
        lambda: make_lowcmd(q=[0.0] * 21),
        lambda: make_lowcmd(dq=[math.nan]),
        lambda: make_lowcmd(mode=0x100),
    ],
)
def test_invalid_fields_raise(build: object) -> None:
    with pytest.raises(InvalidField):
        build()  # type: ignore[operator]


def test_encode_rejects_wrong_type() -> None:
    with pytest.raises(TypeError):
        encode_lowcmd(make_lowstate())  # type: ignore[arg-type]


# --- the 500 Hz paths agree with the message path ------------------------------------


def _random_slots(rng: random.Random) -> list[float] | None:
    if rng.random() < 0.2:
        return None
    return [rng.uniform(-60.0, 60.0) for _ in range(rng.randint(0, 20))]


def test_encode_lowcmd_motors_is_the_message_path_byte_for_byte() -> None:
    rng = random.Random(21)
    for _ in range(200):
        args = [_random_slots(rng) for _ in range(5)]
        mode = rng.choice([0x00, 0x01, 0x0A])
        wire = encode_lowcmd_motors(*args, mode=mode)
        assert wire == encode_lowcmd(make_lowcmd(*args, mode=mode))
    # numpy input and ints take the per-value path and give the same bytes
    q = np.linspace(-1.0, 1.0, 12)
    assert encode_lowcmd_motors(q, kp=[20] * 12) == encode_lowcmd(make_lowcmd(q, kp=[20] * 12))


def test_decode_lowcmd_motors_reads_what_decode_lowcmd_reads() -> None:
    rng = random.Random(22)
    for _ in range(50):
        msg = _random_lowcmd(rng)
        wire = encode_lowcmd(msg)
        m = decode_lowcmd_motors(wire)
        full = decode_lowcmd(wire)
        assert (m.head, m.level_flag) == (full.head, full.level_flag)
        for member in ("mode", "q", "dq", "tau", "kp", "kd"):
            assert getattr(m, member) == tuple(getattr(c, member) for c in full.motor_cmd)
        check_lowcmd(wire)


def test_encode_lowstate_fields_is_the_message_path_byte_for_byte() -> None:
    rng = random.Random(23)
    for _ in range(200):
        q, dq, tau = (_random_slots(rng) for _ in range(3))
        imu = {"quaternion": [rng.uniform(-1, 1) for _ in range(4)],
               "gyroscope": [rng.uniform(-9, 9) for _ in range(3)],
               "accelerometer": [rng.uniform(-30, 30) for _ in range(3)],
               "rpy": [rng.uniform(-3, 3) for _ in range(3)]}
        feet = [rng.randint(0, 32767) for _ in range(4)]
        est = [rng.randint(-32768, 32767) for _ in range(4)]
        tick, mode = rng.randrange(1 << 32), rng.choice([0x00, 0x01])
        wire = encode_lowstate_fields(q, dq, tau, **imu, foot_force=feet, foot_force_est=est,
                                      tick=tick, mode=mode)
        msg = make_lowstate(q, dq, tau, imu_state=IMUState_(**{k: tuple(v) for k, v in imu.items()}),
                            foot_force=tuple(feet), foot_force_est=tuple(est), tick=tick, mode=mode)
        assert wire == encode_lowstate(msg)
        assert LOWSTATE_LAYOUT.build(decode_lowstate_values(wire)) == decode_lowstate(wire)
        full, m = decode_lowstate(wire), decode_lowstate_motors(wire)
        assert m.tick == full.tick == tick
        for member in ("mode", "q", "dq", "tau_est"):
            assert getattr(m, member) == tuple(getattr(s, member) for s in full.motor_state)
        for member in ("quaternion", "gyroscope", "accelerometer", "rpy"):
            assert getattr(m, member) == tuple(getattr(full.imu_state, member))
        assert (m.foot_force, m.foot_force_est) == (tuple(full.foot_force), tuple(full.foot_force_est))
    # sensor values may be non-finite on the wire, as in the message path
    nan_imu = encode_lowstate_fields(gyroscope=(math.nan, 0.0, math.inf))
    assert nan_imu == encode_lowstate(make_lowstate(
        imu_state=IMUState_(quaternion=(1.0, 0.0, 0.0, 0.0), gyroscope=(math.nan, 0.0, math.inf))))


def test_fast_paths_fail_as_the_message_path_fails() -> None:
    good = encode_lowcmd_motors(q=[0.2] * 12, kp=[30.0] * 12)
    corrupted = bytearray(good)
    corrupted[4 + LOWCMD_LAYOUT.node("motor_cmd[5].q").cdr_offset] ^= 0x01
    values = LOWCMD_LAYOUT.flatten(make_lowcmd())
    values[LOWCMD_LAYOUT.value_index("motor_cmd[2].tau")] = math.nan
    values[-1] = crc32_core(LOWCMD_LAYOUT.c_struct.pack(*values), LOWCMD_CRC_WORDS)
    nan_tau = CDR_LE_HEADER + LOWCMD_LAYOUT.cdr_struct.pack(*values)
    for blob, error in ((bytes(corrupted), CrcMismatch), (good[:-1], TruncatedMessage),
                        (good + b"\x00", TrailingBytes), (b"\x00\x00\x00\x00" + good[4:], BadEncapsulation),
                        (nan_tau, InvalidField)):
        for decode in (decode_lowcmd, decode_lowcmd_motors, check_lowcmd):
            with pytest.raises(error):
                decode(blob)
    state = encode_lowstate_fields(q=[0.1] * 12)
    broken = bytearray(state)
    broken[10] ^= 0x40
    for blob, error in ((bytes(broken), CrcMismatch), (state[:-2], TruncatedMessage)):
        for decode in (decode_lowstate, decode_lowstate_values, decode_lowstate_motors):
            with pytest.raises(error):
                decode(blob)
    # bad arguments raise InvalidField, as make_lowcmd / make_lowstate do
    for call in (lambda: encode_lowcmd_motors(q=[0.0] * 21), lambda: encode_lowcmd_motors(dq=[math.nan]),
                 lambda: encode_lowcmd_motors(kp=[1e39]), lambda: encode_lowcmd_motors(tau=["0.1"]),
                 lambda: encode_lowcmd_motors(mode=0x100), lambda: encode_lowstate_fields(q=[math.inf]),
                 lambda: encode_lowstate_fields(quaternion=(1.0, 0.0, 0.0)),
                 lambda: encode_lowstate_fields(foot_force=(0, 0, 0, 40000)),
                 lambda: encode_lowstate_fields(tick=-1), lambda: encode_lowstate_fields(tick=1.0)):
        with pytest.raises(InvalidField):
            call()
