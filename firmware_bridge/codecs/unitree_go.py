"""unitree_go ``LowCmd_`` / ``LowState_`` (Go2 low-level topics ``rt/lowcmd``, ``rt/lowstate``).

Messages are frozen dataclasses whose members follow the unitree_go IDL exactly (names,
order, types; ``__idl__`` on each class is the single description from which both
byte layouts are derived, see :mod:`firmware_bridge.codecs.cdr`):

* wire format: XCDR1 little endian, 4-byte encapsulation header ``00 01 00 00`` then
  the payload (``LowCmd_`` 4 + 808 = 812 bytes, ``LowState_`` 4 + 1176 = 1180 bytes);
* CRC: the SDK's ``crc32_core`` over the C-struct image (natural alignment, zero
  padding) — ``LowCmd_`` is 812 bytes, CRC over its first 202 words; ``LowState_`` is
  1180 bytes, CRC over its first 294 words.

The C image and the CDR payload differ: CDR aligns primitives only (relative to the
first payload byte); a nested struct has no alignment and no tail padding of its own.
So ``LowCmd_.motor_cmd[0].mode`` is at C offset 24 but CDR offset 22, and ``LowState_``'s
``IMUState_`` ends on an octet that C pads to 56 bytes and CDR does not.

Octet arrays are ``bytes``; other arrays are tuples. Floats are Python floats that the
encoder rounds to float32 (values decoded from the wire are exactly float32).

Motor slots (Go2 wire order; joint-order conversion to the model lives in the model):
0 FR_hip, 1 FR_thigh, 2 FR_calf, 3 FL_hip, 4 FL_thigh, 5 FL_calf, 6 RR_hip, 7 RR_thigh,
8 RR_calf, 9 RL_hip, 10 RL_thigh, 11 RL_calf; slots 12..19 unused.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

from firmware_bridge.codecs.cdr import (
    CDR_LE_HEADER,
    FLOAT32,
    FLOAT32_MAX,
    INT16,
    INT32,
    UINT8,
    UINT16,
    UINT32,
    Layout,
    Member,
    build_unchecked,
    check_float,
    check_int,
    layout_of,
    validate_struct,
)
from firmware_bridge.codecs.crc import crc32_core
from firmware_bridge.codecs.errors import (
    BadEncapsulation,
    CrcMismatch,
    InvalidField,
    TrailingBytes,
    TruncatedMessage,
)

__all__ = [
    "GO2_MOTOR_SLOTS",
    "HEAD",
    "LEVEL_FLAG_LOW",
    "LOWCMD_CRC_WORDS",
    "LOWCMD_LAYOUT",
    "LOWSTATE_CRC_WORDS",
    "LOWSTATE_LAYOUT",
    "MOTOR_MODE_SERVO",
    "NUM_MOTOR_SLOTS",
    "BmsCmd_",
    "BmsState_",
    "IMUState_",
    "LowCmd_",
    "LowState_",
    "MotorCmd_",
    "MotorState_",
    "LowCmdMotors",
    "LowStateMotors",
    "check_lowcmd",
    "decode_lowcmd",
    "decode_lowcmd_motors",
    "decode_lowstate",
    "decode_lowstate_motors",
    "decode_lowstate_values",
    "encode_lowcmd",
    "encode_lowcmd_motors",
    "encode_lowstate",
    "encode_lowstate_fields",
    "lowcmd_c_image",
    "lowcmd_crc",
    "lowstate_c_image",
    "lowstate_crc",
    "make_lowcmd",
    "make_lowstate",
]

#: Number of motor slots in both messages.
NUM_MOTOR_SLOTS = 20
#: Go2 wire order of the 12 used motor slots (slots 12..19 unused).
GO2_MOTOR_SLOTS: tuple[str, ...] = tuple(
    f"{leg}_{part}" for leg in ("FR", "FL", "RR", "RL") for part in ("hip", "thigh", "calf")
)
#: Frame head of low-level messages.
HEAD = b"\xfe\xef"
#: ``level_flag`` of low-level control.
LEVEL_FLAG_LOW = 0xFF
#: Motor ``mode`` enabling the servo (PMSM / FOC) loop; 0x00 leaves the motor idle.
MOTOR_MODE_SERVO = 0x01


# --- command ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class MotorCmd_:
    """One motor command (PD + feed-forward at the joint, after the gearbox).

    Attributes:
        mode: 0x01 servo, 0x00 idle.
        q: position target [rad].
        dq: velocity target [rad/s].
        tau: feed-forward torque [N·m].
        kp: position gain [N·m/rad].
        kd: velocity gain [N·m·s/rad].
        reserve: 3 reserved uint32.
    """

    __idl__: ClassVar[tuple[Member, ...]] = (
        Member("mode", UINT8),
        Member("q", FLOAT32),
        Member("dq", FLOAT32),
        Member("tau", FLOAT32),
        Member("kp", FLOAT32),
        Member("kd", FLOAT32),
        Member("reserve", UINT32, 3),
    )
    __idl_finite__: ClassVar[frozenset[str]] = frozenset(("q", "dq", "tau", "kp", "kd"))

    mode: int = 0
    q: float = 0.0
    dq: float = 0.0
    tau: float = 0.0
    kp: float = 0.0
    kd: float = 0.0
    reserve: tuple[int, ...] = (0, 0, 0)

    def __post_init__(self) -> None:
        validate_struct(self)


@dataclass(frozen=True, slots=True)
class BmsCmd_:
    """Battery command. Attributes: off (octet), reserve (3 octets)."""

    __idl__: ClassVar[tuple[Member, ...]] = (Member("off", UINT8), Member("reserve", UINT8, 3))

    off: int = 0
    reserve: bytes = bytes(3)

    def __post_init__(self) -> None:
        validate_struct(self)


def _motor_cmds() -> tuple[MotorCmd_, ...]:
    return tuple(MotorCmd_() for _ in range(NUM_MOTOR_SLOTS))


@dataclass(frozen=True, slots=True)
class LowCmd_:
    """``unitree_go::msg::dds_::LowCmd_`` (topic ``rt/lowcmd``).

    Attributes:
        head: 2 octets, ``HEAD`` (0xFE 0xEF) for low-level control.
        level_flag: ``LEVEL_FLAG_LOW`` (0xFF) for low-level control.
        frame_reserve: octet.
        sn, version: 2 uint32 each.
        bandwidth: uint16.
        motor_cmd: 20 :class:`MotorCmd_`, Go2 wire order (see module docstring).
        bms_cmd: :class:`BmsCmd_`.
        wireless_remote: 40 octets.
        led: 12 octets.
        fan: 2 octets.
        gpio: octet.
        reserve: uint32.
        crc: uint32, SDK CRC over the first 202 words of the C image
            (``encode_lowcmd`` fills it).
    """

    __idl__: ClassVar[tuple[Member, ...]] = (
        Member("head", UINT8, 2),
        Member("level_flag", UINT8),
        Member("frame_reserve", UINT8),
        Member("sn", UINT32, 2),
        Member("version", UINT32, 2),
        Member("bandwidth", UINT16),
        Member("motor_cmd", MotorCmd_, NUM_MOTOR_SLOTS),
        Member("bms_cmd", BmsCmd_),
        Member("wireless_remote", UINT8, 40),
        Member("led", UINT8, 12),
        Member("fan", UINT8, 2),
        Member("gpio", UINT8),
        Member("reserve", UINT32),
        Member("crc", UINT32),
    )

    head: bytes = bytes(2)
    level_flag: int = 0
    frame_reserve: int = 0
    sn: tuple[int, ...] = (0, 0)
    version: tuple[int, ...] = (0, 0)
    bandwidth: int = 0
    motor_cmd: tuple[MotorCmd_, ...] = field(default_factory=_motor_cmds)
    bms_cmd: BmsCmd_ = field(default_factory=BmsCmd_)
    wireless_remote: bytes = bytes(40)
    led: bytes = bytes(12)
    fan: bytes = bytes(2)
    gpio: int = 0
    reserve: int = 0
    crc: int = 0

    def __post_init__(self) -> None:
        validate_struct(self)


# --- state --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class IMUState_:
    """Body IMU.

    Attributes:
        quaternion: orientation (w, x, y, z) — scalar FIRST, body in world.
        gyroscope: angular velocity (x, y, z) [rad/s], body frame.
        accelerometer: specific force (x, y, z) [m/s²], body frame.
        rpy: roll, pitch, yaw [rad].
        temperature: [°C] (octet).
    """

    __idl__: ClassVar[tuple[Member, ...]] = (
        Member("quaternion", FLOAT32, 4),
        Member("gyroscope", FLOAT32, 3),
        Member("accelerometer", FLOAT32, 3),
        Member("rpy", FLOAT32, 3),
        Member("temperature", UINT8),
    )

    quaternion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    gyroscope: tuple[float, ...] = (0.0, 0.0, 0.0)
    accelerometer: tuple[float, ...] = (0.0, 0.0, 0.0)
    rpy: tuple[float, ...] = (0.0, 0.0, 0.0)
    temperature: int = 0

    def __post_init__(self) -> None:
        validate_struct(self)


@dataclass(frozen=True, slots=True)
class MotorState_:
    """One motor's state (joint side of the gearbox).

    Attributes:
        mode: current motor mode (octet).
        q: position [rad]; dq: velocity [rad/s]; ddq: acceleration [rad/s²].
        tau_est: estimated torque [N·m].
        q_raw, dq_raw, ddq_raw: unfiltered q [rad], dq [rad/s], ddq [rad/s²].
        temperature: [°C] (octet).
        lost: lost-frame counter (uint32).
        reserve: 2 uint32.
    """

    __idl__: ClassVar[tuple[Member, ...]] = (
        Member("mode", UINT8),
        Member("q", FLOAT32),
        Member("dq", FLOAT32),
        Member("ddq", FLOAT32),
        Member("tau_est", FLOAT32),
        Member("q_raw", FLOAT32),
        Member("dq_raw", FLOAT32),
        Member("ddq_raw", FLOAT32),
        Member("temperature", UINT8),
        Member("lost", UINT32),
        Member("reserve", UINT32, 2),
    )

    mode: int = 0
    q: float = 0.0
    dq: float = 0.0
    ddq: float = 0.0
    tau_est: float = 0.0
    q_raw: float = 0.0
    dq_raw: float = 0.0
    ddq_raw: float = 0.0
    temperature: int = 0
    lost: int = 0
    reserve: tuple[int, ...] = (0, 0)

    def __post_init__(self) -> None:
        validate_struct(self)


@dataclass(frozen=True, slots=True)
class BmsState_:
    """Battery state.

    Attributes:
        version_high, version_low, status: octets.
        soc: state of charge [%] (octet).
        current: [mA] (int32; sign: positive charging, as reported by the BMS).
        cycle: charge cycles (uint16).
        bq_ntc, mcu_ntc: 2 octets each, temperatures [°C].
        cell_vol: 15 cell voltages [mV] (uint16).
    """

    __idl__: ClassVar[tuple[Member, ...]] = (
        Member("version_high", UINT8),
        Member("version_low", UINT8),
        Member("status", UINT8),
        Member("soc", UINT8),
        Member("current", INT32),
        Member("cycle", UINT16),
        Member("bq_ntc", UINT8, 2),
        Member("mcu_ntc", UINT8, 2),
        Member("cell_vol", UINT16, 15),
    )

    version_high: int = 0
    version_low: int = 0
    status: int = 0
    soc: int = 0
    current: int = 0
    cycle: int = 0
    bq_ntc: bytes = bytes(2)
    mcu_ntc: bytes = bytes(2)
    cell_vol: tuple[int, ...] = (0,) * 15

    def __post_init__(self) -> None:
        validate_struct(self)


def _motor_states() -> tuple[MotorState_, ...]:
    return tuple(MotorState_() for _ in range(NUM_MOTOR_SLOTS))


@dataclass(frozen=True, slots=True)
class LowState_:
    """``unitree_go::msg::dds_::LowState_`` (topic ``rt/lowstate``).

    Attributes:
        head, level_flag, frame_reserve, sn, version, bandwidth: as in :class:`LowCmd_`.
        imu_state: :class:`IMUState_`.
        motor_state: 20 :class:`MotorState_`, Go2 wire order (see module docstring).
        bms_state: :class:`BmsState_`.
        foot_force, foot_force_est: 4 int16 each, raw foot sensor units, order FR FL RR RL.
        tick: firmware tick counter (uint32).
        wireless_remote: 40 octets.
        bit_flag: octet.
        adc_reel: float.
        temperature_ntc1, temperature_ntc2: [°C] (octets).
        power_v: battery voltage [V]; power_a: battery current [A].
        fan_frequency: 4 uint16.
        reserve: uint32.
        crc: uint32, SDK CRC over the first 294 words of the C image.
    """

    __idl__: ClassVar[tuple[Member, ...]] = (
        Member("head", UINT8, 2),
        Member("level_flag", UINT8),
        Member("frame_reserve", UINT8),
        Member("sn", UINT32, 2),
        Member("version", UINT32, 2),
        Member("bandwidth", UINT16),
        Member("imu_state", IMUState_),
        Member("motor_state", MotorState_, NUM_MOTOR_SLOTS),
        Member("bms_state", BmsState_),
        Member("foot_force", INT16, 4),
        Member("foot_force_est", INT16, 4),
        Member("tick", UINT32),
        Member("wireless_remote", UINT8, 40),
        Member("bit_flag", UINT8),
        Member("adc_reel", FLOAT32),
        Member("temperature_ntc1", UINT8),
        Member("temperature_ntc2", UINT8),
        Member("power_v", FLOAT32),
        Member("power_a", FLOAT32),
        Member("fan_frequency", UINT16, 4),
        Member("reserve", UINT32),
        Member("crc", UINT32),
    )

    head: bytes = bytes(2)
    level_flag: int = 0
    frame_reserve: int = 0
    sn: tuple[int, ...] = (0, 0)
    version: tuple[int, ...] = (0, 0)
    bandwidth: int = 0
    imu_state: IMUState_ = field(default_factory=IMUState_)
    motor_state: tuple[MotorState_, ...] = field(default_factory=_motor_states)
    bms_state: BmsState_ = field(default_factory=BmsState_)
    foot_force: tuple[int, ...] = (0, 0, 0, 0)
    foot_force_est: tuple[int, ...] = (0, 0, 0, 0)
    tick: int = 0
    wireless_remote: bytes = bytes(40)
    bit_flag: int = 0
    adc_reel: float = 0.0
    temperature_ntc1: int = 0
    temperature_ntc2: int = 0
    power_v: float = 0.0
    power_a: float = 0.0
    fan_frequency: tuple[int, ...] = (0, 0, 0, 0)
    reserve: int = 0
    crc: int = 0

    def __post_init__(self) -> None:
        validate_struct(self)


# --- layouts ------------------------------------------------------------------------

#: Both byte layouts of ``LowCmd_`` (C image 812 bytes, CDR payload 808 bytes).
LOWCMD_LAYOUT: Layout = layout_of(LowCmd_)
#: Both byte layouts of ``LowState_`` (C image 1180 bytes, CDR payload 1176 bytes).
LOWSTATE_LAYOUT: Layout = layout_of(LowState_)
#: CRC word count of ``LowCmd_``: sizeof / 4 - 1 = 202.
LOWCMD_CRC_WORDS = LOWCMD_LAYOUT.c_size // 4 - 1
#: CRC word count of ``LowState_``: sizeof / 4 - 1 = 294.
LOWSTATE_CRC_WORDS = LOWSTATE_LAYOUT.c_size // 4 - 1

for _layout in (LOWCMD_LAYOUT, LOWSTATE_LAYOUT):
    _last = _layout.leaves[-1]
    if _last.path != "crc" or _last.c_offset != _layout.c_size - 4:
        raise AssertionError(f"{_layout.root.__name__}: crc must be the last C word")


# --- generic encode / decode --------------------------------------------------------


def _c_image(layout: Layout, values: Sequence[Any]) -> bytes:
    try:
        return layout.c_struct.pack(*values)
    except (struct.error, OverflowError) as exc:
        raise InvalidField(f"{layout.root.__name__}: {exc}") from None


def _crc(layout: Layout, values: Sequence[Any]) -> int:
    return crc32_core(_c_image(layout, values), layout.c_size // 4 - 1)


def _encode(layout: Layout, msg: Any) -> bytes:
    if type(msg) is not layout.root:
        raise TypeError(f"expected {layout.root.__name__}, got {type(msg).__name__}")
    return _seal(layout, layout.flatten(msg))


def _seal(layout: Layout, values: list[Any]) -> bytes:
    """CDR bytes of a flat value list, its CRC filled in (``values[-1]`` is overwritten)."""
    values[-1] = _crc(layout, values)
    try:
        payload = layout.cdr_struct.pack(*values)
    except (struct.error, OverflowError) as exc:
        raise InvalidField(f"{layout.root.__name__}: {exc}") from None
    return CDR_LE_HEADER + payload


def _payload_values(layout: Layout, data: bytes | bytearray | memoryview,
                    verify_crc: bool) -> tuple[Any, ...]:
    """The flat value tuple of a CDR sample after the length, header and CRC checks."""
    name = layout.root.__name__
    view = memoryview(data).cast("B")
    if len(view) < 4:
        raise TruncatedMessage(f"{name}: {len(view)} bytes, no room for the CDR header")
    header = bytes(view[:4])
    if header != CDR_LE_HEADER:
        kind = {b"\x00\x00": "CDR big endian", b"\x00\x06": "XCDR2 LE", b"\x00\x07": "XCDR2 BE"}
        what = kind.get(header[:2], f"representation 0x{header[0]:02X}{header[1]:02X}")
        raise BadEncapsulation(
            f"{name}: encapsulation {header.hex(' ')} ({what}); expected 00 01 00 00 (XCDR1 LE)"
        )
    n = len(view) - 4
    if n < layout.cdr_size:
        raise TruncatedMessage(f"{name}: payload {n} bytes, expected {layout.cdr_size}")
    if n > layout.cdr_size:
        raise TrailingBytes(f"{name}: payload {n} bytes, expected {layout.cdr_size}")
    values = layout.cdr_struct.unpack_from(view, 4)
    if verify_crc:
        computed = _crc(layout, values)
        if computed != values[-1]:
            raise CrcMismatch(name, values[-1], computed)
    return values


def _decode(layout: Layout, data: bytes | bytearray | memoryview, verify_crc: bool) -> Any:
    return layout.build(_payload_values(layout, data, verify_crc))


# --- LowCmd_ API --------------------------------------------------------------------


def _per_slot(owner: str, name: str, values: Sequence[float] | None) -> list[float]:
    """Validated per-slot floats: the first ``len(values)`` <= 20 slots, the rest 0.

    Raises:
        InvalidField: more than 20 values, or a value not finite / not a float32.
    """
    if values is None:
        return [0.0] * NUM_MOTOR_SLOTS
    if isinstance(values, (str, bytes)):
        raise InvalidField(f"{owner}: {name} must be a sequence of floats")
    out = list(values)
    # Python floats within float32 range (the 500 Hz callers pass .tolist() results) are
    # accepted as they are; anything else takes check_float's per-value path (NaN fails ≥).
    if not (set(map(type, out)) <= {float} and all(map(FLOAT32_MAX.__ge__, map(abs, out)))):
        out = [check_float(owner, name, v, True) for v in out]
    if len(out) > NUM_MOTOR_SLOTS:
        raise InvalidField(f"{owner}: {len(out)} {name} values for {NUM_MOTOR_SLOTS} motor slots")
    return out + [0.0] * (NUM_MOTOR_SLOTS - len(out))


def make_lowcmd(
    q: Sequence[float] | None = None,
    dq: Sequence[float] | None = None,
    kp: Sequence[float] | None = None,
    kd: Sequence[float] | None = None,
    tau: Sequence[float] | None = None,
    *,
    mode: int = MOTOR_MODE_SERVO,
    head: bytes = HEAD,
    level_flag: int = LEVEL_FLAG_LOW,
    **fields_: Any,
) -> LowCmd_:
    """A low-level ``LowCmd_`` with the project defaults.

    Args:
        q: position targets [rad], slot order, up to 20 (missing slots 0).
        dq: velocity targets [rad/s], same convention.
        kp: position gains [N·m/rad], same convention.
        kd: velocity gains [N·m·s/rad], same convention.
        tau: feed-forward torques [N·m], same convention.
        mode: motor mode of all 20 slots (default 0x01, servo).
        head: frame head (default 0xFE 0xEF).
        level_flag: default 0xFF (low level).
        **fields_: any other ``LowCmd_`` member (``led``, ``bms_cmd``, ...).

    Returns:
        The message, ``crc`` 0 (``encode_lowcmd`` fills it).

    Raises:
        InvalidField: more than 20 values, non-finite values or out-of-range members.
    """
    owner = "make_lowcmd"
    mode = check_int(owner, "mode", mode, UINT8)
    qs, dqs, kps, kds, taus = (
        _per_slot(owner, n, v)
        for n, v in (("q", q), ("dq", dq), ("kp", kp), ("kd", kd), ("tau", tau))
    )
    # Every value is validated above: build the 20 motors on the trusted path.
    motors = tuple(
        build_unchecked(MotorCmd_, (mode, qs[i], dqs[i], taus[i], kps[i], kds[i], 0, 0, 0))
        for i in range(NUM_MOTOR_SLOTS)
    )
    return LowCmd_(head=head, level_flag=level_flag, motor_cmd=motors, **fields_)


def lowcmd_c_image(msg: LowCmd_) -> bytes:
    """The 812-byte C-struct memory image of ``msg`` (zero padding), as the SDK sees it."""
    return _c_image(LOWCMD_LAYOUT, LOWCMD_LAYOUT.flatten(msg))


def lowcmd_crc(msg: LowCmd_) -> int:
    """SDK CRC of ``msg`` (first 202 words of its C image); ``msg.crc`` is not read."""
    return _crc(LOWCMD_LAYOUT, LOWCMD_LAYOUT.flatten(msg))


def encode_lowcmd(msg: LowCmd_) -> bytes:
    """CDR bytes (header + 808-byte payload = 812 bytes) of ``msg`` with its CRC filled in."""
    return _encode(LOWCMD_LAYOUT, msg)


def decode_lowcmd(data: bytes | bytearray | memoryview, *, verify_crc: bool = True) -> LowCmd_:
    """``LowCmd_`` from CDR bytes.

    Raises:
        TruncatedMessage, TrailingBytes: wrong length (must be 812 bytes).
        BadEncapsulation: header not ``00 01 00 00``.
        CrcMismatch: ``crc`` field disagrees with the C-image CRC (if ``verify_crc``).
        InvalidField: a non-finite motor command float.
    """
    msg: LowCmd_ = _decode(LOWCMD_LAYOUT, data, verify_crc)
    return msg


# --- LowState_ API ------------------------------------------------------------------


_IDENTITY_IMU = IMUState_(quaternion=(1.0, 0.0, 0.0, 0.0))


def make_lowstate(
    q: Sequence[float] | None = None,
    dq: Sequence[float] | None = None,
    tau_est: Sequence[float] | None = None,
    *,
    imu_state: IMUState_ | None = None,
    mode: int = MOTOR_MODE_SERVO,
    head: bytes = HEAD,
    level_flag: int = LEVEL_FLAG_LOW,
    **fields_: Any,
) -> LowState_:
    """A ``LowState_`` as a robot (or the twin) would publish it.

    Args:
        q: joint positions [rad], slot order, up to 20 (missing slots 0); also ``q_raw``.
        dq: joint velocities [rad/s], same convention; also ``dq_raw``.
        tau_est: estimated joint torques [N·m], same convention.
        imu_state: IMU state (default identity orientation, zero rates).
        mode: motor mode reported in all 20 slots.
        head, level_flag: as in :func:`make_lowcmd`.
        **fields_: any other ``LowState_`` member (``foot_force``, ``tick``, ...).

    Returns:
        The message, ``crc`` 0 (``encode_lowstate`` fills it).
    """
    owner = "make_lowstate"
    mode = check_int(owner, "mode", mode, UINT8)
    qs, dqs, taus = (
        _per_slot(owner, n, v) for n, v in (("q", q), ("dq", dq), ("tau_est", tau_est))
    )
    motors = tuple(
        build_unchecked(
            MotorState_, (mode, qs[i], dqs[i], 0.0, taus[i], qs[i], dqs[i], 0.0, 0, 0, 0, 0)
        )
        for i in range(NUM_MOTOR_SLOTS)
    )
    return LowState_(
        head=head,
        level_flag=level_flag,
        imu_state=imu_state if imu_state is not None else _IDENTITY_IMU,
        motor_state=motors,
        **fields_,
    )


def lowstate_c_image(msg: LowState_) -> bytes:
    """The 1180-byte C-struct memory image of ``msg`` (zero padding)."""
    return _c_image(LOWSTATE_LAYOUT, LOWSTATE_LAYOUT.flatten(msg))


def lowstate_crc(msg: LowState_) -> int:
    """SDK CRC of ``msg`` (first 294 words of its C image); ``msg.crc`` is not read."""
    return _crc(LOWSTATE_LAYOUT, LOWSTATE_LAYOUT.flatten(msg))


def encode_lowstate(msg: LowState_) -> bytes:
    """CDR bytes (header + 1176-byte payload = 1180 bytes) of ``msg`` with its CRC filled in."""
    return _encode(LOWSTATE_LAYOUT, msg)


def decode_lowstate(data: bytes | bytearray | memoryview, *, verify_crc: bool = True) -> LowState_:
    """``LowState_`` from CDR bytes.

    Raises:
        TruncatedMessage, TrailingBytes: wrong length (must be 1180 bytes).
        BadEncapsulation: header not ``00 01 00 00``.
        CrcMismatch: ``crc`` field disagrees with the C-image CRC (if ``verify_crc``).
    """
    msg: LowState_ = _decode(LOWSTATE_LAYOUT, data, verify_crc)
    return msg


# --- 500 Hz paths: the same bytes, no message objects ------------------------------------
# Building and validating the nested dataclasses costs ~50-70 µs per message in Python, the
# struct packing and the CRC ~20 µs. A link that only checks and forwards, a firmware that
# reads the motor slots, a controller or twin that writes the same few fields every 2 ms use
# these instead; each is tested to agree exactly with the message path above.


def _slots(layout: Layout, array: str, member: str) -> slice:
    """Positions of ``array[i].member`` for the 20 slots in the flat value tuple."""
    first = layout.value_index(f"{array}[0].{member}")
    stride = layout.value_index(f"{array}[1].{member}") - first
    last = layout.value_index(f"{array}[{NUM_MOTOR_SLOTS - 1}].{member}")
    if last != first + stride * (NUM_MOTOR_SLOTS - 1):
        raise AssertionError(f"{layout.root.__name__}.{array}: slots are not evenly spaced")
    return slice(first, last + 1, stride)


_MOTOR_CMD_MEMBERS = ("mode", "q", "dq", "tau", "kp", "kd")
_CMD_SLOTS = {m: _slots(LOWCMD_LAYOUT, "motor_cmd", m) for m in _MOTOR_CMD_MEMBERS}
_CMD_HEAD = LOWCMD_LAYOUT.value_index("head")
_CMD_LEVEL_FLAG = LOWCMD_LAYOUT.value_index("level_flag")
_LOWCMD_TEMPLATE: tuple[Any, ...] = tuple(LOWCMD_LAYOUT.flatten(make_lowcmd()))


@dataclass(frozen=True, slots=True)
class LowCmdMotors:
    """What a Go2 motor firmware reads of a ``LowCmd_``: head, level flag and the 20 motor
    slots as tuples (slot order): mode, q [rad], dq [rad/s], tau [N·m], kp [N·m/rad],
    kd [N·m·s/rad]."""

    head: bytes
    level_flag: int
    mode: tuple[int, ...]
    q: tuple[float, ...]
    dq: tuple[float, ...]
    tau: tuple[float, ...]
    kp: tuple[float, ...]
    kd: tuple[float, ...]


def check_lowcmd(data: bytes | bytearray | memoryview, *, verify_crc: bool = True) -> None:
    """The checks of :func:`decode_lowcmd` without building the message (a link that forwards
    the bytes it checked). Raises exactly what :func:`decode_lowcmd` raises."""
    _checked_lowcmd_values(data, verify_crc)


def _checked_lowcmd_values(data: bytes | bytearray | memoryview,
                           verify_crc: bool) -> tuple[Any, ...]:
    values = _payload_values(LOWCMD_LAYOUT, data, verify_crc)
    LOWCMD_LAYOUT.check_finite(values)
    return values


def decode_lowcmd_motors(data: bytes | bytearray | memoryview, *,
                         verify_crc: bool = True) -> LowCmdMotors:
    """The motor slots of a ``LowCmd_`` from CDR bytes: the values :func:`decode_lowcmd`
    gives, after the same checks (and raising the same errors)."""
    values = _checked_lowcmd_values(data, verify_crc)
    return LowCmdMotors(values[_CMD_HEAD], values[_CMD_LEVEL_FLAG],
                        *(values[_CMD_SLOTS[m]] for m in _MOTOR_CMD_MEMBERS))


def encode_lowcmd_motors(
    q: Sequence[float] | None = None,
    dq: Sequence[float] | None = None,
    kp: Sequence[float] | None = None,
    kd: Sequence[float] | None = None,
    tau: Sequence[float] | None = None,
    *,
    mode: int = MOTOR_MODE_SERVO,
) -> bytes:
    """``encode_lowcmd(make_lowcmd(q, dq, kp, kd, tau, mode=mode))``: the same bytes and the
    same validation (arguments as :func:`make_lowcmd`; every other member at its default).

    Raises:
        InvalidField: more than 20 values, non-finite values or out-of-range members.
    """
    owner = "make_lowcmd"
    values = list(_LOWCMD_TEMPLATE)
    values[_CMD_SLOTS["mode"]] = [check_int(owner, "mode", mode, UINT8)] * NUM_MOTOR_SLOTS
    for name, v in (("q", q), ("dq", dq), ("kp", kp), ("kd", kd), ("tau", tau)):
        if v is not None:
            values[_CMD_SLOTS[name]] = _per_slot(owner, name, v)
    return _seal(LOWCMD_LAYOUT, values)


def _state_range(path: str, n: int) -> slice:
    first = LOWSTATE_LAYOUT.value_index(path)
    return slice(first, first + n)


_STATE_SLOTS = {m: _slots(LOWSTATE_LAYOUT, "motor_state", m)
                for m in ("mode", "q", "dq", "tau_est", "q_raw", "dq_raw")}
_STATE_IMU = {m: _state_range(f"imu_state.{m}", n)
              for m, n in (("quaternion", 4), ("gyroscope", 3), ("accelerometer", 3), ("rpy", 3))}
_STATE_FEET = {m: _state_range(m, 4) for m in ("foot_force", "foot_force_est")}
_STATE_TICK = LOWSTATE_LAYOUT.value_index("tick")
_LOWSTATE_TEMPLATE: tuple[Any, ...] = tuple(LOWSTATE_LAYOUT.flatten(make_lowstate()))


@dataclass(frozen=True, slots=True)
class LowStateMotors:
    """What a controller reads of a ``LowState_``: the tick [ms], the 20 motor slots as
    tuples (slot order): mode, q [rad], dq [rad/s], tau_est [N·m]; the IMU (quaternion w, x,
    y, z; gyroscope [rad/s]; accelerometer [m/s²]; rpy [rad]) and the foot forces (raw
    counts) as in the message."""

    tick: int
    mode: tuple[int, ...]
    q: tuple[float, ...]
    dq: tuple[float, ...]
    tau_est: tuple[float, ...]
    quaternion: tuple[float, ...]
    gyroscope: tuple[float, ...]
    accelerometer: tuple[float, ...]
    rpy: tuple[float, ...]
    foot_force: tuple[int, ...]
    foot_force_est: tuple[int, ...]


def decode_lowstate_motors(data: bytes | bytearray | memoryview, *,
                           verify_crc: bool = True) -> LowStateMotors:
    """The members of a ``LowState_`` a controller reads (:class:`LowStateMotors`), from CDR
    bytes, after the checks of :func:`decode_lowstate` (raising the same errors): the
    controller's 500 Hz path, without the message objects."""
    v = _payload_values(LOWSTATE_LAYOUT, data, verify_crc)
    return LowStateMotors(
        v[_STATE_TICK], v[_STATE_SLOTS["mode"]], v[_STATE_SLOTS["q"]], v[_STATE_SLOTS["dq"]],
        v[_STATE_SLOTS["tau_est"]], *(v[_STATE_IMU[m]] for m in _STATE_IMU),
        v[_STATE_FEET["foot_force"]], v[_STATE_FEET["foot_force_est"]])


