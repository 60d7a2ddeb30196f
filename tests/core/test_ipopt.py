"""The Ipopt link: HS071 solved to its known optimum, with and without exact Hessian."""

from __future__ import annotations

import numpy as np
import pytest

from ctcs import _core

X_STAR = np.array([1.0, 4.74299963, 3.82114998, 1.37940829])
F_STAR = 17.0140173


@pytest.mark.parametrize("exact_hessian", [True, False])
def test_hs071_optimum(exact_hessian):
    r = _core.nlp.solve_hs071(exact_hessian)
    assert r.ok() and r.status == "solved"
    assert r.objective == pytest.approx(F_STAR, abs=1e-6)
    np.testing.assert_allclose(r.x, X_STAR, atol=1e-6)
    # KKT at the optimum: both constraints active (g1 = 25 ≥ lower, g2 = 40).
    x = r.x
    assert np.prod(x) == pytest.approx(25.0, abs=1e-6)
    assert np.sum(x * x) == pytest.approx(40.0, abs=1e-6)
