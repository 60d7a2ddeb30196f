"""q(θ) and Y = D_θ q on the C++ batch realizer (``ctcs._core.candidates.Realizer``).

:class:`CandidateRealizer` binds one task to one scene: per surface it builds the C++
``SurfaceSpec`` (normal, tangents, region A_Π, robot point, the world target
p_e^d = stance point + R_support · task.ee_position_m, the anchors of θ's base offsets, the
walking velocity and duration of C2). The maths lives in C++ (cpp/src/candidates); this
module validates inputs and shapes the results.
"""

from __future__ import annotations

import enum
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ctcs import _core
from ctcs.candidates.theta import ARM, THETA_SIZE, theta_bounds
from ctcs.config import Config, default_config
from ctcs.model import RobotModel, load_robot
from ctcs.model.clearance import robot_link_boxes
from ctcs.model.joint_order import NERO_JOINTS
from ctcs.scene import Scene, Surface, load_scene
from ctcs.task import TaskSpec

_log = logging.getLogger(__name__)

#: |‖quat‖ − 1| above which a given configuration's base quaternion is rejected (check)
_UNIT_QUATERNION_TOL = 1e-9

#: Why a sample was rejected; values and names come from the C++ enum (theta.hpp).
RejectionReason = enum.IntEnum(  # type: ignore[misc]
    "RejectionReason", {n.upper(): i for i, n in enumerate(_core.candidates.REASON_NAMES)})
REASON_NAMES: tuple[str, ...] = tuple(_core.candidates.REASON_NAMES)


class CandidateError(ValueError):
    """Bad input to candidate generation (shapes, NaN, unknown surface, …)."""


