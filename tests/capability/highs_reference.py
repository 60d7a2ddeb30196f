"""Reference solves of the whole-body LPs with HiGHS, and KKT residuals of a primal–dual pair.

An LP is given as returned by ``ExactEvaluator.solve_one``: ``c`` (n,), ``A`` (m, n),
``row_lo``/``row_hi`` (m,), ``col_lo``/``col_hi`` (n,) — minimise cᵀx subject to
row_lo ≤ A x ≤ row_hi, col_lo ≤ x ≤ col_hi. Duals follow the kernel's (and HiGHS') sign
convention c − Aᵀy − z = 0: y_i ≥ 0 at row_lo, ≤ 0 at row_hi, z_j likewise for columns.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import highspy
import numpy as np


class StatusClass(enum.Enum):
    OPTIMAL = "optimal"
    CAPPED = "capped"          #: optimal with t at its column upper bound (t_max)
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    OTHER = "other"


@dataclass(frozen=True)
class ReferenceSolution:
    status: StatusClass
    objective: float      #: cᵀx (nan unless optimal)
    x: np.ndarray         #: (n,) (empty unless optimal)
    y: np.ndarray         #: (m,) row duals
    z: np.ndarray         #: (n,) reduced costs


def _is_capped(x_t: float, t_max: float) -> bool:
    return bool(np.isfinite(t_max) and x_t >= t_max - 1e-9 * (1.0 + abs(t_max)))


def solve_highs(lp: dict, *, directional: bool) -> ReferenceSolution:
    """Solve the LP with HiGHS: dual simplex at tight tolerances without presolve; when
    HiGHS ends with an undecided status ("Unknown" on a few infeasible reach LPs, or
    "unbounded or infeasible"), again with presolve, then with its interior-point solver."""
    for options in _ATTEMPTS:
        sol = _solve_highs_once(lp, directional, options)
        if sol.status != StatusClass.OTHER:
            return sol
    return sol


_ATTEMPTS = (
    {"presolve": "off", "solver": "simplex"},
    {"presolve": "on", "solver": "simplex"},
    {"presolve": "on", "solver": "ipm"},
)


def _solve_highs_once(lp: dict, directional: bool, options: dict) -> ReferenceSolution:
    A = np.asarray(lp["A"], dtype=float)
    m, n = A.shape
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    for key, value in options.items():
        h.setOptionValue(key, value)
    h.setOptionValue("primal_feasibility_tolerance", 1e-10)
    h.setOptionValue("dual_feasibility_tolerance", 1e-10)
    h.setOptionValue("random_seed", 0)
    # keep the tiny (≈1e-9) Jacobian entries of the data instead of dropping them
    h.setOptionValue("small_matrix_value", 1e-12)
    hlp = highspy.HighsLp()
    hlp.num_col_ = n
    hlp.num_row_ = m
    hlp.col_cost_ = np.asarray(lp["c"], dtype=float)
    hlp.col_lower_ = np.asarray(lp["col_lo"], dtype=float)
    hlp.col_upper_ = np.asarray(lp["col_hi"], dtype=float)
    hlp.row_lower_ = np.asarray(lp["row_lo"], dtype=float)
    hlp.row_upper_ = np.asarray(lp["row_hi"], dtype=float)
    # column-wise sparse storage
    starts, index, value = [0], [], []
    for j in range(n):
        nz = np.flatnonzero(A[:, j])
        index.extend(nz.tolist())
        value.extend(A[nz, j].tolist())
        starts.append(len(index))
    hlp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    hlp.a_matrix_.start_ = np.array(starts, dtype=np.int32)
    hlp.a_matrix_.index_ = np.array(index, dtype=np.int32)
    hlp.a_matrix_.value_ = np.array(value, dtype=float)
    hlp.a_matrix_.num_col_ = n
    hlp.a_matrix_.num_row_ = m
    status = h.passModel(hlp)
    if status == highspy.HighsStatus.kError:
        raise ValueError("HiGHS refused the LP data")
    h.run()
    ms = h.getModelStatus()
    if ms == highspy.HighsModelStatus.kOptimal:
        sol = h.getSolution()
        x = np.array(sol.col_value)
        y = np.array(sol.row_dual)
        z = np.array(sol.col_dual)
        capped = directional and _is_capped(x[-1], float(lp["col_hi"][-1]))
        return ReferenceSolution(StatusClass.CAPPED if capped else StatusClass.OPTIMAL,
                                 float(np.dot(lp["c"], x)), x, y, z)
    if ms == highspy.HighsModelStatus.kInfeasible:
        cls = StatusClass.INFEASIBLE
    elif ms == highspy.HighsModelStatus.kUnbounded:
        cls = StatusClass.UNBOUNDED
    else:
        cls = StatusClass.OTHER
    return ReferenceSolution(cls, float("nan"), np.empty(0), np.empty(0), np.empty(0))


@dataclass(frozen=True)
class KktResiduals:
    """Scaled KKT residuals of a pair (x, y, z); all ≥ 0, zero at an exact optimum.

    primal: max bound violation of rows (as a distance gap/‖a_i‖) and columns [x units];
    dual: max wrong-sign multiplier, |mult|·s/‖c‖_∞ (a sign that names a bound that is
    infinite counts whole); stationarity: ‖c − Aᵀy − z‖_∞ / ‖c‖_∞;
    complementarity: max |mult|·s/‖c‖_∞ · (distance to the bound its sign names);
    gap: |cᵀx − dual objective| / (1 + |cᵀx| + Σ|mult·bound|)."""

    primal: float
    dual: float
    stationarity: float
    complementarity: float
    gap: float


def kkt_residuals(lp: dict, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> KktResiduals:
    c = np.asarray(lp["c"], dtype=float)
    A = np.asarray(lp["A"], dtype=float)
    rl, rh = np.asarray(lp["row_lo"], dtype=float), np.asarray(lp["row_hi"], dtype=float)
    cl, ch = np.asarray(lp["col_lo"], dtype=float), np.asarray(lp["col_hi"], dtype=float)
    s = np.linalg.norm(A, axis=1)
    s = np.where(s > 0, s, 1.0)
    cn = max(float(np.max(np.abs(c))), 1e-300) if np.any(c) else 1.0
    ax = A @ x
    with np.errstate(invalid="ignore"):
        row_below = np.where(np.isfinite(rl), (rl - ax) / s, -np.inf)
        row_above = np.where(np.isfinite(rh), (ax - rh) / s, -np.inf)
        col_below = np.where(np.isfinite(cl), cl - x, -np.inf)
        col_above = np.where(np.isfinite(ch), x - ch, -np.inf)
    primal = max(0.0, float(np.max(np.concatenate([row_below, row_above, col_below, col_above]))))

    ys, zs = y * s / cn, z / cn
    # dual feasibility: a positive multiplier needs a finite lower bound, a negative one a
    # finite upper bound (sign-free when lo == hi).
    wrong = np.concatenate([
        np.where(np.isfinite(rl), 0.0, np.maximum(ys, 0.0)),
        np.where(np.isfinite(rh), 0.0, np.maximum(-ys, 0.0)),
        np.where(np.isfinite(cl), 0.0, np.maximum(zs, 0.0)),
        np.where(np.isfinite(ch), 0.0, np.maximum(-zs, 0.0)),
    ])
    dual = float(np.max(wrong)) if wrong.size else 0.0
    stationarity = float(np.max(np.abs(c - A.T @ y - z))) / cn

    def comp(mult_scaled, act, lo, hi, scale):
        with np.errstate(invalid="ignore"):
            d_lo = np.where(np.isfinite(lo), (act - lo) / scale, 0.0)
            d_hi = np.where(np.isfinite(hi), (hi - act) / scale, 0.0)
        return np.where(mult_scaled > 0, mult_scaled * np.abs(d_lo),
                        np.where(mult_scaled < 0, -mult_scaled * np.abs(d_hi), 0.0))

    cs = np.concatenate([comp(ys, ax, rl, rh, s), comp(zs, x, cl, ch, np.ones_like(x))])
    complementarity = float(np.max(cs)) if cs.size else 0.0
    # dual objective: Σ y_i·(bound named by its sign) + Σ z_j·(bound named by its sign)
    b_row = np.where(y > 0, np.where(np.isfinite(rl), rl, 0.0), np.where(np.isfinite(rh), rh, 0.0))
    b_col = np.where(z > 0, np.where(np.isfinite(cl), cl, 0.0), np.where(np.isfinite(ch), ch, 0.0))
    dual_obj = float(y @ b_row + z @ b_col)
    primal_obj = float(c @ x)
    size = 1.0 + abs(primal_obj) + float(np.abs(y) @ np.abs(b_row) + np.abs(z) @ np.abs(b_col))
    gap = abs(primal_obj - dual_obj) / size
    return KktResiduals(primal, dual, stationarity, complementarity, gap)
