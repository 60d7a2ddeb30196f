"""The bridge processes' logic (Go2Bridge, NeroBridge) on real zenoh sessions and a real
python-can ``virtual`` bus, in one process: forwarding, drop counters, watchdogs, latching,
relay payload validation."""

from __future__ import annotations

import threading
import time

import pytest

from firmware_bridge.bridges.go2_bridge import Go2Bridge, Go2BridgeConfig
from firmware_bridge.bridges.nero_bridge import NeroBridge, NeroBridgeConfig
from firmware_bridge.bridges.relay import (
    RelayPayloadError,
    encode_relay,
    parse_relay,
    relay_keys,
)
from firmware_bridge.codecs.nero_can import CanFrame, JointFeedback
from firmware_bridge.codecs.unitree_go import (
    decode_lowcmd,
    encode_lowcmd,
    encode_lowstate,
    make_lowcmd,
    make_lowstate,
)
from firmware_bridge.transports import (
    BytesPublisher,
    BytesSubscriber,
    CanConfig,
    CanPort,
    ZenohConfig,
    open_session,
)


def _wait(pred, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)
    return True


@pytest.fixture()
def session():
    s = open_session(ZenohConfig())  # in-process peer
    yield s
    s.close()


def test_relay_payloads_round_trip_and_reject_bad_input():
    doc = parse_relay(encode_relay("targets", q_rad=[0.0] * 7), ("targets",))
    assert doc["q_rad"] == [0.0] * 7
    for bad in (b"", b"{", b'{"schema": "ctcs.bridge/2", "kind": "targets"}',
                b'{"schema": "ctcs.bridge/1", "kind": "targets", "q_rad": [NaN]}',
                b'{"schema": "ctcs.bridge/1", "kind": "dance"}', b"x" * 20000):
        with pytest.raises(RelayPayloadError):
            parse_relay(bad, ("targets",))
    with pytest.raises(RelayPayloadError):
        encode_relay("targets", q_rad=[float("nan")])
    assert relay_keys("go2-1").go2_lowcmd == "ctcs/go2-1/go2/lowcmd"


def test_go2_bridge_forwards_counts_and_damps(session):
    cfg = Go2BridgeConfig(command_timeout_s=0.05, tick_period_s=0.005, status_period_s=0.05)
    bridge = Go2Bridge(session, "r1", cfg)
    keys = bridge.keys
    to_robot: list[bytes] = []
    to_ctrl: list[bytes] = []
    subs = [BytesSubscriber(session, "rt/lowcmd", to_robot.append),
            BytesSubscriber(session, keys.go2_lowstate, to_ctrl.append)]
    state_pub = BytesPublisher(session, "rt/lowstate")
    cmd_pub = BytesPublisher(session, keys.go2_lowcmd)
    stop = threading.Event()
    runner = threading.Thread(target=bridge.run, args=(stop,), daemon=True)
    runner.start()
    try:
        good = encode_lowstate(make_lowstate([0.1] * 12, [0.0] * 12, [0.0] * 12))
        bad = bytearray(good)
        bad[100] ^= 0xFF
        state_pub.put(good)
        state_pub.put(bytes(bad))           # bad CRC: dropped, counted
        state_pub.put(good[:50])            # truncated: dropped, counted
        assert _wait(lambda: len(to_ctrl) == 1)
        assert to_ctrl[0] == good           # forwarded verbatim
        cmd = encode_lowcmd(make_lowcmd([0.2] * 12, [0.0] * 12, [30.0] * 12, [1.0] * 12,
                                        [0.0] * 12))
        bad_cmd = bytearray(cmd)
        bad_cmd[200] ^= 0x01
        for _ in range(5):                  # keep the state fresh while commanding
            state_pub.put(good)
            cmd_pub.put(cmd)
            time.sleep(0.005)
        cmd_pub.put(bytes(bad_cmd))
        assert _wait(lambda: cmd in to_robot)
        c = bridge.status()["counters"]
        assert c["state_bad_crc"] == 1 and c["state_malformed"] == 1
        assert _wait(lambda: bridge.status()["counters"]["cmd_bad_crc"] == 1)
        # state stream cut: the watchdog trips, damping goes out, commands are refused
        assert _wait(lambda: bridge.link.stale, 2.0)
        n = len(to_robot)
        assert _wait(lambda: len(to_robot) > n + 3)
        damping = decode_lowcmd(to_robot[-1])
        assert all(m.kp == 0.0 and m.kd == pytest.approx(3.0) for m in damping.motor_cmd[:12])
        cmd_pub.put(cmd)
        assert _wait(lambda: bridge.status()["counters"]["commands_blocked"] >= 1)
        # latched after commanding: fresh state alone does not re-arm, `rearm` does
        state_pub.put(good)
        time.sleep(0.05)
        state_pub.put(good)
        assert bridge.link.stale
        BytesPublisher(session, keys.go2_ctl).put(b"not json")
        assert _wait(lambda: bridge.status()["counters"]["ctl_rejected"] == 1)
        ctl = BytesPublisher(session, keys.go2_ctl)
        ctl.put(encode_relay("rearm"))
        state_pub.put(good)
        assert _wait(lambda: (state_pub.put(good), not bridge.link.stale)[1], 2.0)
        assert bridge.status()["counters"]["watchdog_trips"] == 1
    finally:
        stop.set()
        runner.join(5.0)
        for s in subs:
            s.close()
        bridge.close()


