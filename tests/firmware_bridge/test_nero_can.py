"""NERO arm CAN frames: byte layouts, SI conversion bounds, typed rejection, python-can."""

from __future__ import annotations

import math
import random

import can
import pytest

from firmware_bridge.codecs.errors import (
    BadDlc,
    BadFrameId,
    CodecError,
    ExtendedIdRejected,
    InvalidField,
    NotADataFrame,
    UnknownFrame,
    ValueOutOfRange,
)
from firmware_bridge.codecs.nero_can import (
    ALL_JOINTS,
    ArmStatus,
    CanFrame,
    EmergencyStop,
    EnableCommand,
    EstopAction,
    FrameId,
    JointCommand,
    JointFeedback,
    MitMode,
    ModeCommand,
    MotorHighSpeed,
    decode_frame,
    encode_joint_commands,
    encode_joint_feedback,
    from_can_message,
    mdeg_to_rad,
    rad_to_mdeg,
    to_can_message,
)

INT32_MAX = 2**31 - 1
INT32_MIN = -(2**31)
#: Half a count of 0.001 deg [rad], plus float slack.
HALF_MDEG_RAD = 0.5e-3 * math.pi / 180.0 + 1e-12


# --- byte layouts --------------------------------------------------------------------


def test_joint_command_bytes_big_endian_signed() -> None:
    frame = JointCommand.from_rad(1, (math.radians(1.0), math.radians(-1.0))).to_frame()
    assert frame.arbitration_id == 0x155
    assert frame.data == bytes.fromhex("000003E8 FFFFFC18")  # +1000, -1000 mdeg
    frame = JointCommand(3, (0x01020304, -2)).to_frame()
    assert (frame.arbitration_id, frame.data) == (0x156, bytes.fromhex("01020304 FFFFFFFE"))
    assert JointCommand(5, (0, 0)).to_frame().arbitration_id == 0x157


def test_j7_frame_has_four_zero_bytes() -> None:
    frame = JointCommand.from_rad(7, (math.radians(-90.0),)).to_frame()
    assert frame.arbitration_id == 0x170
    assert frame.data == (-90000).to_bytes(4, "big", signed=True) + bytes(4)
    fb = JointFeedback.from_rad(7, (math.radians(45.0),)).to_frame()
    assert (fb.arbitration_id, fb.data) == (0x2A9, (45000).to_bytes(4, "big") + bytes(4))


def test_all_joint_frames_ids() -> None:
    q = [0.1 * (j + 1) * (-1) ** j for j in range(7)]
    cmd = encode_joint_commands(q)
    fb = encode_joint_feedback(q)
    assert [f.arbitration_id for f in cmd] == [0x155, 0x156, 0x157, 0x170]
    assert [f.arbitration_id for f in fb] == [0x2A5, 0x2A6, 0x2A7, 0x2A9]
    decoded = [decode_frame(f) for f in cmd]
    assert all(isinstance(d, JointCommand) for d in decoded)
    joints = [j for d in decoded for j in d.joints]  # type: ignore[union-attr]
    positions = [p for d in decoded for p in d.positions_rad]  # type: ignore[union-attr]
    assert joints == [1, 2, 3, 4, 5, 6, 7]
    assert positions == pytest.approx(q, abs=HALF_MDEG_RAD)
    assert all(isinstance(decode_frame(f), JointFeedback) for f in fb)


def test_status_layout() -> None:
    data = bytes([0x01, 0x00, 0x01, 0x00, 0x01, 0x05, 0x41, 0x02])
    status = decode_frame(CanFrame(0x2A1, data))
    assert status == ArmStatus(1, 0, 1, 0, 1, 5, 0x4102)
    assert isinstance(status, ArmStatus)
    assert status.angle_limit(1) and status.angle_limit(7)
    assert not any(status.angle_limit(j) for j in range(2, 7))
    assert status.comm_fault(2) and not status.comm_fault(1)
    assert status.to_frame().data == data
    with pytest.raises(InvalidField):
        status.comm_fault(8)


def test_mode_enable_estop_layouts() -> None:
    assert ModeCommand().to_frame() == CanFrame(0x151, bytes([0x01, 0x01, 50, 0x00, 0, 0, 0, 0]))
    mit = ModeCommand(speed_percent=100, mit_mode=MitMode.MIT).to_frame()
    assert mit.data[:4] == bytes([0x01, 0x01, 100, 0xAD]) and mit.data[4:] == bytes(4)
    assert EnableCommand().to_frame() == CanFrame(0x471, bytes([0xFF, 0x02]) + bytes(6))
    assert EnableCommand(3, False).to_frame().data[:2] == bytes([0x03, 0x01])
    assert EmergencyStop().to_frame() == CanFrame(0x150, bytes([0x01]) + bytes(7))
    assert EmergencyStop(EstopAction.RESUME).to_frame().data[0] == 0x02


