"""Grouping (SPEC §6 step 2): complete linkage with maximum diameter Δ_grp, on the metric
d² = ‖Δθ‖²_Wθ + w_J‖ΔJ_c‖²_F."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import cdist, pdist

from ctcs import _core
from ctcs.selection.ctcs import Ctcs
from ctcs.selection.grouping import (complete_linkage_groups, complete_linkage_groups_many,
                                     dmax_order, features, pairwise_distances, theta_weights)


def same_partition(groups: list[np.ndarray], labels: np.ndarray) -> bool:
    """groups (index arrays) and labels describe the same partition of range(len(labels))."""
    mine = np.empty(len(labels), dtype=int)
    for k, g in enumerate(groups):
        mine[g] = k
    pairs = set(zip(mine.tolist(), np.asarray(labels).tolist()))
    return len(pairs) == len(groups) == len(set(np.asarray(labels).tolist()))


def scipy_labels(X: np.ndarray, diameter: float) -> np.ndarray:
    """The reference path: scipy's complete linkage, cut at the diameter."""
    return fcluster(linkage(pdist(X), method="complete"), t=diameter, criterion="distance")


@pytest.mark.parametrize("diameter", [0.3, 1.0, 2.5])
def test_groups_partition_and_respect_the_diameter(rng, diameter):
    X = rng.normal(size=(300, 6)) * 0.6
    groups = complete_linkage_groups(X, diameter)
    members = np.sort(np.concatenate(groups))
    np.testing.assert_array_equal(members, np.arange(len(X)))  # a partition
    for g in groups:
        assert cdist(X[g], X[g]).max() <= diameter + 1e-12
    # complete linkage stops merging only when a merge would exceed Δ: no two groups can be
    # merged within Δ... for at least the closest pair of groups, the merged diameter exceeds Δ
    if len(groups) > 1:
        merged = [cdist(X[a], X[b]).max() for i, a in enumerate(groups) for b in groups[i + 1:]]
        assert min(merged) > diameter


@pytest.mark.parametrize("n, k, diameter", [(2, 3, 0.5), (60, 2, 0.8), (400, 6, 1.5),
                                             (700, 37, 4.0), (1500, 5, 2.0), (900, 70, 6.0)])
def test_groups_equal_scipys_complete_linkage(rng, n, k, diameter):
    # 1500 points exercise the in-place compaction of the matrix (every halving below n);
    # 70 coordinates exercise the distance tiles' coordinate chunks (64 at a time).
    X = rng.normal(size=(n, k)) * rng.uniform(0.2, 1.0, size=k)
    assert same_partition(complete_linkage_groups(X, diameter), scipy_labels(X, diameter))


def test_groups_equal_scipy_on_clustered_points(rng):
    # well-separated blobs: whole blobs merge below the cut, no two blobs merge
    centres = rng.normal(size=(12, 4)) * 20.0
    X = np.repeat(centres, 40, axis=0) + rng.normal(size=(480, 4)) * 0.3
    groups = complete_linkage_groups(X, 5.0)
    assert len(groups) == 12 and all(len(g) == 40 for g in groups)
    assert same_partition(groups, scipy_labels(X, 5.0))


def test_float_ties_are_decided_in_double(rng):
    # the matrix is held in float: neighbours at 1 ± 1e-10 share one float distance, so
    # every nearest-neighbour decision here goes through the double recomputation
    x = np.arange(300.0) + rng.uniform(-1e-10, 1e-10, size=300)
    X = np.column_stack([x, np.zeros(300)])
    for diameter in (1.5, 3.5, 7.5):
        assert same_partition(complete_linkage_groups(X, diameter), scipy_labels(X, diameter))
    # the cut's boundary: fl(1 + 1e-12) == fl(1.0), yet the pair is farther apart than 1
    pair = np.array([[0.0], [1.0 + 1e-12]])
    assert len(complete_linkage_groups(pair, 1.0)) == 2
    assert len(complete_linkage_groups(pair, 1.0 + 2e-12)) == 1


def test_many_sets_equal_one_at_a_time(rng):
    Xs = [rng.normal(size=(n, 5)) for n in (300, 0, 1, 50, 800)]
    many = complete_linkage_groups_many(Xs, 1.7, threads=2)
    assert [len(m) for m in many][1:3] == [0, 1]
    for X, groups in zip(Xs, many):
        one = complete_linkage_groups(X, 1.7)
        assert len(groups) == len(one)
        assert all(np.array_equal(a, b) for a, b in zip(groups, one))


