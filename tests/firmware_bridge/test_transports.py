"""Transports: config validation, real zenoh round trips on loopback, python-can buses."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import threading
import time
import uuid

import can
import pytest

from firmware_bridge.codecs.nero_can import (
    CanFrame,
    EmergencyStop,
    EnableCommand,
    JointCommand,
    decode_frame,
    encode_joint_commands,
)
from firmware_bridge.codecs.unitree_go import decode_lowcmd, encode_lowcmd, make_lowcmd
from firmware_bridge.transports.can_transport import CanConfig, CanConfigError, CanPort, open_bus
from firmware_bridge.transports.zenoh_transport import (
    BytesPublisher,
    BytesQueryable,
    BytesSubscriber,
    ZenohConfig,
    ZenohConfigError,
)

Q_ARM = (0.1, -0.2, 0.3, 1.0, -1.5, 0.25, -0.7)


# --- zenoh config ---------------------------------------------------------------------


def test_zenoh_config_defaults_and_from_dict() -> None:
    cfg = ZenohConfig()
    assert (cfg.mode, cfg.multicast_scouting) == ("peer", False)
    cfg = ZenohConfig.from_dict(
        {"mode": "client", "connect_endpoints": ["tcp/127.0.0.1:17447"]}
    )
    assert cfg.connect_endpoints == ("tcp/127.0.0.1:17447",)
    zc = ZenohConfig(listen_endpoints=("tcp/[::1]:0",), scouting_delay_s=0.25).to_zenoh()
    assert json.loads(zc.get_json("scouting/delay")) == 250
    assert json.loads(zc.get_json("mode")) == "peer"
    assert json.loads(zc.get_json("scouting/multicast/enabled")) is False
    assert json.loads(zc.get_json("listen/endpoints")) == ["tcp/[::1]:0"]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mode": "router"},
        {"listen_endpoints": ("127.0.0.1:7000",)},
        {"listen_endpoints": ("tcp/127.0.0.1",)},
        {"listen_endpoints": ("tcp/127.0.0.1:70000",)},
        {"connect_endpoints": "tcp/127.0.0.1:7000"},
        {"connect_endpoints": ("carrier-pigeon/127.0.0.1:7000",)},
        {"mode": "client"},
        {"mode": "client", "listen_endpoints": ("tcp/127.0.0.1:0",),
         "connect_endpoints": ("tcp/127.0.0.1:7000",)},
        {"multicast_scouting": 1},
        {"scouting_delay_s": -1.0},
        {"scouting_delay_s": "0"},
    ],
)
def test_zenoh_config_rejects(kwargs: dict) -> None:
    with pytest.raises(ZenohConfigError):
        ZenohConfig(**kwargs)


def test_zenoh_config_from_dict_rejects_unknown_keys() -> None:
    with pytest.raises(ZenohConfigError, match="unknown"):
        ZenohConfig.from_dict({"mode": "peer", "listen": []})


# --- zenoh on loopback ------------------------------------------------------------------


def test_lowcmd_bytes_round_trip_over_zenoh(zenoh_pair) -> None:
    robot, controller = zenoh_pair
    got: list[bytes] = []
    arrived = threading.Event()

    def on_sample(payload: bytes) -> None:
        got.append(payload)
        arrived.set()

    sub = BytesSubscriber(robot, "rt/lowcmd", on_sample)
    pub = BytesPublisher(controller, "rt/lowcmd")
    try:
        assert pub.wait_for_subscribers(2.0)
        cmd = make_lowcmd(q=[0.1 * i for i in range(12)], kp=[20.0] * 12, kd=[0.5] * 12)
        data = encode_lowcmd(cmd)
        pub.put(data)
        assert arrived.wait(2.0)
        assert got == [data]
        decoded = decode_lowcmd(got[0])
        assert decoded.motor_cmd == decode_lowcmd(data).motor_cmd
        assert sub.received == 1 and sub.callback_errors == 0
    finally:
        pub.close()
        sub.close()


def test_subscriber_survives_a_raising_callback(zenoh_pair) -> None:
    a, b = zenoh_pair
    seen: list[bytes] = []

    def callback(payload: bytes) -> None:
        seen.append(payload)
        if payload == b"bad":
            raise RuntimeError("boom")

    sub = BytesSubscriber(a, "t/x", callback)
    pub = BytesPublisher(b, "t/x")
    try:
        assert pub.wait_for_subscribers(2.0)
        pub.put(b"bad")
        pub.put(b"good")
        deadline = time.monotonic() + 2.0
        while len(seen) < 2 and time.monotonic() < deadline:
            time.sleep(0.001)
        assert seen == [b"bad", b"good"]
        assert sub.callback_errors == 1
    finally:
        pub.close()
        sub.close()


def test_queryable_replies_and_reports_callback_failures(zenoh_pair) -> None:
    server, client = zenoh_pair

    def on_query(pending) -> None:
        if pending.payload == b"fail":
            raise RuntimeError("handler bug")
        pending.reply(b"echo:" + (pending.payload or b""))

    qa = BytesQueryable(server, "t/q", on_query, error_payload=b"internal")
    try:
        querier = client.declare_querier("t/q")
        deadline = time.monotonic() + 2.0
        while not querier.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.001)
        replies = list(client.get("t/q", payload=b"hi", timeout=2.0))
        assert [r.ok.payload.to_bytes() for r in replies] == [b"echo:hi"]
        replies = list(client.get("t/q", payload=b"fail", timeout=2.0))
        assert len(replies) == 1 and replies[0].ok is None
        assert replies[0].err.payload.to_bytes() == b"internal"
        assert qa.received == 2 and qa.callback_errors == 1
        querier.undeclare()
    finally:
        qa.close()


# --- CAN config -------------------------------------------------------------------------


def test_close_within_runs_every_closer_and_bounds_a_hung_one(zenoh_pair) -> None:
    from firmware_bridge.transports import close_within

    calls: list[str] = []

    def failing() -> None:
        calls.append("failing")
        raise RuntimeError("boom")

    assert close_within(2.0, failing, lambda: calls.append("next"))
    assert calls == ["failing", "next"]          # an exception does not skip the next closer
    a, b = zenoh_pair
    sub = BytesSubscriber(b, "test/close_within", lambda p: None)
    assert close_within(5.0, sub.close)          # a real undeclare finishes
    release = threading.Event()
    t0 = time.monotonic()
    assert not close_within(0.2, lambda: release.wait(10.0), lambda: calls.append("after"))
    assert time.monotonic() - t0 < 2.0           # a hung closer is not waited for
    release.set()
    time.sleep(0.1)
    assert calls[-1] == "after"                  # ... and the rest still run once it returns


def test_can_config_defaults_and_validation() -> None:
    assert CanConfig().channel == "can0"
    assert CanConfig(interface="virtual").channel == "nero"
    cfg = CanConfig.from_dict({"interface": "udp_multicast", "udp_port": 40000})
    assert (cfg.channel, cfg.bitrate) == ("239.74.163.2", 1_000_000)
    bad = [
        {"interface": "pcan"},
        {"interface": "udp_multicast", "channel": "10.0.0.1"},
        {"interface": "udp_multicast", "channel": "nero"},
        {"interface": "udp_multicast", "receive_own_messages": True},
        {"interface": "socketcan", "channel": "a-very-long-interface-name"},
        {"bitrate": 2_000_000},
        {"bitrate": 0},
        {"udp_port": 0},
        {"channel": ""},
    ]
    for kwargs in bad:
        with pytest.raises(CanConfigError):
            CanConfig(**kwargs)
    with pytest.raises(CanConfigError, match="unknown"):
        CanConfig.from_dict({"iface": "virtual"})


# --- python-can virtual bus -------------------------------------------------------------


def _nero_frames() -> list[CanFrame]:
    return [
        EnableCommand().to_frame(),
        *encode_joint_commands(Q_ARM),
        EmergencyStop().to_frame(),
    ]


def _receive(port: CanPort, n: int, timeout_s: float = 2.0) -> list[can.Message]:
    out: list[can.Message] = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        msg = port.recv(0.05)
        if msg is not None:
            out.append(msg)
    return out


def test_virtual_bus_round_trip_with_standard_ids() -> None:
    cfg = CanConfig(interface="virtual", channel=f"nero-{uuid.uuid4().hex}")
    controller, arm = CanPort.open(cfg), CanPort.open(cfg)
    try:
        frames = _nero_frames()
        for frame in frames:
            assert controller.send(frame)
        received = _receive(arm, len(frames))
        assert [m.is_extended_id for m in received] == [False] * len(frames)
        assert [(m.arbitration_id, bytes(m.data)) for m in received] == [tuple(f) for f in frames]
        commands = [decode_frame(m) for m in received[1:5]]
        assert all(isinstance(c, JointCommand) for c in commands)
        q = [v for c in commands for v in c.positions_rad]
        assert q == pytest.approx(Q_ARM, abs=1e-5)
        assert controller.recv(0.0) is None  # no own-message receipt
    finally:
        controller.close()
        arm.close()


def test_virtual_bus_filters_extended_ids() -> None:
    cfg = CanConfig(interface="virtual", channel=f"nero-{uuid.uuid4().hex}")
    raw = can.Bus(interface="virtual", channel=cfg.channel)
    port = CanPort(open_bus(cfg))
    try:
        raw.send(can.Message(arbitration_id=0x155, data=bytes(8)))  # python-can default: extended
        raw.send(can.Message(arbitration_id=0x155, data=bytes(8), is_extended_id=False))
        received = _receive(port, 1)
        time.sleep(0.02)
        assert port.poll() == []
        assert len(received) == 1 and not received[0].is_extended_id
    finally:
        raw.shutdown()
        port.close()


def test_can_port_pump_hands_frames_over_without_blocking() -> None:
    cfg = CanConfig(interface="virtual", channel=f"nero-{uuid.uuid4().hex}")
    tx, rx = CanPort.open(cfg), CanPort.open(cfg)
    try:
        assert rx.pump(lambda m: None) == 0
        for frame in encode_joint_commands(Q_ARM):
            tx.send(frame)
        seen: list[int] = []
        deadline = time.monotonic() + 2.0
        while len(seen) < 4 and time.monotonic() < deadline:
            rx.pump(lambda m: seen.append(m.arbitration_id))
        assert seen == [0x155, 0x156, 0x157, 0x170]
        assert (tx.sent, rx.received) == (4, 4)
    finally:
        tx.close()
        rx.close()


# --- python-can udp_multicast -----------------------------------------------------------


def _udp_ports(udp_port: int) -> tuple[CanPort, CanPort]:
    cfg = CanConfig(interface="udp_multicast", channel="239.74.163.2", udp_port=udp_port)
    try:
        return CanPort.open(cfg), CanPort.open(cfg)
    except ImportError as exc:
        pytest.skip(f"udp_multicast needs python-can[multicast] (msgpack): {exc}")
    except OSError as exc:
        pytest.skip(f"UDP multicast unavailable on this host: {exc}")


def test_udp_multicast_round_trip_in_one_process(udp_port: int) -> None:
    a, b = _udp_ports(udp_port)
    try:
        frames = _nero_frames()
        for frame in frames:
            assert a.send(frame)
        received = _receive(b, len(frames))
        if not received:
            pytest.skip("UDP multicast loopback delivers nothing on this host")
        assert [(m.arbitration_id, bytes(m.data), m.is_extended_id) for m in received] == [
            (*tuple(f), False) for f in frames
        ]
        # python-can cannot *request* own-message receipt on udp_multicast, but the
        # kernel's multicast loopback (IP_MULTICAST_LOOP, on by default) may hand a bus
        # its own frames anyway: all of them or none, never altered.
        echoed = _receive(a, len(frames), timeout_s=0.2)
        assert [(m.arbitration_id, bytes(m.data)) for m in echoed] in (
            [],
            [tuple(f) for f in frames],
        )
    finally:
        a.close()
        b.close()


def test_udp_multicast_across_processes(udp_port: int) -> None:
    a, b = _udp_ports(udp_port)
    b.close()
    try:
        sender = textwrap.dedent(
            f"""
            import time
            from firmware_bridge.codecs.nero_can import encode_joint_commands
            from firmware_bridge.transports.can_transport import CanConfig, CanPort
            port = CanPort.open(CanConfig(interface="udp_multicast", channel="239.74.163.2",
                                          udp_port={udp_port}))
            for _ in range(20):  # no delivery guarantee: repeat until the test has it
                for frame in encode_joint_commands({Q_ARM!r}):
                    port.send(frame)
                time.sleep(0.02)
            port.close()
            """
        )
        proc = subprocess.Popen([sys.executable, "-c", sender])
        try:
            received = _receive(a, 4, timeout_s=10.0)
        finally:
            proc.wait(timeout=20.0)
        assert proc.returncode == 0
        assert len(received) == 4
        ids = [m.arbitration_id for m in received]
        assert ids == [0x155, 0x156, 0x157, 0x170]
        q = [v for m in received for v in decode_frame(m).positions_rad]
        assert q == pytest.approx(Q_ARM, abs=1e-5)
    finally:
        a.close()
