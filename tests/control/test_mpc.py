"""The MPC (ctcs._core.mpc.Mpc): derivatives, dynamics and constraints of its plans checked
independently with Pinocchio in Python, the static stand, warm start, deadlines, bad input."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from ctcs.control import make_reference

from plan_checks import WALL, plan_residuals

ROW_TOL = 2e-3  # rows are met to ipopt acceptable_constr_viol_tol_N = 1e-3 (N, N·m, m)


def _solve(mpc, ref, q, v=None, t=0.0, n=1):
    v = np.zeros(len(q) - 1) if v is None else v
    mpc.set_reference(ref)
    plan = None
    for i in range(n):
        mpc.set_observation(t + 0.1 * i, q if plan is None else mpc.plan.q[2], v if plan is None else mpc.plan.v[2])
        plan = mpc.solve()
    return plan


@pytest.mark.parametrize("case", ["stand_wall_sticking", "trot_wall_sliding"])
def test_nlp_derivatives_match_finite_differences(robot, q_balanced, make_mpc, case):
    """Constraint Jacobian and objective gradient vs central differences in the tangent
    parameterisation q = q_obs ⊕ Δ (finite differences on the manifold), at a random point."""
    mpc = make_mpc()
    if case == "stand_wall_sticking":
        ref = make_reference(robot.nominal_stand, ee_wrench=[10, 20, -15, 1, -1, 0.5], support="sticking", **WALL)
        q = robot.nominal_stand
    else:
        ref = make_reference(q_balanced, mode="walking", base_velocity_mps=[0.1, 0, 0],
                             ee_wrench=[0, 20, 0, 0, 0, 0], support="sliding", **WALL)
        q = q_balanced
    mpc.set_reference(ref)
    rng = np.random.default_rng(3)
    v = rng.normal(0, 0.1, robot.nv)
    mpc.set_observation(0.13, q, v)
    err_jac, err_grad = mpc.derivative_check(1e-6, 7)
    assert err_jac < 1e-5
    assert err_grad < 1e-5


def test_static_stand_holds_pose_and_weight(robot, make_mpc, cfg):
    """Nominal stand, zero EE wrench: the plan stays at the stand and the foot forces carry the
    weight (21.3 kg · 9.81) at every interval."""
    q0 = robot.nominal_stand
    mpc = make_mpc()
    plan = _solve(mpc, make_reference(q0), q0)
    assert plan.status in ("solved", "acceptable")
    assert plan.fresh
    weight = robot.total_mass_kg * 9.81
    assert robot.total_mass_kg == pytest.approx(21.3, abs=0.05)
    fz = plan.foot_forces.reshape(plan.knots - 1, 4, 3)[:, :, 2].sum(axis=1)
    np.testing.assert_allclose(fz, weight, rtol=2e-3)
    np.testing.assert_allclose(plan.foot_forces.reshape(-1, 4, 3)[:, :, :2].sum(axis=1), 0.0, atol=0.2)
    dev = max(np.abs(pin.difference(robot.model, q0, qk)).max() for qk in plan.q)
    assert dev < 1e-2  # m, rad
    assert np.abs(plan.v).max() < 0.05
    assert np.allclose(plan.ee_wrench, 0.0, atol=1e-3)
    res = plan_residuals(robot, plan, make_reference(q0), cfg.mpc_settings(robot))
    assert res["centroidal"] < ROW_TOL and res["torque_map"] < 1e-6


@pytest.mark.parametrize("case", ["stand_push_wall_sticking", "trot_wall_sliding", "trot_ground_only"])
def test_plan_satisfies_dynamics_and_constraints(robot, q_balanced, make_mpc, cfg, case):
    """Every constraint of the returned plan, recomputed with Pinocchio in Python."""
    if case == "stand_push_wall_sticking":
        q = robot.nominal_stand
        ref = make_reference(q, ee_wrench=[0, 30, -10, 0, 0, 0], support="sticking", **WALL)
    elif case == "trot_wall_sliding":
        q = q_balanced
        ref = make_reference(q, mode="walking", base_velocity_mps=[0.1, 0, 0], ee_wrench=[0, 20, 0, 0, 0, 0],
                             support="sliding", **WALL)
    else:
        q = q_balanced
        ref = make_reference(q, mode="walking", base_velocity_mps=[0.1, 0, 0], ee_wrench=[5, 0, -10, 0, 0, 0])
    mpc = make_mpc()
    v = np.zeros(robot.nv)
    v[:3] = ref.base_velocity_mps
    plan = _solve(mpc, ref, q, v, t=0.1, n=3)
    assert plan.fresh, plan.status
    assert plan.constraint_violation < 1e-3
    res = plan_residuals(robot, plan, ref, cfg.mpc_settings(robot))
    assert res["integration"] < 1e-9
    assert res["centroidal"] < ROW_TOL
    assert res["torque_map"] < 1e-6
    assert res["torque_limit"] < 1e-3
    assert res["friction"] < 1e-6 and res["normal_bounds"] < 1e-6 and res["swing_force"] == 0.0
    assert res["stance_slip"] < ROW_TOL
    assert res["support_cone"] < 1e-6
    assert res["support_slip"] < ROW_TOL
    assert res["joint_limits"] < 1e-6
    if case == "trot_wall_sliding":
        # Diagonal trot: two feet per knot, alternating FL+RR / FR+RL with the configured period.
        assert set(map(tuple, plan.stance.tolist())) <= {(1, 0, 0, 1), (0, 1, 1, 0)}
        assert len(set(map(tuple, plan.stance.tolist()))) == 2
    if case == "stand_push_wall_sticking":
        # The EE is pushed toward the wall: the plate carries part of the load.
        assert (plan.support_force[:, 1] < -1.0).any()


def test_a_stance_the_lps_certify_on_the_feet_alone_is_planned_still(robot, make_mpc, cfg):
    """paper/sticking/3/60 (60 N pulling the tool away from its support, the wall): the selected
    stance holds on its feet alone (ground-only T1 of the LPs, with the whole friction pyramid
    from f_min up). From rest there, the MPC plans it still, with feet at the edge of that
    pyramid where the load is light: friction the former per-generator bounds (f_min/4 ≤ β) cut
    off (under them the table_0.20 stance this preset selected before the clearance filter
    rolled the base at 0.6 rad/s from its first knot)."""
    import ctcs
    from ctcs.capability.evaluator import ExactEvaluator
    from ctcs.control import reference_from_task
    from ctcs.scene import load_scene
    from ctcs.task import preset

    scene = load_scene()
    task = preset("paper/sticking/3/60")
    sel = ctcs.select(task, scene=scene, candidates_per_surface=200, seed=0)
    assert sel.certified
    q = np.asarray(sel.q, dtype=float)
    si = scene.names.index(sel.surface)
    ev = ExactEvaluator(robot, scene)
    assert ev.evaluate(task, q[None], np.array([si]), ground_only=True, screen_only=True).t1.all()

    ref = reference_from_task(task, q, scene.surface(sel.surface), t_ref_s=0.0, config=cfg, robot=robot)
    settings = cfg.mpc_settings(robot, scene.ground_mu)
    plan = _solve(make_mpc(), ref, q)
    assert plan.status in ("solved", "acceptable")
    assert np.abs(plan.v[:, :6]).max() < 0.15  # m/s, rad/s: still (0.6 rad/s before)
    F = plan.foot_forces.reshape(-1, 4, 3)
    mu = scene.ground_mu / math.sqrt(2.0)
    use = np.abs(F[:, :, :2]).max(axis=2) / (mu * F[:, :, 2])  # share of the pyramid, per axis
    assert (use > 1.0 - settings.foot_force_min_N / F[:, :, 2] + 0.05).any()
    assert plan.foot_friction_use == pytest.approx(use[0].max(), rel=1e-12) and plan.foot_friction_use > 0.99
    res = plan_residuals(robot, plan, ref, settings)
    assert res["friction"] < ROW_TOL and res["normal_bounds"] < ROW_TOL


def test_warm_start_reduces_iterations(robot, make_mpc):
    q0 = robot.nominal_stand
    ref = make_reference(q0, ee_wrench=[-20, 0, -20, 0, 0, 0])
    warm = make_mpc()
    warm.set_reference(ref)
    warm.set_observation(0.0, q0, np.zeros(robot.nv))
    first = warm.solve()
    assert first.fresh
    rng = np.random.default_rng(1)
    q1 = first.q[2].copy()
    q1[7:] += rng.normal(0, 0.005, robot.nv - 6)
    v1 = first.v[2] + rng.normal(0, 0.01, robot.nv)
    cold = make_mpc()
    cold.set_reference(ref)
    cold.set_observation(0.1, q1, v1)
    c = cold.solve()
    warm.set_observation(0.1, q1, v1)
    w = warm.solve()
    assert c.fresh and w.fresh
    assert w.iterations < c.iterations
    # Both reach the same plan (the problem is the same).
    np.testing.assert_allclose(w.q, c.q, atol=5e-3)


def test_a_failed_solve_keeps_the_plan_and_names_ipopts_return(robot, make_mpc):
    """An iteration limit is a failure, counted, with the previous plan kept and Ipopt's own
    return (maxiter_exceeded) reported, so a log can tell it from an infeasible problem."""
    q0 = robot.nominal_stand
    mpc = make_mpc()
    assert mpc.last_solver_status == "none"
    mpc.set_reference(make_reference(q0, ee_wrench=[0, 0, -30, 0, 0, 0]))
    mpc.set_observation(0.0, q0, np.zeros(robot.nv))
    good = mpc.solve()
    assert good.fresh and mpc.last_solver_status in ("success", "stop_at_acceptable_point")
    short = make_mpc(ipopt_max_iter=1)
    short.set_reference(make_reference(q0, ee_wrench=[0, 0, -30, 0, 0, 0]))
    short.set_observation(0.0, q0, np.zeros(robot.nv))
    failed = short.solve()
    assert failed.status == "failed" and short.failures == 1
    assert short.last_solver_status == "maxiter_exceeded"
    assert failed.t0_s == 0.0 and failed.solve_index == -1  # the hold plan is kept


@pytest.mark.parametrize("cold_retry", [True, False])
def test_a_failed_warm_start_is_retried_cold(robot, make_mpc, cold_retry):
    """A warm start far from the new optimum (the reference moved 0.2 m and loaded with 40 N)
    needs more iterations than a cold start here: with the limit between the two, the warm
    attempt fails and the cold retry returns a plan, counted; without the retry the solve
    fails."""
    q0 = robot.nominal_stand
    q1 = q0.copy()
    q1[0] += 0.2

    def second_solve(mpc):
        mpc.set_reference(make_reference(q0))
        mpc.set_observation(0.0, q0, np.zeros(robot.nv))
        assert mpc.solve().fresh
        mpc.set_reference(make_reference(q1, ee_wrench=[0, 0, -40, 0, 0, 0]))
        mpc.set_observation(0.1, q0, np.zeros(robot.nv))
        return mpc.solve()

    # The iterations each start needs, without a limit in the way.
    warm = second_solve(make_mpc(ipopt_max_iter=300))
    cold_mpc = make_mpc(ipopt_max_iter=300)
    cold_mpc.set_reference(make_reference(q1, ee_wrench=[0, 0, -40, 0, 0, 0]))
    cold_mpc.set_observation(0.1, q0, np.zeros(robot.nv))
    cold = cold_mpc.solve()
    assert warm.fresh and cold.fresh and cold.iterations < warm.iterations
    limit = (cold.iterations + warm.iterations) // 2
    mpc = make_mpc(ipopt_max_iter=limit, ipopt_cold_retry=cold_retry)
    plan = second_solve(mpc)
    if cold_retry:
        assert plan.fresh and mpc.cold_retries == 1 and mpc.failures == 0
        assert plan.iterations == limit + cold.iterations  # both attempts are counted
        np.testing.assert_allclose(plan.q, cold.q, atol=1e-9)  # the cold attempt's plan
    else:
        assert plan.status == "failed" and mpc.cold_retries == 0 and mpc.failures == 1
        assert mpc.last_solver_status == "maxiter_exceeded" and plan.iterations == limit


def test_deadline_miss_keeps_previous_plan_and_is_counted(robot, make_mpc):
    q0 = robot.nominal_stand
    mpc = make_mpc()
    mpc.set_reference(make_reference(q0, ee_wrench=[0, 0, -30, 0, 0, 0]))
    mpc.set_observation(0.0, q0, np.zeros(robot.nv))
    good = mpc.solve(1.0)
    assert good.fresh and mpc.deadline_misses == 0
    q1 = q0.copy()
    q1[0] += 0.01
    mpc.set_observation(0.1, q1, np.zeros(robot.nv))
    missed = mpc.solve(1e-6)
    assert missed.status == "deadline_missed"
    assert not missed.fresh
    assert mpc.deadline_misses == 1 and mpc.solves == 2 and mpc.failures == 0
    # The previous plan is returned and kept.
    assert missed.t0_s == good.t0_s and missed.solve_index == good.solve_index
    np.testing.assert_array_equal(missed.q, good.q)
    np.testing.assert_array_equal(mpc.plan.foot_forces, good.foot_forces)
    assert mpc.plan.status == good.status
    # The next solve with a sane deadline replaces it.
    again = mpc.solve(math.inf)
    assert again.fresh and again.t0_s == pytest.approx(0.1)
    assert mpc.deadline_misses == 1


def test_bad_inputs_raise_clear_errors(robot, make_mpc, cfg):
    from ctcs import _core

    q0 = robot.nominal_stand
    mpc = make_mpc()
    with pytest.raises(RuntimeError, match="set_observation"):
        mpc.solve()
    bad_q = q0.copy()
    bad_q[8] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        mpc.set_observation(0.0, bad_q, np.zeros(robot.nv))
    with pytest.raises(ValueError, match="expected nq = 26"):
        mpc.set_observation(0.0, q0[:-1], np.zeros(robot.nv))
    with pytest.raises(ValueError, match="expected nv = 25"):
        mpc.set_observation(0.0, q0, np.zeros(robot.nv + 1))
    unnormalised = q0.copy()
    unnormalised[3:7] = [0, 0, 0, 2.0]
    with pytest.raises(ValueError, match="quaternion"):
        mpc.set_observation(0.0, unnormalised, np.zeros(robot.nv))
    ref = make_reference(q0, support="sticking", **WALL)
    ref.support.frame = "no_such_frame"
    with pytest.raises(ValueError, match="unknown support frame 'no_such_frame'"):
        mpc.set_reference(ref)
    ref = make_reference(q0, support="sticking", **WALL)
    ref.support.normal = np.array([0.0, -2.0, 0.0])
    with pytest.raises(ValueError, match="unit"):
        mpc.set_reference(ref)
    ref = make_reference(q0)
    ref.q_ref = q0[:10]
    with pytest.raises(ValueError, match="q_ref"):
        mpc.set_reference(ref)
    ref = make_reference(q0, support="sliding", **WALL)  # sliding needs a tangential velocity
    with pytest.raises(ValueError, match="sliding"):
        mpc.set_reference(ref)
    with pytest.raises(ValueError, match="horizon_knots"):
        make_mpc(horizon_knots=1)
    s = cfg.mpc_settings(robot)
    s.foot_frames = ["FL_foot", "FR_foot", "RL_foot", "nope"]
    with pytest.raises(ValueError, match="unknown foot frame 'nope'"):
        _core.mpc.Mpc(str(robot.urdf_path), s)
    mpc.set_reference(make_reference(q0))
    mpc.set_observation(0.0, q0, np.zeros(robot.nv))
    with pytest.raises(ValueError, match="deadline_s"):
        mpc.solve(-1.0)
