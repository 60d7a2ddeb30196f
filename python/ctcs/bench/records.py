"""What the benchmark keeps of one condition: per-method outcomes and per-surface counts.

Records are plain, picklable values (they travel back from worker processes) and serialise
to JSON without loss (``to_dict`` / ``from_dict``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ctcs.selection.result import SelectionResult


@dataclass(frozen=True)
class MethodRecord:
    """One method on one condition.

    objective: exact J of the selection, 0 when nothing is certified; runtime_s: the method's
    wall time [s] (timings_s["total"]: shared T1 screening + its own work, candidate
    generation excluded); d1: size of D1 under the method's contact model; capabilities:
    ξ {wrench [N, scaled], reach [m], mobility [m/s] or None} of the selection."""

    method: str
    status: str
    certified: bool
    objective: float
    surface: str | None
    candidate_index: int | None
    runtime_s: float
    exact_evaluations: int
    lp_solves: int
    d1: int
    capabilities: dict[str, float | None] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)       #: per-stage counts of the method
    timings_s: dict[str, float] = field(default_factory=dict)  #: per-stage wall times [s]

    @classmethod
    def from_result(cls, res: SelectionResult) -> MethodRecord:
        return cls(
            method=res.method,
            status=res.status.value,
            certified=bool(res.certified),
            objective=float(res.objective) if res.certified else 0.0,
            surface=res.surface if res.certified else None,
            candidate_index=int(res.candidate_index) if res.certified else None,
            runtime_s=float(res.timings_s["total"]),
            exact_evaluations=int(res.counts["exact_evaluations"]),
            lp_solves=int(res.counts["lp_solves"]),
            d1=int(res.counts["d1"]),
            capabilities={k: (None if v is None else float(v))
                          for k, v in res.capabilities.items()},
            counts={k: int(v) for k, v in res.counts.items()},
            timings_s={k: float(v) for k, v in res.timings_s.items()},
        )

    def selection(self) -> tuple[Any, ...]:
        """What must not depend on timing, threads or worker processes."""
        return (self.status, self.surface, self.candidate_index, self.objective,
                self.exact_evaluations, self.lp_solves, self.d1)

    def to_dict(self) -> dict[str, Any]:
        return {
            "status": self.status, "certified": self.certified, "objective": self.objective,
            "surface": self.surface, "candidate_index": self.candidate_index,
            "runtime_s": self.runtime_s, "exact_evaluations": self.exact_evaluations,
            "lp_solves": self.lp_solves, "d1": self.d1, "capabilities": dict(self.capabilities),
            "counts": dict(self.counts), "timings_s": dict(self.timings_s),
        }

    @classmethod
    def from_dict(cls, method: str, d: dict[str, Any]) -> MethodRecord:
        return cls(method=method, **{k: d[k] for k in (
            "status", "certified", "objective", "surface", "candidate_index", "runtime_s",
            "exact_evaluations", "lp_solves", "d1", "capabilities")},
                   counts=dict(d.get("counts", {})), timings_s=dict(d.get("timings_s", {})))


@dataclass(frozen=True)
class ConditionRecord:
    """One condition of the grid and every requested method on its shared candidate set.

    grid_index: position in ``paper_grid(mode)`` (0–195); seed: the candidate seed used
    (``ctcs select --preset <preset> --seed <seed>`` reproduces one method's selection);
    candidates_per_surface: accepted candidates per surface; d1_per_surface: members of D1
    (T1 in every phase, with the support contact) per surface; generation_s: candidate
    generation wall time [s], shared by all methods."""

    grid_index: int
    preset: str
    seed: int
    candidates: int
    candidates_per_surface: dict[str, int]
    d1_per_surface: dict[str, int]
    generation_s: float
    methods: dict[str, MethodRecord]

    def to_dict(self) -> dict[str, Any]:
        return {
            "grid_index": self.grid_index, "preset": self.preset, "seed": self.seed,
            "candidates": self.candidates,
            "candidates_per_surface": dict(self.candidates_per_surface),
            "d1_per_surface": dict(self.d1_per_surface), "generation_s": self.generation_s,
            "methods": {m: r.to_dict() for m, r in self.methods.items()},
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ConditionRecord:
        return cls(grid_index=int(d["grid_index"]), preset=d["preset"], seed=int(d["seed"]),
                   candidates=int(d["candidates"]),
                   candidates_per_surface=dict(d["candidates_per_surface"]),
                   d1_per_surface=dict(d["d1_per_surface"]),
                   generation_s=float(d["generation_s"]),
                   methods={m: MethodRecord.from_dict(m, r) for m, r in d["methods"].items()})