def default_threads() -> int:
    """Worker threads of the C++ batches: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True, eq=False)
class Realization:
    """Result of a batch realization (N samples).

    q: (N, 26) configurations (meaningful where accepted); reason: (N,) uint8 codes of
    :data:`RejectionReason` (0 = accepted); arm_iterations: (N,) IK iterations;
    arm_residual_m: (N,) final ‖p_ee − p_e^d‖ [m] (0 where the arm IK was not reached)."""

    q: np.ndarray
    reason: np.ndarray
    arm_iterations: np.ndarray
    arm_residual_m: np.ndarray

    @property
    def accepted(self) -> np.ndarray:
        """(N,) bool."""
        return self.reason == RejectionReason.ACCEPTED

    def reason_names(self) -> list[str]:
        return [REASON_NAMES[int(r)] for r in self.reason]


def realizer_settings(config: Config, robot: RobotModel) -> _core.candidates.RealizerSettings:
    """The C++ realizer's settings: the foot radius from the robot description, the filters from
    ``config.candidates`` (the C++ struct holds no values of its own)."""
    s = _core.candidates.RealizerSettings()
    s.foot_radius_m = robot.description.foot_radius_m
    s.leg_extension_max = config.candidates.leg_extension_max
    s.arm_limit_margin_rad = config.candidates.arm_limit_margin_rad
    s.clearance_m = config.candidates.clearance_m
    return s


def clearance_spec(robot: RobotModel, scene: Scene) -> _core.candidates.ClearanceSpec:
    """The clearance filter's geometry: the robot's link boxes (:mod:`ctcs.model.clearance`)
    and every solid of the scene (each surface's :attr:`Surface.solids_m`)."""
    spec = _core.candidates.ClearanceSpec()
    links = []
    for b in robot_link_boxes(robot):
        lb = _core.candidates.LinkBoxSpec()
        lb.frame = b.frame
        lb.centre_m = np.array(b.centre_m)
        lb.axes = np.array(b.axes)
        lb.half_extents_m = np.array(b.half_extents_m)
        links.append(lb)
    solids = []
    for s in scene.surfaces:
        for k, (lo, hi) in enumerate(s.solids_m):
            sp = _core.candidates.SolidSpec()
            sp.name = s.name if k == 0 else f"{s.name}_{k}"
            sp.lower_m, sp.upper_m = lo, hi
            solids.append(sp)
    spec.links = links
    spec.solids = solids
    return spec


def _surface_spec(surface: Surface, task: TaskSpec, config: Config) -> _core.candidates.SurfaceSpec:
    c = config.candidates
    s = _core.candidates.SurfaceSpec()
    s.name = surface.name
    t1, t2 = surface.tangents
    s.normal = surface.normal
    s.tangent1 = t1
    s.tangent2 = t2
    s.point_m = surface.point_m
    s.polygon_m = surface.polygon_m
    s.robot_point = surface.robot_point
    s.stance_point_m = surface.stance_point_m
    s.ee_target_m = surface.stance_point_m + surface.support_rotation @ task.ee_position_m
    s.along_anchor_m = float(t1 @ surface.stance_point_m)
    if surface.kind == "vertical_plane":
        s.second_anchor_m = c.nominal_base_height_m
        s.second_anchor_of = _core.candidates.SecondAnchor.BASE
    elif surface.kind == "horizontal_bar":
        s.second_anchor_m = float(surface.params["height_m"])
        s.second_anchor_of = _core.candidates.SecondAnchor.CONTACT_POINT
    elif surface.kind == "horizontal_top":
        s.second_anchor_m = float(t2 @ surface.stance_point_m)
        s.second_anchor_of = _core.candidates.SecondAnchor.BASE
    else:  # pragma: no cover - the scene loader rejects unknown kinds
        raise CandidateError(f"surface '{surface.name}': unsupported kind {surface.kind!r}")
    s.walking = task.walking
    s.base_velocity_mps = task.base_velocity_mps
    s.walk_duration_s = config.task.walk_duration_s
    return s


class CandidateRealizer:
    """The realization q(θ) of one task on the surfaces of one scene.

    task: the task (p_e^d, mode, v_b^d); scene: default scene if None; surfaces: names to
    consider (default: all, in scene order) — ``surface_index`` arguments index this list."""

    def __init__(self, task: TaskSpec, scene: Scene | None = None, *,
                 surfaces: Sequence[str] | None = None, robot: RobotModel | None = None,
                 config: Config | None = None) -> None:
        if not isinstance(task, TaskSpec):
            raise CandidateError(f"task: expected a TaskSpec, got {type(task).__name__}")
        self.task = task
        self.scene = scene if scene is not None else load_scene()
        self.robot = robot if robot is not None else load_robot()
        self.config = config if config is not None else default_config()
        if surfaces is None:
            chosen = self.scene.surfaces
        else:
            if isinstance(surfaces, str):
                raise CandidateError("surfaces: expected a sequence of surface names, got a string")
            names = list(surfaces)
            unknown = [n for n in names if n not in self.scene.names]
            if unknown:
                raise CandidateError(f"surfaces: unknown surface(s) {unknown} (scene "
                                     f"'{self.scene.name}' has {', '.join(self.scene.names)})")
            if len(set(names)) != len(names):
                raise CandidateError(f"surfaces: duplicate names in {names}")
            if not names:
                raise CandidateError("surfaces: empty selection")
            chosen = tuple(self.scene.surface(n) for n in names)
        self.surfaces: tuple[Surface, ...] = tuple(chosen)
        #: surfaces skipped for this task (walking with v_b^d not tangent), name → reason
        self.skipped: dict[str, str] = {}
        if task.walking:
            for s in self.surfaces:
                if not task.tangent_to(s.normal):
                    self.skipped[s.name] = (f"v_b^d not tangent to the surface "
                                            f"(n·v = {float(s.normal @ task.base_velocity_mps):.3g} m/s)")
        self._core = _core.candidates.Realizer(
            str(self.robot.urdf_path), self.robot.nominal_stand,
            [_surface_spec(s, task, self.config) for s in self.surfaces],
            realizer_settings(self.config, self.robot),
            list(self.robot.description.foot_frames), self.robot.model.frames[self.robot.ee_frame_id].name,
            clearance_spec(self.robot, self.scene))
        iq = np.array([self.robot.q_index(j) for j in NERO_JOINTS])
        self._arm_nominal = self.robot.nominal_stand[iq]
        self._arm_lower = self.robot.model.lowerPositionLimit[iq]
        self._arm_upper = self.robot.model.upperPositionLimit[iq]

    @property
    def surface_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.surfaces)

    def theta_bounds(self, surface_index: int) -> tuple[np.ndarray, np.ndarray]:
        """Sampling box (lo, hi), each (19,), on surface ``surface_index``."""
        return theta_bounds(self.surfaces[surface_index], self.config.candidates,
                            self._arm_nominal, self._arm_lower, self._arm_upper)

    def nominal_theta(self) -> np.ndarray:
        """θ of the nominal stance (19,): nominal arm seed, zero offsets and attitude."""
        th = np.zeros(THETA_SIZE)
        th[ARM] = self._arm_nominal
        return th

    # ------------------------------------------------------------------ validation
    def _check(self, theta: np.ndarray, surface_index) -> tuple[np.ndarray, np.ndarray, bool]:
        th = np.asarray(theta, dtype=float)
        single = th.ndim == 1
        if single:
            th = th[None, :]
        if th.ndim != 2 or th.shape[1] != THETA_SIZE:
            raise CandidateError(f"theta: expected shape (N, {THETA_SIZE}) or ({THETA_SIZE},), "
                                 f"got {np.shape(theta)}")
        if not np.all(np.isfinite(th)):
            rows = np.flatnonzero(~np.all(np.isfinite(th), axis=1))
            raise CandidateError(f"theta: NaN or inf in row(s) {rows[:10].tolist()}")
        return np.ascontiguousarray(th), self._surface_indices(surface_index, len(th)), single

    def _surface_indices(self, surface_index, count: int) -> np.ndarray:
        si = np.asarray(surface_index)
        if si.dtype.kind not in "iu":
            raise CandidateError(f"surface_index: expected integers, got dtype {si.dtype}")
        si = np.broadcast_to(si, (count,)) if si.ndim == 0 else si
        if si.shape != (count,):
            raise CandidateError(f"surface_index: expected shape ({count},), got {si.shape}")
        n = len(self.surfaces)
        if si.size and (si.min() < 0 or si.max() >= n):
            raise CandidateError(f"surface_index: values must be in [0, {n}) "
                                 f"({', '.join(self.surface_names)})")
        return np.ascontiguousarray(si, dtype=np.int32)

    def _configurations(self, q: np.ndarray) -> tuple[np.ndarray, bool]:
        """q (N, 26) or (26,), finite → ((N, 26) array, whether one was given)."""
        arr = np.asarray(q, dtype=float)
        single = arr.ndim == 1
        if single:
            arr = arr[None, :]
        nq = self.robot.nq
        if arr.ndim != 2 or arr.shape[1] != nq:
            raise CandidateError(f"q: expected shape (N, {nq}) or ({nq},), got {np.shape(q)}")
        if not np.all(np.isfinite(arr)):
            rows = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
            raise CandidateError(f"q: NaN or inf in row(s) {rows[:10].tolist()}")
        return arr, single

    # ------------------------------------------------------------------ batch calls
    def realize(self, theta: np.ndarray, surface_index, *, threads: int | None = None,
                complete: bool = False) -> Realization:
        """Realise θ (N, 19) or (19,) on surfaces ``surface_index`` (N,) or scalar.

        complete: False stops each sample at its first failing filter (q is then only partly
        built); True solves every equation that has a solution even past a failing region
        or limit filter (for finite differences and diagnosis); the reasons are the same."""
        th, si, _ = self._check(theta, surface_index)
        q, reason, iters, resid = self._core.realize(th, si, threads or default_threads(),
                                                     bool(complete))
        return Realization(q=q, reason=reason, arm_iterations=iters, arm_residual_m=resid)

    def check(self, q: np.ndarray, surface_index, *, threads: int | None = None) -> np.ndarray:
        """Whether given configurations are candidates: q (N, 26) or (26,) on
        ``surface_index`` (N,) or scalar → reason (N,) (or one) uint8 codes of
        :data:`RejectionReason`, 0 where q meets every condition a realization meets (C1 on
        the plane and in A_Π, C2, the four feet on the ground, leg extension and limits, the
        end effector at p_e^d and not singular, the arm's limit margin), positions to
        ``RealizerSettings.check_tol_m`` (1 µm). Else the first failure, in that order.

        Raises CandidateError on a wrong shape, NaN or inf, or a base quaternion that is not
        unit (|‖quat‖ − 1| > 1e-9: q is a configuration, never normalised here)."""
        arr, single = self._configurations(q)
        bad = np.flatnonzero(np.abs(np.linalg.norm(arr[:, 3:7], axis=1) - 1.0) > _UNIT_QUATERNION_TOL)
        if bad.size:
            raise CandidateError(f"q: the base quaternion q[3:7] is not unit in row(s) "
                                 f"{bad[:10].tolist()}")
        si = self._surface_indices(surface_index, len(arr))
        reason = self._core.check(np.ascontiguousarray(arr), si, threads or default_threads())
        return reason[0] if single else reason

    def link_clearance_m(self, q: np.ndarray, *, threads: int | None = None) -> np.ndarray:
        """Least separation [m] of the robot's link boxes from the scene's solids at q (N, 26)
        or (26,) → (N,) (or one): positive, a lower bound of the gap; negative, the least
        overlap (``candidates.clearance_m`` is the filter's threshold)."""
        arr, single = self._configurations(q)
        out = self._core.link_clearance(np.ascontiguousarray(arr), threads or default_threads())
        return out[0] if single else out

    def sensitivity(self, theta: np.ndarray, surface_index, *, threads: int | None = None,
                    allow_failures: bool = False) -> np.ndarray:
        """Y = D_θ q (N, 25, 19) (or (25, 19) for one θ), in the tangent space:
        q(θ + dθ) ≈ pin.integrate(model, q(θ), Y dθ).

        Raises CandidateError where the realization equations have no solution (leg or arm
        IK fails), unless allow_failures (then those rows are NaN). Region and limit filters
        do not matter here: Y exists wherever the equations do."""
        th, si, single = self._check(theta, surface_index)
        Y, _, reason = self._core.sensitivity(th, si, threads or default_threads())
        bad = ~np.all(np.isfinite(Y.reshape(len(Y), -1)), axis=1)
        if bad.any() and not allow_failures:
            names = sorted({REASON_NAMES[int(r)] for r in reason[bad]})
            raise CandidateError(f"sensitivity: {int(bad.sum())} of {len(Y)} samples have no "
                                 f"realization (reasons: {', '.join(names)})")
        return Y[0] if single else Y


def sensitivity(theta: np.ndarray, surface_index, task: TaskSpec, scene: Scene | None = None, *,
                surfaces: Sequence[str] | None = None, threads: int | None = None) -> np.ndarray:
    """Y = D_θ q (N, 25, 19) for θ (N, 19) on ``surface_index`` (N,) into ``surfaces``
    (default: the scene's surfaces in order, as :func:`generate_candidates` numbers them)."""
    return CandidateRealizer(task, scene, surfaces=surfaces).sensitivity(theta, surface_index,
                                                                         threads=threads)
