"""The twin's firmware: what the Go2 motor drivers and the NERO arm controller do with the
commands they receive, applied to the MuJoCo state (SPEC §8; docs/twin.md "Twin process").

Go2 (``LowCmd_`` / ``LowState_``). Each of the 12 leg motors applies, at every physics
step, the low-level law of the Unitree motor driver with the latest command in force::

    τ = kp (q_des − q) + kd (dq_des − dq) + τ_ff,   clipped to ±torque_limit   (mode 0x01)
    τ = 0                                                                     (any other mode)

q, dq are the measured joint position and velocity (joint side, after the gearbox); the
torque limits are the URDF efforts (hip/thigh 23.7, calf 45.43 N·m). The command is held
between messages (zero-order hold), as the motor drivers do. When no valid command is in
force (none yet, or the last is ``lost_command_s`` = 50 ms old) every motor damps:
kp = 0, kd = ``damping_kd_Nms_per_rad``, τ_ff = 0 (:meth:`Go2MotorCommand.damping`).

``LowState_`` is built from the MuJoCo state: motor q, dq and tau_est (the torque the
motor applied) in wire order, the IMU (quaternion w, x, y, z — Unitree's order, which is
also MuJoCo's ``framequat`` order, so no conversion — gyroscope and accelerometer in the
IMU frame, roll-pitch-yaw with R = Rz(yaw) Ry(pitch) Rx(roll)), ``foot_force`` = each
foot's touch sensor [N] rounded to int16 (the real sensor's raw unit is uncalibrated;
the twin's unit is the newton), and ``tick`` = simulated time [ms].

NERO (CAN, through :class:`firmware_bridge.nero_emulator.NeroEmulator`). While the
emulator has targets (every joint enabled, no e-stop), the 7 joints run the firmware's
position-speed mode as modelled here: a reference ``q_ref`` slews toward the target at
``speed % × v_max`` (v_max: the URDF velocity limit, 3 rad/s, estimated; 0 % counts as
1 %), and each joint applies ::

    τ = g_arm(q) + kp e + ki ∫e dt + kd (dq_ref − dq),   e = q_ref − q,   clipped to ±torque_limit

with g_arm the arm rows of Pinocchio's generalized gravity at the measured configuration
(base attitude included). The integral term is the servo's integral action (a position
loop holds its target under a steady load: a 20 N end-effector load otherwise deflects a
PD arm by ~0.1 rad, 3 cm at the tool); it is clamped to ±``integral_limit_fraction`` of the
torque limit (anti-windup; 1 by default: at the actuator's saturation) and reset whenever the joints leave the position loop. Without targets (a disabled joint, or e-stop) the joints are
only damped: τ = −kd_damp dq. The emulator is fed the measured q, dq and the motor
current τ / K_t (K_t: ``torque_constant_Nm_per_A``, ESTIMATED).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from ctcs.model import GO2_WIRE_ORDER, RobotModel
from ctcs.model.conventions import qpos_mj_to_pin
from ctcs.model.joint_order import NERO_JOINTS
from ctcs.model.rotations import rpy_from_matrix
from ctcs.twin.model import TwinModel
from firmware_bridge.codecs.unitree_go import (
    MOTOR_MODE_SERVO,
    IMUState_,
    LowCmdMotors,
    LowState_,
    encode_lowstate_fields,
    make_lowstate,
)
from firmware_bridge.nero_emulator import JointMeasurement, NeroEmulator, NeroEmulatorConfig

__all__ = [
    "GO2_NUM_MOTORS",
    "Go2Firmware",
    "Go2FirmwareParams",
    "Go2MotorCommand",
    "NeroFirmware",
    "NeroServoParams",
    "go2_motor_law",
    "rpy_from_matrix",
]

#: Leg motors of the Go2 (wire slots 0..11; slots 12..19 of the messages are unused).
GO2_NUM_MOTORS = 12
_INT16_MAX = 32767
_UINT32 = 2**32


def _positive(owner: str, name: str, values: tuple[float, ...], n: int,
              allow_zero: bool = False) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    ok = len(out) == n and all(math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
                               for v in out)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{owner}.{name}: expected {n} finite values {bound}, got {values!r}")
    return out


@dataclass(frozen=True)
class Go2FirmwareParams:
    """The Go2 firmware's own behaviour (defaults live here).

    lost_command_s: a command older than this [s] is no longer applied (SPEC §8: 50 ms);
    damping_kd_Nms_per_rad: velocity gain of the motors' damping mode [N·m·s/rad] when no
    command is in force (kp = 0, τ_ff = 0). 3.0: small next to a stand's PD, the order of
    Unitree's damping gains (the value the controller-side Go2Link also sends). Measured
    in the twin from the nominal stand: the robot settles onto its belly in ≈ 0.8 s, peak
    sink speed 0.7 m/s (1.0 would let it drop in 0.5 s at 1.2 m/s).
    """

    lost_command_s: float = 0.050
    damping_kd_Nms_per_rad: float = 3.0

    def __post_init__(self) -> None:
        _positive("Go2FirmwareParams", "lost_command_s", (self.lost_command_s,), 1)
        _positive("Go2FirmwareParams", "damping_kd_Nms_per_rad", (self.damping_kd_Nms_per_rad,), 1)


@dataclass(frozen=True)
class NeroServoParams:
    """The NERO firmware's joint loop as the twin models it (defaults live here), J1..J7.

    kp_Nm_per_rad, kd_Nms_per_rad: position-speed mode PD around the slewed reference
    (stiff like a position-controlled arm; with the twin's 0.01 kg·m² armature,
    kd·dt/I ≤ 0.8 < 2 and ω·dt ≤ 0.2 at the 2 ms step, so the explicit PD is stable);
    ki_Nm_per_rad_s: integral gain of the position loop [N·m/(rad·s)]: kp / 0.2 s, an
    integral time well above the PD's 1/ω (≤ 0.02 s), so the loop stays a damped PD with a
    slow integral. ESTIMATED: the firmware's loop gains are not public;
    integral_limit_fraction: |ki ∫e| ≤ this × the joint's torque limit (anti-windup; 1: the
    integral may take all the drive can give, so a load within the limits is held without
    sag; 0.5 left 11 mm at the tool under sticking/8/50's 50 N);
    damping_kd_Nms_per_rad: damping without targets (e-stop, disabled): from the nominal
    posture J2 gives way under gravity at ≈ 1.2 rad/s (measured) instead of dropping;
    torque_constant_Nm_per_A: joint torque per motor current [N·m/A] for the 0x251-0x257
    current field. ESTIMATED: no public NERO figure; confirm on hardware.
    """

    kp_Nm_per_rad: tuple[float, ...] = (100.0, 100.0, 80.0, 80.0, 30.0, 30.0, 30.0)
    kd_Nms_per_rad: tuple[float, ...] = (4.0, 4.0, 3.0, 3.0, 0.8, 0.8, 0.8)
    ki_Nm_per_rad_s: tuple[float, ...] = (500.0, 500.0, 400.0, 400.0, 150.0, 150.0, 150.0)
    integral_limit_fraction: float = 1.0
    damping_kd_Nms_per_rad: tuple[float, ...] = (5.0, 5.0, 5.0, 5.0, 1.0, 1.0, 1.0)
    torque_constant_Nm_per_A: tuple[float, ...] = (1.0,) * 7

    def __post_init__(self) -> None:
        if not (math.isfinite(self.integral_limit_fraction)
                and 0.0 <= self.integral_limit_fraction <= 1.0):
            raise ValueError(f"NeroServoParams.integral_limit_fraction: expected a number in "
                             f"[0, 1], got {self.integral_limit_fraction!r}")
        for name in ("kp_Nm_per_rad", "kd_Nms_per_rad", "ki_Nm_per_rad_s",
                     "damping_kd_Nms_per_rad", "torque_constant_Nm_per_A"):
            zero_ok = name != "torque_constant_Nm_per_A"  # it divides the torque
            object.__setattr__(self, name, _positive("NeroServoParams", name,
                                                     getattr(self, name), 7, zero_ok))


_FLOAT_MEMBERS = ("q", "dq", "tau", "kp", "kd")


@dataclass(frozen=True, eq=False)
class Go2MotorCommand:
    """The 12 leg-motor commands in force, Go2 wire order (FR, FL, RR, RL × hip, thigh,
    calf). Arrays (12,): mode (int), q [rad], dq [rad/s], tau [N·m], kp [N·m/rad],
    kd [N·m·s/rad]."""

    mode: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    kp: np.ndarray
    kd: np.ndarray

    def __post_init__(self) -> None:
        # One (5, 12) array for the float members, checked at once (a LowCmd_ arrives at
        # 500 Hz: six separate conversions and finiteness tests cost ~150 µs); the members
        # are its read-only rows. The per-member loop runs only to name what is wrong.
        mode = np.array(self.mode, dtype=int)
        try:
            F = np.array([getattr(self, k) for k in _FLOAT_MEMBERS], dtype=float)
        except (TypeError, ValueError):
            F = None
        if (mode.shape != (GO2_NUM_MOTORS,) or F is None
                or F.shape != (len(_FLOAT_MEMBERS), GO2_NUM_MOTORS) or not np.isfinite(F).all()):
            for name in ("mode",) + _FLOAT_MEMBERS:
                a = np.array(getattr(self, name), dtype=int if name == "mode" else float)
                if a.shape != (GO2_NUM_MOTORS,):
                    raise ValueError(f"Go2MotorCommand.{name}: expected shape (12,), got {a.shape}")
                if name != "mode" and not np.isfinite(a).all():
                    raise ValueError(f"Go2MotorCommand.{name}: non-finite value")
            raise ValueError("Go2MotorCommand: the float members do not form a (5, 12) array")
        mode.setflags(write=False)
        F.setflags(write=False)
        object.__setattr__(self, "mode", mode)
        for i, name in enumerate(_FLOAT_MEMBERS):
            object.__setattr__(self, name, F[i])

    @classmethod
    def from_lowcmd_motors(cls, m: LowCmdMotors) -> Go2MotorCommand:
        """Slots 0..11 of a decoded ``LowCmd_`` (``decode_lowcmd_motors``: the codec has
        checked CRC and finiteness)."""
        n = GO2_NUM_MOTORS
        return cls(mode=m.mode[:n], q=m.q[:n], dq=m.dq[:n], tau=m.tau[:n], kp=m.kp[:n],
                   kd=m.kd[:n])

    def holding(self, q_rad: np.ndarray) -> Go2MotorCommand:
        """This command with its position targets moved to q_rad (12,) [rad] and zero target
        speeds (modes, gains and τ_ff kept): what the twin's placement does to the command in
        force, so that the motors hold the placed joints until the next ``LowCmd_``."""
        return Go2MotorCommand(mode=self.mode, q=np.asarray(q_rad, dtype=float).copy(),
                               dq=np.zeros(GO2_NUM_MOTORS), tau=self.tau, kp=self.kp, kd=self.kd)

    @classmethod
    def damping(cls, kd_Nms_per_rad: float) -> Go2MotorCommand:
        """Every motor in servo mode with kp = 0, kd = kd_Nms_per_rad, no targets, τ_ff = 0."""
        z = np.zeros(GO2_NUM_MOTORS)
        return cls(mode=np.full(GO2_NUM_MOTORS, MOTOR_MODE_SERVO), q=z, dq=z, tau=z, kp=z,
                   kd=np.full(GO2_NUM_MOTORS, kd_Nms_per_rad))


def go2_motor_law(cmd: Go2MotorCommand, q: np.ndarray, dq: np.ndarray,
                  torque_limit_Nm: np.ndarray) -> np.ndarray:
    """Motor torques (12,) [N·m]: kp (q_des − q) + kd (dq_des − dq) + τ_ff clipped to
    ±torque_limit_Nm for mode 0x01, 0 otherwise. q, dq, torque_limit_Nm: (12,), wire order."""
    tau = cmd.kp * (cmd.q - q) + cmd.kd * (cmd.dq - dq) + cmd.tau
    tau = np.clip(tau, -torque_limit_Nm, torque_limit_Nm)
    return np.where(cmd.mode == MOTOR_MODE_SERVO, tau, 0.0)


class Go2Firmware:
    """The Go2 motor law and the ``LowState_`` builder on a twin's ``mjData``.

    robot, twin: the composite robot and its twin; all index maps to wire order come from
    ``robot.joint_order`` (:class:`ctcs.model.JointOrder`) once, here.
    """

    def __init__(self, robot: RobotModel, twin: TwinModel,
                 params: Go2FirmwareParams | None = None) -> None:
        self.params = params if params is not None else Go2FirmwareParams()
        self.twin = twin
        jo = robot.joint_order
        #: (12,) actuated-joint index (tree order, 0..18) of each wire slot
        self.actuated_index = jo.legs_tree_to_wire(jo.leg_indices)
        self.qpos_adr = twin.joint_qpos_adr[self.actuated_index]
        self.dof_adr = twin.joint_dof_adr[self.actuated_index]
        self.actuator_ids = twin.actuator_ids[self.actuated_index]
        self.torque_limit_Nm = twin.torque_limit_Nm[self.actuated_index]
        legs = [GO2_WIRE_ORDER[3 * i].split("_", 1)[0] for i in range(4)]  # FR, FL, RR, RL
        self._touch = [twin.sensor_slices[f"{leg}_foot_touch"].start for leg in legs]
        s = twin.sensor_slices
        self._quat, self._gyro, self._acc = s["imu_quat"], s["imu_gyro"], s["imu_acc"]
        self.damping = Go2MotorCommand.damping(self.params.damping_kd_Nms_per_rad)
        self.tau_Nm = np.zeros(GO2_NUM_MOTORS)  #: last applied torques (12,), wire order

    def joint_state(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(q (12,) [rad], dq (12,) [rad/s]) of the leg motors, wire order."""
        return data.qpos[self.qpos_adr], data.qvel[self.dof_adr]

    def apply(self, cmd: Go2MotorCommand | None, data: mujoco.MjData) -> np.ndarray:
        """Evaluate the motor law for ``cmd`` (None: damping) on the state of ``data``,
        write the torques into ``data.ctrl`` and return them (12,) [N·m], wire order."""
        q, dq = self.joint_state(data)
        tau = go2_motor_law(cmd if cmd is not None else self.damping, q, dq, self.torque_limit_Nm)
        data.ctrl[self.actuator_ids] = tau
        self.tau_Nm = tau
        return tau

    def _lowstate_fields(self, data: mujoco.MjData, tick_ms: int) -> dict[str, Any]:
        q, dq = self.joint_state(data)
        sd = data.sensordata
        R = data.site_xmat[self.twin.imu_site_id].reshape(3, 3)
        feet = tuple(int(min(_INT16_MAX, max(0.0, round(float(sd[i]))))) for i in self._touch)
        return {"q": q.tolist(), "dq": dq.tolist(), "tau_est": self.tau_Nm.tolist(),
                "quaternion": tuple(sd[self._quat].tolist()),
                "gyroscope": tuple(sd[self._gyro].tolist()),
                "accelerometer": tuple(sd[self._acc].tolist()),
                "rpy": tuple(rpy_from_matrix(R).tolist()),
                "foot_force": feet, "foot_force_est": feet, "tick": int(tick_ms) % _UINT32}

    def lowstate(self, data: mujoco.MjData, tick_ms: int) -> LowState_:
        """``LowState_`` of the current state (``data`` after mj_step1: positions and
        velocities current, accelerometer and touch from the last acceleration stage),
        tau_est = the last applied torques, tick = tick_ms (mod 2³²)."""
        f = self._lowstate_fields(data, tick_ms)
        imu = IMUState_(**{k: f.pop(k) for k in ("quaternion", "gyroscope", "accelerometer", "rpy")})
        return make_lowstate(f.pop("q"), f.pop("dq"), f.pop("tau_est"), imu_state=imu, **f)

    def lowstate_bytes(self, data: mujoco.MjData, tick_ms: int) -> bytes:
        """``encode_lowstate(self.lowstate(data, tick_ms))`` without the message objects (the
        twin's 500 Hz path; the same bytes)."""
        return encode_lowstate_fields(**self._lowstate_fields(data, tick_ms))


