"""Build the MPC reference (``ctcs._core.mpc.Reference``) from a task and a selected configuration.

The reference holds (docs/controller.md): the target configuration q_ref (the selected
candidate), v_b^d, p_e^d in the world frame (translating with v_b^d in walking), the EE wrench
w_e^d (applied TO the end effector, world-aligned), the contact schedule (four-foot stance
for sticking, the FL+RR / FR+RL trot for walking) and the support contact (sticking with μ_s,
sliding with μ_k opposing the sliding direction, or none).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ctcs.control.config import ControllerConfig, default_controller_config

SUPPORT_MODES = ("none", "sticking", "sliding")


class ReferenceError(ValueError):
    """A reference cannot be built from the given inputs; the message says which and why."""


def _vec(x: Any, n: int, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise ReferenceError(f"{name}: expected {n} numbers") from e
    if a.shape != (n,):
        raise ReferenceError(f"{name}: expected shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ReferenceError(f"{name}: contains NaN or inf")
    return a


def make_reference(q_ref: np.ndarray, *, mode: str = "sticking",
                   ee_wrench: np.ndarray | None = None,
                   ee_position_m: np.ndarray | None = None,
                   base_velocity_mps: np.ndarray | None = None,
                   support: str = "none", support_frame: str = "plate_face",
                   support_normal: np.ndarray | None = None,
                   support_point_m: np.ndarray | None = None, mu_static: float | None = None,
                   mu_kinetic: float | None = None, t_ref_s: float = 0.0,
                   config: ControllerConfig | None = None, robot: Any | None = None):
    """A validated ``ctcs._core.mpc.Reference``.

    q_ref: target configuration (nq,); mode: "sticking" (four-foot stance) or "walking" (trot
    with ``config.gait.trot_period_s``, first FL+RR stance from t_ref_s); ee_wrench (6,) [N,
    N·m] applied TO the EE (default zero); ee_position_m: p_e^d in the world at t_ref_s (3,)
    [m] (default: the EE position of q_ref); base_velocity_mps (3,) world (default zero);
    support: "none", "sticking" or "sliding" with support_frame (plate_face / plate_edge),
    support_normal (unit, toward the robot), support_point_m (3,) [m]: a point of the surface
    plane (world; when given, the contact point is driven onto the plane, else it keeps its
    observed distance), μ_s, μ_k (required with a support contact: they belong to the surface,
    and the MPC plans a sticking contact inside μ_s as given).
    """
    from ctcs import _core
    from ctcs.model import load_robot

    cfg = config if config is not None else default_controller_config()
    r = robot if robot is not None else load_robot()
    q = _vec(q_ref, r.nq, "q_ref")
    if abs(np.linalg.norm(q[3:7]) - 1.0) > 1e-3:
        raise ReferenceError("q_ref: base quaternion (x y z w) must be unit")
    if mode not in ("sticking", "walking"):
        raise ReferenceError(f"mode: must be 'sticking' or 'walking', got {mode!r}")
    if support not in SUPPORT_MODES:
        raise ReferenceError(f"support: must be one of {SUPPORT_MODES}, got {support!r}")
    ref = _core.mpc.Reference()
    ref.q_ref = q
    ref.t_ref_s = float(t_ref_s)
    ref.base_velocity_mps = (np.zeros(3) if base_velocity_mps is None
                             else _vec(base_velocity_mps, 3, "base_velocity_mps"))
    if mode == "sticking" and np.linalg.norm(ref.base_velocity_mps) != 0.0:
        raise ReferenceError("base_velocity_mps: must be zero in sticking mode")
    ref.ee_wrench = np.zeros(6) if ee_wrench is None else _vec(ee_wrench, 6, "ee_wrench")
    ref.ee_position_m = (r.frame_position(q, "ee") if ee_position_m is None
                         else _vec(ee_position_m, 3, "ee_position_m"))
    kind = _core.mpc.GaitKind.STAND if mode == "sticking" else _core.mpc.GaitKind.TROT
    ref.gait = _core.mpc.GaitSchedule(kind, cfg.gait.trot_period_s, float(t_ref_s))
    sc = _core.mpc.SupportContact()
    sc.mode = {"none": _core.mpc.SupportMode.NONE, "sticking": _core.mpc.SupportMode.STICKING,
               "sliding": _core.mpc.SupportMode.SLIDING}[support]
    if support != "none":
        if support_normal is None:
            raise ReferenceError("support_normal: required with a support contact")
        n = _vec(support_normal, 3, "support_normal")
        if abs(np.linalg.norm(n) - 1.0) > 1e-6:
            raise ReferenceError("support_normal: must be a unit vector")
        if not r.model.existFrame(support_frame):
            raise ReferenceError(f"support_frame: unknown frame '{support_frame}'")
        for name, mu in (("mu_static", mu_static), ("mu_kinetic", mu_kinetic)):
            if mu is None:
                raise ReferenceError(f"{name}: required with a support contact (the surface's friction)")
            if not (np.isfinite(mu) and mu >= 0):
                raise ReferenceError(f"{name}: must be finite and >= 0, got {mu!r}")
        sc.frame = support_frame
        sc.normal = n
        if support_point_m is not None:
            sc.point_m = _vec(support_point_m, 3, "support_point_m")
        sc.mu_static = float(mu_static)
        sc.mu_kinetic = float(mu_kinetic)
    ref.support = sc
    return ref


SUPPORT_PLANES = ("scene", "observed")


def reference_from_task(task: Any, q_ref: np.ndarray, surface: Any | None = None, *,
                        t_ref_s: float = 0.0, config: ControllerConfig | None = None,
                        robot: Any | None = None, support_plane: str = "scene"):
    """The reference for a :class:`ctcs.TaskSpec` and a selected configuration.

    surface: the selected :class:`ctcs.scene.Surface` (None: ground only). p_e^d is given in
    the surface's support frame by the task: world = stance point + R_support p_e^d. Without a
    surface the EE position of q_ref is used. Sticking tasks hold the support still, planned
    inside ``mpc.support_friction_margin`` · μ_s; walking tasks slide it (μ_k against v_b^d).

    support_plane: "scene" — the contact point is driven onto the surface's plane as the scene
    places it (right when the state is the truth: ``ctcs sim``); "observed" — no plane point,
    the contact point keeps the distance it is observed at (right for an estimated state: leg
    odometry drifts by millimetres against the scene, and a plane fixed in the world then
    makes the plan pull the plate out of a wall it is pressed against; docs/controller.md)."""
    if support_plane not in SUPPORT_PLANES:
        raise ReferenceError(f"support_plane: must be one of {SUPPORT_PLANES}, got {support_plane!r}")
    if surface is None:
        return make_reference(q_ref, mode=task.mode, ee_wrench=task.ee_wrench,
                              base_velocity_mps=task.base_velocity_mps, support="none",
                              t_ref_s=t_ref_s, config=config, robot=robot)
    p_world = surface.stance_point_m + surface.support_rotation @ task.ee_position_m
    cfg = config if config is not None else default_controller_config()
    return make_reference(q_ref, mode=task.mode, ee_wrench=task.ee_wrench, ee_position_m=p_world,
                          base_velocity_mps=task.base_velocity_mps,
                          support="sticking" if task.mode == "sticking" else "sliding",
                          support_frame=surface.robot_point, support_normal=surface.normal,
                          support_point_m=surface.point_m if support_plane == "scene" else None,
                          mu_static=cfg.mpc.support_friction_margin * surface.mu_static,
                          mu_kinetic=surface.mu_kinetic, t_ref_s=t_ref_s, config=cfg, robot=robot)


def balanced_stand(robot: Any | None = None, *, iterations: int = 30) -> np.ndarray:
    """The nominal stand with the trunk shifted so that the COM projects onto the centre of the
    four feet (feet kept where they are), a trot-ready q_ref (nq,) for tests and benchmarks.

    The arm reaches forward, so at the nominal stand the COM is about 7 cm ahead of the feet
    centre and about 4.6 cm off each trot diagonal; a point-foot diagonal stance then tips
    within a stance phase. Solved by damped least squares on the feet (3 each) and the COM
    (x, y), moving the base x, y and the leg joints only (height and attitude kept)."""
    import pinocchio as pin

    from ctcs.model import load_robot

    r = robot if robot is not None else load_robot()
    m, d = r.model, r.data
    q = r.nominal_stand.copy()
    feet = [r.frame_position(q, f) for f in r.foot_frame_ids]
    target_com = np.mean(feet, axis=0)[:2]
    cols = [0, 1] + [r.v_index(n) for n in r.joint_order.leg_tree]  # base x, y and the legs
    for _ in range(iterations):
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        rows, errs = [], []
        for fid, target in zip(r.foot_frame_ids, feet):
            rows.append(pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[:3])
            errs.append(target - d.oMf[fid].translation)
        com = pin.centerOfMass(m, d, q)
        rows.append(pin.jacobianCenterOfMass(m, d, q)[:2])
        errs.append(target_com - com[:2])
        J = np.vstack(rows)[:, cols]
        e = np.concatenate(errs)
        if np.max(np.abs(e)) < 1e-9:
            break
        dv = np.zeros(r.nv)
        dv[cols] = np.linalg.solve(J.T @ J + 1e-9 * np.eye(len(cols)), J.T @ e)
        q = pin.integrate(m, q, dv)
    return q
