"""C_acq (SPEC §5): zero at q0, grows with the distance to the lane, vectorised."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ctcs.candidates import acquisition_cost, acquisition_terms
from ctcs.config import default_config
from ctcs.model.rotations import matrix_to_quat_xyzw, rpy_to_matrix


def test_zero_at_q0(robot):
    assert acquisition_cost(robot.nominal_stand) == 0.0
    q0 = pin.neutral(robot.model)
    assert acquisition_cost(q0, q0) == 0.0


def test_terms(robot):
    c = default_config().acquisition
    q0 = robot.nominal_stand
    q = q0.copy()
    q[0] += 1.5
    q[1] -= 2.0
    q[3:7] = matrix_to_quat_xyzw(rpy_to_matrix(-0.1, 0.05, 0.0))
    q[7] += 0.3
    t = acquisition_terms(q, q0)
    assert t.travel_m == pytest.approx(3.5)
    assert t.attitude_rad == pytest.approx(np.hypot(0.1, 0.05))
    assert t.joint_rad == pytest.approx(0.3)
    assert t.cost == pytest.approx(3.5 / c.travel_scale_m + np.hypot(0.1, 0.05) / c.attitude_scale_rad
                                   + 0.3 / c.joint_scale_rad)


def test_monotone_in_the_distance_to_the_lane(robot, candidates, scene):
    q = np.repeat(candidates.q[:1], 5, axis=0)
    q[:, 1] = candidates.q[0, 1] + np.arange(5)  # the same posture, one lane farther each
    cost = acquisition_cost(q)
    assert np.all(np.diff(cost) > 0)
    # Over the generated sets: a farther lane (|lane y|) costs more on average.
    lane = {s.name: abs(s.stance_point_m[1]) for s in scene.surfaces}
    mean = {n: acquisition_cost(candidates.q[candidates.indices(n)]).mean() for n in scene.names}
    order = sorted(scene.names, key=lambda n: lane[n])
    for a, b in zip(order, order[1:]):
        if lane[b] > lane[a]:
            assert mean[b] > mean[a], (a, b)


def test_vectorised_equals_one_by_one(candidates):
    q = candidates.q[::97]
    many = acquisition_cost(q)
    assert many.shape == (len(q),)
    np.testing.assert_allclose(many, [acquisition_cost(x) for x in q], rtol=0, atol=1e-15)


def test_bad_input(robot):
    with pytest.raises(ValueError, match="shape"):
        acquisition_cost(np.zeros(25))
    q = robot.nominal_stand.copy()
    q[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        acquisition_cost(q)
