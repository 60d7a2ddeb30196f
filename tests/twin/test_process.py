"""The twin process end to end: a real zenoh session on loopback (free port, no multicast
scouting) and a python-can ``virtual`` bus, the twin in lockstep, a client in the test.

The client holds the nominal stand the way a controller would: LowCmd_ in wire order with
kp/kd and the contact-consistent gravity feed-forward of :mod:`ctcs.twin.stand`; the arm
over CAN (enable, mode, positions). Joint-order checks compare the wire against MuJoCo
joints looked up by NAME, a path independent of :class:`ctcs.model.JointOrder`.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import socket
import threading
import time
import uuid
from contextlib import redirect_stdout

import mujoco
import numpy as np
import pytest

from ctcs.model import GO2_WIRE_ORDER
from ctcs.model.joint_order import NERO_JOINTS
from ctcs.model.rotations import rpy_to_matrix
from ctcs.twin.firmware import Go2MotorCommand, go2_motor_law, rpy_from_matrix
from ctcs.twin.process import (
    LOAD_KEY,
    LoadPayloadError,
    TwinProcess,
    TwinProcessConfig,
    parse_load,
    parse_load_document,
    support_friction_for,
)
from ctcs.twin.stand import StandGains, contact_gravity_compensation
from firmware_bridge.codecs import (
    ArmStatus,
    EmergencyStop,
    EnableCommand,
    JointFeedback,
    ModeCommand,
    MotorHighSpeed,
    decode_frame,
    decode_lowstate,
    encode_joint_commands,
    encode_lowcmd,
    encode_lowstate,
    make_lowcmd,
)
from firmware_bridge.codecs.nero_can import EstopAction
from firmware_bridge.transports import (
    BytesPublisher,
    BytesSubscriber,
    CanConfig,
    CanPort,
    ZenohConfig,
    open_session,
    wait_for_peers,
)

G = 9.81
WAIT_S = 5.0  # longest wait for a zenoh delivery


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait(predicate, timeout_s: float = WAIT_S) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.0002)
    return True


@pytest.fixture(scope="module")
def twin(robot, scene):
    """The twin as the twin process builds it: static support friction, its plate contact."""
    from ctcs.twin import build_twin_model

    return build_twin_model(robot, scene, support_friction="static",
                            plate_contact=TwinProcessConfig().plate_contact)


@pytest.fixture(scope="module")
def twin_kinetic(robot, scene):
    from ctcs.twin import build_twin_model

    cfg = TwinProcessConfig()
    return build_twin_model(robot, scene, support_friction="kinetic",
                            plate_contact=cfg.plate_contact, kinetic_friction=cfg.kinetic_friction)


class Rig:
    """A twin process plus a client (zenoh session, CAN bus) talking to it."""

    def __init__(self, robot, scene, twin, config: dict | None = None, **process_kwargs) -> None:
        endpoint = f"tcp/127.0.0.1:{_free_port()}"
        channel = f"twin-test-{uuid.uuid4().hex[:8]}"
        cfg = TwinProcessConfig(zenoh=ZenohConfig(listen_endpoints=(endpoint,),
                                                  scouting_delay_s=0.0),
                                can=CanConfig(interface="virtual", channel=channel),
                                **(config or {}))
        self.robot, self.scene = robot, scene
        self.proc = TwinProcess(cfg, robot=robot, scene=scene, twin=twin, **process_kwargs)
        self.client = open_session(ZenohConfig(connect_endpoints=(endpoint,),
                                               scouting_delay_s=0.0))
        assert wait_for_peers(self.client)
        self.lowcmd = BytesPublisher(self.client, "rt/lowcmd")
        self.load = BytesPublisher(self.client, LOAD_KEY)
        self.states: list[bytes] = []
        self.state_sub = BytesSubscriber(self.client, "rt/lowstate", self.states.append)
        assert self.lowcmd.wait_for_subscribers() and self.load.wait_for_subscribers()
        self.bus = CanPort.open(CanConfig(interface="virtual", channel=channel))
        self.frames: list = []
        # The stand command: nominal joints, StandGains, gravity feed-forward at q0.
        jo = robot.joint_order
        q0 = robot.nominal_stand
        gc = contact_gravity_compensation(robot, q0, mu=scene.ground_mu)
        assert gc.is_optimal
        kp, kd = StandGains().arrays(robot)
        legs = jo.leg_indices
        self.stand = dict(q=jo.legs_tree_to_wire(q0[7:][legs]),
                          kp=jo.legs_tree_to_wire(kp[legs]), kd=jo.legs_tree_to_wire(kd[legs]),
                          tau=jo.legs_tree_to_wire(gc.tau_Nm[legs]))
        self.stand_bytes = encode_lowcmd(make_lowcmd(**{k: v.tolist()
                                                        for k, v in self.stand.items()}))

    # ---- Go2 side
    def publish(self, payload: bytes, counter: str = "lowcmd_received") -> None:
        """Publish on rt/lowcmd and wait until the twin has counted it under ``counter``."""
        n = getattr(self.proc.counters, counter)
        self.lowcmd.put(payload)
        assert _wait(lambda: getattr(self.proc.counters, counter) > n), f"no {counter}"

    def hold(self, duration_s: float, every: int = 5) -> float:
        """Stand for duration_s, a fresh command every ``every`` steps (10 ms); returns the
        largest base height deviation [m] from the start."""
        p = self.proc
        z0 = float(p.data.qpos[2])
        drift = 0.0
        for _ in range(int(round(duration_s / p.dt_s / every))):
            self.publish(self.stand_bytes)
            p.step(every)
            drift = max(drift, abs(float(p.data.qpos[2]) - z0))
            self.frames.extend(self.bus.poll(100_000))
        return drift

    def last_state(self, retries: int = 3):
        """The LowState_ of the twin's current tick (waits for it; CRC checked). rt/lowstate is
        best effort (zenoh drops a sample under congestion, as DDS may on the robot): when the
        current tick's does not come, the twin takes one more step (no new command) and the
        next tick's is awaited, up to ``retries`` times."""
        for _ in range(retries + 1):
            tick = round(self.proc.time_s * 1000)
            if _wait(lambda: self.states and decode_lowstate(self.states[-1]).tick == tick,
                     timeout_s=1.0):
                return decode_lowstate(self.states[-1])
            self.proc.step(1)
        raise AssertionError(f"no rt/lowstate of the last {retries + 1} ticks arrived")

    # ---- NERO side
    def arm_hold(self, q_arm: np.ndarray) -> None:
        for f in (EnableCommand().to_frame(), ModeCommand().to_frame(),
                  *encode_joint_commands(q_arm)):
            self.bus.send(f)

    def close(self) -> None:
        self.state_sub.close()
        self.lowcmd.close()
        self.load.close()
        self.client.close()
        self.bus.close()
        self.proc.close()