def decode_lowstate_values(data: bytes | bytearray | memoryview, *,
                           verify_crc: bool = True) -> tuple[Any, ...]:
    """The flat value tuple of a ``LowState_`` (member order: ``LOWSTATE_LAYOUT.value_index``)
    after the checks of :func:`decode_lowstate` (raising the same errors);
    ``LOWSTATE_LAYOUT.build(values)`` is the message."""
    return _payload_values(LOWSTATE_LAYOUT, data, verify_crc)


def encode_lowstate_fields(
    q: Sequence[float] | None = None,
    dq: Sequence[float] | None = None,
    tau_est: Sequence[float] | None = None,
    *,
    quaternion: Sequence[float] | None = None,
    gyroscope: Sequence[float] | None = None,
    accelerometer: Sequence[float] | None = None,
    rpy: Sequence[float] | None = None,
    foot_force: Sequence[int] | None = None,
    foot_force_est: Sequence[int] | None = None,
    tick: int | None = None,
    mode: int = MOTOR_MODE_SERVO,
) -> bytes:
    """``encode_lowstate(make_lowstate(q, dq, tau_est, imu_state=IMUState_(quaternion,
    gyroscope, accelerometer, rpy), foot_force=..., foot_force_est=..., tick=tick,
    mode=mode))``: the same bytes and the same validation (units as there). A member left
    None keeps the message's default (identity quaternion, zero rates, forces and tick).

    Raises:
        InvalidField: wrong lengths, non-finite or out-of-range values.
    """
    owner = "make_lowstate"
    values = list(_LOWSTATE_TEMPLATE)
    values[_STATE_SLOTS["mode"]] = [check_int(owner, "mode", mode, UINT8)] * NUM_MOTOR_SLOTS
    for name, v, slots in (("q", q, ("q", "q_raw")), ("dq", dq, ("dq", "dq_raw")),
                           ("tau_est", tau_est, ("tau_est",))):
        if v is not None:
            per_slot = _per_slot(owner, name, v)
            for slot in slots:
                values[_STATE_SLOTS[slot]] = per_slot
    imu_owner = "IMUState_"
    for name, v in (("quaternion", quaternion), ("gyroscope", gyroscope),
                    ("accelerometer", accelerometer), ("rpy", rpy)):
        if v is None:
            continue
        where = _STATE_IMU[name]
        if isinstance(v, (str, bytes)) or len(v) != where.stop - where.start:
            raise InvalidField(f"{imu_owner}.{name}: expected {where.stop - where.start} floats")
        values[where] = [check_float(imu_owner, name, x, False) for x in v]
    for name, v in (("foot_force", foot_force), ("foot_force_est", foot_force_est)):
        if v is None:
            continue
        if isinstance(v, (str, bytes)) or len(v) != 4:
            raise InvalidField(f"LowState_.{name}: expected 4 integers")
        values[_STATE_FEET[name]] = [check_int("LowState_", name, x, INT16) for x in v]
    if tick is not None:
        values[_STATE_TICK] = check_int("LowState_", "tick", tick, UINT32)
    return _seal(LOWSTATE_LAYOUT, values)
