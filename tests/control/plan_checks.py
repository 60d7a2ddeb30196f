"""Independent checks of MPC plans: every constraint recomputed with Pinocchio in Python."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

GRAVITY = np.array([0.0, 0.0, -9.81])
FEET = ("FL_foot", "FR_foot", "RL_foot", "RR_foot")
#: A wall on the robot's left touching the plate face (normal toward the robot).
WALL = dict(support_frame="plate_face", support_normal=[0.0, -1.0, 0.0], mu_static=0.9, mu_kinetic=0.5)


def _lwa_jacobian(robot, q, frame):
    m, d = robot.model, robot.data
    return pin.computeFrameJacobian(m, d, q, m.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)


def plan_residuals(robot, plan, ref, settings) -> dict[str, float]:
    """Residuals of every constraint of the plan, recomputed from its arrays with Pinocchio in
    Python (nothing taken from the solver but q, v, forces, torques):

    * integration: (q_k ⊖ q_{k+1})/dt − v_{k+1};
    * centroidal balance: (h_{k+1} − h_k)/dt − (Σ forces + m g; Σ (p − c) × f + m_e) [N, N·m];
    * torque mapping: u_k − (g(q_k) − Σ Jᵀ f − J_eᵀ w)_joints [N·m] and (|u| − u_max)⁺;
    * foot friction pyramid μ/√2, normal bounds, zero force in swing; stance feet fixed;
    * support: static pyramid μ_s/√2 (sticking) or λ ∥ (n − μ_k t̂) (sliding); contact point still
      (sticking) or on its plane (sliding)."""
    m, d = robot.model, robot.data
    mass = robot.total_mass_kg
    dt = plan.dt_s
    N = plan.knots - 1
    mu = settings.mu_ground / math.sqrt(2.0)
    umax = m.upperEffortLimit[6:] * settings.torque_limit_fraction
    sup = ref.support
    mode = sup.mode.name
    n = np.asarray(sup.normal)
    out = dict(integration=0.0, centroidal=0.0, torque_map=0.0, torque_limit=0.0, friction=0.0,
               normal_bounds=0.0, swing_force=0.0, stance_slip=0.0, support_cone=0.0,
               support_slip=0.0, joint_limits=0.0)
    lo, hi = m.lowerPositionLimit[7:], m.upperPositionLimit[7:]
    for k in range(N + 1):
        qk = plan.q[k]
        out["joint_limits"] = max(out["joint_limits"], float(np.max(np.maximum(lo - qk[7:], qk[7:] - hi))))
    for k in range(N):
        qa, qb, va, vb = plan.q[k], plan.q[k + 1], plan.v[k], plan.v[k + 1]
        out["integration"] = max(out["integration"], float(np.abs(pin.difference(m, qa, qb) / dt - vb).max()))
        ha = pin.computeCentroidalMomentum(m, d, qa, va).vector.copy()
        com = d.com[0].copy()
        hb = pin.computeCentroidalMomentum(m, d, qb, vb).vector.copy()
        pin.forwardKinematics(m, d, qa)
        pin.updateFramePlacements(m, d)
        pos = {f: d.oMf[m.getFrameId(f)].translation.copy() for f in (*FEET, "ee", sup.frame)}
        F = plan.foot_forces[k].reshape(4, 3)
        lam = plan.support_force[k]
        w = plan.ee_wrench[k]
        lin = F.sum(axis=0) + lam + w[:3] + mass * GRAVITY
        ang = w[3:] + np.cross(pos["ee"] - com, w[:3]) + np.cross(pos[sup.frame] - com, lam)
        for i, f in enumerate(FEET):
            ang = ang + np.cross(pos[f] - com, F[i])
        res = (hb - ha) / dt - np.concatenate([lin, ang])
        out["centroidal"] = max(out["centroidal"], float(np.abs(res).max()))
        tau = pin.computeGeneralizedGravity(m, d, qa).copy()
        for i, f in enumerate(FEET):
            tau -= _lwa_jacobian(robot, qa, f)[:3].T @ F[i]
        tau -= _lwa_jacobian(robot, qa, sup.frame)[:3].T @ lam
        tau -= _lwa_jacobian(robot, qa, "ee").T @ w
        out["torque_map"] = max(out["torque_map"], float(np.abs(plan.u[k] - tau[6:]).max()))
        out["torque_limit"] = max(out["torque_limit"], float(np.max(np.abs(plan.u[k]) / umax - 1.0)))
        for i, f in enumerate(FEET):
            fx, fy, fz = F[i]
            if plan.stance[k, i]:
                out["friction"] = max(out["friction"], abs(fx) - mu * fz, abs(fy) - mu * fz)
                out["normal_bounds"] = max(out["normal_bounds"], settings.foot_force_min_N - fz,
                                           fz - settings.foot_force_max_N)
            else:
                out["swing_force"] = max(out["swing_force"], float(np.abs(F[i]).max()))
            if plan.stance[k, i] and plan.stance[k + 1, i]:
                pb = robot.frame_position(qb, f)
                out["stance_slip"] = max(out["stance_slip"], float(np.abs(pb - pos[f]).max()))
        if mode == "NONE":
            out["support_cone"] = max(out["support_cone"], float(np.abs(lam).max()))
            continue
        lam_n = float(n @ lam)
        lam_t = lam - lam_n * n
        dpc = robot.frame_position(qb, sup.frame) - pos[sup.frame]
        if mode == "STICKING":
            t1 = _unit_orthogonal(n)
            t2 = np.cross(n, t1)
            ms = sup.mu_static / math.sqrt(2.0)
            viol = max(-lam_n, abs(lam_t @ t1) - ms * lam_n, abs(lam_t @ t2) - ms * lam_n)
            out["support_slip"] = max(out["support_slip"], float(np.abs(dpc).max()))
        else:
            vd = np.asarray(ref.base_velocity_mps)
            that = vd - (n @ vd) * n
            that /= np.linalg.norm(that)
            viol = max(-lam_n, float(np.abs(lam - lam_n * (n - sup.mu_kinetic * that)).max()))
            out["support_slip"] = max(out["support_slip"], abs(float(n @ dpc)))
        out["support_cone"] = max(out["support_cone"], viol)
    return out


def _unit_orthogonal(n: np.ndarray) -> np.ndarray:
    """Eigen's unitOrthogonal() for a unit 3-vector (the sticking pyramid's first tangent)."""
    x, y, z = n
    if abs(x) > 1e-6 * abs(z) or abs(y) > 1e-6 * abs(z):
        t = np.array([-y, x, 0.0])
    else:
        t = np.array([0.0, -z, y])
    return t / np.linalg.norm(t)
