"""Exact evaluation of candidates through the C++ evaluator (``ctcs._core.capability``).

One call evaluates a batch of configurations (arrays in, arrays out), GIL released, on
several threads. Per candidate, phase and LP it returns a status (:class:`EvalStatus`),
the reserve t, the nondegeneracy margin and the simplex iterations.
"""

from __future__ import annotations

import enum
import os
from dataclasses import dataclass

import numpy as np

from ctcs import _core
from ctcs.capability.capabilities import Capabilities, capabilities_from_reserves
from ctcs.config import Config, default_config
from ctcs.model import RobotModel, load_robot
from ctcs.model.description import ROBOT_POINTS
from ctcs.scene import Scene, load_scene
from ctcs.task import TaskSpec

_FOOT_BITS = {"FL": 1, "FR": 2, "RL": 4, "RR": 8}


class EvalStatus(enum.IntEnum):
    NOT_EVALUATED = -1
    OPTIMAL = 0
    INFEASIBLE = 1
    UNBOUNDED = 2
    ITERATION_LIMIT = 3
    CAPPED = 4                   #: optimal at t_max: an unbounded direction reported at its cap
    INFEASIBLE_AT_ASSEMBLY = 5   #: a required joint rate alone breaks a joint limit
    INVALID_DATA = 6             #: the assembled LP had non-finite data (a singular leg)


class LpKind(enum.IntEnum):
    FEASIBILITY = 0
    WRENCH = 1
    REACH = 2
    MOBILITY = 3


@dataclass(frozen=True)
class LpSpec:
    kind: LpKind
    axis: int
    sign: int

    @property
    def label(self) -> str:
        if self.kind == LpKind.FEASIBILITY:
            return "T1"
        s = "+" if self.sign > 0 else "-"
        return f"{self.kind.name.lower()}{self.axis}{s}"


def lp_limits_from_config(config: Config, scene: Scene) -> _core.capability.LpLimits:
    lim = _core.capability.LpLimits()
    c = config.lp
    lim.ground_mu = scene.ground_mu
    for key in ("foot_force_min_N", "foot_force_max_N", "support_force_max_N",
                "base_lin_accel_max_mps2", "base_ang_accel_max_radps2", "epsilon_per_N",
                "rhs_perturbation_N",
                "t_max_wrench_N", "t_max_reach_m", "t_max_mobility_mps"):
        setattr(lim, key, float(getattr(c, key)))
    lim.epsilon_velocity = float(c.epsilon_per_N)
    lim.epsilon_accel = float(c.epsilon_per_N)
    return lim


def phase_masks(task: TaskSpec, phases=None) -> list[int]:
    """Stance bit masks (bit i = FL, FR, RL, RR) of the task's phases (or of ``phases``)."""
    ph = task.phases if phases is None else phases
    for phase in ph:
        unknown = [f for f in phase if f not in _FOOT_BITS]
        if unknown or not phase:
            raise ValueError(f"phase {phase!r}: feet must be among {tuple(_FOOT_BITS)}")
    return [sum(_FOOT_BITS[f] for f in phase) for phase in ph]


