"""The dense LP kernel (``ctcs._core.lp``) against HiGHS, by KKT residuals, on the target shapes.

Every optimal solve is accepted by its optimality residuals (primal feasibility, dual feasibility,
stationarity c - A^T y - z = 0, complementary slackness), not by matching a stored answer; the
status and the optimal value are cross-checked with HiGHS (an independent simplex).
"""

from __future__ import annotations

import numpy as np
import pytest

from ctcs._core import lp
from random_lps import directional_family, highs_solve, random_lp

INF = np.inf
KKT_TOL = 1e-8  # scaled residuals, see kkt_residuals
OBJ_RTOL = 1e-7


def kkt_residuals(c, A, row_lo, row_hi, col_lo, col_hi, res) -> dict[str, float]:
    """Scaled KKT residuals of an optimal (x, y, z) under the kernel's convention.

    Rows are measured as distances (divided by |a_i|_2), multipliers relative to |c|_inf, and
    primal quantities relative to max(1, |x|_inf).
    """
    x, y, z = res.x, res.y, res.z
    ax = A @ x
    s = np.linalg.norm(A, axis=1)
    s[s == 0] = 1.0
    xs = max(1.0, float(np.abs(x).max(initial=0.0)))
    cn = max(1.0, float(np.abs(c).max(initial=0.0)))
    primal = max(
        float((np.maximum(row_lo - ax, 0) / s).max(initial=0.0)),
        float((np.maximum(ax - row_hi, 0) / s).max(initial=0.0)),
        float(np.maximum(col_lo - x, 0).max(initial=0.0)),
        float(np.maximum(x - col_hi, 0).max(initial=0.0)),
    ) / xs
    station = float(np.abs(c - A.T @ y - z).max(initial=0.0)) / cn

    def dual_and_comp(mult, act, lo, hi, scale):
        pos, neg = np.maximum(mult, 0.0), np.maximum(-mult, 0.0)
        # a positive multiplier needs a finite lower bound, a negative one a finite upper bound
        dual = np.where(np.isinf(lo), pos, 0.0) + np.where(np.isinf(hi), neg, 0.0)
        gap_lo = np.where(pos > 0, act - np.where(np.isinf(lo), act, lo), 0.0)
        gap_hi = np.where(neg > 0, np.where(np.isinf(hi), act, hi) - act, 0.0)
        comp = pos * np.abs(gap_lo) + neg * np.abs(gap_hi)
        return float((dual * scale).max(initial=0.0)) / cn, float(comp.max(initial=0.0)) / (cn * xs)

    d_row, c_row = dual_and_comp(y, ax, row_lo, row_hi, s)
    d_col, c_col = dual_and_comp(z, x, col_lo, col_hi, np.ones_like(x))
    return {"primal": primal, "stationarity": station, "dual": max(d_row, d_col),
            "complementarity": max(c_row, c_col)}


def assert_kkt(problem, res, tol=KKT_TOL):
    r = kkt_residuals(*problem, res)
    assert max(r.values()) <= tol, r


def assert_matches_highs(problem, res, what="", known=None):
    """Status and optimum as HiGHS; KKT of the kernel's pair. ``known``: the status the LP has by
    construction, used only when HiGHS itself ends without a verdict (it happens, rarely)."""
    hs = highs_solve(*problem)
    if hs[0] == "other" and known is not None:
        assert res.status == known, f"{what}: kernel {res.status}, by construction {known}"
        return hs
    assert res.status == hs[0], f"{what}: kernel {res.status}, HiGHS {hs[0]}"
    if hs[0] == "optimal":
        assert abs(res.objective - hs[1]) <= OBJ_RTOL * max(1.0, abs(hs[1])), (what, res.objective, hs[1])
        assert_kkt(problem, res)
    if hs[0] == "unbounded":
        assert_ray(problem, res)
    return hs


