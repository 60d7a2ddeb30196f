"""Grouping (SPEC §6 step 2): complete linkage with maximum diameter Δ_grp, on the metric
d² = ‖Δθ‖²_Wθ + w_J‖ΔJ_c‖²_F."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from ctcs.selection.ctcs import Ctcs
from ctcs.selection.grouping import (complete_linkage_groups, dmax_order, features,
                                     pairwise_distances, theta_weights)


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
        for g in algo._make_groups(int(s), idx, X, 1.0, 0):
            pos = np.searchsorted(idx, g.members)
            assert cdist(X[pos], X[pos]).max() <= 1.0 + 1e-12
            assert np.all(cond.scene_index[g.members] == s)  # per surface
