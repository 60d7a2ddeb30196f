"""Contact-consistent gravity compensation and the twin's stand check.

Gravity compensation (quasi-static, Pinocchio). With g(q) (nv,) the generalized gravity,
S = [0 I] the actuation selector and J_i (3, nv) the world-aligned linear Jacobian of the
contact point of stance foot i (the bottom of the foot sphere, ``radius`` below the foot
frame), static balance reads

    g(q) = Sᵀ τ + Σ_i J_iᵀ f_i .

The 6 base rows involve no torque; they fix the foot forces f_i up to a null space. The
forces solve the QP

    min ½ Σ ‖f_i‖²   s.t.   Σ_i (J_iᵀ f_i)[0:6] = g(q)[0:6],
                            f_i,z ≥ f_min,  |f_i,x|, |f_i,y| ≤ μ f_i,z   (flat ground),

(proxsuite, 12 variables) and the feed-forward torque is τ = (g(q) − Σ J_iᵀ f_i)[6:].

Stand check. In the twin, from ``robot.nominal_stand``, every actuator applies
τ = τ_ff(q_meas) + kp (q_ref − q) − kd q̇ at every physics step (500 Hz), with the gains
of :class:`StandGains`; the report gives the base height drift, the maximum tilt, the foot
contact fraction and the speed.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass

import mujoco
import numpy as np
import pinocchio as pin
import proxsuite

from ctcs.model import RobotModel, load_robot
from ctcs.scene import Scene, load_scene
from ctcs.twin.model import TwinModel, build_twin_model

log = logging.getLogger(__name__)

_STATUS = {
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED: "optimal",
    proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: "infeasible",
    proxsuite.proxqp.QPSolverOutput.PROXQP_DUAL_INFEASIBLE: "unbounded",
    proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: "limit",
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: "infeasible",
}


@dataclass(frozen=True, eq=False)
class GravityCompensation:
    """Result of one contact-consistent gravity compensation.

    status: "optimal", "infeasible" (the stance cannot carry the robot's weight inside the
    friction cones), "unbounded" or "limit" (iteration limit); tau is only meaningful
    when optimal."""

    status: str
    tau_Nm: np.ndarray          #: (19,) feed-forward joint torques, tree order [N·m]
    foot_forces_N: np.ndarray   #: (4, 3) forces the ground applies to each foot, world axes [N]
    base_residual: np.ndarray   #: (6,) (g − Σ Jᵀ f)[0:6] [N, N·m]; ≈ 0 when optimal
    gravity: np.ndarray         #: (nv,) g(q) [N, N·m]

    @property
    def is_optimal(self) -> bool:
        return self.status == "optimal"


class ContactGravityCompensator:
    """Reusable contact-consistent gravity compensation for a given stance.

    robot: the composite robot (its own Pinocchio data is used; not thread safe);
    stance: which feet (FL, FR, RL, RR, the description's order) carry load;
    mu: ground friction coefficient of the cone (``scene.ground_mu``);
    f_min_N: minimum normal force per stance foot [N].
    """

    def __init__(self, robot: RobotModel, stance: tuple[bool, bool, bool, bool] = (True,) * 4,
                 *, mu: float, f_min_N: float = 0.0) -> None:
        if len(stance) != 4 or not any(stance):
            raise ValueError(f"stance must name 4 feet with at least one in contact, got {stance}")
        if not (mu > 0 and np.isfinite(mu)):
            raise ValueError(f"mu must be > 0, got {mu}")
        if not (f_min_N >= 0 and np.isfinite(f_min_N)):
            raise ValueError(f"f_min_N must be >= 0, got {f_min_N}")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.stance = tuple(bool(s) for s in stance)
        self._feet = [fid for fid, s in zip(robot.foot_frame_ids, self.stance) if s]
        self._offset = np.array([0.0, 0.0, -robot.description.foot_radius_m])
        k = len(self._feet)
        n = 3 * k
        self._n = n
        # Inequalities per foot: f_z ≥ f_min; ±f_x − μ f_z ≤ 0; ±f_y − μ f_z ≤ 0.
        C = np.zeros((5 * k, n))
        lo = np.full(5 * k, -1e20)
        hi = np.zeros(5 * k)
        for i in range(k):
            r, c = 5 * i, 3 * i
            C[r, c + 2] = 1.0
            lo[r], hi[r] = f_min_N, 1e20
            for s, axis in enumerate((0, 0, 1, 1)):
                C[r + 1 + s, c + axis] = 1.0 if s % 2 == 0 else -1.0
                C[r + 1 + s, c + 2] = -mu
        self._C, self._l, self._u = C, lo, hi
        self._H = np.eye(n)
        self._g = np.zeros(n)
        self._qp = proxsuite.proxqp.dense.QP(n, 6, 5 * k)
        self._qp.settings.eps_abs = 1e-9
        self._qp.settings.eps_rel = 0.0
        self._initialised = False
        self._J = np.zeros((n, robot.nv))

    def __call__(self, q: np.ndarray) -> GravityCompensation:
        """Gravity compensation at configuration q (nq,) (Pinocchio, measured state)."""
        m, d = self.model, self.data
        q = self.robot.check_q(q)
        g = pin.computeGeneralizedGravity(m, d, q).copy()
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        for i, fid in enumerate(self._feet):
            J6 = pin.getFrameJacobian(m, d, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            # Contact point c = p_foot + offset: v_c = v_p + ω × offset.
            self._J[3 * i:3 * i + 3] = J6[:3] - pin.skew(self._offset) @ J6[3:]
        A = self._J[:, :6].T  # (6, n): base rows of Σ Jᵀ f
        b = g[:6]
        if not self._initialised:
            self._qp.init(self._H, self._g, A, b, self._C, self._l, self._u)
            self._initialised = True
        else:
            self._qp.update(A=A, b=b)
        self._qp.solve()
        status = _STATUS.get(self._qp.results.info.status, "limit")
        f = np.asarray(self._qp.results.x, dtype=float).copy()
        gen = self._J.T @ f
        forces = np.zeros((4, 3))
        forces[np.array(self.stance)] = f.reshape(-1, 3)
        return GravityCompensation(status=status, tau_Nm=(g - gen)[6:], foot_forces_N=forces,
                                   base_residual=(g - gen)[:6], gravity=g)


def contact_gravity_compensation(robot: RobotModel, q: np.ndarray,
                                 stance: tuple[bool, bool, bool, bool] = (True,) * 4, *,
                                 mu: float, f_min_N: float = 0.0) -> GravityCompensation:
    """One-shot :class:`ContactGravityCompensator` (allocates; use the class in loops).

    q: Pinocchio configuration (nq,); mu: ground friction (``scene.ground_mu``)."""
    return ContactGravityCompensator(robot, stance, mu=mu, f_min_N=f_min_N)(q)


@dataclass(frozen=True)
class StandGains:
    """Joint PD gains of the stand check (the defaults live here).

    Legs: kp 60 N·m/rad, kd 2 N·m·s/rad (stiffer than Unitree's 20/0.5 stand example, as
    the feed-forward already carries the weight and the PD only rejects drift). Arm: kp 40,
    kd 1 on J1–J4 (24/18 N·m drives), kp 10, kd 0.3 on the 8 N·m wrist J5–J7. With the
    0.01 kg·m² armature, kd·dt/I stays ≤ 0.4 < 2, so the explicit PD is stable at 2 ms."""

    leg_kp: float = 60.0
    leg_kd: float = 2.0
    arm_kp: tuple[float, ...] = (40.0, 40.0, 40.0, 40.0, 10.0, 10.0, 10.0)
    arm_kd: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 0.3, 0.3, 0.3)

    def arrays(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        """(kp (19,), kd (19,)) in tree order."""
        kp, kd = np.zeros(19), np.zeros(19)
        jo = robot.joint_order
        kp[jo.leg_indices], kd[jo.leg_indices] = self.leg_kp, self.leg_kd
        kp[jo.arm_indices], kd[jo.arm_indices] = self.arm_kp, self.arm_kd
        return kp, kd


@dataclass(frozen=True)
class StandReport:
    """Outcome of :func:`run_stand_check`.

    status: "ok" (height drift < 2 cm, no fall, feet in contact throughout after
    settling), else "fell", "drift" or "lost_contact"."""

    status: str
    duration_s: float             #: simulated time [s]
    base_height_drift_m: float    #: max |z_base(t) − z_base(0)| [m]
    final_height_drift_m: float   #: z_base(T) − z_base(0) [m]
    max_tilt_rad: float           #: max angle between the base z axis and world z [rad]
    feet_contact_fraction: float  #: share of (step, foot) pairs with touch > 1 N
    min_foot_touch_N: float       #: smallest foot touch reading after the first 0.1 s [N]
    max_abs_torque_Nm: float      #: largest |τ| commanded [N·m]
    qp_failures: int              #: ticks whose gravity-compensation QP was not optimal
    wall_time_s: float            #: wall-clock time of the simulation loop [s]
    real_time_factor: float       #: simulated / wall-clock time

    def as_dict(self) -> dict[str, float | str | int]:
        return asdict(self)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


#: Pass thresholds of the stand check.
MAX_HEIGHT_DRIFT_M = 0.02
MAX_TILT_RAD = 0.2
CONTACT_THRESHOLD_N = 1.0
SETTLE_S = 0.1


class StandController:
    """Joint PD around a reference plus contact-consistent gravity compensation, evaluated
    from the measured twin state at every call (one physics step = one call).

    twin: the compiled twin; robot: the same composite robot; q_ref: Pinocchio reference
    configuration (nq,) (only its joints are tracked); mu: ground friction for the
    compensation's cone."""

    def __init__(self, robot: RobotModel, twin: TwinModel, q_ref: np.ndarray, *, mu: float,
                 gains: StandGains | None = None) -> None:
        self.robot, self.twin = robot, twin
        self.q_ref = robot.check_q(q_ref).copy()
        self.kp, self.kd = (gains if gains is not None else StandGains()).arrays(robot)
        self.compensator = ContactGravityCompensator(robot, mu=mu)
        self.last: GravityCompensation | None = None

    def __call__(self, data: mujoco.MjData) -> np.ndarray:
        """Joint torques (19,) [N·m], tree order, clipped to the limits; also writes them
        into ``data.ctrl``."""
        tm = self.twin
        q, _ = tm.pin_state(data)
        self.last = self.compensator(q)
        tau = (self.last.tau_Nm + self.kp * (self.q_ref[7:] - data.qpos[tm.joint_qpos_adr])
               - self.kd * data.qvel[tm.joint_dof_adr])
        tau = np.clip(tau, -tm.torque_limit_Nm, tm.torque_limit_Nm)
        data.ctrl[tm.actuator_ids] = tau
        return tau


def run_stand_check(duration_s: float = 5.0, *, robot: RobotModel | None = None,
                    scene: Scene | None = None, twin: TwinModel | None = None,
                    gains: StandGains | None = None) -> StandReport:
    """Stand in the twin from ``robot.nominal_stand`` for duration_s [s] with joint PD plus
    contact-consistent gravity compensation computed from the measured state
    (:class:`StandController`)."""
    if not (duration_s > 0 and np.isfinite(duration_s)):
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    robot = robot if robot is not None else load_robot()
    scene = scene if scene is not None else load_scene()
    tm = twin if twin is not None else build_twin_model(robot, scene, support_friction="static")
    m = tm.model
    d = tm.make_data()
    q_ref = robot.nominal_stand.copy()
    tm.set_pin_state(d, q_ref)
    mujoco.mj_forward(m, d)
    ctrl = StandController(robot, tm, q_ref, mu=scene.ground_mu, gains=gains)
    z0 = float(d.qpos[tm.base_qpos_adr + 2])
    n = int(round(duration_s / m.opt.timestep))
    settle = int(round(SETTLE_S / m.opt.timestep))
    drift = tilt = tau_max = 0.0
    contacts = 0
    min_touch = np.inf
    qp_fail = 0
    fell = False
    steps = 0
    t0 = time.perf_counter()
    for k in range(n):
        tau = ctrl(d)
        if ctrl.last is not None and not ctrl.last.is_optimal:
            qp_fail += 1
        tau_max = max(tau_max, float(np.abs(tau).max()))
        mujoco.mj_step(m, d)
        steps = k + 1
        z = float(d.qpos[tm.base_qpos_adr + 2])
        drift = max(drift, abs(z - z0))
        R = d.xmat[tm.base_body_id].reshape(3, 3)
        tilt = max(tilt, float(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))
        touch = tm.foot_touch_N(d)
        contacts += int(np.count_nonzero(touch > CONTACT_THRESHOLD_N))
        if k >= settle:
            min_touch = min(min_touch, float(touch.min()))
        if tilt > 1.0 or z < 0.5 * z0 or not np.all(np.isfinite(d.qpos)):
            fell = True
            break
    wall = time.perf_counter() - t0
    sim_t = steps * m.opt.timestep
    if fell or tilt > MAX_TILT_RAD:
        status = "fell"
    elif drift >= MAX_HEIGHT_DRIFT_M:
        status = "drift"
    elif min_touch <= CONTACT_THRESHOLD_N:
        status = "lost_contact"
    else:
        status = "ok"
    rep = StandReport(
        status=status, duration_s=sim_t, base_height_drift_m=drift,
        final_height_drift_m=float(d.qpos[tm.base_qpos_adr + 2]) - z0, max_tilt_rad=tilt,
        feet_contact_fraction=contacts / (4.0 * steps), min_foot_touch_N=float(min_touch),
        max_abs_torque_Nm=tau_max, qp_failures=qp_fail, wall_time_s=wall,
        real_time_factor=sim_t / wall if wall > 0 else float("inf"),
    )
    log.info("stand check: %s, drift %.2e m, tilt %.2e rad, contact %.3f, RTF %.1f",
             rep.status, rep.base_height_drift_m, rep.max_tilt_rad, rep.feet_contact_fraction,
             rep.real_time_factor)
    return rep