def assert_ray(problem, res):
    c, A, row_lo, row_hi, col_lo, col_hi = problem
    d = res.ray
    assert np.abs(d).max() == pytest.approx(1.0)
    assert c @ d < 0
    ad = A @ d
    tol = 1e-9 * np.linalg.norm(A, axis=1).clip(1.0)
    assert np.all(ad[np.isfinite(row_hi)] <= tol[np.isfinite(row_hi)])
    assert np.all(ad[np.isfinite(row_lo)] >= -tol[np.isfinite(row_lo)])
    assert np.all(d[np.isfinite(col_hi)] <= 1e-9)
    assert np.all(d[np.isfinite(col_lo)] >= -1e-9)


# ----------------------------------------------------------------------------- random LPs

def test_random_lps_match_highs():
    """2000 random LPs of the reduced whole-body shapes: feasible, infeasible and unbounded ones."""
    rng = np.random.default_rng(7)
    seen = {"optimal": 0, "infeasible": 0, "unbounded": 0}
    highs_undecided = 0
    for t in range(2000):
        kind = ("feasible", "feasible", "infeasible", "unbounded")[t % 4]
        n = int(rng.integers(15, 46))
        m_eq = int(rng.integers(6, 13))
        m_in = int(rng.integers(30, 201))
        problem = random_lp(rng, n, m_eq, m_in, kind=kind, free_cols=int(rng.integers(0, 4)))
        res = lp.solve(*problem)
        known = "infeasible" if kind == "infeasible" else None
        hs = assert_matches_highs(problem, res, f"LP {t} ({kind}, n={n}, m={m_eq}+{m_in})", known)
        highs_undecided += hs[0] == "other"
        seen[res.status] += 1
    assert min(seen.values()) >= 300, seen
    assert highs_undecided <= 5


def test_portable_and_vector_kernels_agree():
    rng = np.random.default_rng(8)
    portable = lp.LpSettings()
    portable.portable_kernels = True
    assert lp.Solver(4, 4, portable).kernel_name == "generic"
    for t in range(150):
        problem = random_lp(rng, 30, 8, 120, kind=("feasible", "infeasible", "unbounded")[t % 3])
        a = lp.solve(*problem)
        b = lp.solve(*problem, settings=portable)
        assert a.status == b.status
        if a.status == "optimal":
            assert b.objective == pytest.approx(a.objective, rel=1e-9, abs=1e-9)
            assert_kkt(problem, b)


def test_lazy_and_full_ratio_tests_agree():
    """Phase 2's two ratio tests (every row, or only the rows that can block) take the same
    pivots up to rounding: same statuses and optima, each accepted by its own KKT residuals, cold
    and warm-started, on both sides of the default size switch."""
    assert lp.LpSettings().lazy_rows_min_rows > 110  # the whole-body LPs use the full test
    lazy, full = lp.LpSettings(), lp.LpSettings()
    lazy.lazy_rows_min_rows = 0
    full.lazy_rows_min_rows = 10**9
    rng = np.random.default_rng(18)
    for t in range(160):
        m_in = (40, 120, 300)[t % 3]
        problem = random_lp(rng, 30, 8, m_in, kind=("feasible", "infeasible", "unbounded")[t % 4 % 3])
        a = lp.solve(*problem, settings=lazy)
        b = lp.solve(*problem, settings=full)
        assert a.status == b.status, (t, a.status, b.status)
        if t % 8 == 0:
            assert_matches_highs(problem, b, f"LP {t} (full)")
        if a.status == "optimal":
            assert b.objective == pytest.approx(a.objective, rel=1e-9, abs=1e-9)
            assert_kkt(problem, a)
            assert_kkt(problem, b)
    for _ in range(6):
        fam = directional_family(rng, m_in=250)
        base = lp.solve(*fam.base)
        for v in range(len(fam.t_columns)):
            problem = fam.variant(v)
            a = lp.solve(*problem, basis=base.basis, settings=lazy)
            b = lp.solve(*problem, basis=base.basis, settings=full)
            assert a.status == b.status == "optimal"
            assert b.objective == pytest.approx(a.objective, rel=1e-9, abs=1e-9)
            assert_kkt(problem, a)
            assert_kkt(problem, b)


