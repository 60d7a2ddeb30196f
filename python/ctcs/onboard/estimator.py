"""Leg odometry: the controller's full state (q, v) from ``LowState_`` and the arm feedback.

The robot measures joints and the IMU, not where its base is. :class:`LegOdometry` fills
the free-flyer part of the Pinocchio state:

* orientation: the IMU quaternion (w, x, y, z, Unitree's order) composed with the
  IMU→base rotation of the model, plus a yaw offset fixed when the estimator is anchored
  (the robot's IMU yaw is relative to its power-on heading);
* position: the feet in stance (``foot_force`` > ``stance_force_min_N``) stay where they
  were anchored; the base is the mean of (anchor_i − R·r_i(q_joints)) over stance feet. A
  foot that lands is re-anchored where it touched down;
* velocity: angular from the gyroscope (IMU frame → base frame); linear such that the
  stance feet do not move: v_base_world = −mean_i(v_i) with v_i the foot velocities
  computed with zero base translation rate.

Anchoring (:meth:`LegOdometry.anchor`) takes a known configuration (the start, or a
stance the twin was placed at): its base pose and foot positions become the reference.
Units SI, Pinocchio conventions (q: nq, base quaternion x y z w; v: nv, base twist in the
base frame). Not thread-safe: one control thread calls :meth:`update`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from ctcs.model import GO2_WIRE_ORDER, RobotModel
from ctcs.model.rotations import matrix_to_quat_xyzw, quat_xyzw_to_matrix
from firmware_bridge.codecs.unitree_go import LowStateMotors

__all__ = ["LegOdometry"]

_WIRE_FEET = ("FR", "FL", "RR", "RL")  # foot_force order on the wire


def _yaw(R: np.ndarray) -> float:
    return math.atan2(float(R[1, 0]), float(R[0, 0]))


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class LegOdometry:
    """See the module docstring.

    Args:
        robot: the composite robot.
        stance_force_min_N: a foot with more than this foot force [N] is in stance.
    """

    def __init__(self, robot: RobotModel, stance_force_min_N: float) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.stance_force_min_N = float(stance_force_min_N)
        order = robot.joint_order
        self._leg_q_idx = np.array([robot.q_index(n) for n in order.leg_tree])
        self._leg_v_idx = np.array([robot.v_index(n) for n in order.leg_tree])
        self._arm_q_idx = robot.arm_q_indices
        self._arm_v_idx = robot.arm_v_indices
        self._tree_from_wire = order.tree_from_wire  # tree leg i sits in wire slot [i]
        names = [self.model.frames[f].name for f in robot.foot_frame_ids]
        # foot frame k (model order) <- wire foot_force slot
        self._foot_wire_slot = np.array([_WIRE_FEET.index(n.split("_")[0]) for n in names])
        self._foot_ids = list(robot.foot_frame_ids)
        imu_id = self.model.getFrameId("imu")
        self._R_base_imu = self.model.frames[imu_id].placement.rotation.copy()
        self._anchor_q: np.ndarray | None = None
        self._feet_world: np.ndarray | None = None   # (4, 3) anchored foot positions [m]
        self._stance = np.zeros(4, dtype=bool)
        self._yaw_offset = 0.0
        self._p = np.zeros(3)
        assert len(GO2_WIRE_ORDER) == 12

    def anchor(self, q: Sequence[float] | np.ndarray) -> None:
        """Take configuration q (nq,) as the truth at the next :meth:`update`: its base pose
        (the yaw offset is fixed against the next IMU reading) and its foot positions."""
        self._anchor_q = self.robot.check_q(np.asarray(q, dtype=float)).copy()

    @property
    def anchored(self) -> bool:
        """True once an anchor was taken."""
        return self._feet_world is not None or self._anchor_q is not None

    @property
    def stance(self) -> np.ndarray:
        """(4,) bool: feet in stance at the last update (model foot-frame order)."""
        return self._stance.copy()

    def _feet(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[f].translation for f in self._foot_ids])

    def update(self, lowstate: LowStateMotors, arm_q_rad: Sequence[float],
               arm_dq_rad_s: Sequence[float] | None) -> tuple[np.ndarray, np.ndarray]:
        """The estimated (q (nq,), v (nv,)) from one state sample.

        lowstate: an accepted ``LowState_``'s members (``decode_lowstate_motors``, wire
        order); arm_q_rad (7,) J1..J7 [rad];
        arm_dq_rad_s (7,) [rad/s] or None (zero).

        Raises:
            RuntimeError: never anchored.
        """
        if not self.anchored:
            raise RuntimeError("LegOdometry.update: anchor(q) first")
        q_wire = np.array(lowstate.q[:12])
        dq_wire = np.array(lowstate.dq[:12])
        w, x, y, z = lowstate.quaternion
        R_imu = quat_xyzw_to_matrix((x, y, z, w))
        R_meas = R_imu @ self._R_base_imu.T
        q = np.zeros(self.robot.nq)
        v = np.zeros(self.robot.nv)
        q[self._leg_q_idx] = q_wire[self._tree_from_wire]
        v[self._leg_v_idx] = dq_wire[self._tree_from_wire]
        q[self._arm_q_idx] = np.asarray(arm_q_rad, dtype=float)
        if arm_dq_rad_s is not None:
            v[self._arm_v_idx] = np.asarray(arm_dq_rad_s, dtype=float)
        force = np.array(lowstate.foot_force[:4], dtype=float)[self._foot_wire_slot]
        stance = force > self.stance_force_min_N

        if self._anchor_q is not None:  # fix yaw offset and feet from the anchor
            qa = self._anchor_q
            Ra = quat_xyzw_to_matrix(qa[3:7])
            self._yaw_offset = _yaw(Ra) - _yaw(R_meas)
            self._feet_world = self._feet(qa)
            self._p = qa[:3].copy()
            self._stance = np.ones(4, dtype=bool)
            self._anchor_q = None
        R = _rz(self._yaw_offset) @ R_meas
        q[3:7] = matrix_to_quat_xyzw(R)
        # One kinematics pass with the base at the origin and no base translation rate gives
        # both the feet relative to the base origin (world-aligned) and their velocities
        # (LOCAL_WORLD_ALIGNED linear velocities do not depend on the base position).
        omega_base = self._R_base_imu @ np.asarray(lowstate.gyroscope, dtype=float)
        v[3:6] = omega_base
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, v)
        rel = np.empty((4, 3))
        vel = np.empty((4, 3))
        for i, f in enumerate(self._foot_ids):
            rel[i] = pin.updateFramePlacement(m, d, f).translation
            vel[i] = pin.getFrameVelocity(m, d, f, pin.LOCAL_WORLD_ALIGNED).linear
        assert self._feet_world is not None
        landed = stance & ~self._stance
        n_stance = int(stance.sum())
        if n_stance:
            keep = stance & ~landed
            n_keep = int(keep.sum())
            if n_keep:
                self._p = (self._feet_world[keep] - rel[keep]).sum(axis=0) / n_keep
            self._feet_world[landed] = self._p + rel[landed]
        self._stance = stance
        q[:3] = self._p
        # linear velocity such that the stance feet do not move
        if n_stance:
            v[0:3] = R.T @ -(vel[stance].sum(axis=0) / n_stance)
        return q, v
