"""The Table I metrics (SPEC §6) from per-condition records.

Per method, over the n conditions of one run:

* certification_rate — share of conditions with a certified selection;
* mean_objective — mean exact J, an uncertified condition counting 0;
* selection_agreement — over the conditions Exhaustive certifies, the share where the method
  selects the same candidate (index in the shared candidate set); None without Exhaustive or
  when Exhaustive certifies none;
* runtime_s_per_condition — mean method runtime [s] (shared T1 screening + own work; the
  shared candidate generation is excluded and reported per mode);
* speedup — Σ Exhaustive runtime / Σ method runtime, both measured in this run;
* surface_selection_rate — surface → share of the method's certified conditions that select
  it (0 everywhere when it certifies none);
* objective_gap_pct — 100 (mean_objective − mean_objective_Exh) / |mean_objective_Exh|
  (Exh = Exhaustive); None without Exhaustive or when its mean objective is 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ctcs.bench.records import ConditionRecord

EXHAUSTIVE = "exhaustive"


@dataclass(frozen=True)
class MethodRow:
    """One row of Table I (see the module docstring for each key)."""

    certification_rate: float
    mean_objective: float
    selection_agreement: float | None
    runtime_s_per_condition: float
    speedup: float | None
    surface_selection_rate: dict[str, float]
    objective_gap_pct: float | None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class MethodWork:
    """How much exact work a method did: counts and means per condition."""

    certified_conditions: int
    exact_evaluations_per_condition: float
    lp_solves_per_condition: float
    runtime_s_total: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def surfaces_of(records: Sequence[ConditionRecord]) -> list[str]:
    """Surface names in candidate-set order (union over the records)."""
    out: list[str] = []
    for r in records:
        for s in r.candidates_per_surface:
            if s not in out:
                out.append(s)
    return out


def method_rows(records: Sequence[ConditionRecord], methods: Sequence[str],
                surfaces: Sequence[str]) -> dict[str, MethodRow]:
    """Table I rows, one per method, over ``records`` (every record has every method)."""
    n = len(records)
    if n == 0:
        raise ValueError("method_rows: no conditions")
    exh = EXHAUSTIVE in methods
    exh_total = sum(r.methods[EXHAUSTIVE].runtime_s for r in records) if exh else 0.0
    exh_mean_j = float(np.mean([r.methods[EXHAUSTIVE].objective for r in records])) if exh else 0.0
    exh_cert = [r for r in records if exh and r.methods[EXHAUSTIVE].certified]
    rows: dict[str, MethodRow] = {}
    for m in methods:
        recs = [r.methods[m] for r in records]
        certified = [x for x in recs if x.certified]
        total = sum(x.runtime_s for x in recs)
        mean_j = float(np.mean([x.objective for x in recs]))
        agree = None
        if exh_cert:
            same = sum(r.methods[m].certified and r.methods[m].candidate_index
                       == r.methods[EXHAUSTIVE].candidate_index for r in exh_cert)
            agree = same / len(exh_cert)
        rate = {s: (sum(x.surface == s for x in certified) / len(certified) if certified else 0.0)
                for s in surfaces}
        rows[m] = MethodRow(
            certification_rate=len(certified) / n,
            mean_objective=mean_j,
            selection_agreement=agree,
            runtime_s_per_condition=total / n,
            speedup=(exh_total / total if exh and total > 0 else None),
            surface_selection_rate=rate,
            objective_gap_pct=(100.0 * (mean_j - exh_mean_j) / abs(exh_mean_j)
                               if exh and exh_mean_j != 0 else None),
        )
    return rows


def method_work(records: Sequence[ConditionRecord],
                methods: Sequence[str]) -> dict[str, MethodWork]:
    n = len(records)
    out: dict[str, MethodWork] = {}
    for m in methods:
        recs = [r.methods[m] for r in records]
        out[m] = MethodWork(
            certified_conditions=sum(x.certified for x in recs),
            exact_evaluations_per_condition=sum(x.exact_evaluations for x in recs) / n,
            lp_solves_per_condition=sum(x.lp_solves for x in recs) / n,
            runtime_s_total=sum(x.runtime_s for x in recs),
        )
    return out


def d1_availability(records: Sequence[ConditionRecord],
                    surfaces: Sequence[str]) -> dict[str, float]:
    """Surface → its share of D1, averaged over the conditions whose D1 is not empty."""
    shares = []
    for r in records:
        tot = sum(r.d1_per_surface.values())
        if tot:
            shares.append([r.d1_per_surface.get(s, 0) / tot for s in surfaces])
    if not shares:
        return dict.fromkeys(surfaces, 0.0)
    mean = np.mean(np.array(shares), axis=0)
    return {s: float(v) for s, v in zip(surfaces, mean)}


def d1_pass_rate(records: Sequence[ConditionRecord],
                 surfaces: Sequence[str]) -> dict[str, float]:
    """Surface → share of its candidates that enter D1 (pooled over conditions)."""
    out = {}
    for s in surfaces:
        cands = sum(r.candidates_per_surface.get(s, 0) for r in records)
        d1 = sum(r.d1_per_surface.get(s, 0) for r in records)
        out[s] = d1 / cands if cands else 0.0
    return out