# ----------------------------------------------------------------------------- warm starts

def test_warm_started_directional_sequences_match_cold_solves_with_fewer_iterations():
    rng = np.random.default_rng(9)
    cold_its, prev_its, base_its = [], [], []
    for _ in range(25):
        fam = directional_family(rng)
        base = lp.solve(*fam.base)
        assert base.status == "optimal"
        assert_kkt(fam.base, base)
        solver = lp.Solver(30, 128)
        prev = base
        for v in range(len(fam.t_columns)):
            problem = fam.variant(v)
            cold = lp.solve(*problem)
            from_prev = solver.solve(*problem, basis=prev)
            from_base = lp.solve(*problem, basis=base.basis)
            assert cold.status == from_prev.status == from_base.status == "optimal"
            for r in (from_prev, from_base):
                assert r.objective == pytest.approx(cold.objective, rel=1e-9, abs=1e-9)
                assert_kkt(problem, r)
            cold_its.append(cold.iterations)
            prev_its.append(from_prev.iterations)
            base_its.append(from_base.iterations)
            prev = from_prev
    assert np.mean(prev_its) < 0.8 * np.mean(cold_its), (np.mean(prev_its), np.mean(cold_its))
    assert np.mean(base_its) < 0.7 * np.mean(cold_its), (np.mean(base_its), np.mean(cold_its))


def test_warm_start_from_a_random_or_malformed_basis_is_repaired():
    rng = np.random.default_rng(10)
    for t in range(100):
        problem = random_lp(rng, 25, 7, 60, kind=("feasible", "infeasible", "unbounded")[t % 3])
        n, m = problem[1].shape[1], problem[1].shape[0]
        # any statuses at all: wrong counts, statuses naming infinite bounds, singular sets
        col = rng.integers(0, 4, n).astype(np.int8)
        row = rng.integers(0, 4, m).astype(np.int8)
        res = lp.solve(*problem, basis=(col, row))
        assert res.warm_started
        assert_matches_highs(problem, res, f"LP {t}")
        assert int((res.col_status == lp.BASIS_BASIC).sum() + (res.row_status == lp.BASIS_BASIC).sum()) == m


def test_batch_matches_single_solves_and_threads_agree():
    rng = np.random.default_rng(11)
    fams = [directional_family(rng) for _ in range(12)]
    stack = [np.stack([f.base[i] for f in fams]) for i in range(6)]
    V = len(fams[0].t_columns)
    n = stack[0].shape[1]
    vc = np.stack([np.tile(f.c_dir, (V, 1)) for f in fams])
    vcol = np.stack([f.t_columns for f in fams])
    out1 = lp.solve_batch(*stack, variant_c=vc, variant_col=n - 1, variant_col_values=vcol, threads=1)
    out2 = lp.solve_batch(*stack, variant_c=vc, variant_col=n - 1, variant_col_values=vcol, threads=2)
    for name in ("status", "objective", "x", "y", "z", "iterations", "col_status", "row_status"):
        np.testing.assert_array_equal(getattr(out1, name), getattr(out2, name), err_msg=name)
    assert out1.status.shape == (12, V + 1)
    assert set(out1.status_names()) == {"optimal"}
    for p, fam in enumerate(fams):
        assert out1.objective[p, 0] == pytest.approx(lp.solve(*fam.base).objective, abs=1e-12)
        for v in range(V):
            single = lp.solve(*fam.variant(v))
            assert out1.objective[p, v + 1] == pytest.approx(single.objective, rel=1e-9, abs=1e-9)
    base = lp.solve_batch(*stack, variant_c=vc, variant_col=n - 1, variant_col_values=vcol,
                          warm_start="base", threads=2)
    cold = lp.solve_batch(*stack, variant_c=vc, variant_col=n - 1, variant_col_values=vcol,
                          warm_start="none", threads=2)
    np.testing.assert_allclose(base.objective, cold.objective, rtol=1e-9, atol=1e-9)
    assert base.iterations[:, 1:].mean() < cold.iterations[:, 1:].mean()


