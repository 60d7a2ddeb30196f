"""The trot-balance check (ctcs.capability.trot): the two trot phases' T1 LPs coupled by
a₀ + a₁ = 0. Checked against HiGHS on the same coupled LP, against the per-phase LPs it is
made of, and on generated candidates where it must discriminate."""

from __future__ import annotations

import numpy as np
import pytest

from ctcs import _core
from ctcs.candidates import generate_candidates
from ctcs.capability import LpKind, LpSpec
from ctcs.capability.trot import coupled_lp, trot_balance
from ctcs.task import preset

from highs_reference import StatusClass, solve_highs

SURFACE = "table_0.20"


@pytest.fixture(scope="module")
def cases(scene):
    """(task, q, scene surface index) of generated candidates: sideways pulls of 20–60 N at
    the tool while walking along the low table."""
    names = [s.name for s in scene.surfaces]
    out = []
    for magnitude in (20, 40, 50, 60):
        task = preset(f"paper/walking/3/{magnitude}")
        cs = generate_candidates(task, scene, per_surface=12, seed=1, surfaces=[SURFACE])
        idx = cs.scene_index(names)
        out += [(task, cs.q[i], int(idx[i])) for i in range(len(cs.q))]
    return out


def test_coupled_lp_agrees_with_highs(evaluator, cases):
    """Two solvers on the same coupled LP: the same status, the same least sway ‖a‖₁."""
    statuses = []
    for task, q, si in cases:
        lp, _, _ = coupled_lp(evaluator, task, q, si)
        ref = solve_highs(lp, directional=False)
        res = _core.lp.solve(lp["c"], lp["A"], lp["row_lo"], lp["row_hi"], lp["col_lo"], lp["col_hi"])
        statuses.append(res.status)
        assert res.status == ref.status.value, (task, res.status, ref.status)
        if ref.status == StatusClass.OPTIMAL:
            assert res.objective == pytest.approx(ref.objective, rel=1e-7, abs=1e-9)
    assert "optimal" in statuses and "infeasible" in statuses


def test_balanced_accelerations_hold_each_phase(evaluator, cases):
    """A balanced result's a_b holds the first phase and −a_b the second: each phase's own LP,
    with its accelerations fixed to them, is feasible (and balancing implies each phase holds)."""
    checked = 0
    for task, q, si in cases:
        res = trot_balance(evaluator, task, q, si)
        if not res.feasible:
            continue
        assert res.phases_feasible == (True, True)
        lp, _, _ = coupled_lp(evaluator, task, q, si)
        for ph, sign in ((0, 1.0), (1, -1.0)):
            d = evaluator.solve_one(task, q, si, ph, LpSpec(LpKind.FEASIBILITY, 0, 1))
            a0 = lp["acceleration_columns"][0]  # the layout is the same in both phases' blocks
            lo, hi = np.array(d["col_lo"], dtype=float), np.array(d["col_hi"], dtype=float)
            a = sign * res.base_acceleration
            lo[a0:a0 + 6] = hi[a0:a0 + 6] = np.maximum(a, 0.0)
            lo[a0 + 6:a0 + 12] = hi[a0 + 6:a0 + 12] = np.maximum(-a, 0.0)
            lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
            fixed = _core.lp.solve(np.zeros_like(lo), d["A"], d["row_lo"], d["row_hi"], lo, hi)
            assert fixed.status == "optimal", (task, ph, fixed.status)
        checked += 1
    assert checked >= 3


def test_the_check_is_stricter_than_each_phase(evaluator, cases):
    """At 50–60 N some candidates hold each phase on its own (SPEC §5's T1) but cannot balance
    them over a cycle; a balanced candidate always holds each phase."""
    strict = 0
    for task, q, si in cases:
        res = trot_balance(evaluator, task, q, si)
        if res.feasible:
            assert res.phases_feasible == (True, True)
        elif res.phases_feasible == (True, True):
            strict += 1
            assert res.status == "infeasible"
    assert strict >= 1


def test_bad_input(evaluator, wall_candidate):
    sticking = preset("paper/sticking/3/20")
    with pytest.raises(ValueError, match="two two-foot phases"):
        trot_balance(evaluator, sticking, wall_candidate.q, wall_candidate.surface_index)
    with pytest.raises(TypeError, match="TaskSpec"):
        trot_balance(evaluator, "paper/walking/3/20", wall_candidate.q, wall_candidate.surface_index)