@dataclass(frozen=True, eq=False)
class ExactEvaluation:
    """Arrays (N, P, L) over candidates, stance phases and the LPs of :attr:`specs`."""

    specs: tuple[LpSpec, ...]
    phases: tuple[tuple[str, ...], ...]
    status: np.ndarray
    value: np.ndarray
    margin: np.ndarray
    iterations: np.ndarray         #: simplex iterations per LP (both phases)
    phase1_iterations: np.ndarray  #: of those, the phase-1 (feasibility) iterations
    lp_solves: int
    seconds: float
    walking: bool

    @property
    def t1(self) -> np.ndarray:
        """(N, P) bool: T1 holds in each phase."""
        return self.status[:, :, 0] == EvalStatus.OPTIMAL

    @property
    def certified(self) -> np.ndarray:
        """(N,) bool: T1 in every phase (membership of D1)."""
        return np.all(self.t1, axis=1)

    def _index(self, kind: LpKind) -> list[int]:
        return [i for i, s in enumerate(self.specs) if s.kind == kind]

    def reserves(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(wrench (N, P, 6, 2), reach (N, P, 3, 2), mobility (N, P, 2) or None); (+, −)."""
        v = self.value
        w = v[:, :, self._index(LpKind.WRENCH)].reshape(v.shape[0], v.shape[1], 6, 2)
        r = v[:, :, self._index(LpKind.REACH)].reshape(v.shape[0], v.shape[1], 3, 2)
        m = v[:, :, self._index(LpKind.MOBILITY)] if self.walking else None
        return w, r, m

    def capabilities(self) -> Capabilities:
        """Exact capabilities; zero wherever a phase is not certified."""
        w, r, m = self.reserves()
        cap = capabilities_from_reserves(w, r, m)
        ok = self.certified[:, None]
        xi = np.where(ok, cap.xi, np.where(np.isnan(cap.xi), np.nan, 0.0))
        return Capabilities(rho=cap.rho, xi=xi)


class ExactEvaluator:
    """Exact evaluation of whole-body configurations against a task (SPEC §5)."""

    def __init__(self, robot: RobotModel | None = None, scene: Scene | None = None,
                 config: Config | None = None, threads: int | None = None) -> None:
        self.robot = robot if robot is not None else load_robot()
        self.scene = scene if scene is not None else load_scene()
        self.config = config if config is not None else default_config()
        self.threads = threads if threads is not None else max(1, min(2, os.cpu_count() or 1))
        self.limits = lp_limits_from_config(self.config, self.scene)
        self._core = _core.capability.Evaluator(str(self.robot.urdf_path), self.limits)

    def specs(self, walking: bool) -> tuple[LpSpec, ...]:
        return tuple(LpSpec(LpKind(k), a, s) for k, a, s in self._core.lp_specs(walking))

    def _support_arrays(self, surface_index: np.ndarray, ground_only: bool):
        idx = np.asarray(surface_index, dtype=int)
        if idx.ndim != 1:
            raise ValueError("surface_index must be (N,)")
        if np.any(idx < 0) or np.any(idx >= len(self.scene.surfaces)):
            raise ValueError("surface_index out of range of the scene's surfaces")
        surfs = self.scene.surfaces
        rp = np.array([ROBOT_POINTS.index(surfs[i].robot_point) for i in idx], dtype=np.int32)
        normal = np.array([surfs[i].normal for i in idx], dtype=float).reshape(-1, 3)
        mu_s = np.array([surfs[i].mu_static for i in idx], dtype=float)
        mu_k = np.array([surfs[i].mu_kinetic for i in idx], dtype=float)
        present = np.full(len(idx), not ground_only)
        return rp, normal, mu_s, mu_k, present

    def evaluate(self, task: TaskSpec, q: np.ndarray, surface_index: np.ndarray, *,
                 ground_only: bool = False, screen_only: bool = False,
                 phases: tuple[tuple[str, ...], ...] | None = None) -> ExactEvaluation:
        """q: (N, nq) configurations; surface_index: (N,) index into scene.surfaces;
        phases: stance phases to evaluate (default: the task's).

        The LPs take each q to be a candidate on its surface (the plate on the plane, the
        feet on the ground, the tool at p_e^d): q from generation is; check any other q with
        ``CandidateRealizer.check`` first (``ctcs evaluate --candidates`` does)."""
        q = np.ascontiguousarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.robot.nq:
            raise ValueError(f"q must have shape (N, {self.robot.nq}), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("q contains NaN or inf")
        if len(surface_index) != len(q):
            raise ValueError("surface_index must have one entry per configuration")
        rp, normal, mu_s, mu_k, present = self._support_arrays(surface_index, ground_only)
        out = self._core.evaluate(q, rp, normal, mu_s, mu_k, present, task.walking,
                                  task.ee_wrench, task.base_velocity_mps, task.R_T,
                                  task.ell_w_m, task.tau_s, phase_masks(task, phases),
                                  screen_only=screen_only, threads=self.threads)
        return ExactEvaluation(specs=self.specs(task.walking),
                               phases=task.phases if phases is None else tuple(phases),
                               status=out["status"], value=out["value"], margin=out["margin"],
                               iterations=out["iterations"],
                               phase1_iterations=out["phase1_iterations"], lp_solves=int(out["lp_solves"]),
                               seconds=float(out["seconds"]), walking=task.walking)

    def solve_one(self, task: TaskSpec, q: np.ndarray, surface_index: int, phase: int,
                  spec: LpSpec, *, ground_only: bool = False) -> dict:
        """One LP with its data, primal–dual pair and d(reserve)/dq (nv,)."""
        q = self.robot.check_q(q)
        n_phases = len(task.phases)
        if isinstance(phase, bool) or not isinstance(phase, (int, np.integer)) or not 0 <= phase < n_phases:
            raise ValueError(f"phase must be an integer in [0, {n_phases}), got {phase!r}")
        rp, normal, mu_s, mu_k, present = self._support_arrays(np.array([surface_index]), ground_only)
        return self._core.solve_one(np.asarray(q, dtype=float), int(rp[0]), normal[0], float(mu_s[0]),
                                    float(mu_k[0]), bool(present[0]), task.walking, task.ee_wrench,
                                    task.base_velocity_mps, task.R_T, task.ell_w_m, task.tau_s,
                                    phase_masks(task)[phase], int(spec.kind), spec.axis, spec.sign)