# ----------------------------------------------------------------------------- degeneracy and ties

def test_degenerate_vertices_and_ties_match_highs():
    rng = np.random.default_rng(12)
    for t in range(200):
        n, m = 20, 60
        x0 = rng.integers(-2, 3, n).astype(float)
        A = rng.integers(-2, 3, (m, n)).astype(float)  # small integers: many exact ties
        ax = A @ x0
        row_hi = ax + rng.integers(0, 2, m)  # about half the rows pass through x0
        row_lo = np.full(m, -INF)
        dup = rng.choice(m, 10, replace=False)
        A[dup[:5]] = A[dup[5:]]  # duplicated rows
        row_hi[dup[:5]] = row_hi[dup[5:]]
        col_lo, col_hi = x0 - rng.integers(0, 2, n), x0 + rng.integers(0, 2, n) + 0.0
        c = rng.integers(-3, 4, n).astype(float)
        problem = (c, A, row_lo, row_hi, col_lo, col_hi)
        assert_matches_highs(problem, lp.solve(*problem), f"degenerate LP {t}")


def test_epsilon_secondary_cost_is_resolved_from_a_wrong_warm_start():
    # max t s.t. f1 + f2 - t = 0, f in [0, 100], t <= 50; secondary cost eps (f1 + 2 f2)
    eps = 1e-6
    c = np.array([eps, 2 * eps, -1.0])
    A = np.array([[1.0, 1.0, -1.0]])
    problem = (c, A, np.zeros(1), np.zeros(1), np.zeros(3), np.array([100.0, 100.0, 50.0]))
    wrong = (np.array([lp.BASIS_LOWER, lp.BASIS_BASIC, lp.BASIS_UPPER], np.int8),
             np.array([lp.BASIS_LOWER], np.int8))  # carries the load on f2
    for basis in (None, wrong):
        res = lp.solve(*problem, basis=basis)
        assert res.status == "optimal"
        np.testing.assert_allclose(res.x, [50.0, 0.0, 50.0], atol=1e-12)
        assert res.dual_margin == pytest.approx(eps, rel=1e-6)  # |z_f2| = eps, relative to |c| = 1
        assert_kkt(problem, res)


def test_epsilon_secondary_costs_on_directional_lps():
    """Force splits made interchangeable (duplicated force columns, twice the secondary cost):
    without eps every optimum is dual degenerate (margin 0); with eps = 1e-6 per force the
    kernel finds HiGHS' t and the smallest force sum, and every optimum has dual margin ~eps."""
    rng = np.random.default_rng(13)
    dup = np.arange(8)

    def split(problem):
        c, A, rl, rh, cl, ch = problem
        return (np.concatenate([c, 2 * c[dup]]), np.hstack([A, A[:, dup]]), rl, rh,
                np.concatenate([cl, cl[dup]]), np.concatenate([ch, ch[dup]]))

    margins = {0.0: [], 1e-6: []}
    for _ in range(12):
        seed = int(rng.integers(1 << 30))
        for eps in (0.0, 1e-6):
            fam = directional_family(np.random.default_rng(seed), eps=eps)
            forces = np.concatenate([fam.c_dir > 0, np.ones(len(dup), bool)])
            base = lp.solve(*split(fam.base))
            for v in range(0, len(fam.t_columns), 3):
                problem = split(fam.variant(v))
                res = lp.solve(*problem, basis=base)
                hs = assert_matches_highs(problem, res, "directional")
                margins[eps].append(res.dual_margin)
                if eps:
                    assert res.x[fam.t_col] == pytest.approx(hs[2][fam.t_col], rel=1e-9, abs=1e-9)
                    assert res.x[forces].sum() <= hs[2][forces].sum() * (1 + 1e-9) + 1e-9
    assert max(margins[0.0]) <= 1e-12
    assert min(margins[1e-6]) >= 0.5e-6  # eps / |c|_inf, not swallowed by the dual tolerance


# ----------------------------------------------------------------------------- special structure

