"""Go2 and NERO links: watchdogs on an injected clock, CRC drops, damping/stop commands,
and both links end to end (zenoh on loopback; the emulated arm on a virtual CAN bus)."""

from __future__ import annotations

import dataclasses
import math
import threading
import time
import uuid

import can
import pytest

from firmware_bridge.bridges.go2_link import (
    Go2Link,
    Go2LinkConfig,
    Go2ZenohLink,
)
from firmware_bridge.bridges.nero_link import NeroLink, NeroLinkConfig, NeroStaleAction
from firmware_bridge.bridges.watchdog import Watchdog
from firmware_bridge.codecs.errors import InvalidField, ValueOutOfRange
from firmware_bridge.codecs.nero_can import (
    ArmStatus,
    CanFrame,
    EmergencyStop,
    EnableCommand,
    EstopAction,
    JointCommand,
    MotorHighSpeed,
    decode_frame,
    encode_joint_commands,
    encode_joint_feedback,
)
from firmware_bridge.codecs.unitree_go import (
    MOTOR_MODE_SERVO,
    MotorState_,
    decode_lowcmd,
    encode_lowstate,
    make_lowstate,
)
from firmware_bridge.nero_emulator import NeroEmulator
from firmware_bridge.transports.can_transport import CanConfig, CanPort
from firmware_bridge.transports.zenoh_transport import BytesPublisher, BytesSubscriber

Q_LEGS = tuple(0.1 * (i - 6) for i in range(12))
Q_ARM = (0.1, -0.2, 0.3, 1.0, -1.5, 0.25, -0.7)
HALF_COUNT_RAD = 0.5e-3 * math.pi / 180.0 + 1e-12


