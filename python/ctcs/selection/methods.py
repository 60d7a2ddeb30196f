"""Selection methods (SPEC §6): CTCS and its ablations, and the baselines.

| method        | what it does |
|---------------|--------------|
| exhaustive    | exact evaluation of all of D1, exact argmax |
| ctcs          | grouping, anchors, prediction, probe + cross-anchor validation, shortlist |
| ctcs-nv       | CTCS without validation (no probe, no cross-anchor), shortlist kept |
| ctcs-sa       | CTCS with one group (one anchor) per surface, no validation, shortlist kept |
| ctcs-ffs      | walking: CTCS with the four-foot stance model, then the trot phases checked |
| ground-only   | the same configurations without the support contact, exhaustive |
| fixed-contact | one prescribed candidate: on ``ctcs.fixed_contact_surface``, the one nearest
|               | the nominal θ (W_θ metric) |

Runtime of a method = the shared exact T1 screening of its contact model + its own work.
Candidate generation is shared by all methods of a condition and reported separately.
"""

from __future__ import annotations

import time

import numpy as np

from ctcs.candidates import CandidateRealizer, CandidateSet
from ctcs.capability import ExactEvaluator
from ctcs.capability.trot import trot_balance
from ctcs.selection.context import Condition
from ctcs.selection.ctcs import Ctcs
from ctcs.selection.grouping import theta_weights
from ctcs.selection.result import METHODS, SelectionResult, SelectionStatus
from ctcs.task import TaskSpec

FOUR_FEET = (("FL", "FR", "RL", "RR"),)


class MethodError(ValueError):
    """Unknown method name."""


