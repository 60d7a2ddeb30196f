"""Emulated NERO firmware: state machine, rejection counters, feedback rates in simulated time."""

from __future__ import annotations

import math
from collections import Counter

import can
import pytest

from firmware_bridge.codecs.nero_can import (
    ArmStatus,
    CanFrame,
    EmergencyStop,
    EnableCommand,
    EstopAction,
    JointFeedback,
    ModeCommand,
    MotorHighSpeed,
    decode_frame,
    encode_joint_commands,
    encode_joint_feedback,
)
from firmware_bridge.nero_emulator import JointMeasurement, NeroEmulator, NeroEmulatorConfig

Q0 = (0.05, -0.4, 0.3, 1.2, -0.6, 0.2, 0.1)
Q1 = (0.3, 0.2, -0.5, 0.8, 0.9, -0.3, 0.6)
#: Half a count of 0.001 deg [rad]: the wire quantisation.
HALF_COUNT_RAD = 0.5e-3 * math.pi / 180.0 + 1e-12


def send(emu: NeroEmulator, frames) -> None:
    for frame in frames if isinstance(frames, (list, tuple)) else [frames]:
        emu.on_frame(frame)


def ready(q=Q0) -> NeroEmulator:
    """Emulator at ``q``, CAN control mode, all joints enabled."""
    emu = NeroEmulator()
    emu.set_measurement(q)
    send(emu, [ModeCommand().to_frame(), EnableCommand().to_frame()])
    return emu


def test_initial_state_rejects_joint_commands() -> None:
    emu = NeroEmulator()
    state = emu.state
    assert state.enabled == (False,) * 7 and state.ctrl_mode == 0x00 and not state.estop
    assert emu.targets() is None
    send(emu, list(encode_joint_commands(Q1)))
    counters = emu.counters
    assert counters.ignored_mode == 4 and counters.accepted == 0
    assert emu.targets() is None


def test_enable_commands_estop_resume_cycle() -> None:
    emu = ready()
    # Enable holds the measured position: no jump.
    assert emu.targets() == pytest.approx(Q0, abs=0)
    send(emu, list(encode_joint_commands(Q1)))
    assert emu.targets() == pytest.approx(Q1, abs=HALF_COUNT_RAD)
    assert emu.counters.accepted == 2 + 4

    send(emu, EmergencyStop(EstopAction.STOP).to_frame())
    assert emu.state.estop and emu.targets() is None
    assert emu.joint_targets() == (None,) * 7
    before = emu.counters
    send(emu, list(encode_joint_commands(Q0)))
    send(emu, [ModeCommand(speed_percent=10).to_frame(), EnableCommand(3).to_frame()])
    after = emu.counters
    assert after.ignored_estop - before.ignored_estop == 6
    assert after.accepted == before.accepted
    assert emu.state.speed_percent == 50  # the mode frame was ignored

    # The arm moved while stopped; resume holds where it is, not the old target.
    q_moved = tuple(q + 0.01 for q in Q1)
    emu.set_measurement(q_moved)
    send(emu, EmergencyStop(EstopAction.RESUME).to_frame())
    assert not emu.state.estop
    assert emu.targets() == pytest.approx(q_moved, abs=0)
    send(emu, list(encode_joint_commands(Q0)))
    assert emu.targets() == pytest.approx(Q0, abs=HALF_COUNT_RAD)


def test_disabled_joints_ignore_targets_and_disable_always_works() -> None:
    emu = ready()
    send(emu, EnableCommand(1, enable=False).to_frame())
    assert emu.targets() is None
    assert emu.joint_targets()[0] is None
    assert emu.joint_targets()[1:] == pytest.approx(Q0[1:], abs=0)
    send(emu, list(encode_joint_commands(Q1)))
    # 0x155 carries J1 (disabled) and J2 (enabled): J2 moves, the frame counts as ignored.
    targets = emu.joint_targets()
    assert targets[0] is None
    assert targets[1:] == pytest.approx(Q1[1:], abs=HALF_COUNT_RAD)
    assert emu.counters.ignored_disabled == 1
    # Disable is a safety command: accepted while e-stopped.
    send(emu, [EmergencyStop().to_frame(), EnableCommand(enable=False).to_frame()])
    assert emu.state.enabled == (False,) * 7
    send(emu, EmergencyStop(EstopAction.RESUME).to_frame())
    assert emu.joint_targets() == (None,) * 7


