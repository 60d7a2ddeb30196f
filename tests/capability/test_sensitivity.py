"""d(reserve)/dq of an optimal directional LP (``solve_one(...)["dreserve_dq"]``, (nv,)).

On a nondegenerate optimum (margin > 1e-6) the reserve t*(q) is smooth while the optimal
basis stays, so along q ⊕ s·δ (δ a unit tangent vector, pinocchio.integrate)

    t*(q ⊕ s δ) = t*(q) + s · dreserve_dqᵀ δ + O(s²):

halving s must divide the first-order error by ≈ 4. dreserve_dq is also compared with
central differences of the exactly re-solved reserve along the tangent axes e_k.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ctcs.capability import EvalStatus, LpKind, LpSpec
from ctcs.task import preset

STEPS = (2e-4, 1e-4, 5e-5, 2.5e-5)  # the rhs perturbation (1e-6 N) leaves basic variables ~1e-6 from their bounds
_SEARCH = ("paper/sticking/0/20", "paper/sticking/2/30", "paper/sticking/9/30",
           "paper/walking/0/20")


def _active_set(r: dict, tol: float = 1e-9) -> tuple:
    """Which rows and column bounds the optimum sits on (a proxy for its basis)."""
    A, x = r["A"], r["x"]
    s = np.maximum(np.linalg.norm(A, axis=1), 1.0)
    ax = A @ x
    rows_lo = np.abs(ax - r["row_lo"]) <= tol * s
    rows_hi = np.abs(r["row_hi"] - ax) <= tol * s
    cols_lo = np.abs(x - r["col_lo"]) <= tol * np.maximum(1.0, np.abs(r["col_lo"]))
    cols_hi = np.abs(r["col_hi"] - x) <= tol * np.maximum(1.0, np.abs(r["col_hi"]))
    return tuple(np.flatnonzero(rows_lo | rows_hi)), tuple(np.flatnonzero(cols_lo | cols_hi))


@pytest.fixture(scope="module")
def anchor(evaluator, wall_candidate):
    """The first wrench LP of the hand-made wall candidate with margin > 1e-6, in a phase
    where T1 holds. (At this left–right symmetric stand every sticking wrench LP is
    degenerate, margin 0; the search ends in the walking preset.)"""
    cand = wall_candidate
    for name in _SEARCH:
        task = preset(name)
        for phase in range(len(task.phases)):
            t1 = evaluator.solve_one(task, cand.q, cand.surface_index, phase,
                                     LpSpec(LpKind.FEASIBILITY, 0, 1))
            if t1["status"] != EvalStatus.OPTIMAL:
                continue
            for j in range(6):
                for s in (1, -1):
                    spec = LpSpec(LpKind.WRENCH, j, s)
                    r = evaluator.solve_one(task, cand.q, cand.surface_index, phase, spec)
                    if r["status"] == EvalStatus.OPTIMAL and r["margin"] > 1e-6:
                        return task, phase, spec, r
    pytest.fail("no wrench LP of the wall candidate has margin > 1e-6")


def _reserve(evaluator, task, q, surface_index, phase, spec) -> tuple[float, dict]:
    r = evaluator.solve_one(task, q, surface_index, phase, spec)
    assert r["status"] == EvalStatus.OPTIMAL
    return r["value"], r


def test_anchor_has_a_gradient(anchor, robot):
    _, _, _, r = anchor
    g = r["dreserve_dq"]
    assert g.shape == (robot.nv,)
    assert np.all(np.isfinite(g)) and np.linalg.norm(g) > 0


def test_first_order_error_shrinks_quadratically(anchor, evaluator, wall_candidate, robot):
    task, phase, spec, r0 = anchor
    q0, si = wall_candidate.q, wall_candidate.surface_index
    t0, g = r0["value"], r0["dreserve_dq"]
    basis0 = _active_set(r0)
    rng = np.random.default_rng(42)
    for _attempt in range(10):
        delta = rng.normal(size=robot.nv)
        delta /= np.linalg.norm(delta)
        errs, same_basis = [], True
        for s in STEPS:
            q = pin.integrate(robot.model, q0, s * delta)
            t, r = _reserve(evaluator, task, q, si, phase, spec)
            same_basis &= _active_set(r) == basis0
            errs.append(abs(t - (t0 + s * float(g @ delta))))
        if same_basis:
            break
    else:
        pytest.fail("the optimal active set changed within s ≤ 2e-4 along 10 random tangents")
    errs = np.array(errs)
    ratios = errs[:-1] / errs[1:]
    assert np.mean(ratios) >= 3.0, (
        f"{task.name} phase {phase} {spec.label}: first-order errors {errs} "
        f"(ratios {ratios}) do not shrink quadratically")
    assert errs[-1] <= 1e-6 * max(1.0, abs(t0)), (errs, t0)


@pytest.mark.parametrize("k", range(0, 25, 3))
def test_dreserve_dq_matches_central_differences(anchor, evaluator, wall_candidate, robot, k):
    task, phase, spec, r0 = anchor
    q0, si = wall_candidate.q, wall_candidate.surface_index
    g = r0["dreserve_dq"]
    h = 2e-7  # below the basis-stability radius (the rhs perturbation leaves margins ~1e-6)
    e = np.zeros(robot.nv)
    e[k] = h
    tp, rp = _reserve(evaluator, task, pin.integrate(robot.model, q0, e), si, phase, spec)
    tm, rm = _reserve(evaluator, task, pin.integrate(robot.model, q0, -e), si, phase, spec)
    assert _active_set(rp) == _active_set(r0) == _active_set(rm)
    fd = (tp - tm) / (2 * h)
    # dreserve_dq is −d(cᵀx*)/dq, the derivative of the regularised value −t + ε‖λ‖₁ (the next
    # test checks that to ~2e-8); it differs from dt*/dq by ε·d‖λ‖₁/dq (docs/formulation.md),
    # bounded here by ε × 1000 N per unit of q.
    eps = evaluator.limits.epsilon_per_N
    tol = 1e-6 * max(1.0, np.abs(g).max()) + 1e3 * eps
    assert abs(g[k] - fd) <= tol + 1e-5 * abs(fd), (
        f"k={k}: dreserve_dq {g[k]:.8g} vs central difference of t* {fd:.8g} "
        f"(difference {g[k] - fd:.3g}, tolerance {tol + 1e-5 * abs(fd):.2g})")


@pytest.mark.parametrize("k", range(0, 25, 3))
def test_dreserve_dq_is_the_derivative_of_the_regularised_value(anchor, evaluator,
                                                                wall_candidate, robot, k):
    """What dreserve_dq computes (the envelope theorem on the Lagrangian): −d(cᵀx*)/dq, with
    cᵀx* = −t* + ε·(force and rate splits). It differs from dt*/dq by ε·d(splits)/dq."""
    task, phase, spec, r0 = anchor
    q0, si = wall_candidate.q, wall_candidate.surface_index
    h = 2e-7  # below the basis-stability radius (the rhs perturbation leaves margins ~1e-6)
    e = np.zeros(robot.nv)
    e[k] = h
    _, rp = _reserve(evaluator, task, pin.integrate(robot.model, q0, e), si, phase, spec)
    _, rm = _reserve(evaluator, task, pin.integrate(robot.model, q0, -e), si, phase, spec)
    fd = -(rp["c"] @ rp["x"] - rm["c"] @ rm["x"]) / (2 * h)
    g = r0["dreserve_dq"]
    assert g[k] == pytest.approx(fd, rel=1e-5, abs=1e-6 * max(1.0, np.abs(g).max())), (k, g[k], fd)
