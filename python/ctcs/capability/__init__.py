"""Exact capability evaluation (SPEC §5): the whole-body LPs, reserves, ρ, ξ and J."""

from __future__ import annotations

from ctcs.capability.capabilities import (
    CAPABILITIES,
    Capabilities,
    capabilities_from_reserves,
    objective,
)
from ctcs.capability.evaluator import (
    EvalStatus,
    ExactEvaluation,
    ExactEvaluator,
    LpKind,
    LpSpec,
    lp_limits_from_config,
)

__all__ = [
    "CAPABILITIES",
    "Capabilities",
    "EvalStatus",
    "ExactEvaluation",
    "ExactEvaluator",
    "LpKind",
    "LpSpec",
    "capabilities_from_reserves",
    "lp_limits_from_config",
    "objective",
]
