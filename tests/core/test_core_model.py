"""C++ (ctcs._core, Pinocchio C++) vs Python (pin) on the same composite URDF."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ctcs import _core


def test_sizes_and_masses_agree(robot, core_model):
    assert (core_model.nq, core_model.nv) == (robot.nq, robot.nv) == (26, 25)
    assert core_model.total_mass() == pytest.approx(robot.total_mass_kg, rel=1e-12)
    assert core_model.joint_names() == list(robot.joint_names)
    py_masses = {f.name: f.inertia.mass for f in robot.model.frames if f.type == pin.BODY}
    assert dict(core_model.body_masses()) == pytest.approx(py_masses, rel=1e-12)


def test_gravity_agrees_at_random_q(robot, core_model, rng):
    for _ in range(20):
        q = robot.random_configuration(rng)
        g_cpp = core_model.gravity(q)
        g_py = pin.computeGeneralizedGravity(robot.model, robot.data, q)
        np.testing.assert_allclose(g_cpp, g_py, rtol=0, atol=1e-9)


def test_gravity_is_weight_on_base_rows(robot, core_model):
    """With the base upright, the base-force rows of g(q) carry the total weight m·g."""
    q = robot.nominal_stand
    g = core_model.gravity(q)
    assert g[2] == pytest.approx(robot.total_mass_kg * 9.81, rel=1e-6)
    assert abs(g[0]) < 1e-9 and abs(g[1]) < 1e-9


@pytest.mark.parametrize("frame", ["ee", "plate_face", "plate_edge", "FL_foot", "RR_foot"])
def test_frame_jacobian_agrees_and_matches_finite_differences(robot, core_model, rng, frame):
    fid = robot.frame_id(frame)
    for _ in range(5):
        q = robot.random_configuration(rng)
        J = core_model.frame_jacobian(q, frame, _core.JacobianFrame.LOCAL_WORLD_ALIGNED)
        J_py = pin.computeFrameJacobian(robot.model, robot.data, q, fid,
                                        pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(J, J_py, atol=1e-12)
        # Central differences on the manifold: p(integrate(q, ±h e_i)).
        h = 1e-6
        p = lambda qq: core_model.frame_placement(qq, frame)[:3, 3]  # noqa: E731
        for i in range(robot.nv):
            e = np.zeros(robot.nv)
            e[i] = h
            dp = (p(pin.integrate(robot.model, q, e)) - p(pin.integrate(robot.model, q, -e))) / (2 * h)
            np.testing.assert_allclose(dp, J[:3, i], atol=1e-7)


def test_mass_matrix_agrees(robot, core_model, rng):
    q = robot.random_configuration(rng)
    M = core_model.mass_matrix(q)
    M_py = pin.crba(robot.model, robot.data, q)
    M_py = np.triu(M_py) + np.triu(M_py, 1).T
    np.testing.assert_allclose(M, M_py, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_bad_input_is_rejected(core_model):
    with pytest.raises(ValueError, match="nq"):
        core_model.gravity(np.zeros(25))
    q = np.zeros(26)
    q[6] = 1.0
    q[10] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        core_model.gravity(q)
    q[10] = 0.0
    with pytest.raises(ValueError, match="unknown frame"):
        core_model.frame_placement(q, "no_such_frame")
