"""Acquisition cost C_acq(χ | q0) (SPEC §5): how far a candidate is from the current q0.

    C_acq = travel / travel_scale_m + ‖(Δroll, Δpitch)‖ / attitude_scale_rad
            + ‖Δq_joints‖ / joint_scale_rad

* travel [m]: the ground path from q0's base to the candidate's base through the lanes. In
  the default layout the lanes are parallel to x and open toward the start (the hall in
  front of them runs along y), so the path is |Δx| + |Δy| of the base positions.
* Δroll, Δpitch [rad]: base attitude (ZYX Euler angles of the base quaternion) relative to q0.
* Δq_joints [rad]: the 19 joint angles (legs and arm) relative to q0.
The scales live in configs/ctcs.yaml ``acquisition``. The cost is zero at q0 itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctcs.config import AcquisitionConfig, default_config
from ctcs.model import NQ, load_robot


@dataclass(frozen=True, eq=False)
class AcquisitionTerms:
    """Per candidate (N,): travel_m [m], attitude_rad [rad], joint_rad [rad], and the cost."""

    travel_m: np.ndarray
    attitude_rad: np.ndarray
    joint_rad: np.ndarray
    cost: np.ndarray


def _roll_pitch(quat_xyzw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ZYX roll, pitch [rad] of unit quaternions (..., 4) in (x, y, z, w) order."""
    x, y, z, w = np.moveaxis(quat_xyzw / np.linalg.norm(quat_xyzw, axis=-1, keepdims=True), -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def _check_q(q: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(q, dtype=float)
    if a.ndim not in (1, 2) or a.shape[-1] != NQ:
        raise ValueError(f"{name}: expected shape (N, {NQ}) or ({NQ},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or inf")
    return a


def acquisition_terms(q: np.ndarray, q0: np.ndarray | None = None, *,
                      config: AcquisitionConfig | None = None) -> AcquisitionTerms:
    """The terms of C_acq for candidates q (N, 26) (or one (26,)) from q0 (26,) (default:
    the nominal stand at the origin)."""
    qq = _check_q(q, "q")
    single = qq.ndim == 1
    qq = np.atleast_2d(qq)
    q0a = _check_q(load_robot().nominal_stand if q0 is None else q0, "q0")
    if q0a.ndim != 1:
        raise ValueError(f"q0: expected shape ({NQ},), got {q0a.shape}")
    c = config if config is not None else default_config().acquisition
    travel = np.abs(qq[:, 0] - q0a[0]) + np.abs(qq[:, 1] - q0a[1])
    r, p = _roll_pitch(qq[:, 3:7])
    r0, p0 = _roll_pitch(q0a[3:7])
    attitude = np.hypot(r - r0, p - p0)
    joints = np.linalg.norm(qq[:, 7:] - q0a[7:], axis=1)
    cost = travel / c.travel_scale_m + attitude / c.attitude_scale_rad + joints / c.joint_scale_rad
    if single:
        travel, attitude, joints, cost = travel[0], attitude[0], joints[0], cost[0]
    return AcquisitionTerms(travel_m=travel, attitude_rad=attitude, joint_rad=joints, cost=cost)


def acquisition_cost(q: np.ndarray, q0: np.ndarray | None = None, *,
                     config: AcquisitionConfig | None = None) -> np.ndarray:
    """C_acq (N,) (or a 0-d array for one q (26,)), dimensionless."""
    return acquisition_terms(q, q0, config=config).cost