def test_bad_frames_are_counted_never_raised() -> None:
    emu = ready()
    targets = emu.targets()
    bad = [
        CanFrame(0x123, bytes(8)),  # unknown id
        CanFrame(0x155, bytes(4)),  # truncated
        CanFrame(0x471, bytes([0xFF, 0x07, 0, 0, 0, 0, 0, 0])),  # bad enable byte
        CanFrame(0x150, bytes([0x05, 0, 0, 0, 0, 0, 0, 0])),  # bad e-stop byte
        can.Message(arbitration_id=0x155, data=bytes(8)),  # extended id (python-can default)
        can.Message(arbitration_id=0x155, is_remote_frame=True, is_extended_id=False, dlc=8),
        can.Message(arbitration_id=0x155, data=bytes(8), is_extended_id=False, dlc=6),
    ]
    send(emu, bad)
    c = emu.counters
    assert (c.unknown, c.truncated, c.malformed) == (1, 2, 4)
    assert c.rejected_by_type == {
        "UnknownFrame": 1,
        "BadDlc": 2,
        "InvalidField": 2,
        "ExtendedIdRejected": 1,
        "NotADataFrame": 1,
    }
    assert emu.targets() == targets and not emu.state.estop
    # Arm-to-controller frames on the bus are not commands.
    send(emu, [*encode_joint_feedback(Q1), ArmStatus().to_frame(), MotorHighSpeed(1).to_frame()])
    assert emu.counters.foreign == 6 and emu.targets() == targets


def test_targets_clamped_to_joint_limits() -> None:
    limits = tuple((-1.0, 1.0) for _ in range(7))
    emu = NeroEmulator(NeroEmulatorConfig(joint_limits_rad=limits))
    emu.set_measurement(Q0)
    send(emu, [ModeCommand().to_frame(), EnableCommand().to_frame()])
    send(emu, list(encode_joint_commands([2.0, -2.0, 0.5, 0.5, 0.5, 0.5, 0.5])))
    assert emu.targets()[:2] == (1.0, -1.0)
    assert emu.counters.clamped == 2 + 1  # Q0[3] = 1.2 was clamped on enable


def _simulate(emu: NeroEmulator, duration_s: float, dt_s: float) -> list[tuple[float, CanFrame]]:
    out = []
    for k in range(round(duration_s / dt_s)):
        now = k * dt_s
        out.extend((now, f) for f in emu.step(now))
    return out


def test_feedback_rates_in_simulated_time() -> None:
    emu = NeroEmulator(NeroEmulatorConfig(200.0, 200.0, 50.0))
    frames = _simulate(emu, 1.0, 0.0005)
    per_id = Counter(f.arbitration_id for _, f in frames)
    for fid in (0x2A5, 0x2A6, 0x2A7, 0x2A9, *range(0x251, 0x258)):
        assert per_id[fid] == 200, hex(fid)
    assert per_id[0x2A1] == 50
    assert set(per_id) == {0x2A5, 0x2A6, 0x2A7, 0x2A9, 0x2A1, *range(0x251, 0x258)}
    # Evenly spaced: position frames every 5 ms, status every 20 ms.
    t_pos = [t for t, f in frames if f.arbitration_id == 0x2A5]
    assert [b - a for a, b in zip(t_pos, t_pos[1:])] == pytest.approx([0.005] * 199)
    t_status = [t for t, f in frames if f.arbitration_id == 0x2A1]
    assert t_status[:3] == pytest.approx([0.0, 0.02, 0.04])
    c = emu.counters
    assert (c.joint_feedback_sent, c.motor_feedback_sent, c.status_sent) == (800, 1400, 50)


@pytest.mark.parametrize(("rate_Hz", "dt_s"), [(300.0, 0.001), (200.0, 0.002), (125.0, 0.001)])
def test_feedback_rate_with_steps_not_dividing_the_period(rate_Hz: float, dt_s: float) -> None:
    emu = NeroEmulator(NeroEmulatorConfig(rate_Hz, rate_Hz, 10.0))
    frames = _simulate(emu, 2.0, dt_s)
    n = sum(1 for _, f in frames if f.arbitration_id == 0x2A5)
    assert n == round(2.0 * rate_Hz)


