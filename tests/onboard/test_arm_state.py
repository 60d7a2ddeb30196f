"""The controller's arm state: the commanded arm replaces the measured one, nothing else."""

from __future__ import annotations

import numpy as np

from ctcs.model.joint_order import NERO_JOINTS
from ctcs.onboard.process import with_commanded_arm


def test_commanded_arm_replaces_only_the_arm(robot, rng):
    q_idx = np.array([robot.q_index(n) for n in NERO_JOINTS])
    v_idx = np.array([robot.v_index(n) for n in NERO_JOINTS])
    q = robot.nominal_stand.copy()
    q[:3] += rng.normal(0, 0.01, 3)
    v = rng.normal(0, 0.1, robot.nv)
    q0, v0 = q.copy(), v.copy()
    assert with_commanded_arm(q, v, None, q_idx, v_idx) == (q, v)   # before any command
    cmd = (rng.uniform(-0.5, 0.5, 7), rng.uniform(-1, 1, 7))
    qc, vc = with_commanded_arm(q, v, cmd, q_idx, v_idx)
    np.testing.assert_array_equal(qc[q_idx], cmd[0])
    np.testing.assert_array_equal(vc[v_idx], cmd[1])
    others_q = np.setdiff1d(np.arange(robot.nq), q_idx)
    others_v = np.setdiff1d(np.arange(robot.nv), v_idx)
    np.testing.assert_array_equal(qc[others_q], q0[others_q])     # base, legs untouched
    np.testing.assert_array_equal(vc[others_v], v0[others_v])
    np.testing.assert_array_equal(q, q0)                           # inputs not modified
    np.testing.assert_array_equal(v, v0)