@pytest.fixture()
def rig(robot, scene, twin):
    r = Rig(robot, scene, twin)
    try:
        yield r
    finally:
        r.close()


@pytest.fixture()
def rig_applied(robot, scene, twin):
    """A rig whose end-effector loads are massless external wrenches (ee_load "applied"): for
    the servo's and the sensor's response to a load as such, without a hung mass's inertia."""
    r = Rig(robot, scene, twin, config={"ee_load": "applied"})
    try:
        yield r
    finally:
        r.close()


def _mj_qpos(m: mujoco.MjModel, d: mujoco.MjData, name: str) -> float:
    return float(d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]])


def _mj_qvel(m: mujoco.MjModel, d: mujoco.MjData, name: str) -> float:
    return float(d.qvel[m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]])


def _mj_force(m: mujoco.MjModel, d: mujoco.MjData, name: str) -> float:
    return float(d.actuator_force[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR,
                                                    f"{name}_motor")])


# ------------------------------------------------------------------------- pure parts
def test_motor_law_clips_and_needs_servo_mode():
    rng = np.random.default_rng(3)
    q, dq = rng.normal(size=12), rng.normal(size=12)
    limit = np.full(12, 23.7)
    cmd = Go2MotorCommand(mode=[1] * 11 + [0], q=rng.normal(size=12), dq=rng.normal(size=12),
                          tau=rng.normal(size=12), kp=np.full(12, 20.0), kd=np.full(12, 0.5))
    tau = go2_motor_law(cmd, q, dq, limit)
    ref = np.clip(20.0 * (cmd.q - q) + 0.5 * (cmd.dq - dq) + cmd.tau, -23.7, 23.7)
    np.testing.assert_allclose(tau[:11], ref[:11], rtol=0, atol=1e-12)
    assert tau[11] == 0.0
    big = Go2MotorCommand(mode=[1] * 12, q=np.full(12, 10.0), dq=np.zeros(12),
                          tau=np.zeros(12), kp=np.full(12, 100.0), kd=np.zeros(12))
    np.testing.assert_array_equal(go2_motor_law(big, np.zeros(12), np.zeros(12), limit), limit)
    with pytest.raises(ValueError, match=r"Go2MotorCommand\.q: non-finite"):
        Go2MotorCommand(mode=[1] * 12, q=[math.nan] * 12, dq=[0] * 12, tau=[0] * 12,
                        kp=[0] * 12, kd=[0] * 12)
    with pytest.raises(ValueError, match=r"Go2MotorCommand\.kd: expected shape \(12,\), got \(11,\)"):
        Go2MotorCommand(mode=[1] * 12, q=[0] * 12, dq=[0] * 12, tau=[0] * 12,
                        kp=[0] * 12, kd=[0] * 11)
    with pytest.raises(ValueError, match=r"Go2MotorCommand\.mode: expected shape"):
        Go2MotorCommand(mode=[1] * 13, q=[0] * 12, dq=[0] * 12, tau=[0] * 12,
                        kp=[0] * 12, kd=[0] * 12)
    # the members are read-only copies: the command in force cannot change under the twin
    src = np.full(12, 0.3)
    held = Go2MotorCommand(mode=[1] * 12, q=src, dq=src, tau=src, kp=src, kd=src)
    src[0] = 9.0
    assert held.q[0] == 0.3 and not held.q.flags.writeable and not held.mode.flags.writeable


def test_rpy_from_matrix_inverts_rpy_to_matrix(rng):
    for _ in range(50):
        rpy = rng.uniform([-math.pi, -1.5, -math.pi], [math.pi, 1.5, math.pi])
        np.testing.assert_allclose(rpy_from_matrix(rpy_to_matrix(*rpy)), rpy, atol=1e-12)


def test_parse_load():
    np.testing.assert_array_equal(parse_load(b'{"ee_wrench": [1, 2, 3, 4, 5, 6.5]}'),
                                  [1, 2, 3, 4, 5, 6.5])
    parse_load(b'{"schema": "ctcs.twin.load/1", "ee_wrench": [0, 0, 0, 0, 0, 0]}')
    for bad in (b"", b"{", b"[1, 2]", b'{"ee_wrench": [1, 2, 3]}',
                b'{"ee_wrench": [NaN, 0, 0, 0, 0, 0]}', b'{"ee_wrench": [1e999, 0, 0, 0, 0, 0]}',
                b'{"ee_wrench": [true, 0, 0, 0, 0, 0]}', b'{"ee_wrench": "six"}',
                b'{"ee_wrench": [0, 0, 0, 0, 0, 0], "extra": 1}',
                b'{"ee_wrench": [0, 0, 0, 0, 0, 0], "ee_wrench": [1, 0, 0, 0, 0, 0]}',
                b'{"schema": "ctcs.twin.load/2", "ee_wrench": [0, 0, 0, 0, 0, 0]}',
                b"\xff\xfe", b"{}"):
        with pytest.raises(LoadPayloadError):
            parse_load(bad)