def test_nero_bridge_relays_feedback_and_stops_the_arm_when_stale(session):
    arm = CanPort.open(CanConfig(interface="virtual", channel="nero-bridge-test"))
    port = CanPort.open(CanConfig(interface="virtual", channel="nero-bridge-test"))
    bridge = NeroBridge(session, port, "r2", NeroBridgeConfig())
    keys = bridge.keys
    states: list[bytes] = []
    sub = BytesSubscriber(session, keys.nero_state, states.append)
    cmd = BytesPublisher(session, keys.nero_cmd)
    stop = threading.Event()
    runner = threading.Thread(target=bridge.run, args=(stop,), daemon=True)
    runner.start()
    received: list = []

    def feedback(q: float) -> None:
        for first in (1, 3, 5, 7):
            n = 1 if first == 7 else 2
            arm.send(JointFeedback.from_rad(first, (q,) * n).to_frame())

    try:
        for _ in range(5):
            feedback(0.1)
            arm.send(CanFrame(0x3FF, bytes(8)))           # unknown id
            arm.send(CanFrame(0x2A5, bytes(4)))           # truncated
            time.sleep(0.005)
        assert _wait(lambda: len(states) > 0)
        doc = parse_relay(states[-1], ("nero_state",))
        assert doc["q_rad"] == pytest.approx([0.1] * 7, abs=1e-5) and doc["stale"] is False
        c = bridge.status()["counters"]
        assert c["unknown"] >= 1 and c["truncated"] >= 1
        cmd.put(encode_relay("enable"))
        cmd.put(encode_relay("targets", q_rad=[0.2] * 7))
        cmd.put(b'{"schema": "ctcs.bridge/1", "kind": "targets", "q_rad": [1, 2]}')
        assert _wait(lambda: bridge.status()["counters"]["cmd_rejected"] == 1)
        assert _wait(lambda: bridge.status()["counters"]["targets_sent"] == 1)
        seen = []
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and 0x150 not in seen:   # feedback stops: stale
            msg = arm.recv(0.01)
            if msg is not None:
                seen.append(msg.arbitration_id)
        assert {0x151, 0x471, 0x155, 0x156, 0x157, 0x170} <= set(seen)
        assert 0x150 in seen and bridge.link.stale
        assert bridge.status()["counters"]["watchdog_trips"] == 1
        received.append(True)
    finally:
        stop.set()
        runner.join(5.0)
        sub.close()
        cmd.close()
        bridge.close()
        arm.close()
    assert received
