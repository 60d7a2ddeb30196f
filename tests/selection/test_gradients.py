"""∇_θ V = Yᵀ ∇_q L (SPEC §6 step 4): the batched anchor gradients (forward differences of the
Lagrangian along the columns of Y, one call for many candidates) against an independent
path — solve_one's dreserve_dq (central differences along the tangent axes) contracted with Y —
and against exact re-solves at realised θ + s·δ (first-order error shrinking ~quadratically)."""

from __future__ import annotations

import numpy as np
import pytest

from ctcs.candidates import CandidateRealizer
from ctcs.capability.evaluator import EvalStatus, LpKind


def _anchors(run, evaluator, count=4):
    cond = run.condition()
    cands = run.candidates
    idx = cond.d1[:: max(1, len(cond.d1) // count)][:count]
    realizer = CandidateRealizer(run.task, evaluator.scene, surfaces=cands.surface_names,
                                 robot=evaluator.robot, config=evaluator.config)
    Y = realizer.sensitivity(cands.theta[idx], cands.surface_index[idx])
    G = cond.gradients(idx, Y)  # also their exact evaluation, recorded in the store
    return cond, realizer, idx, Y, G


@pytest.fixture(scope="module")
def anchors(sticking_run, evaluator):
    return _anchors(sticking_run, evaluator)


@pytest.mark.parametrize("mode", ["sticking", "walking"])
def test_batch_gradient_matches_solve_one_through_Y(mode, request, evaluator):
    """Every optimal directional LP of every phase (the trot phases and mobility LPs in
    walking): the batch path (one assembly per phase and shape at each perturbed q, the other
    LPs' t columns from WholeBodyLp::t_column) against solve_one (each LP assembled by itself,
    central differences along the tangent axes) contracted with Y."""
    run = request.getfixturevalue(f"{mode}_run")
    cond, _, idx, Y, G = _anchors(run, evaluator, count=3)
    assert cond.store.have[idx].all() and cond.exact_evaluations == len(np.unique(idx))
    checked = set()
    for j, i in enumerate(idx):
        for p in range(cond.P):
            for l in range(1, cond.L):
                if cond.store.status[i][p, l] != EvalStatus.OPTIMAL:
                    assert np.all(G[j, p, l] == 0.0)
                    continue
                r = evaluator.solve_one(run.task, cond.candidates.q[i], int(cond.scene_index[i]),
                                        p, cond.specs[l])
                np.testing.assert_allclose(G[j, p, l], Y[j].T @ r["dreserve_dq"], rtol=2e-4,
                                           atol=2e-4 * (1 + np.abs(G[j, p, l]).max()))
                checked.add(cond.specs[l].kind)
    kinds = {LpKind.WRENCH, LpKind.REACH} | ({LpKind.MOBILITY} if mode == "walking" else set())
    assert kinds <= checked


def test_batch_gradient_predicts_re_solves_to_first_order(anchors, sticking_run, evaluator, rng):
    cond, realizer, idx, Y, G = anchors
    j, i = 0, int(idx[0])
    si = cond.candidates.surface_index[i]
    opt = np.flatnonzero((cond.store.status[i][0] == EvalStatus.OPTIMAL)
                         & (cond.store.margin[i][0] > 1e-6))
    opt = opt[opt > 0]
    assert len(opt) >= 3
    d = rng.normal(size=19)
    d /= np.linalg.norm(d)
    errs = []
    for s in (4e-4, 2e-4, 1e-4):
        rz = realizer.realize(cond.candidates.theta[i] + s * d, si)
        e = evaluator.evaluate(sticking_run.task, rz.q, np.array([cond.scene_index[i]]))
        pred = cond.store.value[i][0, opt] + s * (G[j, 0, opt] @ d)
        errs.append(np.abs(e.value[0, 0, opt] - pred))
    errs = np.array(errs)  # (3 steps, LPs)
    lin = np.abs(G[j, 0, opt] @ d) * 1e-4
    keep = errs[0] > 1e-9 + 1e-3 * lin  # above round-off
    if keep.any():
        ratio = errs[0, keep] / np.maximum(errs[2, keep], 1e-15)
        assert np.median(ratio) > 8.0  # O(s²): 4× step → ~16× error
    assert np.all(errs[2] <= 1e-3 * (1 + lin))