class FakeClock:
    """Monotonic seconds, advanced by hand."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def state_bytes(q=Q_LEGS, tick: int = 0) -> bytes:
    return encode_lowstate(make_lowstate(q=q, dq=[0.0] * 12, tick=tick))


def command_args(q=Q_LEGS):
    return q, [0.0] * 12, [30.0] * 12, [0.8] * 12, [0.5] * 12


# --- watchdog -----------------------------------------------------------------------------


def test_watchdog_trips_at_the_limit_and_latches() -> None:
    wd = Watchdog(0.05, start_s=10.0)
    assert not wd.update(10.049, None)
    assert wd.update(10.05, None) and wd.latched and wd.trips == 1
    assert not wd.update(10.2, None) and wd.trips == 1  # trips once
    assert not wd.rearm(10.2, 10.1)  # input 100 ms old: stays latched
    assert wd.rearm(10.2, 10.19) and not wd.latched
    with pytest.raises(ValueError):
        Watchdog(0.0, 0.0)


# --- Go2Link --------------------------------------------------------------------------------


def test_go2_watchdog_sends_damping_after_50_ms_without_state() -> None:
    clock, sent = FakeClock(), []
    link = Go2Link(sent.append, clock=clock)
    assert link.on_lowstate(state_bytes())  # stamped t = 0
    clock.t = 0.049
    assert not link.tick() and not link.stale and sent == []
    assert link.send_command(*command_args())
    assert len(sent) == 1

    clock.t = 0.050
    assert link.tick()
    assert link.stale and link.counters.stale == 1
    damping = decode_lowcmd(sent[-1])
    kd = Go2LinkConfig().damping_kd_Nms_per_rad
    for i, m in enumerate(damping.motor_cmd):
        assert m.mode == MOTOR_MODE_SERVO
        assert (m.q, m.dq, m.kp, m.tau) == (0.0, 0.0, 0.0, 0.0)
        assert m.kd == pytest.approx(kd if i < 12 else 0.0)
    assert damping.head == b"\xfe\xef" and damping.level_flag == 0xFF

    # While tripped: damping on every tick, controller commands refused.
    for k in range(1, 4):
        clock.t = 0.050 + 0.002 * k
        link.tick()
    assert not link.send_command(*command_args())
    c = link.counters
    assert (c.stale, c.damping_sent, c.commands_sent, c.commands_blocked) == (1, 5, 1, 1)
    assert all(decode_lowcmd(b).motor_cmd == damping.motor_cmd for b in sent[1:])


def test_go2_watchdog_latches_until_rearmed_with_fresh_state() -> None:
    clock, sent = FakeClock(), []
    link = Go2Link(sent.append, clock=clock)
    clock.t = 0.06
    assert link.tick()  # no state ever: trips 50 ms after creation
    assert not link.rearm()  # still nothing fresh
    clock.t = 0.07
    link.on_lowstate(state_bytes())
    assert link.stale  # latched: fresh state alone does not leave damping
    assert not link.send_command(*command_args())
    assert link.rearm() and not link.stale
    n = len(sent)
    assert link.send_command(*command_args())
    cmd = decode_lowcmd(sent[n])
    assert [m.q for m in cmd.motor_cmd[:12]] == pytest.approx(Q_LEGS, abs=1e-6)
    assert [m.kp for m in cmd.motor_cmd[:12]] == [30.0] * 12


def test_go2_send_command_checks_the_watchdog_between_ticks() -> None:
    clock, sent = FakeClock(), []
    link = Go2Link(sent.append, clock=clock)
    link.on_lowstate(state_bytes())
    clock.t = 0.051
    assert not link.send_command(*command_args())  # no tick ran, still refused
    assert link.stale and link.counters.damping_sent == 1


def test_go2_bad_crc_and_malformed_samples_are_dropped_and_counted() -> None:
    clock, sent = FakeClock(), []
    link = Go2Link(sent.append, clock=clock)
    good = state_bytes(tick=7)
    assert link.on_lowstate(good)
    accepted = link.latest()

    corrupted = bytearray(state_bytes(q=[1.0] * 12, tick=8))
    corrupted[100] ^= 0x01  # one bit of a motor value; crc field unchanged
    wrong_header = b"\x00\x00" + good[2:]
    base = make_lowstate()
    motors = (MotorState_(q=math.nan), *base.motor_state[1:])
    nan_state = encode_lowstate(dataclasses.replace(base, motor_state=motors))
    for bad in (bytes(corrupted), good[:-1], good + b"\x00", wrong_header, nan_state, b""):
        clock.t += 0.01
        assert not link.on_lowstate(bad)
    c = link.counters
    assert (c.received, c.bad_crc, c.malformed) == (1, 1, 5)
    assert c.rejected_by_type == {
        "CrcMismatch": 1,
        "TrailingBytes": 1,
        "TruncatedMessage": 2,
        "BadEncapsulation": 1,
        "InvalidField": 1,
    }
    # The accepted state is kept (not replaced by the corrupted one) ...
    assert link.latest() is accepted and link.latest().msg.tick == 7
    # ... and dropped samples do not feed the watchdog: 60 ms since the good one.
    assert link.tick() and link.counters.stale == 1


def test_go2_send_command_validates_inputs() -> None:
    link = Go2Link(lambda b: None, clock=FakeClock())
    link.on_lowstate(state_bytes())
    q, dq, kp, kd, tau = command_args()
    with pytest.raises(ValueError):
        link.send_command(q[:11], dq, kp, kd, tau)
    with pytest.raises(ValueError):
        link.send_command(q, dq, [-1.0] * 12, kd, tau)
    with pytest.raises(InvalidField):
        link.send_command(q, dq, kp, kd, [math.nan] * 12)
    assert link.counters.commands_sent == 0
    with pytest.raises(ValueError):
        Go2LinkConfig(stale_after_s=0.0)
    assert Go2LinkConfig.from_dict({"damping_kd_Nms_per_rad": 2}).damping_kd_Nms_per_rad == 2.0


def _wait(predicate, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.001)
    return True


def test_go2_link_over_zenoh(zenoh_pair) -> None:
    robot_session, controller_session = zenoh_pair
    commands: list[bytes] = []
    got = threading.Event()

    def on_cmd(payload: bytes) -> None:
        commands.append(payload)
        got.set()

    robot_cmd = BytesSubscriber(robot_session, "rt/lowcmd", on_cmd)
    robot_state = BytesPublisher(robot_session, "rt/lowstate")
    clock = FakeClock(100.0)  # frozen: the test's wall time cannot trip the watchdog
    go2 = Go2ZenohLink(controller_session, clock=clock)
    try:
        assert robot_state.wait_for_subscribers() and go2.publisher.wait_for_subscribers()
        robot_state.put(state_bytes(tick=42))
        robot_state.put(bytes(8))  # garbage on the same key
        assert _wait(lambda: go2.link.counters.malformed == 1 and go2.link.latest() is not None)
        assert go2.link.latest().msg.tick == 42
        assert go2.link.send_command(*command_args())
        assert got.wait(2.0)
        cmd = decode_lowcmd(commands[0])
        assert [m.q for m in cmd.motor_cmd[:12]] == pytest.approx(Q_LEGS, abs=1e-6)
        clock.t += 0.05
        assert go2.link.tick()
        assert _wait(lambda: len(commands) == 2)
        assert decode_lowcmd(commands[1]).motor_cmd[0].kd == pytest.approx(3.0)
    finally:
        go2.close()
        robot_state.close()
        robot_cmd.close()


# --- NeroLink -------------------------------------------------------------------------------


def feed(link: NeroLink, frames, now_s: float) -> None:
    for frame in frames:
        link.on_frame(frame, now_s)


def test_nero_link_assembles_feedback() -> None:
    link = NeroLink(lambda f: None, clock=FakeClock())
    frames = list(encode_joint_feedback(Q_ARM))
    feed(link, frames[:3], 0.0)
    assert link.feedback() is None  # J7 missing
    feed(link, frames[3:], 0.001)
    fb = link.feedback()
    assert fb is not None and fb.stamp_s == 0.0 and fb.dq_rad_s is None
    assert fb.q_rad == pytest.approx(Q_ARM, abs=HALF_COUNT_RAD)
    motors = [
        MotorHighSpeed.from_si(j + 1, 0.1 * j, 0.2 * j, Q_ARM[j]).to_frame() for j in range(7)
    ]
    feed(link, [*motors, ArmStatus(arm_status=0x01).to_frame()], 0.002)
    fb = link.feedback()
    assert fb.dq_rad_s == pytest.approx([0.1 * j for j in range(7)], abs=5e-4)
    assert fb.current_a == pytest.approx([0.2 * j for j in range(7)], abs=5e-4)
    assert fb.status is not None and fb.status.arm_status == 0x01
    assert link.counters.received == 4 + 7 + 1


def test_nero_link_counts_bad_and_foreign_frames() -> None:
    link = NeroLink(lambda f: None, clock=FakeClock())
    frames = [
        CanFrame(0x123, bytes(8)),
        CanFrame(0x2A5, bytes(3)),
        can.Message(arbitration_id=0x2A5, data=bytes(8)),  # extended id
        *encode_joint_commands(Q_ARM),  # a controller's frames (ours echoed, or another's)
        EnableCommand().to_frame(),
    ]
    for frame in frames:
        assert not link.on_frame(frame, 0.0)
    c = link.counters
    assert (c.unknown, c.truncated, c.malformed, c.foreign, c.received) == (1, 1, 1, 5, 0)
    assert link.feedback() is None


def test_nero_watchdog_estops_resends_and_resumes_on_rearm() -> None:
    clock, sent = FakeClock(), []
    link = NeroLink(sent.append, clock=clock)
    feed(link, encode_joint_feedback(Q_ARM), 0.0)
    clock.t = 0.02
    assert link.send_joint_targets(Q_ARM) and len(sent) == 4
    assert [f.arbitration_id for f in sent] == [0x155, 0x156, 0x157, 0x170]

    clock.t = 0.049
    assert not link.tick()
    clock.t = 0.05
    assert link.tick() and link.stale
    assert decode_frame(sent[-1]) == EmergencyStop(EstopAction.STOP)
    n = len(sent)
    clock.t = 0.1
    link.tick()
    assert not link.send_joint_targets(Q_ARM)  # refused; stop not yet due again
    assert len(sent) == n
    clock.t = 0.15
    link.tick()  # 100 ms after the first stop: repeated
    assert len(sent) == n + 1 and decode_frame(sent[-1]) == EmergencyStop(EstopAction.STOP)
    c = link.counters
    assert (c.stale, c.stop_sent, c.commands_sent, c.commands_blocked) == (1, 2, 1, 1)

    assert not link.rearm()  # feedback still stale
    feed(link, encode_joint_feedback(Q_ARM), 0.16)
    clock.t = 0.17
    assert link.rearm() and not link.stale
    assert decode_frame(sent[-1]) == EmergencyStop(EstopAction.RESUME)
    assert link.send_joint_targets(Q_ARM)


def test_nero_watchdog_uses_the_oldest_position_frame() -> None:
    link = NeroLink(lambda f: None, clock=FakeClock())
    frames = list(encode_joint_feedback(Q_ARM))
    feed(link, frames, 0.0)
    for k in range(1, 10):  # J7's frame (0x2A9) stops coming
        feed(link, frames[:3], 0.01 * k)
    assert not link.tick(0.049)
    assert link.tick(0.05)


@pytest.mark.parametrize(
    ("action", "expected"),
    [
        (NeroStaleAction.DISABLE, [EnableCommand(enable=False)]),
        (NeroStaleAction.HOLD, []),
        ("estop", [EmergencyStop(EstopAction.STOP)]),
    ],
)
def test_nero_stale_actions(action, expected) -> None:
    sent: list[CanFrame] = []
    link = NeroLink(sent.append, config=NeroLinkConfig(on_stale=action), clock=FakeClock())
    assert link.tick(0.06)
    assert [decode_frame(f) for f in sent] == expected
    assert not link.send_joint_targets(Q_ARM, now_s=0.07)


def test_nero_send_joint_targets_validates() -> None:
    link = NeroLink(lambda f: None, clock=FakeClock())
    feed(link, encode_joint_feedback(Q_ARM), 0.0)
    with pytest.raises(ValueOutOfRange):
        link.send_joint_targets(Q_ARM[:6], now_s=0.01)
    with pytest.raises(ValueOutOfRange):
        link.send_joint_targets([math.inf] * 7, now_s=0.01)
    with pytest.raises(ValueError):
        NeroLinkConfig(on_stale="drop")


def test_nero_link_and_emulator_on_a_virtual_bus_in_lockstep() -> None:
    """Controller link and emulated firmware on one python-can virtual bus, simulated time:
    enable, track targets, then the feedback stops -> the watchdog e-stops the firmware
    -> feedback returns -> rearm resumes it."""
    cfg = CanConfig(interface="virtual", channel=f"nero-{uuid.uuid4().hex}")
    ctrl_port, arm_port = CanPort.open(cfg), CanPort.open(cfg)
    clock = FakeClock()
    link = NeroLink(ctrl_port.send, clock=clock)
    emu = NeroEmulator()
    emu.set_measurement(Q_ARM)

    def drain(port: CanPort, handler) -> None:
        port.pump(handler)  # a virtual bus delivers synchronously inside send()

    def step(dt_s: float, arm_alive: bool = True) -> None:
        clock.t += dt_s
        drain(arm_port, emu.on_frame)
        if arm_alive:
            for frame in emu.step(clock.t):
                arm_port.send(frame)
        drain(ctrl_port, link.on_frame)
        link.tick()

    try:
        link.set_mode()
        link.enable()
        targets = tuple(q + 0.1 for q in Q_ARM)
        for _ in range(40):  # 40 ms at 1 kHz
            step(0.001)
            if link.feedback() is not None:
                link.send_joint_targets(targets)
        assert _wait_for(lambda: emu.counters.accepted >= 3, lambda: step(0.001))
        assert emu.targets() == pytest.approx(targets, abs=HALF_COUNT_RAD)
        assert not link.stale
        assert link.feedback().q_rad == pytest.approx(Q_ARM, abs=HALF_COUNT_RAD)

        for _ in range(60):  # the arm stops talking for 60 ms
            step(0.001, arm_alive=False)
        assert link.stale and link.counters.stale == 1
        drain(arm_port, emu.on_frame)
        assert emu.state.estop and emu.targets() is None

        for _ in range(10):
            step(0.001)
        assert link.rearm()
        drain(arm_port, emu.on_frame)
        assert not emu.state.estop
        assert emu.targets() == pytest.approx(Q_ARM, abs=0)  # resumed where it is
        assert emu.counters.ignored_estop == 0
    finally:
        ctrl_port.close()
        arm_port.close()


def _wait_for(predicate, step, max_steps: int = 200) -> bool:
    for _ in range(max_steps):
        if predicate():
            return True
        step()
    return predicate()


def test_joint_command_frames_round_trip_through_the_link() -> None:
    sent: list[CanFrame] = []
    link = NeroLink(sent.append, clock=FakeClock())
    feed(link, encode_joint_feedback(Q_ARM), 0.0)
    link.send_joint_targets(Q_ARM, now_s=0.001)
    decoded = [decode_frame(f) for f in sent]
    assert all(isinstance(d, JointCommand) for d in decoded)
    assert [v for d in decoded for v in d.positions_rad] == pytest.approx(Q_ARM, abs=HALF_COUNT_RAD)