def test_parse_load_document_with_the_friction_regime():
    from ctcs.onboard.process import encode_relay_twin_load

    w, f = parse_load_document(b'{"ee_wrench": [1, 2, 3, 4, 5, 6], "support_friction": "kinetic"}')
    np.testing.assert_array_equal(w, [1, 2, 3, 4, 5, 6])
    assert f == "kinetic"
    assert parse_load_document(b'{"ee_wrench": [0, 0, 0, 0, 0, 0]}')[1] is None
    for bad in (b'{"ee_wrench": [0, 0, 0, 0, 0, 0], "support_friction": "sliding"}',
                b'{"ee_wrench": [0, 0, 0, 0, 0, 0], "support_friction": 1}',
                b'{"support_friction": "static"}'):
        with pytest.raises(LoadPayloadError):
            parse_load_document(bad)
    # what the controller sends for a walking task
    w, f = parse_load_document(encode_relay_twin_load([0, 20, 0, 0, 0, 0], "kinetic"))
    np.testing.assert_array_equal(w, [0, 20, 0, 0, 0, 0])
    assert f == "kinetic"
    assert parse_load_document(encode_relay_twin_load([0, 0, -5, 0, 0, 0]))[1] is None


def _surface_friction(proc, name: str) -> tuple[float, int]:
    g = proc.twin.surface_geom_ids[name]
    return float(proc.model.geom_friction[g, 0]), int(proc.model.geom_condim[g])


def test_a_load_document_switches_the_support_friction(robot, scene, twin):
    """SPEC §8: the twin uses μ_k for the support in walking tasks and μ_s in sticking ones.
    A twin started without a task learns the regime with the task's load."""
    from ctcs.task import preset

    wall = scene.surface("wall")
    r = Rig(robot, scene, twin)
    try:
        p = r.proc
        assert p.support_friction == "static"
        assert _surface_friction(p, "wall") == (pytest.approx(wall.mu_static), 3)
        n = p.counters.load_updates
        r.load.put(json.dumps({"ee_wrench": [0, 20, 0, 0, 0, 0], "support_friction": "kinetic"}).encode())
        assert _wait(lambda: p.counters.load_updates == n + 1)
        p.step(1)
        assert p.support_friction == "kinetic"
        # explicit kinetic friction (docs/twin.md): frictionless in the solver, μ_k applied
        assert _surface_friction(p, "wall") == (pytest.approx(wall.mu_kinetic), 1)
        assert p.twin.explicit_friction_mu[p.twin.surface_geom_ids["wall"]] == wall.mu_kinetic
        assert json.loads(p.truth_payload())["support_friction"] == "kinetic"
        np.testing.assert_array_equal(p.ee_load, [0, 20, 0, 0, 0, 0])
        r.load.put(json.dumps({"ee_wrench": [0, 0, 0, 0, 0, 0]}).encode())  # regime unchanged
        assert _wait(lambda: p.counters.load_updates == n + 2)
        p.step(1)
        assert p.support_friction == "kinetic"
        r.load.put(json.dumps({"ee_wrench": [0, 0, 0, 0, 0, 0], "support_friction": "sliding"}).encode())
        assert _wait(lambda: p.counters.load_rejected == 1)
        p.set_support_friction(preset("paper/sticking/5/20").support_friction)
        p.step(1)
        assert p.support_friction == "static" and _surface_friction(p, "wall")[1] == 3
        assert not np.any(p.data.qfrc_applied)
        with pytest.raises(ValueError, match="support friction"):
            p.set_support_friction("sliding")  # type: ignore[arg-type]
    finally:
        r.close()


def test_switched_twin_steps_as_one_built_for_the_regime(robot, scene, twin, twin_kinetic):
    """Two paths agree: a twin started static and switched to kinetic before its first step
    follows, step for step, a twin started kinetic. The robot leans its plate on the wall and,
    uncommanded (the Go2 motors damp), slides down it: the wall's friction decides the motion
    (a twin left static moves differently)."""
    wall = scene.surface("wall")
    d = twin.make_data()
    twin.set_pin_state(d, robot.nominal_stand)
    mujoco.mj_forward(twin.model, d)
    face = d.xpos[twin.frame_body_ids["plate_face"]]
    q = robot.nominal_stand.copy()
    q[:3] += (float(wall.normal @ (wall.point_m - face)) - 0.002) * wall.normal  # 2 mm into it
    q[:3] += np.array([wall.point_m[0] - face[0], 0.0, 0.0])   # in front of the wall's middle

    def twin_process(model, friction):
        cfg = TwinProcessConfig(support_friction=friction,
                                can=CanConfig(interface="virtual", channel=f"sw-{uuid.uuid4().hex[:8]}"))
        proc = TwinProcess(cfg, robot=robot, scene=scene, twin=model)
        proc.set_ee_load([0.0, 30.0, 0.0, 0.0, 0.0, 0.0])   # pushes the robot onto the wall
        proc.place(q)
        return proc

    switched, built, static = (twin_process(twin, "static"), twin_process(twin_kinetic, "kinetic"),
                               twin_process(twin, "static"))
    try:
        switched.set_support_friction("kinetic")
        forces = []
        for _ in range(150):
            for p in (switched, built, static):
                p.step(1)
            forces.append(built.twin.plate_normal_forces_N(built.data).get("wall", 0.0))
        assert switched.support_friction == built.support_friction == "kinetic"
        assert np.mean(np.array(forces) > 1.0) > 0.5, "the plate did not lean on the wall"
        assert max(forces) < 300.0
        np.testing.assert_allclose(switched.data.qpos, built.data.qpos, rtol=0, atol=1e-9)
        np.testing.assert_allclose(switched.data.qvel, built.data.qvel, rtol=0, atol=1e-7)
        assert np.max(np.abs(static.data.qpos - built.data.qpos)) > 1e-5
    finally:
        for p in (switched, built, static):
            p.close()