def test_late_step_sends_once_and_skips_missed_slots() -> None:
    emu = NeroEmulator()
    assert len(emu.step(0.0)) == 4 + 7 + 1
    assert emu.step(0.001) == []
    assert len(emu.step(0.1)) == 4 + 7 + 1  # 100 ms late: one burst, not twenty
    assert emu.step(0.1004) == []


def test_feedback_content_follows_the_physics() -> None:
    q = (0.5, -1.0, 0.25, 1.5, -0.75, 0.3, -1.2)
    dq = (0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 40.0)  # J7 beyond the int16 speed field
    current = (1.0, -2.0, 0.5, 0.0, 3.25, -0.125, 0.75)
    emu = NeroEmulator(measure=lambda: JointMeasurement(q, dq, current))
    frames = {f.arbitration_id: decode_frame(f) for f in emu.step(0.0)}
    positions = [v for fid in (0x2A5, 0x2A6, 0x2A7, 0x2A9) for v in frames[fid].positions_rad]
    assert positions == pytest.approx(q, abs=HALF_COUNT_RAD)
    motors = [frames[0x251 + j] for j in range(7)]
    assert all(isinstance(m, MotorHighSpeed) for m in motors)
    assert [m.speed_rad_s for m in motors] == pytest.approx([*dq[:6], 32.767], abs=5e-4)
    assert [m.current_a for m in motors] == pytest.approx([abs(c) for c in current], abs=5e-4)
    assert [m.position_rad for m in motors] == pytest.approx(q, abs=5e-4)
    assert emu.counters.saturated == 1
    assert isinstance(frames[0x2A1], ArmStatus) and frames[0x2A1].arm_status == 0x00
    assert all(isinstance(frames[fid], JointFeedback) for fid in (0x2A5, 0x2A6, 0x2A7, 0x2A9))


def test_status_reports_estop_motion_and_limits() -> None:
    limits = tuple((-1.0, 1.0) for _ in range(7))
    emu = NeroEmulator(NeroEmulatorConfig(status_rate_Hz=100.0, joint_limits_rad=limits))
    q = [0.0] * 7
    emu.set_measurement(q)
    send(emu, [ModeCommand().to_frame(), EnableCommand().to_frame()])

    def status(now: float) -> ArmStatus:
        (frame,) = [f for f in emu.step(now) if f.arbitration_id == 0x2A1]
        out = decode_frame(frame)
        assert isinstance(out, ArmStatus)
        return out

    assert status(0.0).motion_status == 0x00  # at the held target
    send(emu, list(encode_joint_commands([0.5] * 7)))
    s = status(0.01)
    assert (s.ctrl_mode, s.arm_status, s.motion_status, s.error_code) == (0x01, 0x00, 0x01, 0)
    emu.set_measurement([0.5] * 6 + [1.2])  # J7 beyond its upper limit, not at 0.5
    s = status(0.02)
    assert s.angle_limit(7) and not s.angle_limit(6) and s.motion_status == 0x01
    send(emu, EmergencyStop().to_frame())
    assert status(0.03).arm_status == 0x01


def test_config_validation() -> None:
    with pytest.raises(ValueError):
        NeroEmulatorConfig(joint_feedback_rate_Hz=0.0)
    with pytest.raises(ValueError):
        NeroEmulatorConfig(status_rate_Hz=math.inf)
    with pytest.raises(ValueError):
        NeroEmulatorConfig(joint_limits_rad=((0.0, 1.0),) * 6)
    with pytest.raises(ValueError):
        NeroEmulatorConfig(joint_limits_rad=((1.0, 0.0),) * 7)
    with pytest.raises(ValueError, match="unknown"):
        NeroEmulatorConfig.from_dict({"feedback_rate_Hz": 100.0})
    assert NeroEmulatorConfig.from_dict({"status_rate_Hz": 25}).status_rate_Hz == 25.0
    emu = NeroEmulator()
    with pytest.raises(ValueError):
        emu.set_measurement([0.0] * 6)
    with pytest.raises(ValueError):
        emu.set_measurement([math.nan] * 7)
