"""Y = D_θ q (implicit function theorem, C++) against central finite differences of the
realization, taken on the manifold (pin.difference) and re-solving every IK."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ctcs.candidates import THETA_SIZE, CandidateError
from ctcs.candidates.theta import ARM, FEET


def _fd(realizer, model, theta, surface_index, h):
    """(25, 19) central differences of q(θ): difference(q(θ − h e_k), q(θ + h e_k)) / 2h."""
    E = h * np.eye(THETA_SIZE)
    qp = realizer.realize(theta + E, surface_index, complete=True).q
    qm = realizer.realize(theta - E, surface_index, complete=True).q
    return np.stack([pin.difference(model, qm[k], qp[k]) / (2 * h) for k in range(THETA_SIZE)], 1)


def _solvable_thetas(realizer, surface_index, n, rng, random_theta):
    """n random θ (inside the sampling box) whose realization equations are solvable."""
    th = random_theta(realizer, surface_index, 8 * n, rng)
    Y = realizer.sensitivity(th, surface_index, allow_failures=True)
    ok = np.flatnonzero(np.all(np.isfinite(Y.reshape(len(Y), -1)), axis=1))
    assert len(ok) >= n
    return th[ok[:n]], Y[ok[:n]]


@pytest.mark.parametrize("surface", ["wall", "table_0.20", "rail_0.22", "table_0.32", "rail_0.355"])
def test_sensitivity_matches_finite_differences(realizer, robot, rng, random_theta, surface):
    i = realizer.surface_names.index(surface)
    thetas, Ys = _solvable_thetas(realizer, i, 3, rng, random_theta)
    for th, Y in zip(thetas, Ys):
        assert Y.shape == (robot.nv, THETA_SIZE)
        err = {h: np.abs(Y - _fd(realizer, robot.model, th, i, h)).max()
               for h in (1e-3, 1e-4, 1e-6)}
        assert err[1e-6] <= 1e-5
        # Central differences: the error is O(h²) until round-off takes over.
        assert 30.0 < err[1e-3] / err[1e-4] < 300.0, err


def test_sensitivity_is_a_tangent_map(realizer, robot, rng, random_theta):
    """q(θ + ε d) ≈ integrate(q(θ), ε Y d) with an O(ε²) error."""
    i = realizer.surface_names.index("rail_0.31")
    (th,), (Y,) = _solvable_thetas(realizer, i, 1, rng, random_theta)
    q = realizer.realize(th, i, complete=True).q[0]
    d = rng.normal(size=THETA_SIZE)
    errs = []
    for eps in (1e-3, 1e-4):
        q_eps = realizer.realize(th + eps * d, i, complete=True).q[0]
        errs.append(np.abs(pin.difference(robot.model, pin.integrate(robot.model, q, eps * Y @ d),
                                          q_eps)).max())
    assert errs[1] < errs[0] / 30.0


def test_sensitivity_structure(realizer, robot, rng, random_theta):
    """The arm seed moves only the arm; a foothold moves only its own leg."""
    i = realizer.surface_names.index("table_0.24")
    _, Ys = _solvable_thetas(realizer, i, 4, rng, random_theta)
    iv = robot.v_index("nero_joint1")
    for Y in Ys:
        assert np.all(Y[:iv, ARM] == 0.0)
        assert np.all(Y[:6, FEET] == 0.0)
        assert np.all(Y[iv:, FEET] == 0.0)
        for leg, foot in enumerate(("FL", "FR", "RL", "RR")):
            rows = slice(robot.v_index(f"{foot}_hip_joint"), robot.v_index(f"{foot}_hip_joint") + 3)
            cols = [11 + 2 * k + a for k in range(4) if k != leg for a in (0, 1)]
            assert np.all(Y[rows][:, cols] == 0.0)
            assert np.linalg.matrix_rank(Y[rows][:, [11 + 2 * leg, 12 + 2 * leg]]) == 2


def test_sensitivity_of_unsolvable_samples(realizer):
    """A foothold far out of reach: an error by default, NaN rows on request."""
    th = realizer.nominal_theta()
    bad = th.copy()
    bad[11] = 0.5  # FL foothold 0.5 m forward
    i = realizer.surface_names.index("wall")
    with pytest.raises(CandidateError, match="leg_ik|leg_extension"):
        realizer.sensitivity(np.stack([th, bad]), i)
    Y = realizer.sensitivity(np.stack([th, bad]), i, allow_failures=True)
    assert np.all(np.isfinite(Y[0])) and np.all(np.isnan(Y[1]))


def test_module_level_sensitivity_matches_the_realizer(sticking_task, scene, realizer):
    from ctcs.candidates import sensitivity

    th = realizer.nominal_theta()
    Y = sensitivity(th[None], np.array([2]), sticking_task, scene)
    np.testing.assert_allclose(Y[0], realizer.sensitivity(th, 2), rtol=0, atol=0)