def test_support_friction_follows_the_task_mode():
    from ctcs.task import preset

    assert support_friction_for(None) == "static"
    assert support_friction_for(preset("paper/sticking/0/10")) == "static"
    assert support_friction_for(preset("paper/walking/0/10")) == "kinetic"


# ------------------------------------------------------------------------- end to end
def test_a_stands_on_lowcmd_and_reports_state_in_wire_order(rig):
    p, robot = rig.proc, rig.robot
    m, d = p.model, p.data
    q_arm0 = robot.nominal_stand[7:][robot.joint_order.arm_indices]
    rig.arm_hold(q_arm0)
    drift = rig.hold(3.0)
    c = p.counters
    assert drift < 0.02, f"base height drift {drift:.4f} m"
    assert c.steps == 1500 and c.lowcmd_received == 300 and c.lowcmd_bad_crc == 0
    assert c.watchdog_trips == 0 and c.damping_steps == 0 and c.callback_errors == 0
    assert c.lowstate_published == 1500 and c.can_unknown == 0 and c.nero_ignored == 0
    # The arm tracks the CAN targets (gravity feed-forward + PD).
    assert p.nero.emulator.targets() is not None
    np.testing.assert_allclose([_mj_qpos(m, d, n) for n in NERO_JOINTS], q_arm0, atol=0.01)

    ls = rig.last_state()  # decode_lowstate checks the CRC
    assert ls.tick == round(p.time_s * 1000) >= 3000   # ms (3000 unless a sample was dropped)
    # the published bytes (the 500 Hz path) are the message path's
    assert p.go2.lowstate_bytes(d, ls.tick) == encode_lowstate(p.go2.lowstate(d, ls.tick))
    for slot, name in enumerate(GO2_WIRE_ORDER):
        ms = ls.motor_state[slot]
        assert ms.q == pytest.approx(_mj_qpos(m, d, name), abs=1e-6), name
        assert ms.dq == pytest.approx(_mj_qvel(m, d, name), abs=1e-5), name
        assert ms.tau_est == pytest.approx(_mj_force(m, d, name), abs=1e-5), name
    # IMU: the imu link is not rotated in the base, so its quaternion is the base's (wxyz).
    quat = np.array(ls.imu_state.quaternion)
    np.testing.assert_allclose(quat * np.sign(quat[0]), d.qpos[3:7] * np.sign(d.qpos[3]),
                               atol=1e-6)
    assert ls.imu_state.accelerometer[2] == pytest.approx(G, abs=0.05)  # specific force at rest
    assert np.abs(ls.imu_state.rpy[:2]).max() < 0.02
    # Foot forces (FR, FL, RR, RL) carry the robot's weight; front feet carry the arm.
    assert sum(ls.foot_force) == pytest.approx(robot.total_mass_kg * G, rel=0.03)
    assert min(ls.foot_force) > 10
    for slot, leg in enumerate(("FR", "FL", "RR", "RL")):  # each foot by its sensor name
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"{leg}_foot_touch")
        assert ls.foot_force[slot] == round(float(d.sensordata[m.sensor_adr[sid]])), leg

    # NERO feedback on the bus: positions and currents of J1..J7, by name.
    fb, cur = {}, {}
    for msg in rig.frames:
        f = decode_frame(msg)
        if isinstance(f, JointFeedback):
            fb.update(zip(f.joints, f.positions_rad))
        elif isinstance(f, MotorHighSpeed):
            cur[f.joint] = f.current_raw / 1000.0
    assert sorted(fb) == list(range(1, 8)) and sorted(cur) == list(range(1, 8))
    for j, name in enumerate(NERO_JOINTS, start=1):
        assert fb[j] == pytest.approx(_mj_qpos(m, d, name), abs=5e-5), name
        kt = p.config.nero.torque_constant_Nm_per_A[j - 1]
        assert cur[j] == pytest.approx(abs(_mj_force(m, d, name)) / kt, abs=0.05), name