def test_high_speed_layout() -> None:
    hs = MotorHighSpeed.from_si(4, speed_rad_s=-1.5, current_a=2.25, position_rad=-0.001)
    frame = hs.to_frame()
    assert frame.arbitration_id == 0x254
    assert frame.data == bytes.fromhex("FA24 08CA FFFFFFFF")  # -1500, 2250, -1
    back = decode_frame(frame)
    assert back == hs and isinstance(back, MotorHighSpeed)
    assert (back.speed_rad_s, back.current_a, back.position_rad) == (-1.5, 2.25, -0.001)
    assert [MotorHighSpeed(j).arbitration_id for j in range(1, 8)] == list(range(0x251, 0x258))


# --- round trips ---------------------------------------------------------------------


def test_round_trip_every_frame_type() -> None:
    rng = random.Random(1)
    frames = [
        JointCommand(1, (rng.randint(INT32_MIN, INT32_MAX), rng.randint(INT32_MIN, INT32_MAX))),
        JointCommand(7, (rng.randint(INT32_MIN, INT32_MAX),)),
        JointFeedback(5, (-1, 1)),
        JointFeedback(7, (INT32_MIN,)),
        ArmStatus(0x02, 0x07, 0x01, 0x00, 0x01, 255, 0xFFFF),
        ModeCommand(0x01, 0x01, 0, MitMode.MIT),
        EnableCommand(7, True),
        EnableCommand(ALL_JOINTS, False),
        EmergencyStop(EstopAction.RESUME),
    ]
    frames += [
        MotorHighSpeed(
            j, rng.randint(-32768, 32767), rng.randint(0, 65535), rng.randint(INT32_MIN, INT32_MAX)
        )
        for j in range(1, 8)
    ]
    for obj in frames:
        frame = obj.to_frame()
        assert len(frame.data) == 8
        assert decode_frame(frame) == obj
        assert decode_frame(to_can_message(frame)) == obj


def test_quantisation_error_bound() -> None:
    rng = random.Random(2)
    for _ in range(2000):
        q = rng.uniform(-4 * math.pi, 4 * math.pi)
        back = mdeg_to_rad(rad_to_mdeg(q))
        assert abs(back - q) <= HALF_MDEG_RAD
    # rounding is to the nearest count, symmetric in sign
    assert rad_to_mdeg(math.radians(0.0004)) == 0
    assert rad_to_mdeg(math.radians(0.0006)) == 1
    assert rad_to_mdeg(math.radians(-0.0006)) == -1


def test_int32_limits_exact_and_one_past_rejected() -> None:
    top, bottom = mdeg_to_rad(INT32_MAX), mdeg_to_rad(INT32_MIN)
    cmd = JointCommand.from_rad(1, (top, bottom))
    assert cmd.positions_mdeg == (INT32_MAX, INT32_MIN)
    assert decode_frame(cmd.to_frame()).positions_rad == (top, bottom)  # type: ignore[union-attr]
    for past in (mdeg_to_rad(INT32_MAX + 1), mdeg_to_rad(INT32_MIN - 1)):
        with pytest.raises(ValueOutOfRange):
            JointCommand.from_rad(1, (0.0, past))
        with pytest.raises(ValueError):  # a ValueError subclass, never wrapped
            rad_to_mdeg(past)
    with pytest.raises(InvalidField):
        JointCommand(1, (INT32_MAX + 1, 0))


def test_high_speed_limits() -> None:
    ok = MotorHighSpeed.from_si(1, 32.767, 65.535, INT32_MAX / 1000)
    assert (ok.speed_raw, ok.current_raw, ok.position_raw) == (32767, 65535, INT32_MAX)
    low = MotorHighSpeed.from_si(1, -32.768, 0.0, INT32_MIN / 1000)
    assert (low.speed_raw, low.position_raw) == (-32768, INT32_MIN)
    for kwargs in (
        {"speed_rad_s": 32.768},
        {"speed_rad_s": -32.769},
        {"current_a": 65.536},
        {"current_a": -0.001},
        {"position_rad": (INT32_MAX + 1) / 1000},
    ):
        args = {"speed_rad_s": 0.0, "current_a": 0.0, "position_rad": 0.0, **kwargs}
        with pytest.raises(ValueOutOfRange):
            MotorHighSpeed.from_si(1, **args)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_rejected(bad: float) -> None:
    with pytest.raises(ValueOutOfRange):
        JointCommand.from_rad(3, (0.0, bad))
    with pytest.raises(ValueOutOfRange):
        encode_joint_commands([0.0] * 6 + [bad])
    with pytest.raises(ValueOutOfRange):
        MotorHighSpeed.from_si(2, bad, 0.0, 0.0)


def test_si_encoders_do_not_parse_strings() -> None:
    with pytest.raises(TypeError):
        rad_to_mdeg("0.5")  # type: ignore[arg-type]


# --- typed rejection -----------------------------------------------------------------


@pytest.mark.parametrize("dlc", [0, 1, 4, 7])
def test_wrong_dlc_rejected(dlc: int) -> None:
    for aid in [int(f) for f in FrameId]:
        with pytest.raises(BadDlc):
            decode_frame(CanFrame(aid, bytes(dlc)))


