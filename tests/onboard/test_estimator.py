"""Leg odometry against the twin's true state: LowState_ from the twin's firmware model (its
wire bytes, decoded as the controller decodes them), arm joints as the NERO feedback would
give them."""

from __future__ import annotations

import numpy as np

from ctcs.onboard.estimator import LegOdometry
from ctcs.twin.process import TwinProcess, TwinProcessConfig
from firmware_bridge.codecs.unitree_go import decode_lowstate_motors


def test_leg_odometry_tracks_the_twin(robot):
    q0 = robot.nominal_stand.copy()
    q0[:2] += (0.3, -0.2)                  # anywhere on the floor
    arm_q = [robot.q_index(f"nero_joint{i}") for i in range(1, 8)]
    arm_v = [robot.v_index(f"nero_joint{i}") for i in range(1, 8)]
    est = LegOdometry(robot, stance_force_min_N=10.0)
    est.anchor(q0)
    with TwinProcess(TwinProcessConfig(), robot=robot, q0=q0) as twin:
        for k in range(60):               # no command: the legs damp, the body settles
            twin.step(1)
            q_true, v_true = twin.pin_state()
            state = decode_lowstate_motors(twin.go2.lowstate_bytes(twin.data, 2 * k))
            q, v = est.update(state, q_true[arm_q], v_true[arm_v])
    np.testing.assert_allclose(q[7:], q_true[7:], atol=1e-6)          # joints as measured
    assert abs(abs(float(q[3:7] @ q_true[3:7])) - 1.0) < 1e-6          # attitude from the IMU
    assert np.linalg.norm(q[:3] - q_true[:3]) < 5e-3                  # position [m]
    np.testing.assert_allclose(v[3:6], v_true[3:6], atol=1e-6)        # gyro [rad/s]
    assert np.linalg.norm(v[:3] - v_true[:3]) < 0.05                  # linear [m/s]
    assert est.stance.all()
