"""Candidates (SPEC §4): θ sampling, the realization q(θ), its sensitivity Y = D_θ q, and
the acquisition cost C_acq (SPEC §5).

θ layout (19 numbers; details in :mod:`ctcs.candidates.theta` and docs/candidates.md):
[arm posture seed q_s (7) rad, base offset along t1 (x) m, offset along t2 m (vertical
surfaces: height; tables: lateral y), roll, pitch rad, foothold (dx, dy) × FL, FR, RL, RR m].
"""

from __future__ import annotations

from ctcs.candidates.acquisition import AcquisitionTerms, acquisition_cost, acquisition_terms
from ctcs.candidates.generation import (
    REJECTION_REASONS,
    CandidateSet,
    SurfaceCounts,
    generate_candidates,
)
from ctcs.candidates.realization import (
    REASON_NAMES,
    CandidateError,
    CandidateRealizer,
    Realization,
    RejectionReason,
    sensitivity,
)
from ctcs.candidates.theta import THETA_NAMES, THETA_SIZE, theta_bounds

__all__ = [
    "AcquisitionTerms",
    "CandidateError",
    "CandidateRealizer",
    "CandidateSet",
    "REASON_NAMES",
    "REJECTION_REASONS",
    "Realization",
    "RejectionReason",
    "SurfaceCounts",
    "THETA_NAMES",
    "THETA_SIZE",
    "acquisition_cost",
    "acquisition_terms",
    "generate_candidates",
    "sensitivity",
    "theta_bounds",
]
