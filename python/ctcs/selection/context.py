"""What every selection method of one task condition shares: the candidates, their exact T1
screening, the acquisition costs, and a cache of exact evaluations (reused, never redone)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ctcs.candidates import CandidateSet, acquisition_cost, generate_candidates
from ctcs.capability import ExactEvaluator, capabilities_from_reserves, objective
from ctcs.capability.evaluator import EvalStatus, LpKind
from ctcs.task import TaskSpec


@dataclass
class ExactStore:
    """Exact results per candidate: status/value/margin (P, L) rows, filled on demand."""

    n: int
    P: int
    L: int
    status: np.ndarray = field(init=False)
    value: np.ndarray = field(init=False)
    margin: np.ndarray = field(init=False)
    have: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.status = np.full((self.n, self.P, self.L), EvalStatus.NOT_EVALUATED, dtype=np.int8)
        self.value = np.zeros((self.n, self.P, self.L))
        self.margin = np.zeros((self.n, self.P, self.L))
        self.have = np.zeros(self.n, dtype=bool)


class Condition:
    """One task condition: candidates + shared screening + exact-evaluation bookkeeping.

    Methods call :meth:`exact` for exact evaluations; it counts candidates, LP solves and
    time, and never re-solves a candidate already evaluated."""

    def __init__(self, task: TaskSpec, candidates: CandidateSet, evaluator: ExactEvaluator,
                 *, ground_only: bool = False,
                 phases: tuple[tuple[str, ...], ...] | None = None) -> None:
        self.task = task
        self.eval_task = task
        self.phases = task.phases if phases is None else tuple(phases)
        self.candidates = candidates
        self.evaluator = evaluator
        self.ground_only = ground_only
        self.scene_index = candidates.scene_index(evaluator.scene.names)
        self.c_acq = (acquisition_cost(candidates.q, task.q0) if len(candidates)
                      else np.zeros(0))
        self.specs = evaluator.specs(self.eval_task.walking)
        self.P = len(self.phases)
        self.L = len(self.specs)
        self.store = ExactStore(len(candidates), self.P, self.L)
        self.lp_solves = 0
        self.exact_evaluations = 0
        self.exact_seconds = 0.0
        self.screen_seconds = 0.0
        self._t1: np.ndarray | None = None
        self.directional = np.array([s.kind != LpKind.FEASIBILITY for s in self.specs])
        self.t_max = np.array([self._t_max(s) for s in self.specs])

    def _t_max(self, spec) -> float:
        lim = self.evaluator.limits
        if spec.kind == LpKind.WRENCH:
            return lim.t_max_wrench_N
        if spec.kind == LpKind.REACH:
            return lim.t_max_reach_m
        if spec.kind == LpKind.MOBILITY:
            return lim.t_max_mobility_mps if spec.sign > 0 else min(lim.t_max_mobility_mps,
                                                                    self.eval_task.speed_mps)
        return 0.0

    # --------------------------------------------------------------------- screening
    def screen(self) -> np.ndarray:
        """T1 in every phase for every candidate (N,) bool — exact, computed once."""
        if self._t1 is None:
            t0 = time.perf_counter()
            if len(self.candidates):
                e = self.evaluator.evaluate(self.eval_task, self.candidates.q, self.scene_index,
                                            ground_only=self.ground_only, screen_only=True,
                                            phases=self.phases)
                self._t1 = e.certified
                self.lp_solves += e.lp_solves
            else:
                self._t1 = np.zeros(0, dtype=bool)
            self.screen_seconds = time.perf_counter() - t0
        return self._t1

    @property
    def d1(self) -> np.ndarray:
        return np.flatnonzero(self.screen())

    # --------------------------------------------------------------------- exact evaluation
    def exact(self, idx: np.ndarray) -> np.ndarray:
        """Evaluate candidates idx exactly (those not yet done); returns idx."""
        idx = np.asarray(idx, dtype=int)
        todo = idx[~self.store.have[idx]]
        todo = np.unique(todo)
        if len(todo):
            t0 = time.perf_counter()
            e = self.evaluator.evaluate(self.eval_task, self.candidates.q[todo],
                                        self.scene_index[todo], ground_only=self.ground_only,
                                        phases=self.phases)
            self._record(todo, e.status, e.value, e.margin)
            self.lp_solves += e.lp_solves
            self.exact_seconds += time.perf_counter() - t0
        return idx

    def _record(self, idx: np.ndarray, status: np.ndarray, value: np.ndarray,
                margin: np.ndarray) -> None:
        """Store the exact results of candidates idx (distinct, not yet stored) and count them."""
        self.store.status[idx] = status
        self.store.value[idx] = value
        self.store.margin[idx] = margin
        self.store.have[idx] = True
        self.exact_evaluations += len(idx)

    def gradients(self, idx: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """d(reserve)/dθ (len(idx), P, L, nθ) at candidates idx (Y: their D_θq, (n, nv, nθ)).

        The call solves every LP of idx exactly to get the optimal primal–dual pairs, so it is
        also their exact evaluation: candidates not yet in the store are recorded there and
        counted, as :meth:`exact` would (no candidate is solved twice for an anchor). The
        call's time, the derivative assemblies included, counts in ``exact_seconds``."""
        idx = np.asarray(idx, dtype=int)
        ev = self.evaluator
        rp, normal, mu_s, mu_k, present = ev._support_arrays(self.scene_index[idx], self.ground_only)
        from ctcs.capability.evaluator import phase_masks

        t = self.eval_task
        t0 = time.perf_counter()
        out = ev._core.gradients(np.ascontiguousarray(self.candidates.q[idx]), rp, normal, mu_s,
                                 mu_k, present, t.walking, t.ee_wrench, t.base_velocity_mps,
                                 t.R_T, t.ell_w_m, t.tau_s, phase_masks(t, self.phases),
                                 np.ascontiguousarray(Y), threads=ev.threads)
        self.lp_solves += int(out["lp_solves"])
        self.exact_seconds += time.perf_counter() - t0
        first = np.unique(idx, return_index=True)[1]     # positions of distinct candidates
        new = first[~self.store.have[idx[first]]]
        self._record(idx[new], out["status"][new], out["value"][new], out["margin"][new])
        return out["grad"]

    # --------------------------------------------------------------------- capabilities
    def capabilities_of(self, status: np.ndarray, value: np.ndarray) -> np.ndarray:
        """ξ (N, 3) from (N, P, L) statuses/values; zero where T1 fails in some phase."""
        n = len(value)
        spec = self.specs
        w = value[:, :, [i for i, s in enumerate(spec) if s.kind == LpKind.WRENCH]].reshape(n, self.P, 6, 2)
        r = value[:, :, [i for i, s in enumerate(spec) if s.kind == LpKind.REACH]].reshape(n, self.P, 3, 2)
        m = (value[:, :, [i for i, s in enumerate(spec) if s.kind == LpKind.MOBILITY]]
             if self.eval_task.walking else None)
        cap = capabilities_from_reserves(w, r, m)
        ok = np.all(status[:, :, 0] == EvalStatus.OPTIMAL, axis=1)[:, None]
        return np.where(ok, cap.xi, np.where(np.isnan(cap.xi), np.nan, 0.0))

    def exact_xi(self, idx: np.ndarray) -> np.ndarray:
        idx = np.asarray(idx, dtype=int)
        return self.capabilities_of(self.store.status[idx], self.store.value[idx])

    def objective_of(self, xi: np.ndarray, idx: np.ndarray) -> np.ndarray:
        return objective(xi, self.c_acq[np.asarray(idx, dtype=int)], self.task.weights)


def make_candidates(task: TaskSpec, evaluator: ExactEvaluator, per_surface: int | None,
                    seed: int) -> CandidateSet:
    return generate_candidates(task, evaluator.scene, per_surface=per_surface, seed=seed,
                               robot=evaluator.robot, config=evaluator.config)
