"""The whole-body LPs solved by the kernel against HiGHS, and the KKT residuals of the pair.

A few hundred real LPs (SPEC §5): hand-made candidates against a wall, tables and rails;
sticking and walking presets in several directions plus an overload; both trot phases; with
the support and ground-only; every LP kind (T1, wrench, reach, mobility). For each LP the
data returned by ``solve_one`` are re-solved with HiGHS (an independent simplex) and:

* the status class agrees (optimal / capped = optimal with t at its column upper bound /
  infeasible / unbounded);
* the optimal values cᵀx agree to 1e-7 relative (1e-9 absolute floor);
* the returned pair (x, y, z) satisfies the KKT conditions of that LP: primal feasibility,
  the sign of every multiplier matching the bound it is active at, stationarity
  c − Aᵀy − z = 0, complementary slackness and a zero duality gap.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np
import pytest
from highs_reference import ReferenceSolution, StatusClass, kkt_residuals, solve_highs

from ctcs.capability import EvalStatus, LpKind, LpSpec
from ctcs.selection.context import Condition, make_candidates
from ctcs.task import TaskSpec, preset

_PRESETS = (
    "paper/sticking/0/10",    # +x
    "paper/sticking/4/60",    # +z, heavy
    "paper/sticking/9/30",    # diagonal
    "paper/walking/0/20",
    "paper/walking/11/40",
)
#: Kernel status → status class of the reference.
_CLASS = {
    EvalStatus.OPTIMAL: StatusClass.OPTIMAL,
    EvalStatus.CAPPED: StatusClass.CAPPED,
    EvalStatus.INFEASIBLE: StatusClass.INFEASIBLE,
    EvalStatus.UNBOUNDED: StatusClass.UNBOUNDED,
}
VALUE_RTOL, VALUE_ATOL = 1e-7, 1e-9
#: Statuses without an LP to compare (decided before the solve).
_NO_LP = {EvalStatus.INFEASIBLE_AT_ASSEMBLY, EvalStatus.INVALID_DATA}


@dataclass(frozen=True)
class LpCase:
    label: str
    spec: LpSpec
    ground_only: bool
    status: EvalStatus
    lp: dict
    ref: ReferenceSolution | None    #: None when no LP was solved (_NO_LP)


def _tasks() -> list[TaskSpec]:
    overload = TaskSpec(mode="sticking", ee_wrench=[400.0, 0, 0, 0, 0, 0], name="overload")
    return [preset(p) for p in _PRESETS] + [overload]


@pytest.fixture(scope="module")
def lp_cases(evaluator, candidates) -> tuple[LpCase, ...]:
    rng = np.random.default_rng(1234)
    out = []
    for cand in candidates[:4]:
        for task in _tasks():
            for phase in range(len(task.phases)):
                for spec in evaluator.specs(task.walking):
                    for ground_only in (False, True):
                        # a deterministic ~60 % subset keeps the module fast
                        if spec.kind != LpKind.FEASIBILITY and rng.random() > 0.6:
                            continue
                        r = evaluator.solve_one(task, cand.q, cand.surface_index, phase, spec,
                                                ground_only=ground_only)
                        st = EvalStatus(r["status"])
                        ref = None
                        if st not in _NO_LP:
                            ref = solve_highs(r, directional=spec.kind != LpKind.FEASIBILITY)
                        label = (f"{cand.name}|{task.name}|phase{phase}|{spec.label}"
                                 f"|{'ground' if ground_only else 'support'}")
                        out.append(LpCase(label, spec, ground_only, st, r, ref))
    return tuple(out)


def test_cases_cover_the_lp_set(lp_cases):
    """Hundreds of LPs, every kind, both phases, both support settings, some infeasible."""
    assert len(lp_cases) >= 300
    kinds = collections.Counter(c.spec.kind for c in lp_cases)
    assert set(kinds) == set(LpKind), kinds
    statuses = collections.Counter(c.status for c in lp_cases)
    assert statuses[EvalStatus.OPTIMAL] >= 100, statuses
    assert statuses[EvalStatus.INFEASIBLE] >= 10, statuses
    assert statuses[EvalStatus.CAPPED] >= 1, statuses
    assert {c.ground_only for c in lp_cases} == {False, True}
    assert any("phase1" in c.label for c in lp_cases)


def test_status_class_matches_highs(lp_cases):
    mismatches = [
        (c.label, c.status.name, c.ref.status.value)
        for c in lp_cases
        if c.ref is not None and _CLASS.get(c.status) != c.ref.status
    ]
    assert not mismatches, f"{len(mismatches)} status mismatches, e.g. {mismatches[:5]}"


def test_optimal_value_matches_highs(lp_cases):
    worst, bad = 0.0, []
    for c in lp_cases:
        if c.ref is None or c.ref.status not in (StatusClass.OPTIMAL, StatusClass.CAPPED):
            continue
        if _CLASS.get(c.status) != c.ref.status:
            continue  # reported by the status test
        v = float(np.dot(c.lp["c"], c.lp["x"]))
        diff = abs(v - c.ref.objective)
        worst = max(worst, diff / max(abs(c.ref.objective), VALUE_ATOL / VALUE_RTOL))
        if diff > VALUE_RTOL * abs(c.ref.objective) + VALUE_ATOL:
            bad.append((c.label, v, c.ref.objective))
        # the reserve is the last column, reported as `value`
        assert c.lp["value"] == pytest.approx(c.lp["x"][-1], abs=1e-12)
    assert not bad, f"{len(bad)} value mismatches (worst rel {worst:.2e}), e.g. {bad[:5]}"


def test_capped_means_t_at_its_upper_bound(lp_cases):
    for c in lp_cases:
        if c.status == EvalStatus.CAPPED:
            t_max = c.lp["col_hi"][-1]
            assert c.lp["x"][-1] == pytest.approx(t_max, rel=1e-9), c.label
        elif c.status == EvalStatus.OPTIMAL and c.spec.kind != LpKind.FEASIBILITY:
            assert c.lp["x"][-1] < c.lp["col_hi"][-1] * (1 - 1e-9), c.label


@pytest.mark.parametrize("field, tol", [
    ("primal", 1e-8),           # distance in x-space [units of x]
    ("dual", 1e-9),             # wrong-sign multipliers, relative to ‖c‖∞
    ("stationarity", 1e-9),     # ‖c − Aᵀy − z‖∞ / ‖c‖∞
    ("complementarity", 1e-8),
    ("gap", 1e-9),
])
def test_kkt_residuals_of_returned_pair(lp_cases, field, tol):
    worst = (0.0, "")
    n = 0
    for c in lp_cases:
        if c.status not in (EvalStatus.OPTIMAL, EvalStatus.CAPPED):
            continue
        n += 1
        k = kkt_residuals(c.lp, c.lp["x"], c.lp["y"], c.lp["z"])
        worst = max(worst, (getattr(k, field), c.label))
    assert n >= 100
    assert worst[0] <= tol, f"{field} residual {worst[0]:.3e} > {tol:g} at {worst[1]}"


def test_dual_signs_per_active_bound(lp_cases):
    """y_i > 0 only at an active finite row_lo, y_i < 0 only at an active row_hi; z likewise."""
    for c in lp_cases:
        if c.status not in (EvalStatus.OPTIMAL, EvalStatus.CAPPED):
            continue
        lp, x, y, z = c.lp, c.lp["x"], c.lp["y"], c.lp["z"]
        A = lp["A"]
        s = np.linalg.norm(A, axis=1)
        cn = max(np.abs(lp["c"]).max(), 1e-300)
        ax = A @ x
        tol_act = 1e-7
        big_y = np.abs(y) * s / cn > 1e-9
        at_lo = np.abs(ax - lp["row_lo"]) <= tol_act * np.maximum(s, 1.0)
        at_hi = np.abs(lp["row_hi"] - ax) <= tol_act * np.maximum(s, 1.0)
        assert np.all(~big_y | np.where(y > 0, at_lo, at_hi)), c.label
        big_z = np.abs(z) / cn > 1e-9
        zl = np.abs(x - lp["col_lo"]) <= tol_act * np.maximum(1.0, np.abs(lp["col_lo"]))
        zh = np.abs(lp["col_hi"] - x) <= tol_act * np.maximum(1.0, np.abs(lp["col_hi"]))
        assert np.all(~big_z | np.where(z > 0, zl, zh)), c.label


def test_reference_pair_satisfies_the_same_kkt(lp_cases):
    """The reference solution is itself a KKT point of the same data (the data are sane)."""
    for c in lp_cases:
        if c.ref is None or c.ref.status not in (StatusClass.OPTIMAL, StatusClass.CAPPED):
            continue
        k = kkt_residuals(c.lp, c.ref.x, c.ref.y, c.ref.z)
        assert k.primal <= 1e-7 and k.stationarity <= 1e-7, (c.label, k)


def test_batch_evaluate_agrees_with_solve_one(evaluator, candidates):
    """The batched, warm-started evaluation reproduces the single cold solves."""
    for name in ("paper/sticking/9/30", "paper/walking/0/20"):
        task = preset(name)
        q = np.stack([c.q for c in candidates])
        idx = np.array([c.surface_index for c in candidates])
        for ground_only in (False, True):
            ev = evaluator.evaluate(task, q, idx, ground_only=ground_only)
            for i, cand in enumerate(candidates):
                for p in range(len(task.phases)):
                    t1_ok = ev.status[i, p, 0] == EvalStatus.OPTIMAL
                    for l, spec in enumerate(ev.specs):
                        if l > 0 and not t1_ok:
                            assert ev.status[i, p, l] == EvalStatus.NOT_EVALUATED
                            continue
                        r = evaluator.solve_one(task, cand.q, cand.surface_index, p, spec,
                                                ground_only=ground_only)
                        assert ev.status[i, p, l] == r["status"], (name, cand.name, p, spec.label)
                        if r["status"] in (EvalStatus.OPTIMAL, EvalStatus.CAPPED):
                            assert ev.value[i, p, l] == pytest.approx(r["value"], rel=1e-7,
                                                                      abs=1e-9)
                        else:
                            assert ev.value[i, p, l] == 0.0


@pytest.mark.parametrize("name", ["paper/sticking/9/50", "paper/walking/7/40"])
def test_directional_lps_start_feasible_from_the_t1_vertex(evaluator, name):
    """t = 0 with zero added rates is T1's point, so T1's vertex (mapped into each shape)
    starts every directional LP of its phase feasible: no phase-1 iteration in any of them,
    with or without the support, on sampled candidates of every surface."""
    task = preset(name)
    cands = make_candidates(task, evaluator, 20, 5)
    cond = Condition(task, cands, evaluator)
    for ground_only in (False, True):
        ev = evaluator.evaluate(task, cands.q, cond.scene_index, ground_only=ground_only)
        directional = ev.status[:, :, 1:] != EvalStatus.NOT_EVALUATED
        assert directional.sum() > 1000
        assert np.all(ev.phase1_iterations[:, :, 1:][directional] == 0)
        assert np.all(ev.phase1_iterations <= ev.iterations)
        # ... and the solves are real: T1 needs phase 1 from the previous candidate's vertex
        assert ev.phase1_iterations[:, :, 0].sum() > 0