def test_free_variables_and_equality_only_lps():
    rng = np.random.default_rng(14)
    for t in range(60):
        n, m = 12, 5
        A = rng.standard_normal((m, n))
        b = A @ rng.standard_normal(n)
        free = (np.full(n, -INF), np.full(n, INF))
        # c in the row space: every feasible point is optimal; otherwise unbounded
        c = A.T @ rng.standard_normal(m) if t % 2 == 0 else rng.standard_normal(n)
        problem = (c, A, b, b, *free)
        res = lp.solve(*problem)
        assert res.status == ("optimal" if t % 2 == 0 else "unbounded")
        assert_matches_highs(problem, res, "equality only")
        if res.status == "optimal":
            assert res.dual_margin <= 1e-9  # free nonbasic columns: the optimum is not a vertex
    # square system: unique solution
    A = rng.standard_normal((6, 6))
    x = rng.standard_normal(6)
    res = lp.solve(np.zeros(6), A, A @ x, A @ x, np.full(6, -INF), np.full(6, INF))
    np.testing.assert_allclose(res.x, x, atol=1e-10)
    # free columns held by inequalities
    problem = (np.array([1.0, 1.0]), np.array([[1.0, -1.0], [1.0, 1.0], [1.0, 3.0]]),
               np.array([-1.0, 1.0, -INF]), np.array([INF, INF, 4.0]), np.full(2, -INF), np.full(2, INF))
    assert_matches_highs(problem, lp.solve(*problem), "free columns")
    # no rows at all
    res = lp.solve(np.array([1.0, -1.0]), np.zeros((0, 2)), np.zeros(0), np.zeros(0),
                   np.array([0.0, -1.0]), np.array([1.0, 2.0]))
    assert res.status == "optimal"
    np.testing.assert_array_equal(res.x, [0.0, 2.0])


@pytest.mark.parametrize("gap, status", [(1e-6, "infeasible"), (1e-4, "infeasible"), (1e-12, "optimal")])
def test_empty_feasible_region_by_a_hair(gap, status):
    # x1 + x2 >= 1 + gap with x in [0, 0.5]^2
    problem = (np.array([1.0, 1.0]), np.array([[1.0, 1.0]]), np.array([1.0 + gap]), np.array([INF]),
               np.zeros(2), np.full(2, 0.5))
    res = lp.solve(*problem)
    assert res.status == status
    assert_matches_highs(problem, res, "hair")


def test_random_infeasible_lps_by_a_hair():
    rng = np.random.default_rng(15)
    for t in range(60):
        problem = random_lp(rng, 30, 8, 120, kind="infeasible", gap=1e-6)
        assert_matches_highs(problem, lp.solve(*problem), f"LP {t}")


def test_margins_are_exact_on_a_small_lp_and_zero_when_degenerate():
    # min -x - 2y, x + y <= 1.5, x, y in [0, 1]: vertex (0.5, 1), nondegenerate
    A = np.array([[1.0, 1.0]])
    lo, hi = np.zeros(2), np.ones(2)
    res = lp.solve(np.array([-1.0, -2.0]), A, np.array([-INF]), np.array([1.5]), lo, hi)
    np.testing.assert_allclose(res.x, [0.5, 1.0])
    np.testing.assert_allclose(res.y, [-1.0])
    np.testing.assert_allclose(res.z, [0.0, -1.0])
    assert res.primal_margin == pytest.approx(0.5)  # x is 0.5 from both bounds
    assert res.dual_margin == pytest.approx(0.5)  # |z_y| / |c|_inf; |y_row| |a|_2 / |c| = 0.707
    assert res.margin == pytest.approx(0.5)
    assert list(res.col_status) == [lp.BASIS_BASIC, lp.BASIS_UPPER]
    assert list(res.row_status) == [lp.BASIS_UPPER]
    # primal degenerate: x + y <= 1 passes through the vertex (0, 1) with three active constraints
    res = lp.solve(np.array([-1.0, -2.0]), A, np.array([-INF]), np.array([1.0]), lo, hi)
    np.testing.assert_allclose(res.x, [0.0, 1.0])
    assert res.margin <= 1e-12
    # dual degenerate: the cost is parallel to the row, the optimum is an edge
    res = lp.solve(np.array([-1.0, -1.0]), A, np.array([-INF]), np.array([1.5]), lo, hi)
    assert res.objective == pytest.approx(-1.5)
    assert res.dual_margin <= 1e-12
    # nearly degenerate: the margin is reported, not rounded away
    res = lp.solve(np.array([-1.0, -2.0]), A, np.array([-INF]), np.array([1.0 + 1e-7]), lo, hi)
    assert res.primal_margin == pytest.approx(1e-7, rel=1e-6)