def test_b_bad_crc_is_dropped_and_the_previous_command_stays(rig):
    p = rig.proc
    rig.hold(0.1)
    before = p.go2_command
    raw = bytearray(encode_lowcmd(make_lowcmd(q=[0.0] * 12, kp=[0.0] * 12, kd=[0.0] * 12)))
    raw[-1] ^= 0x5A  # the crc word is the last 4 bytes of the sample
    rig.publish(bytes(raw), counter="lowcmd_bad_crc")
    rig.publish(rig.stand_bytes[:-8], counter="lowcmd_malformed")  # truncated
    q, dq = (a.copy() for a in p.go2.joint_state(p.data))
    p.step(1)
    c = p.counters
    assert c.lowcmd_bad_crc == 1 and c.lowcmd_malformed == 1
    assert c.lowcmd_rejected_by_type == {"CrcMismatch": 1, "TruncatedMessage": 1}
    assert p.go2_command is before and not p.go2_damping
    np.testing.assert_allclose(p.go2.tau_Nm, go2_motor_law(before, q, dq, p.go2.torque_limit_Nm),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(before.kp, rig.stand["kp"], rtol=1e-6)


def test_c_no_lowcmd_for_50_ms_means_damping(rig):
    p = rig.proc
    assert p.go2_damping  # nothing received yet: damping from the start
    rig.hold(0.1)
    rig.publish(rig.stand_bytes)
    p.step(1)  # the command takes effect at this boundary
    p.step(23)
    assert not p.go2_damping  # 24 steps = 48 ms old
    p.step(1)
    assert p.go2_damping      # 25 steps = 50 ms old: the next step damps
    q, dq = (a.copy() for a in p.go2.joint_state(p.data))
    p.step(1)
    kd = p.config.go2.damping_kd_Nms_per_rad
    np.testing.assert_allclose(p.go2.tau_Nm, np.clip(-kd * dq, -p.go2.torque_limit_Nm,
                                                     p.go2.torque_limit_Nm), rtol=0, atol=1e-12)
    assert p.counters.watchdog_trips == 1
    # Damping has no stiffness: the robot sinks.
    z = float(p.data.qpos[2])
    p.step(250)
    assert float(p.data.qpos[2]) < z - 0.01
    ls = rig.last_state()
    np.testing.assert_allclose([m.tau_est for m in ls.motor_state[:12]], p.go2.tau_Nm, atol=1e-5)
    # A fresh command ends the damping at once (no latch in the firmware).
    rig.publish(rig.stand_bytes)
    p.step(1)
    assert not p.go2_damping and p.counters.watchdog_trips == 1


def test_d_nero_estop_over_can_damps_the_arm(rig):
    p, robot = rig.proc, rig.robot
    rig.arm_hold(robot.nominal_stand[7:][robot.joint_order.arm_indices])
    rig.hold(0.1)
    assert p.nero.emulator.targets() is not None and p.nero.q_ref is not None
    rig.bus.send(EmergencyStop(EstopAction.STOP).to_frame())
    dq = p.data.qvel[p.nero.dof_adr].copy()
    p.step(1)
    assert p.nero.emulator.targets() is None and p.nero.q_ref is None
    kd = np.array(p.config.nero.damping_kd_Nms_per_rad)
    np.testing.assert_allclose(p.nero.tau_Nm, np.clip(-kd * dq, -p.nero.torque_limit_Nm,
                                                      p.nero.torque_limit_Nm), rtol=0, atol=1e-12)
    rig.hold(0.1)
    status = [decode_frame(f) for f in rig.frames if f.arbitration_id == ArmStatus.ID]
    assert status[-1].arm_status == 0x01  # e-stop reported on 0x2A1
    # Joint commands are ignored while e-stopped; resume holds where the arm is.
    rig.arm_hold(np.zeros(7))
    p.step(1)
    assert p.nero.emulator.targets() is None and p.counters.nero_ignored > 0
    rig.bus.send(EmergencyStop(EstopAction.RESUME).to_frame())
    q_now = p.data.qpos[p.nero.qpos_adr].copy()
    p.step(1)
    np.testing.assert_allclose(p.nero.emulator.targets(), q_now, atol=1e-9)


def test_e_load_from_zenoh_appears_in_the_wrist_sensor(rig_applied):
    rig = rig_applied
    p, robot = rig.proc, rig.robot
    rig.arm_hold(robot.nominal_stand[7:][robot.joint_order.arm_indices])
    rig.hold(0.1)
    np.testing.assert_allclose(p.twin.measured_ee_wrench(p.data), 0.0, atol=1e-9)
    wrench = [5.0, -3.0, -20.0, 0.5, 0.2, -0.1]
    n = p.counters.load_updates
    rig.load.put(json.dumps({"ee_wrench": wrench}).encode())
    assert _wait(lambda: p.counters.load_updates == n + 1)
    rig.hold(2.0)  # the arm's servo integral (0.2 s) settles: the sensor reads a still arm
    np.testing.assert_array_equal(p.ee_load, wrench)
    np.testing.assert_allclose(p.twin.measured_ee_wrench(p.data), wrench, atol=1e-3)
    bad = [b"{", b'{"ee_wrench": [1, 2, 3]}', b'{"ee_wrench": [NaN, 0, 0, 0, 0, 0]}',
           b'{"ee_wrench": [0, 0, 0, 0, 0, 0], "extra": 1}',
           b'{"ee_wrench": [true, 0, 0, 0, 0, 0]}']
    for k, payload in enumerate(bad, start=1):   # one at a time: a burst of express puts
        rig.load.put(payload)                    # can be dropped under congestion
        assert _wait(lambda k=k: p.counters.load_rejected == k), payload
    rig.hold(0.02)
    assert p.counters.load_updates == n + 1
    np.testing.assert_array_equal(p.ee_load, wrench)
    # The local setter goes through the same boundary rule.
    p.set_ee_load(np.zeros(6))
    p.step(1)
    np.testing.assert_allclose(p.twin.measured_ee_wrench(p.data), 0.0, atol=1e-3)
    with pytest.raises(ValueError):
        p.set_ee_load([0.0] * 5)


def test_real_time_watchdog_needs_both_clocks():
    """Real time: a command is lost only when 50 ms passed on the simulated clock and on the
    wall clock; lockstep: on the simulated clock alone."""
    from ctcs.twin.process import go2_command_lost

    lost = 25
    assert not go2_command_lost(24, lost, None, 0.05)
    assert go2_command_lost(25, lost, None, 0.05)          # lockstep: steps decide
    assert not go2_command_lost(24, lost, 0.5, 0.05)       # twin descheduled, physics not
    assert not go2_command_lost(60, lost, 0.03, 0.05)      # twin catching up faster than wall
    assert go2_command_lost(25, lost, 0.05, 0.05)          # both: the controller went silent


def test_lockstep_is_deterministic_and_real_time_is_paced(robot, scene, twin):
    finals = []
    for _ in range(2):
        r = Rig(robot, scene, twin)
        try:
            r.arm_hold(robot.nominal_stand[7:][robot.joint_order.arm_indices])
            r.hold(0.1)
            r.proc.run_lockstep(0.05)  # no commands: the watchdog trips midway
            finals.append(r.proc.data.qpos.copy())
        finally:
            r.close()
    np.testing.assert_array_equal(finals[0], finals[1])

    r = Rig(robot, scene, twin)
    try:
        stop = threading.Event()
        timer = threading.Timer(0.3, stop.set)
        timer.start()
        rep = r.proc.run(stop)
        timer.join()
        assert rep.wall_time_s > 0.29
        assert rep.steps == r.proc.counters.steps > 0
        # Paced: never ahead of the wall clock (by more than a step); behind only when the
        # machine stalls the loop (each stall beyond max_lag_s is a clock slip).
        assert rep.sim_time_s <= rep.wall_time_s + r.proc.dt_s
        assert rep.real_time_factor > 0.1, rep
        assert rep.late_steps <= rep.steps
    finally:
        r.close()


def test_command_pacing_commands_every_step_and_falls_back_on_silence(robot, scene, twin):
    """Command-paced real time: each step waits for a LowCmd_ received since the previous
    one. Commands 100 ms apart (50 steps of wall-paced physics, twice the firmware's 50 ms
    watchdog) then command every step: about one step per command, no watchdog trip. When
    they stop, one wait of command_wait_s ends in vain and the twin steps on the wall clock
    alone, where its firmware watchdog trips as on the robot."""
    wait_s, gap_s, n_cmd = 0.3, 0.1, 10
    r = Rig(robot, scene, twin, config=dict(command_paced=True, command_wait_s=wait_s,
                                           start_on_command=True))
    try:
        stop = threading.Event()
        out: list = []
        runner = threading.Thread(target=lambda: out.append(r.proc.run(stop)))
        runner.start()
        try:
            assert _wait(lambda: len(r.states) > 20)      # before any command: real time
            r.publish(r.stand_bytes)
            time.sleep(gap_s)
            s0 = len(r.states)
            for _ in range(n_cmd):
                r.publish(r.stand_bytes)
                time.sleep(gap_s)
            s1 = len(r.states)
            # one step per command (a state in flight may land on either side of s0 / s1)
            assert n_cmd - 2 <= s1 - s0 <= n_cmd + 2, (s0, s1)
            # silence: after wait_s the twin runs on the wall clock, ~500 steps per second
            assert _wait(lambda: len(r.states) > s1 + 100, wait_s + 2.0)
        finally:
            stop.set()
            runner.join(10.0)
        rep = out[0]
        c = rep.counters
        assert rep.command_paced and rep.paced
        assert c.command_waits >= n_cmd - 1 and c.command_wait_timeouts == 1, c
        assert rep.command_wait_s >= n_cmd * gap_s * 0.8 + wait_s * 0.9, rep
        assert c.watchdog_trips == 1, c                 # only once the commands stopped
        assert rep.sim_time_s <= rep.wall_time_s + r.proc.dt_s   # never ahead of real time
    finally:
        r.close()


def test_command_pacing_settings_are_checked():
    with pytest.raises(ValueError, match="command_wait_s"):
        TwinProcessConfig(command_paced=True, command_wait_s=0.0)
    with pytest.raises(ValueError, match="command_wait_s"):
        TwinProcessConfig(command_wait_s=math.nan)
    with pytest.raises(ValueError, match="command_paced"):
        TwinProcessConfig(command_paced=1)


def test_task_sets_friction_and_load(robot, scene, twin_kinetic):
    from ctcs.task import preset

    task = preset("paper/walking/4/30")  # +z, 30 N
    r = Rig(robot, scene, twin_kinetic, task=task)
    try:
        assert r.proc.twin.support_friction == "kinetic"
        np.testing.assert_array_equal(r.proc.ee_load, task.ee_wrench)
        r.proc.step(1)
        # No commands: the arm starts to fall under damping. The F/T reading is from the
        # step's acceleration stage, the site orientation one step later: |ω| dt |f| apart.
        np.testing.assert_allclose(r.proc.twin.measured_ee_wrench(r.proc.data), task.ee_wrench,
                                   atol=0.05)
    finally:
        r.close()
    with pytest.raises(ValueError, match="support friction"):
        TwinProcess(TwinProcessConfig(), robot=robot, scene=scene, twin=twin_kinetic)


def test_downward_loads_are_hung(robot, scene, twin):
    """ee_load "hung": the task's 20 N downward load becomes a 2.04 kg mass in both friction
    regimes' twins, and each load document re-hangs the mass of its downward part and applies
    the rest (w − m g), so at rest the end effector carries the document's wrench. The given
    twin is not changed (the process hangs the mass on its own copy)."""
    from ctcs.task import preset

    task = preset("paper/sticking/5/20")
    with pytest.raises(ValueError, match="ee_load"):
        TwinProcessConfig(ee_load="glued")
    with TwinProcess(TwinProcessConfig(), robot=robot, scene=scene, task=task, twin=twin) as p:
        assert twin.ee_payload_kg == 0.0 and p.twin.model is not twin.model
        assert all(t.ee_payload_kg == pytest.approx(20.0 / 9.81) for t in p._twins.values())
        ee = p.twin.ee_body_id
        np.testing.assert_allclose(p.data.xfrc_applied[ee], 0.0, atol=1e-12)  # all of it hung
        p.set_ee_load([4.0, 0.0, -10.0, 0.0, 0.3, 0.0])
        p.step(1)
        assert all(t.ee_payload_kg == pytest.approx(10.0 / 9.81) for t in p._twins.values())
        np.testing.assert_allclose(p.data.xfrc_applied[ee], [4.0, 0.0, 0.0, 0.0, 0.3, 0.0],
                                   atol=1e-12)
        p.set_ee_load([0.0, 0.0, 15.0, 0.0, 0.0, 0.0])   # upward: nothing to hang
        p.set_support_friction("kinetic")
        p.step(1)
        assert p.twin.support_friction == "kinetic"
        assert all(t.ee_payload_kg == 0.0 for t in p._twins.values())
        np.testing.assert_allclose(p.data.xfrc_applied[ee], [0.0, 0.0, 15.0, 0.0, 0.0, 0.0])
    assert twin.ee_payload_kg == 0.0
    with TwinProcess(TwinProcessConfig(ee_load="applied"), robot=robot, scene=scene,
                     task=task) as p:
        assert p.twin.ee_payload_kg == 0.0
        np.testing.assert_allclose(p.data.xfrc_applied[p.twin.ee_body_id], task.ee_wrench)


# ------------------------------------------------------------------------- command line
def _twin_cli(argv: list[str]) -> tuple[int, str]:
    from ctcs.cli.twin_cmd import add_parser

    parser = argparse.ArgumentParser(prog="ctcs")
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    out = io.StringIO()
    with redirect_stdout(out):
        code = args.func(args)
    return code, out.getvalue()


def test_cli_lockstep_json_summary(tmp_path):
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    channel = f"twin-cli-{uuid.uuid4().hex[:8]}"
    code, out = _twin_cli(["twin", "--zenoh-endpoint", endpoint, "--can-interface", "virtual",
                           "--can-channel", channel, "--preset", "paper/sticking/0/10",
                           "--q0", "nominal", "--duration", "0.2", "--lockstep", "--json"])
    assert code == 0
    doc = json.loads(out)
    assert doc["status"] == "ok" and doc["mode"] == "lockstep" and doc["stopped_by"] == "duration"
    assert doc["support_friction"] == "static" and doc["ee_load"] == [10.0, 0, 0, 0, 0, 0]
    assert doc["steps"] == 100 and doc["counters"]["steps"] == 100
    assert doc["counters"]["lowstate_published"] == 100 and doc["real_time_factor"] > 0
    assert doc["go2_lost_command_s"] == pytest.approx(0.05)
    code, out = _twin_cli(["twin", "--zenoh-endpoint", f"tcp/127.0.0.1:{_free_port()}",
                           "--can-interface", "virtual", "--can-channel", channel,
                           "--go2-lost-command-s", "0.4", "--duration", "0.01", "--lockstep",
                           "--json"])
    assert code == 0 and json.loads(out)["go2_lost_command_s"] == pytest.approx(0.4)
    bad_q0 = tmp_path / "q0.json"
    bad_q0.write_text("[1, 2, 3]")
    for argv, match in ((["--q0", "bogus"], "--q0"), (["--q0", str(bad_q0)], "--q0"),
                        (["--duration", "-1"], "--duration"),
                        (["--zenoh-endpoint", "nonsense"], "nonsense"),
                        (["--go2-lost-command-s", "0"], "lost-command"),
                        (["--go2-lost-command-s", "nan"], "lost-command"),
                        (["--preset", "paper/nope/0/1"], "preset")):
        with pytest.raises(ValueError, match=match):
            _twin_cli(["twin", "--can-interface", "virtual", "--lockstep", "--duration", "0.01",
                       *argv])


def test_arm_servo_holds_its_target_under_a_tool_load(rig_applied):
    """The NERO position loop has integral action: under a steady 20 N tool load the joints
    return to their targets (a PD alone deflects ~0.1 rad at J2/J4)."""
    rig = rig_applied
    p, robot = rig.proc, rig.robot
    q_arm = robot.nominal_stand[7:][robot.joint_order.arm_indices]
    rig.arm_hold(q_arm)
    rig.hold(0.1)
    p.set_ee_load([0.0, 15.0, -20.0, 0.0, 0.0, 0.0])
    rig.hold(0.05)
    peak = float(np.max(np.abs(p.data.qpos[p.nero.qpos_adr] - q_arm)))
    rig.hold(1.5)
    err = float(np.max(np.abs(p.data.qpos[p.nero.qpos_adr] - q_arm)))
    assert peak > 5 * err and err < 2e-3, (peak, err)
    cap = p.config.nero.integral_limit_fraction * p.nero.torque_limit_Nm
    assert np.all(np.abs(p.nero.integral_Nm) <= cap + 1e-12)


def test_arm_servo_integral_reaches_the_torque_limit(rig_applied):
    """The servo's integral term is bounded by the torque limit itself (anti-windup at the
    actuator's saturation), not below it. A 40 N upward tool load needs 60 % of J2's limit
    from the integral (its gravity feed-forward takes the arm's weight, which the load
    partly cancels: 34 % in all): it is held at the target. A cap at half the limit left the
    rest to the P term, a sag of (τ − cap)/kp (11 mm at the tool for sticking/8/50 on the
    onboard stack, docs/twin.md)."""
    import pinocchio as pin

    from ctcs.model.conventions import qpos_mj_to_pin

    rig = rig_applied
    p, robot = rig.proc, rig.robot
    q_arm = robot.nominal_stand[7:][robot.joint_order.arm_indices]
    rig.arm_hold(q_arm)
    rig.hold(0.1)
    load = np.array([0.0, 0.0, 40.0, 0.0, 0.0, 0.0])
    J = pin.computeFrameJacobian(robot.model, robot.model.createData(),
                                 qpos_mj_to_pin(p.data.qpos), robot.ee_frame_id,
                                 pin.LOCAL_WORLD_ALIGNED)
    share = np.abs((J.T @ load)[robot.arm_v_indices]) / p.nero.torque_limit_Nm
    k = int(np.argmax(share))
    assert share[k] > 0.55, share                         # beyond half the limit
    p.set_ee_load(load)
    rig.hold(2.0)
    assert p.data.qpos[2] > 0.2                           # still standing
    err = float(np.max(np.abs(p.data.qpos[p.nero.qpos_adr] - q_arm)))
    assert err < 2e-3, err
    assert abs(p.nero.integral_Nm[k]) > 0.5 * p.nero.torque_limit_Nm[k]


def test_arm_servo_settles_under_a_hung_load(rig):
    """The same 20 N down (and 15 N sideways) with its downward part hung as a 2.04 kg mass
    (the default): the servo, tuned without a payload, rings at ~3 Hz (±2–3 N at the wrist)
    and settles in ~3 s (docs/twin.md); the sensor then reads the load."""
    p, robot = rig.proc, rig.robot
    q_arm = robot.nominal_stand[7:][robot.joint_order.arm_indices]
    rig.arm_hold(q_arm)
    rig.hold(0.1)
    load = np.array([0.0, 15.0, -20.0, 0.0, 0.0, 0.0])
    p.set_ee_load(load)
    rig.hold(0.3)
    assert p.twin.ee_payload_kg == pytest.approx(20.0 / 9.81)
    ring = float(np.max(np.abs(p.twin.measured_ee_wrench(p.data)[:3] - load[:3])))
    rig.hold(3.7)
    err = float(np.max(np.abs(p.data.qpos[p.nero.qpos_adr] - q_arm)))
    settled = float(np.max(np.abs(p.twin.measured_ee_wrench(p.data)[:3] - load[:3])))
    assert err < 5e-3 and settled < 0.5 and ring > 2 * settled, (err, ring, settled)


def test_placement_under_a_load_holds_the_placed_arm(rig_applied):
    """A placement with a new 40 N tool load (load and place in the same step): the arm's
    integral term starts at the static torque −(J_eᵀ w)_arm, so the arm stays at the placed
    joints (the same load stepped onto a servo without it deflects the arm several times
    more in the first 50 ms, see the test above)."""
    rig = rig_applied
    import pinocchio as pin

    from ctcs.model.conventions import qpos_mj_to_pin

    p, robot = rig.proc, rig.robot
    q_arm = robot.nominal_stand[7:][robot.joint_order.arm_indices]
    rig.arm_hold(q_arm)
    rig.hold(0.1)
    q = robot.nominal_stand.copy()
    q[7:][robot.joint_order.arm_indices] += 0.1      # another arm posture
    load = np.array([0.0, 20.0, -35.0, 0.0, 0.0, 0.0])
    p.set_ee_load(load)
    p.place(q)
    p.step(1)
    J = pin.computeFrameJacobian(robot.model, robot.model.createData(),
                                 qpos_mj_to_pin(p.data.qpos), robot.ee_frame_id,
                                 pin.LOCAL_WORLD_ALIGNED)
    v_idx = [robot.v_index(f"nero_joint{i}") for i in range(1, 8)]
    cap = p.config.nero.integral_limit_fraction * p.nero.torque_limit_Nm
    np.testing.assert_allclose(p.nero.integral_Nm, np.clip(-(J.T @ load)[v_idx], -cap, cap),
                               atol=0.05)   # one servo step of ki·e·dt on top
    placed = p.data.qpos[p.nero.qpos_adr].copy()
    early = 0.0
    for _ in range(20):                               # the first 0.2 s, every 10 ms
        rig.hold(0.01)
        early = max(early, float(np.max(np.abs(p.data.qpos[p.nero.qpos_adr] - placed))))
    rig.hold(0.7)
    late = float(np.max(np.abs(p.data.qpos[p.nero.qpos_adr] - placed)))
    # measured: 14 mrad peak (the body settling on its legs), 8 mrad at 0.9 s; with the integral
    # restarted from zero instead the peak is 83 mrad at 0.1 s
    assert early < 0.03 and late < 0.015, (early, late)


def test_placement_backs_out_and_holds_and_truth_is_published(rig, scene):
    """A placement with the plate reaching 1 cm into the wall is moved out along the wall's
    normal, and the legs hold the placed joints (the command in force is re-targeted); the
    ground truth on ctcs/twin/truth reports the placed state and the plate's wall force."""
    from ctcs.twin.process import TRUTH_KEY

    p, robot = rig.proc, rig.robot
    truths: list[dict] = []
    sub = BytesSubscriber(rig.client, TRUTH_KEY, lambda b: truths.append(json.loads(b)))
    try:
        rig.arm_hold(robot.nominal_stand[7:][robot.joint_order.arm_indices])
        rig.hold(0.1)
        wall = scene.surface("wall")
        n = np.asarray(wall.normal, dtype=float)            # toward the robot
        q = robot.nominal_stand.copy()
        q[:2] = np.asarray(wall.stance_point_m)[:2]
        p.twin.set_pin_state(p.data, q)
        mujoco.mj_forward(p.model, p.data)
        gap = float(n @ (p.data.geom_xpos[p.twin.plate_contact_geom_id] - np.asarray(wall.point_m)))
        q[:3] -= (gap + 0.01) * n                           # plate centre 1 cm inside the wall
        jo = robot.joint_order
        legs = np.array(jo.leg_indices)
        q[7 + legs[[2, 5, 8, 11]]] -= 0.03                   # calves: other joints than the stand's
        p.place(q)
        p.step(1)
        pen, _ = p.twin.plate_penetration(p.data)
        assert pen < 1e-6, pen
        moved = np.asarray(p.data.qpos[:3]) - q[:3]
        assert np.linalg.norm(moved) > 0.005 and abs(float(n @ moved)) > 0.005  # along n
        cmd = p.go2_command
        np.testing.assert_allclose(cmd.q, jo.legs_tree_to_wire(q[7:][legs]), atol=1e-12)
        np.testing.assert_array_equal(cmd.dq, 0.0)
        period = p.config.truth_period_steps
        p.step(2 * period - p.counters.steps % period)   # end on a truth step
        # ctcs/twin/truth is best effort like rt/lowstate: when this truth step's document does
        # not come (zenoh drops a sample under congestion), the next truth step's is awaited
        for _ in range(4):
            if _wait(lambda: bool(truths) and abs(truths[-1]["t_s"] - p.time_s) < 1e-9,
                     timeout_s=1.0):
                break
            p.step(period)
        else:
            raise AssertionError("no ctcs/twin/truth of the last 4 truth steps arrived")
        d = truths[-1]
        assert d["schema"] == "ctcs.twin.truth/1"
        assert len(d["q"]) == robot.nq and len(d["v"]) == robot.nv
        np.testing.assert_allclose(d["q"][:3], p.pin_state()[0][:3], atol=1e-9)
        assert set(d["plate_normal_force_N"]) <= set(scene.names)
        c = p.counters
        assert (d["go2_watchdog_trips"], d["go2_damping_steps"]) == (c.watchdog_trips,
                                                                     c.damping_steps)
    finally:
        sub.close()
