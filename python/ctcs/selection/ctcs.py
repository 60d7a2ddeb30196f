"""CTCS (SPEC §6): grouping, anchors (R1, R2), first-order prediction, validation (probe,
cross-anchor), ranking, exact shortlist, exact argmax.

All exact evaluations go through :class:`~ctcs.selection.context.Condition`, which never
evaluates a candidate twice; predictions use exact values wherever they exist.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.distance import cdist

from ctcs.candidates import CandidateRealizer
from ctcs.capability.evaluator import EvalStatus, LpKind
from ctcs.config import CtcsConfig
from ctcs.selection.context import Condition
from ctcs.selection.grouping import complete_linkage_groups_many, dmax_order, features
from ctcs.selection.linalg import matmul_one_thread

log = logging.getLogger(__name__)

_KINDS = {LpKind.WRENCH: "wrench", LpKind.REACH: "reach", LpKind.MOBILITY: "mobility"}
_CAP_INDEX = {"wrench": 0, "reach": 1, "mobility": 2}


def _median_over_present(V: np.ndarray, present: np.ndarray) -> np.ndarray:
    """Median over axis 1 of V (n, A, ...) of the entries where present (n, A) is True (at
    least one per row); the rest may hold anything. A sort, not np.nanmedian (10× slower)."""
    n, A = present.shape
    flat = np.where(present[:, :, None], V.reshape(n, A, -1), np.inf)
    flat.sort(axis=1)
    k = present.sum(axis=1)
    lo = ((k - 1) // 2)[:, None, None]
    hi = (k // 2)[:, None, None]
    idx = np.broadcast_to(lo, (n, 1, flat.shape[2]))
    med = 0.5 * (np.take_along_axis(flat, idx, axis=1)
                 + np.take_along_axis(flat, np.broadcast_to(hi, idx.shape), axis=1))
    return med.reshape(n, *V.shape[2:])


@dataclass
class Anchor:
    index: int                 #: candidate index
    theta: np.ndarray          #: (19,)
    status: np.ndarray         #: (P, L)
    value: np.ndarray          #: (P, L)
    grad: np.ndarray           #: (P, L, 19): d reserve / dθ


@dataclass
class Group:
    surface: int
    members: np.ndarray        #: candidate indices
    X: np.ndarray              #: features (n, k)
    diameter: float
    anchor: Anchor | None = None
    exact_all: bool = False    #: no anchor: every member evaluated exactly
    level: int = 0             #: 0 first grouping, 1 after a regroup at Δ/2


@dataclass
class CtcsStats:
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("groups", "anchors", "anchor_trials", "probes", "probe_failures", "regroups",
         "cross_anchor_checks", "cross_anchor_reevaluations", "shortlist"), 0))
    timings_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(
        ("grouping", "anchors", "prediction", "validation", "shortlist"), 0.0))


class Ctcs:
    """One run of CTCS (or an ablation) on a :class:`Condition`.

    validate: probe + cross-anchor checks (False: CTCS-NV); group: complete-linkage grouping
    (False: CTCS-SA, one group — one anchor — per surface)."""

    def __init__(self, cond: Condition, cfg: CtcsConfig, *, validate: bool = True,
                 group: bool = True) -> None:
        self.cond = cond
        self.cfg = cfg
        self.validate = validate
        self.group = group
        self.stats = CtcsStats()
        specs = cond.specs
        self.dir_idx = np.array([i for i, s in enumerate(specs) if s.kind != LpKind.FEASIBILITY])
        self.r_min = np.array([cfg.r_min[_KINDS[s.kind]] if s.kind in _KINDS else 0.0 for s in specs])
        self.caps = [c for c in ("wrench", "reach", "mobility")
                     if c != "mobility" or cond.eval_task.walking]
        self.eps_pr = np.array([cfg.eps_pr[c] for c in self.caps])
        self.eps_x = np.array([cfg.eps_x[c] for c in self.caps])
        self.cap_cols = [_CAP_INDEX[c] for c in self.caps]
        self._realizer: CandidateRealizer | None = None
        n = len(cond.candidates)
        self.pred_value = np.zeros((n, cond.P, cond.L))
        self.pred_status = np.full((n, cond.P, cond.L), EvalStatus.NOT_EVALUATED, dtype=np.int8)
        self.owner = np.full(n, -1)  #: group id that predicts each candidate
        self.probe_errors: list[np.ndarray] = []  #: |ξ̂ − ξ| of every probe

    # ------------------------------------------------------------------ helpers
    @property
    def realizer(self) -> CandidateRealizer:
        if self._realizer is None:
            c = self.cond
            self._realizer = CandidateRealizer(c.task, c.evaluator.scene,
                                               surfaces=c.candidates.surface_names,
                                               robot=c.evaluator.robot, config=c.evaluator.config)
        return self._realizer

    def _features(self, idx: np.ndarray) -> np.ndarray:
        c = self.cond
        rp = [0 if c.evaluator.scene.surfaces[s].robot_point == "plate_face" else 1
              for s in c.scene_index[idx]]
        J = c.evaluator._core.support_jacobians(np.ascontiguousarray(c.candidates.q[idx]), rp,
                                                threads=c.evaluator.threads)
        return features(c.candidates.theta[idx], J, self.cfg.W_theta, self.cfg.w_J)

    def _passes_r1_r2(self, i: int) -> bool:
        st = self.cond.store.status[i][:, self.dir_idx]
        mg = self.cond.store.margin[i][:, self.dir_idx]
        val = self.cond.store.value[i][:, self.dir_idx]
        ok_status = np.isin(st, (EvalStatus.OPTIMAL, EvalStatus.CAPPED)).all()
        return bool(ok_status and (mg >= self.cfg.tau_nd).all()
                    and (val >= self.r_min[self.dir_idx]).all())

    def _xi_exact(self, idx: np.ndarray) -> np.ndarray:
        return self.cond.exact_xi(idx)[:, self.cap_cols]

    def _finish(self, st: np.ndarray, v_a: np.ndarray, val: np.ndarray) -> np.ndarray:
        """Clip linear predictions val to [0, t_max], hold capped LPs at the anchor's value v_a
        (st, v_a broadcast against val), T1 entries 0."""
        np.clip(val, 0.0, self.cond.t_max, out=val)
        val = np.where(st == EvalStatus.CAPPED, v_a, val)
        val[..., 0] = 0.0
        return val

    @staticmethod
    def _linear(a: Anchor, theta: np.ndarray) -> np.ndarray:
        """The anchor's first-order model V_a + ∇_θV_a·(θ − θ_a) at theta (n, 19): (n, P, L)."""
        lin = matmul_one_thread(theta - a.theta, a.grad.reshape(-1, a.grad.shape[-1]).T)
        return a.value + lin.reshape(len(theta), *a.value.shape)

    def _predict_table(self, anchors: list[Anchor], idx: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Predicted (status, value) of candidates idx from each of the anchors: statuses
        (A, P, L) (an anchor's own), values (n, A, P, L) = clip(V_a + ∇_θV_a·(θ_i − θ_a),
        0, t_max), capped LPs held at the anchor's value, T1 entries 0."""
        v_a = np.stack([a.value for a in anchors])          # (A, P, L)
        st = np.stack([a.status for a in anchors])          # (A, P, L)
        th = self.cond.candidates.theta[idx]
        val = np.empty((len(th), *v_a.shape))
        for k, a in enumerate(anchors):
            val[:, k] = self._linear(a, th)
        return st, self._finish(st[None], v_a[None], val)

    def _predict_rows(self, anchors: list[Anchor], idx: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Predicted (status, value) (n, P, L) of candidate idx[i] from anchors[i]."""
        v_a = np.stack([a.value for a in anchors])
        st = np.stack([a.status for a in anchors])
        th = self.cond.candidates.theta[idx]
        val = np.stack([self._linear(a, th[i:i + 1])[0] for i, a in enumerate(anchors)])
        return st, self._finish(st, v_a, val)

    def _predict(self, anchor: Anchor, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted (status, value) (n, P, L) of candidates idx from one anchor."""
        st, val = self._predict_table([anchor], idx)
        return np.broadcast_to(st[0], val[:, 0].shape).copy(), val[:, 0]

    def _xi_table(self, st: np.ndarray, val: np.ndarray) -> np.ndarray:
        """ξ (n, A, caps) of a prediction table (statuses (A, P, L), values (n, A, P, L))."""
        n, A, P, L = val.shape
        flat = self.cond.capabilities_of(np.broadcast_to(st, val.shape).reshape(n * A, P, L),
                                         val.reshape(n * A, P, L))
        return flat[:, self.cap_cols].reshape(n, A, len(self.cap_cols))

    # ------------------------------------------------------------------ stages
    def _make_groups(self, sets: list[tuple[int, np.ndarray, np.ndarray]], diameter: float,
                     level: int) -> list[Group]:
        """Groups of each (surface, member indices, features) set, the sets clustered in one
        batch on the evaluator's threads."""
        sets = [(s, idx, X) for s, idx, X in sets if len(idx)]
        if not self.group:
            return [Group(s, idx, X, diameter, level=level) for s, idx, X in sets]
        parts = complete_linkage_groups_many([X for _, _, X in sets], diameter,
                                             self.cond.evaluator.threads)
        return [Group(s, idx[g], X[g], diameter, level=level)
                for (s, idx, X), groups in zip(sets, parts) for g in groups]

    def _find_anchors(self, groups: list[Group]) -> None:
        """Rounds: evaluate the next member (ascending d_max) of every group without an anchor,
        batched; accept the first that passes R1 and R2.

        A trial is evaluated together with its gradients (one call: the solve that gives the
        exact values also gives the primal–dual pairs the gradients need), so an accepted
        anchor is never solved twice; a rejected trial's gradients are dropped (most trials
        pass: e.g. 112 anchors from 116 trials in ``paper/sticking/9/50``)."""
        c = self.cond
        orders = [dmax_order(g.X)[0] for g in groups]
        ptr = [0] * len(groups)
        pending = [k for k in range(len(groups))]
        while pending:
            trial = np.array([int(groups[k].members[orders[k][ptr[k]]]) for k in pending])
            Y = self.realizer.sensitivity(c.candidates.theta[trial],
                                          c.candidates.surface_index[trial])
            G = c.gradients(trial, Y)
            self.stats.counts["anchor_trials"] += len(trial)
            still: list[int] = []
            for j, (k, i) in enumerate(zip(pending, trial.tolist())):
                if self._passes_r1_r2(i):
                    groups[k].anchor = Anchor(i, c.candidates.theta[i].copy(),
                                              c.store.status[i].copy(), c.store.value[i].copy(), G[j])
                    self.stats.counts["anchors"] += 1
                else:
                    ptr[k] += 1
                    if ptr[k] >= len(groups[k].members):
                        groups[k].exact_all = True  # every member was tried: all exact
                    else:
                        still.append(k)
            pending = still

    def _assign(self, gid: int, g: Group) -> None:
        if g.anchor is None:
            return
        st, val = self._predict(g.anchor, g.members)
        self.pred_status[g.members] = st
        self.pred_value[g.members] = val
        self.owner[g.members] = gid

    def _probe(self, groups: list[Group]) -> list[bool]:
        """Exact evaluation (one batch) of each group's member farthest from its anchor;
        True where every capability error is within ε_pr (or the group has no anchor)."""
        far: list[int] = []
        for g in groups:
            a = g.anchor
            if a is None:
                far.append(-1)
                continue
            pos = int(np.flatnonzero(g.members == a.index)[0])
            d = np.linalg.norm(g.X - g.X[pos], axis=1)
            f = int(g.members[int(np.argmax(d))])
            far.append(-1 if f == a.index else f)
        todo = np.array([f for f in far if f >= 0], dtype=int)
        self.cond.exact(todo)
        self.stats.counts["probes"] += len(todo)
        ok = [True] * len(groups)
        probed = [k for k, f in enumerate(far) if f >= 0]
        if probed:
            st, val = self._predict_rows([groups[k].anchor for k in probed], todo)
            err = np.abs(self.cond.capabilities_of(st, val)[:, self.cap_cols] - self._xi_exact(todo))
            for k, e in zip(probed, err):
                self.probe_errors.append(e)
                ok[k] = bool(np.all(np.nan_to_num(e) <= self.eps_pr))
                self.stats.counts["probe_failures"] += not ok[k]
        return ok

    # ------------------------------------------------------------------ run
    def run(self) -> np.ndarray:
        """Returns the candidate indices evaluated exactly and certified, best J first."""
        c, cfg = self.cond, self.cfg
        d1 = c.d1
        t0 = time.perf_counter()
        feats: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for s in np.unique(c.scene_index[d1]):
            idx = d1[c.scene_index[d1] == s]
            feats[int(s)] = (idx, self._features(idx))
        groups = self._make_groups([(s, idx, X) for s, (idx, X) in feats.items()],
                                   cfg.delta_grp, 0)
        self.stats.counts["groups"] = len(groups)
        self.stats.timings_s["grouping"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        self._find_anchors(groups)
        self.stats.timings_s["anchors"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        final: list[Group] = []
        if self.validate and self.group:
            passed = self._probe(groups)
            failed = [g for g, ok in zip(groups, passed) if not ok]
            final += [g for g, ok in zip(groups, passed) if ok]
            self.stats.counts["regroups"] += len(failed)
            subs = self._make_groups([(g.surface, g.members, g.X) for g in failed],
                                     0.5 * cfg.delta_grp, 1)
            self.stats.counts["groups"] += len(subs)
            self._find_anchors(subs)
            for sg, ok in zip(subs, self._probe(subs)):
                if not ok:
                    sg.exact_all = True
                    sg.anchor = None
                final.append(sg)
        else:
            final = groups
        exact_members = [g.members for g in final if g.exact_all]
        if exact_members:
            c.exact(np.concatenate(exact_members))
        self.stats.timings_s["validation"] = time.perf_counter() - t0

        self.groups = final  #: the final groups (anchor or exact_all), for introspection
        t0 = time.perf_counter()
        for gid, g in enumerate(final):
            self._assign(gid, g)
        self.stats.timings_s["prediction"] = time.perf_counter() - t0

        cons_idx, cons_j = self._neighbours(final, feats)

        # Ranking by Ĵ (exact where available), exact shortlist, exact argmax.
        t0 = time.perf_counter()
        have = c.store.have[d1]
        xi_hat = np.zeros((len(d1), 3))
        predicted = self.owner[d1] >= 0
        if np.any(predicted):
            xi_hat[predicted] = c.capabilities_of(self.pred_status[d1[predicted]],
                                                  self.pred_value[d1[predicted]])
        if np.any(have):
            xi_hat[have] = c.exact_xi(d1[have])
        orphan = ~have & ~predicted
        if np.any(orphan):  # cannot happen: every D1 member has an anchor or is exact
            c.exact(d1[orphan])
            xi_hat[orphan] = c.exact_xi(d1[orphan])
        J_hat = c.objective_of(xi_hat, d1)
        J_hat[np.searchsorted(d1, cons_idx)] = cons_j
        self.j_hat = J_hat                                   #: Ĵ over D1 (exact where known)
        self.exact_before_shortlist = c.store.have[d1].copy()  #: D1 members exact before it
        self.ranking = d1[np.argsort(-J_hat, kind="stable")]  #: D1 by decreasing Ĵ
        short = self.ranking[: cfg.n_short]
        c.exact(short)
        self.stats.counts["shortlist"] = len(short)
        exact = d1[c.store.have[d1]]
        J = c.objective_of(c.exact_xi(exact), exact)
        self.stats.timings_s["shortlist"] = time.perf_counter() - t0
        return exact[np.argsort(-J, kind="stable")]

    def _still_predicted(self, groups: list[Group],
                         feats: dict[int, tuple[np.ndarray, np.ndarray]]
                         ) -> Iterator[tuple[np.ndarray, list[tuple[int, Group]], np.ndarray]]:
        """Per surface with at least two valid anchors: (todo, mine, D) — the members not yet
        exact, that surface's (group id, group) with an anchor, and the metric distances
        (n_todo, A) from each member to each of those anchors."""
        c = self.cond
        anchors = [(gid, g) for gid, g in enumerate(groups) if g.anchor is not None]
        for s, (idx, X) in feats.items():
            mine = [(gid, g) for gid, g in anchors if g.surface == s]
            todo_mask = ~c.store.have[idx] & (self.owner[idx] >= 0)
            if len(mine) < 2 or not todo_mask.any():
                continue
            AX = X[np.searchsorted(idx, [g.anchor.index for _, g in mine])]   # idx ascending
            yield idx[todo_mask], mine, cdist(X[todo_mask], AX)

    def _neighbours(self, groups: list[Group], feats: dict[int, tuple[np.ndarray, np.ndarray]]
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Per surface with at least two valid anchors, from one table of every member's
        prediction from every anchor there: the cross-anchor check (when validating), then the
        consensus Ĵ of the members still predicted. Returns (candidate indices, their Ĵ); empty
        when ``consensus_margin`` is None.

        Cross-anchor: members (not yet exact) within Δ_grp of another group's anchor on their
        surface are predicted from that anchor too; a capability disagreement over ε_× with
        their own anchor's prediction → exact evaluation.

        Consensus: each reserve of a member still predicted is the median of its predictions
        from every valid anchor on its surface within d_own + ``consensus_margin`` (d_own: the
        distance to its own anchor, which is always in); ρ, ξ, Ĵ follow from those reserves.
        One anchor's first-order model is accurate only within ~0.1 of the metric while members
        sit ~1 from it (docs/selection.md); anchors at a similar distance err differently, and
        a median per reserve keeps one collapsed LP prediction from zeroing ρ."""
        c, cfg, margin = self.cond, self.cfg, self.cfg.consensus_margin
        timings = self.stats.timings_s
        idx_out: list[np.ndarray] = []
        j_out: list[np.ndarray] = []
        if not self.validate and margin is None:
            return np.zeros(0, dtype=int), np.zeros(0)
        for todo, mine, D in self._still_predicted(groups, feats):
            t0 = time.perf_counter()
            gids = np.array([gid for gid, _ in mine])
            own = self.owner[todo][:, None] == gids[None, :]   # one True per row
            st, V = self._predict_table([g.anchor for _, g in mine], todo)   # (n, A, P, L)
            timings["prediction"] += time.perf_counter() - t0
            if self.validate:
                t0 = time.perf_counter()
                foreign = (D <= cfg.delta_grp) & ~own
                rows = np.flatnonzero(foreign.any(axis=1))
                self.stats.counts["cross_anchor_checks"] += len(rows)
                if len(rows):
                    xi = self._xi_table(st, V[rows])                    # (r, A, caps)
                    err = np.nan_to_num(np.abs(xi - xi[own[rows]][:, None]))
                    bad = np.any(err > self.eps_x, axis=2) & foreign[rows]
                    recheck = todo[rows[bad.any(axis=1)]]
                    if len(recheck):
                        c.exact(recheck)
                        self.stats.counts["cross_anchor_reevaluations"] += len(recheck)
                timings["validation"] += time.perf_counter() - t0
            if margin is not None:
                t0 = time.perf_counter()
                keep = ~c.store.have[todo]
                if keep.any():
                    Dk, ownk, left = D[keep], own[keep], todo[keep]
                    near = ownk | (Dk <= Dk[ownk][:, None] + margin)   # Dk[ownk]: d_own
                    val = _median_over_present(V[keep], near)
                    idx_out.append(left)
                    j_out.append(c.objective_of(c.capabilities_of(self.pred_status[left], val), left))
                timings["prediction"] += time.perf_counter() - t0
        if not idx_out:
            return np.zeros(0, dtype=int), np.zeros(0)
        return np.concatenate(idx_out), np.concatenate(j_out)