def test_frame_construction_limits() -> None:
    with pytest.raises(BadDlc):
        CanFrame(0x155, bytes(9))
    with pytest.raises(BadFrameId):
        CanFrame(0x800, bytes(8))
    with pytest.raises(BadFrameId):
        CanFrame(-1, bytes(8))
    aid, data = CanFrame(0x155, bytearray(8))
    assert (aid, type(data)) == (0x155, bytes)


def test_wrong_id_rejected_by_typed_decoders() -> None:
    with pytest.raises(BadFrameId):
        JointCommand.from_frame(CanFrame(0x2A5, bytes(8)))
    with pytest.raises(BadFrameId):
        JointFeedback.from_frame(CanFrame(0x155, bytes(8)))
    with pytest.raises(BadFrameId):
        ArmStatus.from_frame(CanFrame(0x2A2, bytes(8)))
    with pytest.raises(BadFrameId):
        MotorHighSpeed.from_frame(CanFrame(0x258, bytes(8)))


@pytest.mark.parametrize("aid", [0x000, 0x123, 0x158, 0x250, 0x258, 0x2A8, 0x2A2, 0x7FF])
def test_unknown_id(aid: int) -> None:
    with pytest.raises(UnknownFrame):
        decode_frame(CanFrame(aid, bytes(8)))


def test_invalid_byte_values_rejected() -> None:
    with pytest.raises(InvalidField):
        decode_frame(CanFrame(0x471, bytes([0x01, 0x03]) + bytes(6)))
    with pytest.raises(InvalidField):
        decode_frame(CanFrame(0x471, bytes([0x08, 0x02]) + bytes(6)))
    with pytest.raises(InvalidField):
        decode_frame(CanFrame(0x150, bytes(8)))
    with pytest.raises(InvalidField):
        decode_frame(CanFrame(0x151, bytes([0x01, 0x01, 101, 0x00]) + bytes(4)))
    with pytest.raises(InvalidField):
        decode_frame(CanFrame(0x151, bytes([0x01, 0x01, 50, 0x01]) + bytes(4)))
    for build in (
        lambda: EnableCommand(0),
        lambda: EnableCommand(1, 1),  # type: ignore[arg-type]
        lambda: JointCommand(2, (0, 0)),
        lambda: JointCommand(7, (0, 0)),
        lambda: JointFeedback(1, (0,)),
        lambda: MotorHighSpeed(8),
        lambda: ArmStatus(error_code=0x10000),
    ):
        with pytest.raises(InvalidField):
            build()


def test_joint_vector_length_checked() -> None:
    with pytest.raises(ValueOutOfRange):
        encode_joint_commands([0.0] * 6)
    with pytest.raises(ValueOutOfRange):
        encode_joint_feedback([0.0] * 8)


def test_all_errors_are_codec_errors() -> None:
    errors = (BadDlc, BadFrameId, ExtendedIdRejected, InvalidField, NotADataFrame, UnknownFrame)
    for err in (*errors, ValueOutOfRange):
        assert issubclass(err, CodecError) and issubclass(err, ValueError)


# --- python-can ----------------------------------------------------------------------


def test_to_can_message_is_standard_id() -> None:
    msg = to_can_message(JointCommand(1, (1, 2)).to_frame())
    assert msg.is_extended_id is False
    assert msg.arbitration_id == 0x155 and msg.dlc == 8
    assert bytes(msg.data) == bytes.fromhex("00000001 00000002")
    assert not (msg.is_remote_frame or msg.is_error_frame or msg.is_fd)
    assert from_can_message(msg) == CanFrame(0x155, bytes.fromhex("00000001 00000002"))


def test_python_can_default_extended_id_rejected() -> None:
    msg = can.Message(arbitration_id=0x155, data=bytes(8))  # python-can default: extended
    assert msg.is_extended_id
    with pytest.raises(ExtendedIdRejected):
        decode_frame(msg)
    with pytest.raises(ExtendedIdRejected):
        from_can_message(msg)


def test_non_data_frames_rejected() -> None:
    remote = can.Message(arbitration_id=0x2A5, is_extended_id=False, is_remote_frame=True, dlc=8)
    error = can.Message(arbitration_id=0x2A5, is_extended_id=False, is_error_frame=True)
    fd = can.Message(arbitration_id=0x2A5, is_extended_id=False, is_fd=True, data=bytes(8))
    for msg in (remote, error, fd):
        with pytest.raises(NotADataFrame):
            from_can_message(msg)


def test_round_trip_over_a_virtual_bus() -> None:
    channel = f"nero-codec-test-{random.Random().getrandbits(32):08x}"
    with (
        can.Bus(interface="virtual", channel=channel) as tx,
        can.Bus(interface="virtual", channel=channel) as rx,
    ):
        frames = encode_joint_commands([0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7])
        for frame in frames:
            tx.send(to_can_message(frame))
        received = [rx.recv(timeout=1.0) for _ in frames]
    assert all(m is not None and m.is_extended_id is False for m in received)
    decoded = [decode_frame(m) for m in received]  # type: ignore[arg-type]
    assert [d.to_frame() for d in decoded] == list(frames)
