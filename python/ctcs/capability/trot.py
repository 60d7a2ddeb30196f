"""Can a trot's two phases balance each other over a gait cycle? (a check beyond SPEC §5).

SPEC §5 certifies each trot phase on its own, with a bounded base acceleration a_b ∈ R⁶ that
is free in every phase. A gait repeats, so the base's velocity must come back after a cycle:
with two half periods of equal length this asks a_b(FL+RR) + a_b(FR+RL) = 0 (the base then
sways around a mean pose instead of drifting). A candidate whose phases are each feasible may
need, say, the same pitch acceleration in both (walking/3/50's selection: +3 rad/s² about y
and −0.5 m/s² in z in both phases, at their bounds), which no trot realises.

:func:`trot_balance` solves the two phases' T1 LPs (SPEC §5, as assembled by the C++
evaluator) as one LP with the 6 coupling rows a₀ + a₁ = 0, with the project's LP kernel,
minimising ‖a_b‖₁ so that the returned acceleration is the least sway that balances them.
``ctcs sim`` reports it for the configuration it tracks; selection uses it only when asked
(``ctcs.trot_balance``, ``--trot-balance``: docs/formulation.md), since SPEC §6 does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctcs import _core
from ctcs.capability.evaluator import EvalStatus, ExactEvaluator, LpKind, LpSpec
from ctcs.task import TaskSpec

_ACCEL = 6  # a_b = a⁺ − a⁻, (lin xyz, ang xyz), base frame


@dataclass(frozen=True)
class TrotBalance:
    """Outcome of :func:`trot_balance`.

    feasible: both phases hold with accelerations that cancel over the cycle; status: the
    coupled LP's status ("optimal", "infeasible", ...); phases_feasible: each phase's own T1
    (SPEC §5); base_acceleration: (6,) a_b of the first phase [m/s², rad/s²] in the base frame
    (the second phase's is its negative), None unless feasible."""

    feasible: bool
    status: str
    phases_feasible: tuple[bool, bool]
    base_acceleration: np.ndarray | None


def _acceleration_column(col_hi: np.ndarray, amax: np.ndarray) -> int:
    """The first a⁺ column of a trot phase's T1 LP: the one run of 12 columns bounded by the
    acceleration limits (lin ×3, ang ×3, for a⁺ then a⁻); the feet and the support are bounded
    by forces [N] or not at all (docs/formulation.md, Columns)."""
    pattern = np.tile(amax, 2)
    hits = [k for k in range(len(col_hi) - 2 * _ACCEL + 1)
            if np.array_equal(col_hi[k:k + 2 * _ACCEL], pattern)]
    if len(hits) != 1:
        raise RuntimeError(f"trot_balance: expected one run of acceleration columns in the LP, "
                           f"found {len(hits)}")
    return hits[0]


def coupled_lp(evaluator: ExactEvaluator, task: TaskSpec, q: np.ndarray, surface_index: int, *,
               ground_only: bool = False) -> tuple[dict | None, str, tuple[bool, bool]]:
    """The two phases' T1 LPs as one, coupled by a₀ + a₁ = 0 and minimising ‖a_b‖₁ (each axis
    in units of its bound). Returns (lp, status, phases_feasible): lp has c, A, row_lo, row_hi,
    col_lo, col_hi (as ``ExactEvaluator.solve_one`` gives an LP) and ``acceleration_columns``
    (the first a⁺ column of each phase); it is None, with the status, when a phase has no LP
    (infeasible at assembly, invalid data)."""
    if not isinstance(task, TaskSpec):
        raise TypeError(f"task: expected a TaskSpec, got {type(task).__name__}")
    if len(task.phases) != 2 or any(len(p) != 2 for p in task.phases):
        raise ValueError(f"task: a trot has two two-foot phases, got {task.phases}")
    t1 = LpSpec(LpKind.FEASIBILITY, 0, 1)
    lps = [evaluator.solve_one(task, q, surface_index, ph, t1, ground_only=ground_only) for ph in range(2)]
    phases_ok = (bool(lps[0]["status"] == EvalStatus.OPTIMAL), bool(lps[1]["status"] == EvalStatus.OPTIMAL))
    lim = evaluator.limits
    amax = np.array([lim.base_lin_accel_max_mps2] * 3 + [lim.base_ang_accel_max_radps2] * 3)
    blocks = []
    for d in lps:
        if d["status"] in (EvalStatus.INFEASIBLE_AT_ASSEMBLY, EvalStatus.INVALID_DATA):
            return None, EvalStatus(d["status"]).name.lower(), phases_ok
        a0 = _acceleration_column(np.asarray(d["col_hi"], dtype=float), amax)
        blocks.append((np.asarray(d["A"], dtype=float), d, a0))
    n = sum(A.shape[1] for A, _, _ in blocks)
    m = sum(A.shape[0] for A, _, _ in blocks) + _ACCEL
    A = np.zeros((m, n))
    rl, rh = np.zeros(m), np.zeros(m)
    cl, ch, c = np.zeros(n), np.zeros(n), np.zeros(n)
    r = k = 0
    acc = []
    for Ab, d, a0 in blocks:
        mb, nb = Ab.shape
        A[r:r + mb, k:k + nb] = Ab
        rl[r:r + mb], rh[r:r + mb] = d["row_lo"], d["row_hi"]
        cl[k:k + nb], ch[k:k + nb] = d["col_lo"], d["col_hi"]
        c[k + a0:k + a0 + 2 * _ACCEL] = 1.0 / np.tile(amax, 2)
        acc.append(k + a0)
        r += mb
        k += nb
    for j in range(_ACCEL):  # a₀ + a₁ = 0, a = a⁺ − a⁻
        for a0 in acc:
            A[r + j, a0 + j] = 1.0
            A[r + j, a0 + _ACCEL + j] = -1.0
    lp = {"c": c, "A": A, "row_lo": rl, "row_hi": rh, "col_lo": cl, "col_hi": ch,
          "acceleration_columns": tuple(acc)}
    return lp, "assembled", phases_ok


def trot_balance(evaluator: ExactEvaluator, task: TaskSpec, q: np.ndarray, surface_index: int, *,
                 ground_only: bool = False) -> TrotBalance:
    """Whether candidate q (nq,) on scene surface ``surface_index`` balances ``task``'s two trot
    phases with base accelerations that cancel over a cycle (module docstring)."""
    lp, status, phases_ok = coupled_lp(evaluator, task, q, surface_index, ground_only=ground_only)
    if lp is None:
        return TrotBalance(False, status, phases_ok, None)
    res = _core.lp.solve(lp["c"], lp["A"], lp["row_lo"], lp["row_hi"], lp["col_lo"], lp["col_hi"])
    if str(res.status) != "optimal":
        return TrotBalance(False, str(res.status), phases_ok, None)
    x = np.asarray(res.x)
    a0 = lp["acceleration_columns"][0]
    return TrotBalance(True, "optimal", phases_ok, x[a0:a0 + _ACCEL] - x[a0 + _ACCEL:a0 + 2 * _ACCEL])
