"""The 500 Hz tracking layer (ctcs._core.mpc.Tracker): its QP meets its constraints (whole-body
dynamics recomputed with Pinocchio in Python, contacts, friction, torque limits), swing-foot
trajectories, the contact schedule, bad input."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from ctcs.control import make_reference

from plan_checks import FEET, WALL


@pytest.fixture()
def make_tracker(robot, cfg):
    from ctcs import _core

    def make(**overrides):
        s = cfg.tracker_settings(robot)
        for k, v in overrides.items():
            setattr(s, k, v)
        return _core.mpc.Tracker(str(robot.urdf_path), s)

    return make


def _plan(make_mpc, ref, q, v):
    mpc = make_mpc()
    mpc.set_reference(ref)
    mpc.set_observation(0.0, q, v)
    plan = mpc.solve()
    assert plan.fresh
    return plan


def _check_qp(robot, trk, cmd, q, v, settings, support=None):
    """Whole-body dynamics M a + b = Sᵀτ + Σ Jᵀ f + J_cᵀ λ + J_eᵀ w, stance contacts, friction,
    torque limits — recomputed from the QP solution with Pinocchio."""
    m, d = robot.model, robot.data
    rep = trk.last_qp
    assert rep.qp_status == "solved"
    M = pin.crba(m, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    b = pin.nonLinearEffects(m, d, q, v)
    rhs = np.zeros(robot.nv)
    rhs[6:] = rep.tau
    F = rep.foot_forces.reshape(4, 3)
    for i, f in enumerate(FEET):
        rhs += pin.computeFrameJacobian(m, d, q, m.getFrameId(f), pin.LOCAL_WORLD_ALIGNED)[:3].T @ F[i]
    if support is not None:
        rhs += pin.computeFrameJacobian(m, d, q, m.getFrameId(support), pin.LOCAL_WORLD_ALIGNED)[:3].T @ rep.support_force
    rhs += pin.computeFrameJacobian(m, d, q, m.getFrameId("ee"), pin.LOCAL_WORLD_ALIGNED).T @ rep.ee_wrench
    dyn = np.abs(M @ rep.a + b - rhs).max()
    assert dyn < 1e-4, dyn
    assert rep.dynamics_residual < 1e-4 and rep.contact_residual < 1e-4
    umax = m.upperEffortLimit[6:] * settings.torque_limit_fraction
    assert np.all(np.abs(cmd.tau_ff) <= umax)
    mu = settings.mu_ground / math.sqrt(2.0)
    for i in range(4):
        if cmd.stance[i]:
            assert abs(F[i, 0]) <= mu * F[i, 2] + 1e-5 and abs(F[i, 1]) <= mu * F[i, 2] + 1e-5
            assert F[i, 2] >= settings.foot_force_min_N - 1e-5
            # Stance feet: J a + J̇ v = −k_d J v.
            pin.forwardKinematics(m, d, q, v, rep.a)
            acc = pin.getFrameClassicalAcceleration(m, d, m.getFrameId(FEET[i]), pin.LOCAL_WORLD_ALIGNED).linear
            J = pin.computeFrameJacobian(m, d, q, m.getFrameId(FEET[i]), pin.LOCAL_WORLD_ALIGNED)[:3]
            np.testing.assert_allclose(acc, -settings.contact_kd_per_s * (J @ v), atol=1e-4)
        else:
            assert np.abs(F[i]).max() < 1e-6  # swing: zero (box [0, 0], met to the QP tolerance)
    # Met to the QP tolerance (eps_abs); the command itself is clipped to the limits exactly.
    assert rep.friction_violation < 1e-5 and rep.torque_violation < 1e-5
    np.testing.assert_allclose(cmd.tau_ff, rep.tau, atol=1e-5)


@pytest.mark.parametrize("case", ["stand", "stand_wall", "trot"])
def test_tracking_qp_meets_its_constraints(robot, q_balanced, make_mpc, make_tracker, cfg, case):
    if case == "trot":
        q0 = q_balanced
        ref = make_reference(q0, mode="walking", base_velocity_mps=[0.1, 0, 0], ee_wrench=[0, 0, -10, 0, 0, 0])
    elif case == "stand_wall":
        q0 = robot.nominal_stand
        ref = make_reference(q0, ee_wrench=[0, 30, -10, 0, 0, 0], support="sticking", **WALL)
    else:
        q0 = robot.nominal_stand
        ref = make_reference(q0, ee_wrench=[-15, 0, -15, 0, 0, 0])
    v0 = np.zeros(robot.nv)
    v0[:3] = ref.base_velocity_mps
    plan = _plan(make_mpc, ref, q0, v0)
    trk = make_tracker()
    trk.set_reference(ref)
    trk.set_plan(plan)
    rng = np.random.default_rng(5)
    settings = cfg.tracker_settings(robot)
    for t in (0.0, 0.012, 0.034, 0.078):
        # Measured state: the plan at t plus noise.
        k = int(t / plan.dt_s)
        q = plan.q[k].copy()
        q[7:] += rng.normal(0, 0.01, robot.nv - 6)
        v = plan.v[k] + rng.normal(0, 0.05, robot.nv)
        cmd = trk.update(t, q, v)
        assert cmd.status == "optimal"
        _check_qp(robot, trk, cmd, q, v, settings, support=WALL["support_frame"] if case == "stand_wall" else None)
        assert cmd.q_des.shape == cmd.qd_des.shape == cmd.kp.shape == cmd.kd.shape == cmd.tau_ff.shape == (19,)
        assert np.all(cmd.kp > 0) and np.all(cmd.kd > 0)
    if case == "stand":
        # Consistent with the plan: near the plan's quasi-static torques and contact forces.
        cmd = trk.update(0.0, plan.q[0], plan.v[0])
        np.testing.assert_allclose(cmd.tau_ff, plan.u[0], atol=1.0)
        np.testing.assert_allclose(trk.last_qp.foot_forces, plan.foot_forces[0], atol=3.0)


@pytest.mark.parametrize("mode", ["sticking", "walking"])
def test_arm_accelerations_hold_the_end_effector_in_world(robot, q_balanced, make_mpc,
                                                          make_tracker, cfg, mode):
    """With ee_world_feedback, the desired accelerations a_des move the end effector as
    J_e a_des + J̇_e v = kp (p_e^d(t) − p_e) + kd (v_b^d − v_e) (recomputed with Pinocchio), and
    differ from the joint-space feedback's only in the arm, by a least-norm correction (in the
    row space of the arm's EE Jacobian); without it the EE target is not met. The arm's joint
    targets are corrected the same way, in position."""
    m, d = robot.model, robot.data
    ee = m.getFrameId("ee")
    walking = mode == "walking"
    q0 = q_balanced if walking else robot.nominal_stand
    ref = make_reference(q0, mode=mode, base_velocity_mps=[0.1, 0, 0] if walking else None,
                         ee_wrench=[0, 0, -10, 0, 0, 0])
    v0 = np.zeros(robot.nv)
    v0[:3] = ref.base_velocity_mps
    plan = _plan(make_mpc, ref, q0, v0)
    on, off = make_tracker(ee_world_feedback=True), make_tracker(ee_world_feedback=False)
    kp, kd = cfg.tracker.ee_kp_per_s2, cfg.tracker.ee_kd_per_s
    rng = np.random.default_rng(11)
    arm = np.array(robot.arm_v_indices)
    for trk in (on, off):
        trk.set_reference(ref)
        trk.set_plan(plan)
    for t in (0.006, 0.041):
        k = int(t / plan.dt_s)
        q = plan.q[k].copy()
        q[:3] += rng.normal(0, 0.004, 3)            # the base off its plan: the EE with it
        q[7:] += rng.normal(0, 0.01, robot.nv - 6)
        v = plan.v[k] + rng.normal(0, 0.05, robot.nv)
        on.update(t, q, v)
        off.update(t, q, v)
        a_on, a_off = on.last_qp.a_des, off.last_qp.a_des
        J = pin.computeFrameJacobian(m, d, q, ee, pin.LOCAL_WORLD_ALIGNED)[:3]
        pin.forwardKinematics(m, d, q, v, np.zeros(robot.nv))
        pin.updateFramePlacements(m, d)
        dJv = pin.getFrameClassicalAcceleration(m, d, ee, pin.LOCAL_WORLD_ALIGNED).linear
        p_ref = np.asarray(ref.ee_position_m) + np.asarray(ref.base_velocity_mps) * (t - ref.t_ref_s)
        target = (kp * (p_ref - d.oMf[ee].translation)
                  + kd * (np.asarray(ref.base_velocity_mps) - J @ v))
        assert np.linalg.norm(target) > 0.5          # a real correction is asked for [m/s²]
        err_on = np.linalg.norm(J @ a_on + dJv - target)
        err_off = np.linalg.norm(J @ a_off + dJv - target)
        assert err_on < 1e-2 * np.linalg.norm(target), (err_on, target)   # damping λ = 1e-4
        assert err_off > 0.1 * np.linalg.norm(target), err_off
        others = np.setdiff1d(np.arange(robot.nv), arm)
        np.testing.assert_allclose(a_on[others], a_off[others], atol=1e-12)
        Ja = J[:, arm]
        dz = a_on[arm] - a_off[arm]
        y, *_ = np.linalg.lstsq(Ja.T, dz, rcond=None)   # dz = Ja^T y: least-norm correction
        assert np.linalg.norm(Ja.T @ y - dz) < 1e-9 * max(1.0, np.linalg.norm(dz))
        # both trackers' QPs still meet their constraints
        assert on.last_qp.qp_status == off.last_qp.qp_status == "solved"
        # The arm's joint targets: on the measured base, the plan's arm joints miss p_e^d(t);
        # the corrected targets put the EE there (one Newton step: the miss shrinks by ≥ 20×).
        # The legs' targets are the same.
        c_on, c_off = on.update(t, q, v), off.update(t, q, v)
        legs = np.setdiff1d(np.arange(robot.nv - 6), arm - 6)
        np.testing.assert_array_equal(np.asarray(c_on.q_des)[legs], np.asarray(c_off.q_des)[legs])

        def ee_miss(q_arm):
            qm = q.copy()
            qm[arm + 1] = q_arm
            pin.framesForwardKinematics(m, d, qm)
            return np.linalg.norm(d.oMf[ee].translation - p_ref)

        miss_plan = ee_miss(np.asarray(c_off.q_des)[arm - 6])
        miss_on = ee_miss(np.asarray(c_on.q_des)[arm - 6])
        assert miss_plan > 1e-3 and miss_on < 0.05 * miss_plan, (miss_plan, miss_on)


def test_end_effector_world_task_saturates_far_from_its_reference(robot, make_mpc, make_tracker,
                                                                  cfg):
    """A reference 0.3 m from where the plan holds the end effector (a transient, a fall): the
    world task sees its error saturated at 2 cm, so the arm's joint targets move the EE by
    ~2 cm toward it, not 0.3 m, and the EE acceleration asked for is kp · 2 cm."""
    m, d = robot.model, robot.data
    ee = m.getFrameId("ee")
    q0 = robot.nominal_stand
    ref = make_reference(q0, ee_wrench=[0, 0, -10, 0, 0, 0])
    plan = _plan(make_mpc, ref, q0, np.zeros(robot.nv))
    far = make_reference(q0, ee_wrench=[0, 0, -10, 0, 0, 0],
                         ee_position_m=np.asarray(ref.ee_position_m) + [0.0, 0.3, 0.0])
    trk = make_tracker()
    trk.set_reference(far)
    trk.set_plan(plan)
    q, v = plan.q[0].copy(), np.zeros(robot.nv)
    cmd = trk.update(0.0, q, v)
    assert cmd.status == "optimal"
    arm = np.array(robot.arm_v_indices)

    def ee_at(q_arm):
        qm = q.copy()
        qm[arm + 1] = q_arm
        pin.framesForwardKinematics(m, d, qm)
        return d.oMf[ee].translation.copy()

    p_plan = ee_at(q[arm + 1])
    step = ee_at(np.asarray(cmd.q_des)[arm - 6]) - p_plan
    toward = (np.asarray(far.ee_position_m) - p_plan) / np.linalg.norm(np.asarray(far.ee_position_m) - p_plan)
    assert 0.015 < step @ toward < 0.021 and np.linalg.norm(step) < 0.022, step
    J = pin.computeFrameJacobian(m, d, q, ee, pin.LOCAL_WORLD_ALIGNED)[:3]
    pin.forwardKinematics(m, d, q, v, np.zeros(robot.nv))
    dJv = pin.getFrameClassicalAcceleration(m, d, ee, pin.LOCAL_WORLD_ALIGNED).linear
    a_e = J @ trk.last_qp.a_des + dJv
    assert np.linalg.norm(a_e) == pytest.approx(cfg.tracker.ee_kp_per_s2 * 0.02, rel=0.02)


def test_torque_limits_hold_when_binding(robot, make_mpc, make_tracker, cfg):
    """With a tight torque limit (30 % of the URDF effort) the QP still returns |τ| ≤ limit
    (it trades acceleration tracking for it) and the dynamics stay exact."""
    q0 = robot.nominal_stand
    ref = make_reference(q0, ee_wrench=[0, 0, -20, 0, 0, 0])
    plan = _plan(make_mpc, ref, q0, np.zeros(robot.nv))
    trk = make_tracker(torque_limit_fraction=0.3)
    trk.set_reference(ref)
    trk.set_plan(plan)
    q = q0.copy()
    q[7:19] += 0.1  # large posture error → large feedback torques
    cmd = trk.update(0.0, q, np.zeros(robot.nv))
    settings = cfg.tracker_settings(robot)
    settings.torque_limit_fraction = 0.3
    umax = 0.3 * robot.model.upperEffortLimit[6:]
    assert np.isclose(np.abs(cmd.tau_ff) / umax, 1.0, atol=1e-6).any()  # some limit is active
    _check_qp(robot, trk, cmd, q, np.zeros(robot.nv), settings)


def _trotting_tracker(robot, q, make_mpc, make_tracker, gait_t0_s: float = 0.0, plan=None,
                      **settings):
    """A tracker (``settings`` overriding the configured ones) on a 0.1 m/s trot reference from
    q (its gait starting at gait_t0_s [s]) with one plan (default: solved here), after its first
    update at t = 0 → (tracker, that command, the plan)."""
    from ctcs import _core

    ref = make_reference(q, mode="walking", base_velocity_mps=[0.1, 0, 0])
    g = ref.gait
    ref.gait = _core.mpc.GaitSchedule(g.kind, g.period_s, gait_t0_s)
    v0 = np.zeros(robot.nv)
    v0[0] = 0.1
    if plan is None:
        plan = _plan(make_mpc, ref, q, v0)
    trk = make_tracker(**settings)
    trk.set_reference(ref)
    trk.set_plan(plan)
    return trk, trk.update(0.0, q, v0), plan


def _check_swing(trk, robot, cfg, foot: int, p0: np.ndarray, duration_s: float):
    """Swing of ``foot`` from t = 0: starts at p0 at rest, its apex swing_height_m above the
    mean of lift-off and ground at half its duration, lands on the ground at rest at
    duration_s [s] → the landing point."""
    p, vel, _ = trk.swing_foot_target(foot, 0.0)
    np.testing.assert_allclose(p, p0, atol=1e-12)
    np.testing.assert_allclose(vel, 0.0, atol=1e-12)
    apex, _, _ = trk.swing_foot_target(foot, 0.5 * duration_s)
    assert apex[2] == pytest.approx(0.5 * (p0[2] + robot.description.foot_radius_m) + cfg.gait.swing_height_m, abs=1e-9)
    end, vend, _ = trk.swing_foot_target(foot, duration_s - 1e-9)
    assert end[2] == pytest.approx(robot.description.foot_radius_m, abs=1e-6)
    np.testing.assert_allclose(vend, 0.0, atol=1e-5)
    return end


def test_swing_trajectory_lifts_and_lands(robot, q_balanced, make_mpc, make_tracker, cfg):
    """Trot swing: starts at the lift-off point, rises by swing_height_m, lands on the ground
    with zero velocity after half a period, horizontal step within step_length_max_m."""
    trk, cmd, _ = _trotting_tracker(robot, q_balanced, make_mpc, make_tracker)
    assert list(cmd.stance) == [True, False, False, True]  # FL+RR first
    half = 0.5 * cfg.gait.trot_period_s
    p0 = robot.frame_position(q_balanced, "FR_foot")
    end = _check_swing(trk, robot, cfg, 1, p0, half)
    step = np.linalg.norm((end - p0)[:2])
    assert 0.0 < step <= cfg.gait.step_length_max_m + 1e-12
    assert end[0] > p0[0]  # steps forward, with the walk
    with pytest.raises(ValueError, match="not in swing"):
        trk.swing_foot_target(0, 0.0)  # FL is in stance


def test_swing_lands_where_the_plan_puts_the_foot(robot, q_balanced, make_mpc, make_tracker, cfg):
    """swing_target_from_plan (the default): the FR swing lands at the plan's FR foothold at its
    touchdown knot, so the stance that follows starts where the plan has it. Without it, or
    with a plan that ends before the touchdown, it lands at the Raibert point under the
    reference: p_nom + v_b^d (t_td − t_ref) + v_b^d T/4."""

    assert cfg.tracker.swing_target_from_plan
    half = 0.5 * cfg.gait.trot_period_s
    trk, _, plan = _trotting_tracker(robot, q_balanced, make_mpc, make_tracker)
    stance = np.asarray(plan.stance)
    k = next(j for j in range(1, stance.shape[0]) if stance[j, 1] and not stance[j - 1, 1])
    assert plan.t0_s + k * plan.dt_s == pytest.approx(half, abs=1e-12)
    planned = robot.frame_position(np.asarray(plan.q)[k], "FR_foot")
    p0 = robot.frame_position(q_balanced, "FR_foot")
    end = _check_swing(trk, robot, cfg, 1, p0, half)
    np.testing.assert_allclose(end[:2], planned[:2], atol=1e-6)

    v_d = np.array([0.1, 0.0, 0.0])
    raibert = p0 + v_d * half + v_d * 0.5 * half
    off, _, _ = _trotting_tracker(robot, q_balanced, make_mpc, make_tracker, plan=plan,
                                  swing_target_from_plan=False)
    np.testing.assert_allclose(_check_swing(off, robot, cfg, 1, p0, half)[:2], raibert[:2], atol=1e-6)
    assert np.linalg.norm(planned[:2] - raibert[:2]) > 1e-4  # the two targets are distinguishable

    k_short = k - 1  # a plan over k − 1 intervals ends one knot before the touchdown
    cut, _, short = _trotting_tracker(robot, q_balanced, lambda: make_mpc(horizon_knots=k_short),
                                      make_tracker)
    assert short.t0_s + (short.knots - 1) * short.dt_s < half
    np.testing.assert_allclose(_check_swing(cut, robot, cfg, 1, p0, half)[:2], raibert[:2], atol=1e-6)


def test_swing_begun_part_way_into_its_phase_starts_where_the_foot_is(robot, q_balanced, make_mpc,
                                                                      make_tracker, cfg):
    """A reference set while the schedule is part-way into a swing (a new task while trotting,
    or a trot started mid-phase): the swing starts at the foot, now, at rest, and still lands
    at the scheduled touchdown with zero velocity, instead of jumping to where a swing begun
    on schedule would be."""
    half = 0.5 * cfg.gait.trot_period_s
    late = 0.4 * half  # [s] into the FR+RL swing when the reference arrives
    trk, _, _ = _trotting_tracker(robot, q_balanced, make_mpc, make_tracker, gait_t0_s=-late)
    _check_swing(trk, robot, cfg, 1, robot.frame_position(q_balanced, "FR_foot"), half - late)


def test_contact_schedule(cfg):
    from ctcs import _core

    stand = _core.mpc.GaitSchedule(_core.mpc.GaitKind.STAND, 0.5, 0.0)
    assert all(list(stand.stance(t)) == [True] * 4 for t in np.linspace(0, 2, 17))
    T = cfg.gait.trot_period_s
    trot = _core.mpc.GaitSchedule(_core.mpc.GaitKind.TROT, T, 0.3)
    assert list(trot.stance(0.3)) == [True, False, False, True]
    assert list(trot.stance(0.3 + 0.49 * T)) == [True, False, False, True]
    assert list(trot.stance(0.3 + 0.51 * T)) == [False, True, True, False]
    assert list(trot.stance(0.3 + 1.01 * T)) == [True, False, False, True]


def test_tracker_without_plan_and_bad_input(robot, make_tracker, make_mpc):
    trk = make_tracker()
    q0 = robot.nominal_stand
    cmd = trk.update(0.0, q0, np.zeros(robot.nv))
    assert cmd.status == "no_plan" and np.all(cmd.tau_ff == 0.0)
    np.testing.assert_array_equal(cmd.q_des, q0[7:])
    with pytest.raises(ValueError, match="NaN"):
        trk.update(0.0, np.full(robot.nq, np.nan), np.zeros(robot.nv))
    with pytest.raises(ValueError, match="expected nv = 25"):
        trk.update(0.0, q0, np.zeros(3))
    ref = make_reference(q0, support="sticking", **WALL)
    ref.support.frame = "plate_middle"
    with pytest.raises(ValueError, match="unknown support frame 'plate_middle'"):
        trk.set_reference(ref)
    from ctcs import _core

    with pytest.raises(ValueError, match="malformed plan"):
        trk.set_plan(_core.mpc.Plan())


@pytest.mark.parametrize("force_control", [True, False])
def test_plate_normal_force_or_kinematic_row(robot, cfg, make_mpc, make_tracker, force_control):
    """Force-controlled plate normal: the QP's normal force is the plan's (at least the
    configured minimum); kinematic: the plate's normal acceleration row holds instead."""
    q0 = robot.nominal_stand
    ref = make_reference(q0, ee_wrench=[0, 30, -10, 0, 0, 0], support="sticking", **WALL)
    plan = _plan(make_mpc, ref, q0, np.zeros(robot.nv))
    trk = make_tracker(support_normal_force_control=force_control, smooth_feedforward=False)
    trk.set_reference(ref)
    trk.set_plan(plan)
    cmd = trk.update(0.01, plan.q[0], plan.v[0])
    assert cmd.status == "optimal"
    n = np.asarray(WALL["support_normal"], dtype=float)
    lam_n = float(n @ trk.last_qp.support_force)
    planned = max(float(n @ plan.support_force[0]), cfg.mpc.support_force_min_N)
    if force_control:
        assert lam_n == pytest.approx(planned, abs=1e-4)
    else:
        assert trk.last_qp.contact_residual < 1e-4 and lam_n >= -1e-6