def test_edge_cases_and_bad_input(rng):
    assert complete_linkage_groups(np.zeros((0, 3)), 1.0) == []
    np.testing.assert_array_equal(complete_linkage_groups(np.ones((1, 3)), 1.0)[0], [0])
    # identical points (all distances 0, ties everywhere) form one group at any cut ≥ 0
    assert len(complete_linkage_groups(np.ones((50, 3)), 0.0)) == 1
    # a cut of 0 keeps distinct points apart
    assert len(complete_linkage_groups(rng.normal(size=(30, 2)), 0.0)) == 30
    cut = _core.grouping.complete_linkage_cut
    X = rng.normal(size=(10, 3))
    for bad in (np.nan, np.inf, -np.inf):
        Y = X.copy()
        Y[4, 1] = bad
        with pytest.raises(ValueError, match="row 4 has NaN or inf"):
            cut(Y, 1.0)
    with pytest.raises(ValueError, match="too large"):
        cut(X * 1e151, 1.0)
    for d in (-1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="max_diameter"):
            cut(X, d)
    with pytest.raises(ValueError, match=r"shape \(n, k\)"):
        cut(X[0], 1.0)
    with pytest.raises(ValueError, match="threads"):
        _core.grouping.complete_linkage_cut_many([X], 1.0, 0)
    with pytest.raises(ValueError, match=r"Xs\[1\]"):
        _core.grouping.complete_linkage_cut_many([X, X[0]], 1.0, 1)


def test_metric_is_the_weighted_distance(rng):
    W = {"arm_rad": 1.0, "base_m": 20.0, "attitude_rad": 5.0, "foot_m": 40.0}
    th = rng.normal(size=(5, 19))
    J = rng.normal(size=(5, 3, 25))
    J[:, :, 10:] = 0.0  # columns that never move the support point are dropped
    X = features(th, J, W, 2.0)
    w = theta_weights(W)
    for i in range(5):
        for j in range(5):
            d2 = np.sum(w * (th[i] - th[j]) ** 2) + 2.0 * np.sum((J[i] - J[j]) ** 2)
            assert np.linalg.norm(X[i] - X[j]) == pytest.approx(np.sqrt(d2), rel=1e-12)


def test_dmax_order_and_distances(rng):
    X = rng.normal(size=(40, 4))
    order, D = dmax_order(X)
    np.testing.assert_allclose(D, cdist(X, X), atol=1e-12)
    np.testing.assert_allclose(pairwise_distances(X), cdist(X, X), atol=1e-12)
    dmax = D.max(axis=1)
    assert np.all(np.diff(dmax[order]) >= 0)


def test_real_groups_respect_the_diameter(sticking_run, evaluator):
    cond = sticking_run.condition()
    algo = Ctcs(cond, evaluator.config.ctcs)
    d1 = cond.d1
    for s in np.unique(cond.scene_index[d1]):
        idx = d1[cond.scene_index[d1] == s]
        X = algo._features(idx)
        for g in algo._make_groups([(int(s), idx, X)], 1.0, 0):
            pos = np.searchsorted(idx, g.members)
            assert cdist(X[pos], X[pos]).max() <= 1.0 + 1e-12
            assert np.all(cond.scene_index[g.members] == s)  # per surface


def test_support_jacobians_are_the_plate_points_velocity_map(sticking_run, evaluator, robot):
    """J_c of the metric (``_core.support_jacobians``, LOCAL_WORLD_ALIGNED linear rows) on real
    candidates of both contact points: equal to Pinocchio's own frame Jacobian, and the map
    from v to the point's world velocity (central differences of its position along
    q ⊕ h·v)."""
    import pinocchio as pin

    cands = sticking_run.candidates
    names = ("plate_face", "plate_edge")
    rp = np.array([names.index(evaluator.scene.surfaces[s].robot_point)
                   for s in sticking_run.condition().scene_index])
    pick = np.concatenate([np.flatnonzero(rp == k)[:4] for k in (0, 1)])
    assert len(pick) == 8
    J = evaluator._core.support_jacobians(np.ascontiguousarray(cands.q[pick]), rp[pick].tolist(),
                                          threads=2)
    model = robot.model
    data = model.createData()
    h = 1e-6
    rng = np.random.default_rng(3)
    for Jc, i, k in zip(J, pick, rp[pick]):
        q = cands.q[i]
        f = robot.frame_id(names[k])
        ref = pin.computeFrameJacobian(model, data, q, f, pin.LOCAL_WORLD_ALIGNED)[:3]
        np.testing.assert_allclose(Jc, ref, rtol=0, atol=1e-12)
        for _ in range(3):
            v = rng.normal(size=model.nv)

            def p(s):
                pin.framesForwardKinematics(model, data, pin.integrate(model, q, s * v))
                return data.oMf[f].translation.copy()

            np.testing.assert_allclose(Jc @ v, (p(h) - p(-h)) / (2 * h), rtol=0, atol=1e-7)
    # only the base moves a trunk-mounted plate: the leg and arm columns vanish
    assert np.all(J[:, :, 6:] == 0.0)
    with pytest.raises(ValueError, match="NaN"):
        bad = np.ascontiguousarray(cands.q[pick[:1]]).copy()
        bad[0, 7] = np.nan
        evaluator._core.support_jacobians(bad, [0], threads=1)