class ConditionRun:
    """All methods of one task condition on one shared candidate set."""

    def __init__(self, task: TaskSpec, candidates: CandidateSet, evaluator: ExactEvaluator, *,
                 trot_balance: bool | None = None) -> None:
        """trot_balance: walking, select the best exact candidate whose trot phases balance
        over a cycle (:mod:`ctcs.capability.trot`); None: configs ``ctcs.trot_balance``."""
        self.task = task
        self.candidates = candidates
        self.evaluator = evaluator
        self.trot_balance = (evaluator.config.ctcs.trot_balance if trot_balance is None
                             else bool(trot_balance)) and task.walking
        self._screens: dict[tuple, tuple[np.ndarray, float, int]] = {}

    def condition(self, *, ground_only: bool = False, phases=None) -> Condition:
        """A fresh condition (own exact store) sharing the T1 screening of its contact model."""
        c = Condition(self.task, self.candidates, self.evaluator, ground_only=ground_only,
                      phases=phases)
        key = (ground_only, c.phases)
        if key not in self._screens:
            t1 = c.screen()
            self._screens[key] = (t1, c.screen_seconds, c.lp_solves)
        else:
            t1, secs, solves = self._screens[key]
            c._t1, c.screen_seconds, c.lp_solves = t1, secs, solves
        return c

    # ------------------------------------------------------------------ methods
    def run(self, method: str) -> SelectionResult:
        if method not in METHODS:
            raise MethodError(f"unknown method {method!r} (expected one of {', '.join(METHODS)})")
        t0 = time.perf_counter()
        if method == "exhaustive":
            cond = self.condition()
            ranked = self._exhaustive(cond)
            stages: dict[str, float] = {}
            counts: dict[str, int] = {}
        elif method == "ground-only":
            cond = self.condition(ground_only=True)
            ranked = self._exhaustive(cond)
            stages, counts = {}, {}
        elif method == "fixed-contact":
            cond = self.condition()
            ranked = self._fixed(cond)
            stages, counts = {}, {}
        elif method == "ctcs-ffs" and self.task.walking:
            return self._ffs(t0)
        else:
            cond = self.condition()
            variant = {"ctcs": {}, "ctcs-ffs": {}, "ctcs-nv": {"validate": False},
                       "ctcs-sa": {"validate": False, "group": False}}[method]
            algo = Ctcs(cond, self.evaluator.config.ctcs, **variant)
            ranked = algo.run()
            stages, counts = algo.stats.timings_s, algo.stats.counts
        ranked = self._balanced(cond, ranked, stages, counts)
        elapsed = time.perf_counter() - t0
        return self._result(method, cond, ranked, elapsed, stages, counts)

    def _balanced(self, cond: Condition, ranked: np.ndarray, stages: dict[str, float],
                  counts: dict[str, int]) -> np.ndarray:
        """With ``trot_balance``: the first of ``ranked`` (exact, by decreasing J) whose trot
        phases balance over a cycle, or none; otherwise ``ranked`` unchanged."""
        if not self.trot_balance:
            return ranked
        t0 = time.perf_counter()
        out = np.zeros(0, dtype=int)
        checks = 0
        for i in ranked:
            checks += 1
            if trot_balance(self.evaluator, self.task, self.candidates.q[i], int(cond.scene_index[i]),
                            ground_only=cond.ground_only).feasible:
                out = np.array([i])
                break
        stages["trot_balance"] = time.perf_counter() - t0
        counts["trot_balance_checks"] = checks
        return out

    def _exhaustive(self, cond: Condition) -> np.ndarray:
        d1 = cond.d1
        cond.exact(d1)
        J = cond.objective_of(cond.exact_xi(d1), d1)
        return d1[np.argsort(-J, kind="stable")]

    def prescribed_index(self) -> int | None:
        """The Fixed-Contact candidate, or None if the surface has no candidate."""
        cfg = self.evaluator.config.ctcs
        name = cfg.fixed_contact_surface
        if name not in self.candidates.surface_names:
            return None
        idx = self.candidates.indices(name)
        if len(idx) == 0:
            return None
        realizer = CandidateRealizer(self.task, self.evaluator.scene,
                                     surfaces=self.candidates.surface_names,
                                     robot=self.evaluator.robot, config=self.evaluator.config)
        w = theta_weights(cfg.W_theta)
        d = ((self.candidates.theta[idx] - realizer.nominal_theta()) ** 2 * w).sum(axis=1)
        return int(idx[int(np.argmin(d))])

    def _fixed(self, cond: Condition) -> np.ndarray:
        i = self.prescribed_index()
        if i is None or not cond.screen()[i]:
            return np.zeros(0, dtype=int)
        cond.exact(np.array([i]))
        return np.array([i])

    def _ffs(self, t0: float) -> SelectionResult:
        four = self.condition(phases=FOUR_FEET)
        algo = Ctcs(four, self.evaluator.config.ctcs)
        ranked4 = algo.run()
        trot = self.condition()  # the task's own (trot) phases
        ranked = np.zeros(0, dtype=int)
        if len(ranked4):
            best = ranked4[:1]
            if trot.screen()[best[0]]:
                trot.exact(best)
                ranked = best
        counts = dict(algo.stats.counts)
        stages = dict(algo.stats.timings_s)
        ranked = self._balanced(trot, ranked, stages, counts)
        elapsed = time.perf_counter() - t0
        res = self._result("ctcs-ffs", trot, ranked, elapsed, stages, counts,
                           extra_lp=four.lp_solves, extra_exact=four.exact_evaluations,
                           d1=int(four.screen().sum()))
        return res

    # ------------------------------------------------------------------ result
    def _result(self, method: str, cond: Condition, ranked: np.ndarray, elapsed: float,
                stages: dict[str, float], counts: dict[str, int], *, extra_lp: int = 0,
                extra_exact: int = 0, d1: int | None = None) -> SelectionResult:
        cands = self.candidates
        timings = {"generation": cands.generation_time_s, "screening": cond.screen_seconds,
                   **{k: float(v) for k, v in stages.items()},
                   "exact": cond.exact_seconds, "total": cond.screen_seconds + elapsed}
        all_counts = {"generated": sum(c.generated for c in cands.counts.values()),
                      "candidates": len(cands),
                      "d1": int(cond.screen().sum()) if d1 is None else d1,
                      **counts,
                      "exact_evaluations": cond.exact_evaluations + extra_exact,
                      "lp_solves": cond.lp_solves + extra_lp}
        if len(cands) == 0:
            status = SelectionStatus.NO_CANDIDATES
        elif len(ranked) == 0:
            status = SelectionStatus.NO_CERTIFIED
        else:
            status = SelectionStatus.SELECTED
        if status != SelectionStatus.SELECTED:
            caps = {"wrench": 0.0, "reach": 0.0, "mobility": 0.0 if self.task.walking else None}
            return SelectionResult(status, method, None, None, None, None, caps, 0.0, all_counts,
                                   timings)
        best = int(ranked[0])
        xi = cond.exact_xi(np.array([best]))[0]
        J = float(cond.objective_of(xi[None], np.array([best]))[0])
        caps = {"wrench": float(xi[0]), "reach": float(xi[1]),
                "mobility": float(xi[2]) if self.task.walking else None}
        surface = cands.surface_names[int(cands.surface_index[best])]
        return SelectionResult(status, method, surface, best, cands.q[best].copy(),
                               cands.theta[best].copy(), caps, J, all_counts, timings,
                               extra={"c_acq": float(cond.c_acq[best])})
