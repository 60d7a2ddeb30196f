"""The two conversion traps, each in one named place.

* Quaternions: Pinocchio stores (x, y, z, w), MuJoCo stores (w, x, y, z).
* Free-flyer velocity: Pinocchio's v = (linear velocity in the base frame, angular velocity
  in the base frame); MuJoCo's free-joint qvel = (linear velocity in the world frame,
  angular velocity in the base frame).

Both simulators order the 19 actuated joints identically (the composite URDF's tree order);
the Go2 wire order is handled by :mod:`ctcs.model.joint_order`.
"""

from __future__ import annotations

import numpy as np

from ctcs.model.rotations import quat_xyzw_to_matrix


def quat_xyzw_to_wxyz(q_xyzw: np.ndarray) -> np.ndarray:
    """(x, y, z, w) → (w, x, y, z); works on (..., 4) arrays."""
    q = np.asarray(q_xyzw, dtype=float)
    return np.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)


def quat_wxyz_to_xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """(w, x, y, z) → (x, y, z, w); works on (..., 4) arrays."""
    q = np.asarray(q_wxyz, dtype=float)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def qpos_pin_to_mj(q_pin: np.ndarray) -> np.ndarray:
    """Pinocchio configuration (nq,) → MuJoCo qpos (nq,) for the free-floating robot."""
    q = np.asarray(q_pin, dtype=float).copy()
    q[3:7] = quat_xyzw_to_wxyz(q[3:7])
    return q


def qpos_mj_to_pin(qpos: np.ndarray) -> np.ndarray:
    """MuJoCo qpos (nq,) → Pinocchio configuration (nq,)."""
    q = np.asarray(qpos, dtype=float).copy()
    q[3:7] = quat_wxyz_to_xyzw(q[3:7])
    return q


def qvel_mj_to_pin(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """MuJoCo qvel (nv,) → Pinocchio v (nv,): base linear velocity from world to base frame.

    qpos: MuJoCo qpos (nq,), for the base orientation."""
    v = np.asarray(qvel, dtype=float).copy()
    R = quat_xyzw_to_matrix(quat_wxyz_to_xyzw(np.asarray(qpos, dtype=float)[3:7]))
    v[0:3] = R.T @ v[0:3]
    return v


def qvel_pin_to_mj(q_pin: np.ndarray, v_pin: np.ndarray) -> np.ndarray:
    """Pinocchio v (nv,) → MuJoCo qvel (nv,). q_pin: Pinocchio configuration (nq,)."""
    v = np.asarray(v_pin, dtype=float).copy()
    R = quat_xyzw_to_matrix(np.asarray(q_pin, dtype=float)[3:7])
    v[0:3] = R @ v[0:3]
    return v
