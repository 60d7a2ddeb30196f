"""From directional reserves to capabilities (SPEC §5) — the only place this maths lives.

r_j = min(r_j⁺, r_j⁻); ρ_wrench = (Σ_j r_j⁻²)^(-1/2) over the 6 scaled wrench axes [N],
ρ_reach likewise over the 3 position axes [m], ρ_mob = min(r⁺, r⁻) [m/s]; any zero reserve
makes that ρ zero. ξ = the minimum of each ρ over the stance phases. Mobility is NaN in
sticking mode (omitted from ξ and J).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctcs.config import Weights

CAPABILITIES = ("wrench", "reach", "mobility")


def _ball_radius(r: np.ndarray) -> np.ndarray:
    """(Σ r_j⁻²)^(-1/2) over the last axis, 0 where any r_j is 0; r: (..., k) ≥ 0."""
    r = np.asarray(r, dtype=float)
    zero = np.any(r <= 0.0, axis=-1)
    with np.errstate(divide="ignore"):
        inv = np.where(r > 0.0, 1.0 / np.where(r > 0.0, r, 1.0) ** 2, np.inf)
    out = 1.0 / np.sqrt(np.sum(inv, axis=-1))
    return np.where(zero, 0.0, out)


@dataclass(frozen=True)
class Capabilities:
    """rho: (N, P, 3) per phase; xi: (N, 3) weakest phase; columns wrench, reach, mobility."""

    rho: np.ndarray
    xi: np.ndarray

    @property
    def wrench(self) -> np.ndarray:
        return self.xi[:, 0]

    @property
    def reach(self) -> np.ndarray:
        return self.xi[:, 1]

    @property
    def mobility(self) -> np.ndarray:
        return self.xi[:, 2]


def capabilities_from_reserves(wrench_pm: np.ndarray, reach_pm: np.ndarray,
                               mobility_pm: np.ndarray | None) -> Capabilities:
    """Reserves → capabilities.

    wrench_pm: (N, P, 6, 2) scaled wrench reserves [N] for (+, −) along each task axis;
    reach_pm: (N, P, 3, 2) [m]; mobility_pm: (N, P, 2) [m/s] or None (sticking)."""
    w = np.min(np.asarray(wrench_pm, dtype=float), axis=-1)
    r = np.min(np.asarray(reach_pm, dtype=float), axis=-1)
    rho_w = _ball_radius(w)
    rho_r = _ball_radius(r)
    if mobility_pm is None:
        rho_m = np.full(rho_w.shape, np.nan)
    else:
        rho_m = np.maximum(np.min(np.asarray(mobility_pm, dtype=float), axis=-1), 0.0)
    rho = np.stack([rho_w, rho_r, rho_m], axis=-1)
    xi = np.min(rho, axis=1)
    return Capabilities(rho=rho, xi=xi)


def objective(xi: np.ndarray, c_acq: np.ndarray, weights: Weights) -> np.ndarray:
    """J = Σ_k α_k ξ_k − α_acq C_acq; xi: (N, 3) (mobility NaN = omitted); c_acq: (N,)."""
    xi = np.asarray(xi, dtype=float)
    alpha = np.array([weights.wrench, weights.reach, weights.mobility])
    terms = np.where(np.isnan(xi), 0.0, xi * alpha)
    return terms.sum(axis=-1) - weights.acquisition * np.asarray(c_acq, dtype=float)
