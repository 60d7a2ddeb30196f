"""Grouping for CTCS (SPEC §6): the metric d and complete-linkage groups of bounded diameter.

d²(χ_i, χ_j) = ‖θ_i − θ_j‖²_{W_θ} + w_J ‖J_c(q_i) − J_c(q_j)‖²_F, realised as the Euclidean
distance between feature vectors [√W_θ ⊙ θ, √w_J vec(J_c)].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ctcs import _core
from ctcs.candidates import THETA_SIZE
from ctcs.selection.linalg import matmul_one_thread

#: θ blocks and their W_θ key: arm (7), base offsets (2), roll/pitch (2), footholds (8).
_BLOCKS = (("arm_rad", 7), ("base_m", 2), ("attitude_rad", 2), ("foot_m", 8))


def theta_weights(W_theta: dict[str, float]) -> np.ndarray:
    """The diagonal of W_θ (19,) from the per-block weights [1/unit²]."""
    w = np.concatenate([np.full(n, float(W_theta[k])) for k, n in _BLOCKS])
    assert w.shape == (THETA_SIZE,)
    if np.any(w <= 0):
        raise ValueError("W_theta: every weight must be > 0")
    return w


def features(theta: np.ndarray, J_c: np.ndarray, W_theta: dict[str, float], w_J: float) -> np.ndarray:
    """(N, 19 + 3·nv) features whose Euclidean distances are d. theta (N, 19), J_c (N, 3, nv)."""
    th = np.asarray(theta, dtype=float) * np.sqrt(theta_weights(W_theta))
    jc = np.sqrt(float(w_J)) * np.asarray(J_c, dtype=float).reshape(len(th), -1)
    # Columns of J_c that vanish for every candidate (joints that cannot move the support
    # point, e.g. the legs for a trunk-mounted plate) add nothing to any distance: drop them.
    keep = np.any(jc != 0.0, axis=0)
    return np.hstack([th, jc[:, keep]])


def _groups_of(labels: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the flat clusters, largest first (ties: the smallest member first)."""
    labels = np.asarray(labels)
    if len(labels) == 0:
        return []
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    groups = np.split(order, bounds)
    groups.sort(key=len, reverse=True)
    return groups


def complete_linkage_groups(X: np.ndarray, max_diameter: float) -> list[np.ndarray]:
    """Complete-linkage clustering of the rows of X (n, k) cut so that every group's diameter
    (largest pairwise Euclidean distance) is ≤ max_diameter (same units as X). Returns index
    arrays into X, largest groups first.

    Exact: the flat clusters of scipy's ``fcluster(linkage(pdist(X), "complete"),
    max_diameter, "distance")``, computed in C++ (``ctcs._core.grouping``, docs/selection.md)."""
    return _groups_of(_core.grouping.complete_linkage_cut(np.asarray(X, dtype=float),
                                                          float(max_diameter)))


def complete_linkage_groups_many(Xs: Sequence[np.ndarray], max_diameter: float,
                                 threads: int) -> list[list[np.ndarray]]:
    """:func:`complete_linkage_groups` of independent point sets (e.g. one per surface), on up
    to ``threads`` threads without the GIL."""
    labels = _core.grouping.complete_linkage_cut_many(
        [np.asarray(X, dtype=float) for X in Xs], float(max_diameter), int(threads))
    return [_groups_of(lab) for lab in labels]


def pairwise_distances(X: np.ndarray) -> np.ndarray:
    """Euclidean distance matrix (n, n) of the rows of X (Gram form; exact zeros on the
    diagonal, negatives from round-off clipped)."""
    X = np.asarray(X, dtype=float)
    sq = np.einsum("ij,ij->i", X, X)
    D2 = sq[:, None] + sq[None, :] - 2.0 * matmul_one_thread(X, X.T)
    np.fill_diagonal(D2, 0.0)
    return np.sqrt(np.maximum(D2, 0.0))


def dmax_order(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Members ordered by d_max (largest distance to the other members), ascending, and the
    pairwise distance matrix (n, n)."""
    D = pairwise_distances(X) if len(X) else np.zeros((0, 0))
    dmax = D.max(axis=1) if len(X) else np.zeros(0)
    return np.argsort(dmax, kind="stable"), D