def test_tracker_holds_past_the_plan_horizon(robot, make_mpc, make_tracker):
    """A tick after the plan's last knot (dropped replans) holds the last knot: a finite command."""
    q0 = robot.nominal_stand
    ref = make_reference(q0, ee_wrench=[0, 0, -20, 0, 0, 0])
    plan = _plan(make_mpc, ref, q0, np.zeros(robot.nv))
    trk = make_tracker()
    trk.set_reference(ref)
    trk.set_plan(plan)
    t_end = plan.t0_s + plan.dt_s * (plan.knots - 1)
    cmd = trk.update(t_end + 0.5, plan.q[-1], np.zeros(robot.nv))
    assert cmd.status == "optimal" and np.all(np.isfinite(cmd.tau_ff))
    # the legs hold the last knot; the arm too, up to its world correction (the plan's EE miss
    # of its reference, a fraction of a millimetre here)
    arm = np.array(robot.arm_v_indices) - 6
    legs = np.setdiff1d(np.arange(robot.nv - 6), arm)
    np.testing.assert_allclose(np.asarray(cmd.q_des)[legs], plan.q[-1][7:][legs], atol=1e-9)
    np.testing.assert_allclose(np.asarray(cmd.q_des)[arm], plan.q[-1][7:][arm], atol=1e-3)
    off = make_tracker(ee_world_feedback=False)
    off.set_reference(ref)
    off.set_plan(plan)
    np.testing.assert_allclose(off.update(t_end + 0.5, plan.q[-1], np.zeros(robot.nv)).q_des,
                               plan.q[-1][7:], atol=1e-9)