class NeroFirmware:
    """The NERO firmware: the CAN state machine (:class:`NeroEmulator`, owned here) plus
    the joint loop of the module docstring on a twin's ``mjData``.

    robot, twin: the composite robot and its twin; params: servo gains and torque
    constant; emulator_config: rates and tolerance (joint limits default to the URDF's).
    Call :meth:`bind` with the ``mjData`` before feeding frames (enable and resume read the
    measured position).
    """

    def __init__(self, robot: RobotModel, twin: TwinModel, params: NeroServoParams | None = None,
                 emulator_config: NeroEmulatorConfig | None = None) -> None:
        self.params = params if params is not None else NeroServoParams()
        self.robot, self.twin = robot, twin
        idx = robot.joint_order.arm_indices
        if [robot.joint_order.actuated[i] for i in idx] != list(NERO_JOINTS):
            raise ValueError("arm joints out of J1..J7 order")
        self.qpos_adr = twin.joint_qpos_adr[idx]
        self.dof_adr = twin.joint_dof_adr[idx]
        self.actuator_ids = twin.actuator_ids[idx]
        self.torque_limit_Nm = twin.torque_limit_Nm[idx]
        self._v_idx = robot.arm_v_indices
        self._q_idx = robot.arm_q_indices
        self.v_max_rad_s = robot.model.velocityLimit[self._v_idx].copy()
        p = self.params
        self._kp, self._kd = np.array(p.kp_Nm_per_rad), np.array(p.kd_Nms_per_rad)
        self._ki = np.array(p.ki_Nm_per_rad_s)
        self._integral_cap_Nm = p.integral_limit_fraction * self.torque_limit_Nm
        self._kd_damp = np.array(p.damping_kd_Nms_per_rad)
        self._kt = np.array(p.torque_constant_Nm_per_A)
        self._pin_data = robot.model.createData()
        if emulator_config is None:
            lo = robot.model.lowerPositionLimit[self._q_idx]
            hi = robot.model.upperPositionLimit[self._q_idx]
            emulator_config = NeroEmulatorConfig(
                joint_limits_rad=tuple((float(a), float(b)) for a, b in zip(lo, hi)))
        self.emulator = NeroEmulator(emulator_config, measure=self._measure)
        self._data: mujoco.MjData | None = None
        self.q_ref: np.ndarray | None = None   #: slewed reference (7,) [rad], None: damping
        self.integral_Nm = np.zeros(7)          #: integral term ki ∫e dt (7,) [N·m]
        self.tau_Nm = np.zeros(7)               #: last applied torques (7,) [N·m], J1..J7
        self.gravity_Nm = np.zeros(7)           #: last gravity feed-forward (7,) [N·m]

    def bind(self, data: mujoco.MjData) -> None:
        """The ``mjData`` whose joints this firmware measures and drives."""
        self._data = data

    def hold_placed(self, data: mujoco.MjData, ee_wrench_world: np.ndarray) -> None:
        """After the twin moved the arm outside the firmware's control (a placement): the
        slewed reference restarts at the measured joints, and the integral term takes the
        static torque that holds them under the end-effector load ee_wrench_world (6,)
        [N, N·m, world axes, applied TO the end effector]: −(J_eᵀ w)_arm, clipped to the
        anti-windup cap — as if the servo had been holding this posture with the load, which
        is what the placement stands in for. Without it the integral restarts from zero and
        a 50 N load first sags the arm by ~0.1 rad. The CAN targets are the emulator's
        (:meth:`NeroEmulator.hold_position`)."""
        q = qpos_mj_to_pin(data.qpos)
        m, d = self.robot.model, self._pin_data
        J = pin.computeFrameJacobian(m, d, q, self.robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
        tau_load = J.T @ np.asarray(ee_wrench_world, dtype=float)
        cap = self._integral_cap_Nm
        self.integral_Nm = np.clip(-tau_load[self._v_idx], -cap, cap)
        self.q_ref = data.qpos[self.qpos_adr].copy()

    def _measure(self) -> JointMeasurement:
        if self._data is None:
            raise RuntimeError("NeroFirmware: bind(data) before use")
        d = self._data
        return JointMeasurement(tuple(d.qpos[self.qpos_adr].tolist()),
                                tuple(d.qvel[self.dof_adr].tolist()),
                                tuple((self.tau_Nm / self._kt).tolist()))

    def apply(self, data: mujoco.MjData, dt_s: float) -> np.ndarray:
        """One joint-loop evaluation on the state of ``data`` (time step dt_s [s]): write
        the torques into ``data.ctrl`` and return them (7,) [N·m], J1..J7."""
        q, dq = data.qpos[self.qpos_adr], data.qvel[self.dof_adr]
        targets = self.emulator.targets()
        if targets is None:
            self.q_ref = None
            self.gravity_Nm = np.zeros(7)
            tau = -self._kd_damp * dq
        else:
            if self.q_ref is None:  # (re)entering the position loop: start where the arm is
                self.q_ref = q.copy()
                self.integral_Nm = np.zeros(7)
            speed = max(1, self.emulator.state.speed_percent) / 100.0
            step = speed * self.v_max_rad_s * dt_s
            delta = np.clip(np.asarray(targets) - self.q_ref, -step, step)
            self.q_ref = self.q_ref + delta
            dq_ref = delta / dt_s
            g = pin.computeGeneralizedGravity(self.robot.model, self._pin_data,
                                              qpos_mj_to_pin(data.qpos))
            self.gravity_Nm = g[self._v_idx].copy()
            e = self.q_ref - q
            cap = self._integral_cap_Nm
            self.integral_Nm = np.clip(self.integral_Nm + self._ki * e * dt_s, -cap, cap)
            tau = self.gravity_Nm + self._kp * e + self.integral_Nm + self._kd * (dq_ref - dq)
        tau = np.clip(tau, -self.torque_limit_Nm, self.torque_limit_Nm)
        data.ctrl[self.actuator_ids] = tau
        self.tau_Nm = tau
        return tau