def test_iteration_limit_is_a_status():
    rng = np.random.default_rng(16)
    settings = lp.LpSettings()
    settings.max_iterations = 2
    res = lp.solve(*random_lp(rng, 30, 8, 120), settings=settings)
    assert res.status == "iteration_limit"
    assert res.iterations == 2


def test_result_arrays_and_basis_round_trip():
    rng = np.random.default_rng(17)
    problem = random_lp(rng, 20, 6, 40)
    res = lp.solve(*problem)
    assert res.x.shape == (20,) and res.z.shape == (20,) and res.ray.shape == (20,)
    assert res.y.shape == (46,) and res.row_activity.shape == (46,)
    np.testing.assert_allclose(res.row_activity, problem[1] @ res.x, atol=1e-9)
    basis = lp.LpBasis(res.col_status, res.row_status)
    for warm in (res, res.basis, basis, (res.col_status, res.row_status)):
        again = lp.solve(*problem, basis=warm)
        assert again.iterations == 0
        assert again.objective == pytest.approx(res.objective, rel=1e-12)


# ----------------------------------------------------------------------------- bad input

def _ok():
    return (np.array([1.0, 2.0]), np.array([[1.0, 1.0]]), np.array([1.0]), np.array([INF]),
            np.zeros(2), np.ones(2))


@pytest.mark.parametrize("index, value, match", [
    (0, np.ones((2, 1)), "c must be 1-D"),
    (1, np.ones((1, 3)), "A must have shape"),
    (1, np.ones(2), "A must be 2-D"),
    (2, np.ones(2), "row_lo must have shape"),
    (5, np.ones(3), "col_hi must have shape"),
    (0, np.array([np.nan, 1.0]), "not finite"),
    (1, np.array([[1.0, np.nan]]), "not finite"),
    (3, np.array([np.nan]), "NaN"),
    (4, np.array([0.0, 2.0]), "lower bound .* > upper bound"),
    (2, np.array([INF]), "lower bound is \\+inf"),
    (3, np.array([-INF]), "lower bound .* > upper bound|upper bound is -inf"),
])
def test_bad_input_raises_value_error(index, value, match):
    args = list(_ok())
    args[index] = value
    with pytest.raises(ValueError, match=match):
        lp.solve(*args)


def test_bad_basis_and_batch_input_raise_value_error():
    args = _ok()
    with pytest.raises(ValueError, match="col_status"):
        lp.solve(*args, basis=(np.zeros(3, np.int8), np.zeros(1, np.int8)))
    with pytest.raises(ValueError, match="0..3"):
        lp.solve(*args, basis=(np.array([5, 1], np.int8), np.zeros(1, np.int8)))
    stack = [np.stack([a, a]) for a in args]
    with pytest.raises(ValueError, match="warm_start"):
        lp.solve_batch(*stack, warm_start="sideways")
    with pytest.raises(ValueError, match="c must have shape"):
        lp.solve_batch(stack[0][:1], *stack[1:])
    bad = [s.copy() for s in stack]
    bad[1][1, 0, 0] = np.nan
    with pytest.raises(ValueError, match="problem 1"):
        lp.solve_batch(*bad)
    with pytest.raises(ValueError, match="variant_col"):
        lp.solve_batch(*stack, variant_col_values=np.zeros((2, 3, 1)), variant_col=5)
    with pytest.raises(ValueError, match="capacity"):
        lp.Solver(1, 1).solve(*args)