def test_base_acceleration_observer_is_the_low_passed_prediction_error(robot, q_balanced, make_mpc,
                                                                       make_tracker, cfg):
    """Trot, EE held in world: the base acceleration the arm compensates is the desired one plus
    c_k = c_{k−1} + α (r_k − c_{k−1}), α = dt/(τ + dt), r_k = (v_k − v_{k−1})/dt − a_des,k−1 (base
    rows): recomputed here from the reports while the base accelerates upward at 1 m/s² that
    the plan does not ask for; c follows r. Off (τ = 0) or standing, the correction is zero."""
    tau = 0.01  # s (configured off: docs/controller.md)
    assert cfg.tracker.ee_world_feedback
    dt = cfg.loop.control_period_s
    trk, _, plan = _trotting_tracker(robot, q_balanced, make_mpc, make_tracker,
                                     ee_base_accel_observer_time_constant_s=tau)
    v = np.zeros(robot.nv)
    v[0] = 0.1
    np.testing.assert_array_equal(trk.last_qp.base_accel_correction, 0.0)  # first tick: no difference yet
    a_prev = np.asarray(trk.last_qp.a_des)[:6].copy()
    c = np.zeros(6)
    alpha = dt / (tau + dt)
    for k in range(1, 31):
        v_prev = v.copy()
        v[2] += 1.0 * dt  # the base's z velocity grows at 1 m/s²
        trk.update(k * dt, q_balanced, v)
        r = (v[:6] - v_prev[:6]) / dt - a_prev
        c = c + alpha * (r - c)
        np.testing.assert_allclose(trk.last_qp.base_accel_correction, c, rtol=1e-9, atol=1e-9)
        a_prev = np.asarray(trk.last_qp.a_des)[:6].copy()
    # r_z: the unplanned 1 m/s² and the base feedback's growing pull against v_z; c follows
    # that ramp one time constant behind (0.89 r_z after 30 ticks)
    assert r[2] > 1.0 and 0.8 * r[2] < c[2] < r[2]
    off, _, _ = _trotting_tracker(robot, q_balanced, make_mpc, make_tracker, plan=plan,
                                  ee_base_accel_observer_time_constant_s=0.0)
    v[:] = 0.0
    v[0], v[2] = 0.1, 0.002
    off.update(dt, q_balanced, v)
    np.testing.assert_array_equal(off.last_qp.base_accel_correction, 0.0)
    stand = make_tracker(ee_base_accel_observer_time_constant_s=tau)
    stand.set_reference(make_reference(q_balanced))
    stand.update(0.0, q_balanced, np.zeros(robot.nv))
    stand.update(dt, q_balanced, v)
    np.testing.assert_array_equal(stand.last_qp.base_accel_correction, 0.0)
