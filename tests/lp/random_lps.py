"""Random LPs of the whole-body LP's reduced shape (SPEC §5), for the LP kernel tests and benchmark.

Every LP is ``(c, A, row_lo, row_hi, col_lo, col_hi)`` with A (m, n) row-major, equality rows
first. Generators are seeded by the caller's ``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INF = np.inf


@dataclass(frozen=True)
class DirectionalFamily:
    """A feasibility LP (c = 0) and directional LPs that differ from it in c and in column ``t_col``.

    base: the feasibility LP (t's column is zero). t_columns: (V, m) the column of t in variant v
    (the direction);
    c_dir: (n,) objective of every variant: maximise t plus eps * (sum of the force columns).
    """

    base: tuple
    t_col: int
    t_columns: np.ndarray
    c_dir: np.ndarray

    def variant(self, v: int) -> tuple:
        c, A, rl, rh, cl, ch = self.base
        A = A.copy()
        A[:, self.t_col] = self.t_columns[v]
        return self.c_dir.copy(), A, rl, rh, cl, ch


def random_lp(rng: np.random.Generator, n: int = 30, m_eq: int = 8, m_in: int = 120,
              kind: str = "feasible", gap: float = 0.5, free_cols: int = 2) -> tuple:
    """A dense random LP of the target shape.

    kind: "feasible" (bounded: every column boxed or bounded on the side its cost pushes to),
    "infeasible" (an added row contradicts a positive combination of rows by ``gap``), or
    "unbounded" (feasible, with a recession direction r: A_eq r = 0, rows and bounds admit r,
    c^T r < 0).
    """
    x0 = rng.uniform(-1.0, 1.0, n)
    row_scale = 10.0 ** rng.uniform(-1.0, 1.0, m_eq + m_in)
    A = rng.standard_normal((m_eq + m_in, n)) * row_scale[:, None]
    # a share of exact zeros, as in the real (partly sparse) rows
    A[rng.random(A.shape) < 0.3] = 0.0
    col_lo = x0 - rng.uniform(0.1, 2.0, n)
    col_hi = x0 + rng.uniform(0.1, 2.0, n)
    c = rng.standard_normal(n)
    free = rng.choice(n, size=min(free_cols, n), replace=False)
    one_sided = rng.choice(np.setdiff1d(np.arange(n), free), size=n // 5, replace=False)
    col_lo[free], col_hi[free] = -INF, INF
    for j in one_sided:  # keep the side the cost pushes towards
        if c[j] > 0:
            col_hi[j] = INF
        else:
            col_lo[j] = -INF
    if kind == "unbounded":
        r = rng.standard_normal(n)
        # r in the null space of the equality rows
        q, _ = np.linalg.qr(A[:m_eq].T, mode="complete")
        r = q[:, m_eq:] @ rng.standard_normal(n - m_eq)
        r /= np.abs(r).max()
        # open the bounds r moves towards, and make c^T r < 0
        col_hi[r > 0] = INF
        col_lo[r < 0] = -INF
        c -= (c @ r + 1.0) * r / (r @ r)
    ax = A @ x0
    row_lo = np.full(m_eq + m_in, -INF)
    row_hi = np.full(m_eq + m_in, INF)
    row_lo[:m_eq] = row_hi[:m_eq] = ax[:m_eq]
    slack = rng.exponential(1.0, m_in) * row_scale[m_eq:]
    wide = rng.random(m_in) < 0.5  # many rows far from active
    slack[wide] *= 20.0
    kinds = rng.random(m_in)
    ai = A[m_eq:]
    if kind == "unbounded":
        ar = ai @ r
        upper = ar <= 0  # rows the ray never violates
        row_hi[m_eq:][upper] = (ax[m_eq:] + slack)[upper]
        row_lo[m_eq:][~upper] = (ax[m_eq:] - slack)[~upper]
    else:
        up = kinds < 0.7
        lo_only = (kinds >= 0.7) & (kinds < 0.85)
        ranged = kinds >= 0.85
        row_hi[m_eq:][up | ranged] = (ax[m_eq:] + slack)[up | ranged]
        row_lo[m_eq:][lo_only | ranged] = (ax[m_eq:] - slack)[lo_only | ranged]
        row_lo[m_eq:][ranged] = (ax[m_eq:] - 0.5 * slack)[ranged]
    if kind == "infeasible":
        ups = np.flatnonzero(np.isfinite(row_hi[m_eq:])) + m_eq
        pick = rng.choice(ups, size=min(4, len(ups)), replace=False)
        w = rng.uniform(0.5, 1.5, len(pick))
        a_new = w @ A[pick]
        implied = w @ row_hi[pick]
        A = np.vstack([A, a_new])
        row_lo = np.append(row_lo, implied + gap * np.abs(implied).clip(1.0))
        row_hi = np.append(row_hi, INF)
    return c, A, row_lo, row_hi, col_lo, col_hi


def directional_family(rng: np.random.Generator, n: int = 30, m_eq: int = 8, m_in: int = 120,
                       num_dirs: int = 12, eps: float = 1e-6, t_max: float = 1e3) -> DirectionalFamily:
    """A SPEC §5-like family: forces in [0, 300] N, bounded 'motion' columns, a few free columns,
    t in [0, t_max] (the last column). Directions come in +- pairs (wrench +-e_j)."""
    t = n - 1
    n_force = (2 * (n - 1)) // 3
    n_free = 3
    force = np.arange(n_force)
    x0 = np.zeros(n)
    x0[force] = rng.uniform(10.0, 80.0, n_force)
    col_lo = np.full(n, -3.0)
    col_hi = np.full(n, 3.0)
    col_lo[force], col_hi[force] = 0.0, 300.0
    x0[n_force:t] = rng.uniform(-1.0, 1.0, t - n_force)
    free = np.arange(t - n_free, t)
    col_lo[free], col_hi[free] = -INF, INF
    col_lo[t], col_hi[t] = 0.0, t_max
    m = m_eq + m_in
    A = np.zeros((m, n))
    A[:m_eq, :t] = rng.standard_normal((m_eq, t))
    # inequality rows: friction-pyramid-like rows on the forces and torque-like rows on all
    n_fric = min(m_in // 2, n_force * 2)
    for i in range(n_fric):
        f = rng.choice(n_force, size=3, replace=False)
        A[m_eq + i, f] = [1.0, -0.6, rng.uniform(-0.6, 0.6)]
    A[m_eq + n_fric:, :t] = rng.standard_normal((m_in - n_fric, t)) * (rng.random((m_in - n_fric, t)) < 0.5)
    ax = A @ x0
    row_lo = np.full(m, -INF)
    row_hi = np.full(m, INF)
    row_lo[:m_eq] = row_hi[:m_eq] = ax[:m_eq]
    slack = rng.exponential(1.0, m_in) * np.maximum(1.0, np.abs(ax[m_eq:]))
    slack[rng.random(m_in) < 0.6] *= 50.0  # most rows are never active
    row_hi[m_eq:] = ax[m_eq:] + slack
    cols = []
    for _ in range(num_dirs // 2):
        d = np.zeros(m)
        d[:m_eq] = rng.standard_normal(m_eq) * 5.0
        mask = rng.random(m_in) < 0.3
        d[m_eq:][mask] = rng.standard_normal(mask.sum())
        cols += [d, -d]
    t_columns = np.array(cols[:num_dirs])
    c_dir = np.zeros(n)
    c_dir[t] = -1.0
    c_dir[force] = eps
    # the feasibility LP has no t (SPEC §5): a zero column, so t stays nonbasic at 0 and every
    # directional LP warm-started from it starts primal feasible
    A_base = A.copy()
    A_base[:, t] = 0.0
    base = (np.zeros(n), A_base, row_lo, row_hi, col_lo, col_hi)
    return DirectionalFamily(base=base, t_col=t, t_columns=t_columns, c_dir=c_dir)


def highs_solve(c, A, row_lo, row_hi, col_lo, col_hi, highspy_module=None, tol: float = 1e-9):
    """Reference solve with HiGHS (simplex, no presolve, tight tolerances).

    Returns (status, objective, x, y, z, basis_cols, basis_rows, iterations) with status one of
    "optimal", "infeasible", "unbounded", "other" and HiGHS' sign convention (c - A^T y - z = 0).
    """
    import highspy

    m, n = A.shape
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("presolve", "off")
    h.setOptionValue("solver", "simplex")
    h.setOptionValue("primal_feasibility_tolerance", tol)
    h.setOptionValue("dual_feasibility_tolerance", tol / 10)
    lp = highspy.HighsLp()
    lp.num_col_ = n
    lp.num_row_ = m
    lp.col_cost_ = np.asarray(c, float)
    lp.col_lower_ = np.asarray(col_lo, float)
    lp.col_upper_ = np.asarray(col_hi, float)
    lp.row_lower_ = np.asarray(row_lo, float)
    lp.row_upper_ = np.asarray(row_hi, float)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_ = np.arange(0, m * n + 1, n, dtype=np.int32)
    lp.a_matrix_.index_ = np.tile(np.arange(n, dtype=np.int32), m)
    lp.a_matrix_.value_ = np.ascontiguousarray(A, float).ravel()
    h.passModel(lp)
    h.run()
    st = h.getModelStatus()
    names = {
        highspy.HighsModelStatus.kOptimal: "optimal",
        highspy.HighsModelStatus.kInfeasible: "infeasible",
        highspy.HighsModelStatus.kUnbounded: "unbounded",
    }
    status = names.get(st, "other")
    sol = h.getSolution()
    info = h.getInfo()
    return (status, info.objective_function_value, np.array(sol.col_value), np.array(sol.row_dual),
            np.array(sol.col_dual), None, None, info.simplex_iteration_count)
