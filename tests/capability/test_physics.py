"""Physics of the whole-body LPs (SPEC §5) as properties and as a second, independent path.

(a) adding the support contact never decreases a wrench reserve (sticking);
(b) a sticking contact never increases a reach reserve;
(c) an impossible required wrench makes T1 false: not certified, zero capabilities;
(d) a heavier load along the same direction never enlarges ρ_wrench (for loads without an
    upward component), the load-axis reserve plus the load is constant, and ρ_wrench is
    concave in the load magnitude (every direction);
(e) static (and, in trot phases, dynamic) balance of the T1 optimum recomputed with
    Pinocchio in Python from the column layout of whole_body_lp.hpp: base rows, joint
    torques within the limits, friction pyramids and normal-force bounds;
(f) ρ, ξ and J from reserves, against hand computations.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from ctcs.capability import (
    Capabilities,
    EvalStatus,
    LpKind,
    LpSpec,
    capabilities_from_reserves,
    objective,
)
from ctcs.config import Weights
from ctcs.task import PAPER_DIRECTIONS, PAPER_MAGNITUDES_N, TaskSpec, preset

_FOOT_BITS = (("FL", 1), ("FR", 2), ("RL", 4), ("RR", 8))
_STICKING = ("paper/sticking/0/10", "paper/sticking/2/30", "paper/sticking/4/20",
             "paper/sticking/7/40", "paper/sticking/13/60")
TOL = 1e-7


def _wrench_specs():
    return [LpSpec(LpKind.WRENCH, j, s) for j in range(6) for s in (1, -1)]


def _reach_specs():
    return [LpSpec(LpKind.REACH, j, s) for j in range(3) for s in (1, -1)]


def _usable(status: int) -> bool:
    return status in (EvalStatus.OPTIMAL, EvalStatus.CAPPED)


# ----------------------------------------------------------------------------- (a), (b)
@pytest.mark.parametrize("name", _STICKING)
def test_support_never_decreases_a_wrench_reserve(evaluator, candidates, name):
    task = preset(name)
    compared = 0
    for cand in candidates:
        t1_g = evaluator.solve_one(task, cand.q, cand.surface_index, 0,
                                   LpSpec(LpKind.FEASIBILITY, 0, 1), ground_only=True)
        t1_s = evaluator.solve_one(task, cand.q, cand.surface_index, 0,
                                   LpSpec(LpKind.FEASIBILITY, 0, 1))
        if t1_g["status"] == EvalStatus.OPTIMAL:   # feasible without ⇒ feasible with
            assert t1_s["status"] == EvalStatus.OPTIMAL, cand.name
        for spec in _wrench_specs():
            g = evaluator.solve_one(task, cand.q, cand.surface_index, 0, spec, ground_only=True)
            s = evaluator.solve_one(task, cand.q, cand.surface_index, 0, spec)
            if not _usable(g["status"]):
                continue
            assert _usable(s["status"]), (cand.name, spec.label, s["status"])
            compared += 1
            assert g["value"] <= s["value"] + TOL * max(1.0, abs(g["value"])), \
                (cand.name, spec.label, g["value"], s["value"])
    assert compared >= 12 * len(candidates) // 2


@pytest.mark.parametrize("name", _STICKING[:3])
def test_sticking_contact_never_increases_a_reach_reserve(evaluator, candidates, name):
    task = preset(name)
    compared = 0
    for cand in candidates:
        for spec in _reach_specs():
            g = evaluator.solve_one(task, cand.q, cand.surface_index, 0, spec, ground_only=True)
            s = evaluator.solve_one(task, cand.q, cand.surface_index, 0, spec)
            if not _usable(s["status"]):
                continue
            assert _usable(g["status"]), (cand.name, spec.label, g["status"])
            compared += 1
            assert s["value"] <= g["value"] + TOL * max(1.0, abs(g["value"])), \
                (cand.name, spec.label, s["value"], g["value"])
    assert compared >= 6 * len(candidates) // 2


# ----------------------------------------------------------------------------- (c)
@pytest.mark.parametrize("wrench", [
    [400.0, 0, 0, 0, 0, 0],     # pulling the end effector forward (away from the robot)
    [0, 0, -400.0, 0, 0, 0],    # 400 N down on the end effector
    [0, 0, 0, 0, 40.0, 0],      # 40 N·m about y at the wrist (limit 8 N·m)
])
def test_impossible_wrench_is_not_certified(evaluator, candidates, wrench):
    task = TaskSpec(mode="sticking", ee_wrench=wrench)
    q = np.stack([c.q for c in candidates])
    idx = np.array([c.surface_index for c in candidates])
    for ground_only in (False, True):
        ev = evaluator.evaluate(task, q, idx, ground_only=ground_only)
        assert np.all(ev.status[:, :, 0] == EvalStatus.INFEASIBLE)
        assert not np.any(ev.certified)
        # the directional LPs of an uncertified phase are not evaluated, and no
        # capability of an uncertified candidate is positive
        assert np.all(ev.status[:, :, 1:] == EvalStatus.NOT_EVALUATED)
        cap = ev.capabilities()
        assert np.all(cap.xi[:, :2] == 0.0)
        assert np.all(np.isnan(cap.xi[:, 2]))      # mobility omitted in sticking
        # solve_one says the same
        r = evaluator.solve_one(task, candidates[0].q, candidates[0].surface_index, 0,
                                LpSpec(LpKind.FEASIBILITY, 0, 1), ground_only=ground_only)
        assert r["status"] == EvalStatus.INFEASIBLE


# ----------------------------------------------------------------------------- (d)
def _rho_and_reserves(evaluator, cands, direction):
    """ρ_wrench (magnitudes, candidates), the +x (load-axis) reserve, and certification."""
    q = np.stack([c.q for c in cands])
    idx = np.array([c.surface_index for c in cands])
    rho, r_plus, ok = [], [], []
    for mag in PAPER_MAGNITUDES_N:
        ev = evaluator.evaluate(preset(f"paper/sticking/{direction}/{int(mag)}"), q, idx)
        rho.append(ev.capabilities().xi[:, 0])
        r_plus.append(ev.reserves()[0][:, 0, 0, 0])       # wrench axis 0 (+): along the load
        ok.append(ev.certified)
    return np.array(rho), np.array(r_plus), np.array(ok)


#: Directions whose force has no upward component. An upward load carries part of the
#: arm's weight, so a small one can *raise* the reserves (ρ is concave in the magnitude, not
#: monotone); see test_rho_wrench_is_concave_in_the_load for every direction.
_NOT_LIFTING = tuple(i for i, d in enumerate(PAPER_DIRECTIONS) if d[2] <= 0.0)


@pytest.mark.parametrize("direction", _NOT_LIFTING)
def test_heavier_load_never_enlarges_rho_wrench(evaluator, candidates, direction):
    rho, _, _ = _rho_and_reserves(evaluator, candidates[:3], direction)
    inc = np.diff(rho, axis=0)
    worst = inc.max()
    assert worst <= TOL * max(1.0, rho.max()), (
        f"ρ_wrench grows with the load along direction {direction}: "
        f"by {worst:.4g} N between magnitudes; ρ(m) = {np.round(rho.T, 4).tolist()}")


@pytest.mark.parametrize("direction", range(14))
def test_load_axis_reserve_plus_load_is_constant(evaluator, candidates, direction):
    """Along the load's own axis (task x), w_d + t·x̂ = (m + t)·x̂: the reserve r_x⁺(m) + m is
    the largest sustainable load, the same for every m (while certified and uncapped)."""
    _, r_plus, ok = _rho_and_reserves(evaluator, candidates[:3], direction)
    mags = np.array(PAPER_MAGNITUDES_N)[:, None]
    total = np.where(ok, r_plus + mags, np.nan)        # (magnitudes, candidates)
    for c in range(total.shape[1]):
        col = total[:, c][~np.isnan(total[:, c])]
        if len(col) < 2:
            continue
        assert np.ptp(col) <= 1e-6 * max(1.0, col.max()), (direction, c, col)


@pytest.mark.parametrize("direction", range(14))
def test_rho_wrench_is_concave_in_the_load(evaluator, candidates, direction):
    """The feasible wrench set is convex, so each reserve, their minima and the ball radius
    (Σ r⁻²)^(-1/2) are concave in the magnitude m: second differences ≤ 0 where certified.
    Together with ρ(10 N) ≤ ρ(5 N) this is what makes ρ monotone."""
    rho, _, ok = _rho_and_reserves(evaluator, candidates[:3], direction)
    for c in range(rho.shape[1]):
        r = rho[ok[:, c], c]
        if len(r) < 3:
            continue
        second = r[2:] - 2 * r[1:-1] + r[:-2]
        assert second.max() <= 1e-6 * max(1.0, r.max()), (direction, c, np.round(r, 4))


# ----------------------------------------------------------------------------- (e)
def _stance_feet(mask: int) -> list[int]:
    return [i for i, (_, bit) in enumerate(_FOOT_BITS) if mask & bit]


def _phase_mask(task: TaskSpec, phase: int) -> int:
    return sum(bit for name, bit in _FOOT_BITS if name in task.phases[phase])


def _reconstruct(x: np.ndarray, task: TaskSpec, phase: int, surface, present: bool):
    """Forces from x (layout of whole_body_lp.hpp): feet (k, 3), λ_c (3,), a_b (6,), t."""
    feet_idx = _stance_feet(_phase_mask(task, phase))
    k = 0
    feet = {}
    for i in feet_idx:
        px, mx, py, my, fz = x[k:k + 5]
        feet[i] = np.array([px - mx, py - my, fz])
        k += 5
    lam_c = np.zeros(3)
    if present:
        n = surface.normal
        if task.walking:       # sliding [fn]: λ_c = fn (n − μ_k t̂)
            t_hat = task.base_velocity_mps / np.linalg.norm(task.base_velocity_mps)
            lam_c = x[k] * (n - surface.mu_kinetic * t_hat)
            k += 1
        else:                  # sticking [β1..β4]: λ_c = Σ β (n ± μ_s' t_{1,2}), β ≥ 0
            t1, t2 = surface.tangents
            mu = surface.mu_static / math.sqrt(2.0)
            edges = (n + mu * t1, n - mu * t1, n + mu * t2, n - mu * t2)
            lam_c = sum(b * e for b, e in zip(x[k:k + 4], edges))
            k += 4
    a_b = np.zeros(6)
    if len(feet_idx) < 4:
        a_b = x[k:k + 6] - x[k + 6:k + 12]
        k += 12
    assert k == len(x) - 1
    return feet, lam_c, a_b, x[-1]


#: (preset, phase, ground_only). A two-foot trot phase is not feasible without the support
#: at these candidates (SPEC §5: "a two-foot stance is almost never feasible" unbalanced).
_BALANCE_CASES = [
    ("paper/sticking/0/10", 0, False), ("paper/sticking/0/10", 0, True),
    ("paper/sticking/3/40", 0, False), ("paper/sticking/3/40", 0, True),
    ("paper/sticking/12/40", 0, False), ("paper/sticking/12/40", 0, True),
    ("paper/walking/0/20", 1, False), ("paper/walking/5/30", 1, False),
]


@pytest.mark.parametrize("name, phase, ground_only", _BALANCE_CASES)
def test_t1_optimum_balances_the_robot(robot, scene, evaluator, candidates, name, phase,
                                       ground_only):
    task = preset(name)
    model, data = robot.model, robot.model.createData()
    checked = 0
    for cand in candidates:
        surface = scene.surfaces[cand.surface_index]
        r = evaluator.solve_one(task, cand.q, cand.surface_index, phase,
                                LpSpec(LpKind.FEASIBILITY, 0, 1), ground_only=ground_only)
        if r["status"] != EvalStatus.OPTIMAL:
            continue
        checked += 1
        feet, lam_c, a_b, t = _reconstruct(r["x"], task, phase, surface, not ground_only)
        assert t == 0.0
        q = cand.q
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        g = pin.computeGeneralizedGravity(model, data, q)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T

        def J(fid):
            return pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

        tau_c = sum(J(robot.foot_frame_ids[i])[:3].T @ f for i, f in feet.items())
        support_fid = robot.frame_id(surface.robot_point)
        tau_c = tau_c + J(support_fid)[:3].T @ lam_c
        tau_e = J(robot.ee_frame_id).T @ task.ee_wrench
        # quasi-static balance, with −M[:, 0:6] a_b in the trot phases (a_b = 0 with 4 feet)
        lhs = tau_c + tau_e - M[:, :6] @ a_b
        residual = lhs[:6] - g[:6]
        assert np.max(np.abs(residual)) <= 1e-8 * max(1.0, np.max(np.abs(g[:6]))), \
            (cand.name, residual)
        # joint torques u = (g − Σ Jᵀλ − J_eᵀ w_e + M a)_joints within the speed–torque envelope
        u = (g - lhs)[6:]
        u_max = model.effortLimit[6:]
        qd_max = model.velocityLimit[6:]
        qd = _stance_joint_rates(robot, model, data, q, task, feet)
        envelope = np.abs(u) + u_max / qd_max * np.abs(qd)
        assert np.all(envelope <= u_max * (1 + 1e-9) + 1e-8), (
            cand.name, np.array(robot.joint_names[1:])[envelope > u_max], envelope - u_max)
        # friction pyramids (inner, μ/√2 per tangent) and normal bounds
        lim = evaluator.limits
        mu_g = scene.ground_mu / math.sqrt(2.0)
        for f in feet.values():
            assert lim.foot_force_min_N - 1e-9 <= f[2] <= lim.foot_force_max_N + 1e-9
            assert abs(f[0]) <= mu_g * f[2] + 1e-9 and abs(f[1]) <= mu_g * f[2] + 1e-9
        if not ground_only:
            n = surface.normal
            fn = float(lam_c @ n)
            assert -1e-9 <= fn <= lim.support_force_max_N + 1e-9
            k0 = 5 * len(feet)
            n_sup = 1 if task.walking else 4
            assert np.all(r["x"][k0:k0 + n_sup] >= -1e-12)   # β ≥ 0 (or f_n ≥ 0)
            if not task.walking:
                t1, t2 = surface.tangents
                mu_s = surface.mu_static / math.sqrt(2.0)
                assert abs(lam_c @ t1) <= mu_s * fn + 1e-9
                assert abs(lam_c @ t2) <= mu_s * fn + 1e-9
            else:  # kinetic friction opposes the sliding direction
                v = task.base_velocity_mps
                assert lam_c @ v <= 1e-9
        if len(feet) < 4:
            assert np.all(np.abs(a_b[:3]) <= lim.base_lin_accel_max_mps2 + 1e-9)
            assert np.all(np.abs(a_b[3:]) <= lim.base_ang_accel_max_radps2 + 1e-9)
    assert checked >= 1


def _stance_joint_rates(robot, model, data, q, task, feet) -> np.ndarray:
    """Joint rates (nv − 6,) of the stance legs with the base at v_b^d, feet still."""
    v = np.zeros(model.nv)
    R = data.oMi[1].rotation
    v[:3] = R.T @ task.base_velocity_mps        # free-flyer linear velocity, base frame
    qd = np.zeros(model.nv - 6)
    for i in feet:
        leg = _FOOT_BITS[i][0]
        iv = [robot.v_index(f"{leg}_{j}_joint") for j in ("hip", "thigh", "calf")]
        Jf = pin.getFrameJacobian(model, data, robot.foot_frame_ids[i], pin.LOCAL_WORLD_ALIGNED)[:3]
        rates = -np.linalg.solve(Jf[:, iv], Jf[:, :6] @ v[:6])
        qd[np.array(iv) - 6] = rates
    return qd


def test_wrench_optimum_carries_the_extra_wrench(robot, scene, evaluator, wall_candidate):
    """At a wrench-LP optimum the balance holds with w_e = w_d + t·T_ℓ⁻¹(±e_j) (Python T_ℓ⁻¹)."""
    task = preset("paper/sticking/9/30")
    model, data = robot.model, robot.model.createData()
    cand = wall_candidate
    surface = scene.surfaces[cand.surface_index]
    q = cand.q
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    g = pin.computeGeneralizedGravity(model, data, q)

    def J(fid):
        return pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    for spec in _wrench_specs():
        r = evaluator.solve_one(task, q, cand.surface_index, 0, spec)
        assert r["status"] == EvalStatus.OPTIMAL, spec.label
        feet, lam_c, _, t = _reconstruct(r["x"], task, 0, surface, True)
        e = np.zeros(6)
        e[spec.axis] = spec.sign
        w = task.ee_wrench + t * (task.T_ell_inv @ e)
        tau = sum(J(robot.foot_frame_ids[i])[:3].T @ f for i, f in feet.items())
        tau = tau + J(robot.frame_id(surface.robot_point))[:3].T @ lam_c + J(robot.ee_frame_id).T @ w
        assert np.max(np.abs(tau[:6] - g[:6])) <= 1e-8 * max(1.0, np.abs(g[:6]).max()), spec.label
        u = (g - tau)[6:]
        # each envelope row carries a generic slack ≤ 2·rhs_perturbation_N (docs/selection.md)
        slack = 2.0 * evaluator.config.lp.rhs_perturbation_N
        assert np.all(np.abs(u) <= model.effortLimit[6:] * (1 + 1e-9) + slack + 1e-8), spec.label


# ----------------------------------------------------------------------------- (f)
def _ball(r):
    r = np.asarray(r, dtype=float)
    return 0.0 if np.any(r <= 0) else 1.0 / math.sqrt(sum(1.0 / v ** 2 for v in r))


def test_capabilities_from_reserves_by_hand():
    rng = np.random.default_rng(5)
    w = rng.uniform(1.0, 90.0, size=(3, 2, 6, 2))
    r = rng.uniform(0.05, 1.0, size=(3, 2, 3, 2))
    m = rng.uniform(0.01, 0.5, size=(3, 2, 2))
    cap = capabilities_from_reserves(w, r, m)
    assert cap.rho.shape == (3, 2, 3) and cap.xi.shape == (3, 3)
    for i in range(3):
        for p in range(2):
            rw = [min(w[i, p, j, 0], w[i, p, j, 1]) for j in range(6)]
            rr = [min(r[i, p, j, 0], r[i, p, j, 1]) for j in range(3)]
            assert cap.rho[i, p, 0] == pytest.approx(_ball(rw), rel=1e-13)
            assert cap.rho[i, p, 1] == pytest.approx(_ball(rr), rel=1e-13)
            assert cap.rho[i, p, 2] == pytest.approx(min(m[i, p]), rel=1e-13)
        for k in range(3):
            assert cap.xi[i, k] == min(cap.rho[i, 0, k], cap.rho[i, 1, k])   # weakest phase
    # a concrete case: six equal reserves r give r/√6
    w6 = np.full((1, 1, 6, 2), 12.0)
    w6[0, 0, :, 1] = 30.0
    cap6 = capabilities_from_reserves(w6, np.full((1, 1, 3, 2), 0.3), None)
    assert cap6.rho[0, 0, 0] == pytest.approx(12.0 / math.sqrt(6.0), rel=1e-14)
    assert cap6.rho[0, 0, 1] == pytest.approx(0.3 / math.sqrt(3.0), rel=1e-14)


def test_zero_reserve_makes_rho_zero():
    w = np.full((2, 1, 6, 2), 50.0)
    w[0, 0, 3, 1] = 0.0                  # one zero (−) reserve on one axis
    r = np.full((2, 1, 3, 2), 0.4)
    r[1, 0, 2, 0] = 0.0
    m = np.array([[[0.2, 0.0]], [[0.3, 0.1]]])
    cap = capabilities_from_reserves(w, r, m)
    assert cap.rho[0, 0, 0] == 0.0 and cap.rho[1, 0, 0] > 0.0
    assert cap.rho[1, 0, 1] == 0.0 and cap.rho[0, 0, 1] > 0.0
    assert cap.rho[0, 0, 2] == 0.0 and cap.rho[1, 0, 2] == pytest.approx(0.1)


def test_sticking_omits_mobility_from_xi_and_j():
    w = np.full((2, 1, 6, 2), 40.0)
    r = np.full((2, 1, 3, 2), 0.5)
    cap = capabilities_from_reserves(w, r, None)
    assert np.all(np.isnan(cap.mobility))
    weights = Weights(wrench=1.0, reach=10.0, mobility=100.0, acquisition=2.0)
    c_acq = np.array([0.0, 0.25])
    J = objective(cap.xi, c_acq, weights)
    expected = 1.0 * cap.xi[:, 0] + 10.0 * cap.xi[:, 1] - 2.0 * c_acq
    np.testing.assert_allclose(J, expected, rtol=1e-14)
    assert np.all(np.isfinite(J))
    # walking: mobility enters with its weight
    cap_w = capabilities_from_reserves(np.full((2, 2, 6, 2), 40.0), np.full((2, 2, 3, 2), 0.5),
                                       np.full((2, 2, 2), 0.2))
    J_w = objective(cap_w.xi, c_acq, weights)
    np.testing.assert_allclose(J_w, expected + 100.0 * 0.2, rtol=1e-14)


def test_exact_evaluation_capabilities_from_its_reserves(evaluator, candidates):
    """ExactEvaluation.capabilities is capabilities_from_reserves of its values (walking,
    two phases), zeroed where a phase is not certified."""
    task = preset("paper/walking/0/20")
    q = np.stack([c.q for c in candidates])
    idx = np.array([c.surface_index for c in candidates])
    ev = evaluator.evaluate(task, q, idx)
    w, r, m = ev.reserves()
    cap: Capabilities = ev.capabilities()
    for i in range(len(candidates)):
        rho = [[_ball(np.min(w[i, p], axis=1)), _ball(np.min(r[i, p], axis=1)),
                max(0.0, min(m[i, p]))] for p in range(2)]
        xi = np.min(np.array(rho), axis=0)
        if not ev.certified[i]:
            xi = np.zeros(3)
        np.testing.assert_allclose(cap.xi[i], xi, rtol=1e-13, atol=0.0)
