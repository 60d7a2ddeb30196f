"""The typed result of a selection."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np


class SelectionStatus(str, enum.Enum):
    SELECTED = "selected"                  #: a certified candidate with exact capabilities
    NO_CERTIFIED = "no_certified_candidate"  #: no candidate satisfies T1 in every phase
    NO_CANDIDATES = "no_candidates"        #: no candidate passed C1, C2, limits and IK


METHODS = ("ctcs", "exhaustive", "ground-only", "fixed-contact", "ctcs-nv", "ctcs-sa", "ctcs-ffs")


@dataclass(frozen=True, eq=False)
class SelectionResult:
    """Outcome of one selection.

    capabilities: ξ {wrench [N, scaled], reach [m], mobility [m/s] (None when sticking)};
    objective: exact J; counts: per-stage counts; timings_s: per-stage wall times [s]."""

    status: SelectionStatus
    method: str
    surface: str | None
    candidate_index: int | None
    q: np.ndarray | None
    theta: np.ndarray | None
    capabilities: dict[str, float | None]
    objective: float
    counts: dict[str, int]
    timings_s: dict[str, float]
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        return self.status == SelectionStatus.SELECTED

    def to_dict(self) -> dict[str, Any]:
        return {
            "status": self.status.value,
            "method": self.method,
            "surface": self.surface,
            "objective": float(self.objective),
            "capabilities": self.capabilities,
            "candidate": {
                "index": self.candidate_index,
                "q": None if self.q is None else [float(x) for x in self.q],
                "theta": None if self.theta is None else [float(x) for x in self.theta],
            },
            "timings_s": {k: float(v) for k, v in self.timings_s.items()},
            "counts": {k: int(v) for k, v in self.counts.items()},
            **({"extra": self.extra} if self.extra else {}),
        }
