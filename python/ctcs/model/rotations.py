"""Small rotation helpers (unit quaternions in Pinocchio's (x, y, z, w) order, RPY in rad)."""

from __future__ import annotations

import math

import numpy as np


def quat_xyzw_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (x, y, z, w); normalises first (a zero
    quaternion gives NaN). Scalar arithmetic on Python floats: the 500 Hz estimator calls it,
    and the same formulas on numpy scalars took ~3x as long (34 vs 11 µs here)."""
    x, y, z, w = (float(c) for c in q_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    inv = 1.0 / n if n > 0.0 else math.nan
    x, y, z, w = x * inv, y * inv, z * inv, w * inv
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def rpy_to_matrix(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (URDF convention), (3, 3)."""
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def matrix_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) with w >= 0 of a rotation matrix (3, 3) (Python-float
    arithmetic, as :func:`quat_xyzw_to_matrix`)."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R must have shape (3, 3), got {R.shape}")
    M = R.tolist()
    t = M[0][0] + M[1][1] + M[2][2]
    if t > 0:
        s = 2.0 * math.sqrt(t + 1.0)
        q = [(M[2][1] - M[1][2]) / s, (M[0][2] - M[2][0]) / s, (M[1][0] - M[0][1]) / s, 0.25 * s]
    else:
        diag = (M[0][0], M[1][1], M[2][2])
        i = diag.index(max(diag))              # the first largest, as np.argmax
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + M[i][i] - M[j][j] - M[k][k])
        q = [0.0] * 4
        q[i] = 0.25 * s
        q[j] = (M[j][i] + M[i][j]) / s
        q[k] = (M[k][i] + M[i][k]) / s
        q[3] = (M[k][j] - M[j][k]) / s
    n = math.sqrt(sum(c * c for c in q))
    sign = 1.0 if q[3] >= 0 else -1.0
    return np.array([sign * c / n for c in q])


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) [rad] with R = Rz(yaw) Ry(pitch) Rx(roll) (the inverse of
    :func:`rpy_to_matrix`; pitch in [−π/2, π/2])."""
    return np.array([math.atan2(R[2, 1], R[2, 2]),
                     math.asin(max(-1.0, min(1.0, -R[2, 0]))),
                     math.atan2(R[1, 0], R[0, 0])])
