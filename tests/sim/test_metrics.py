"""Metric definitions of the closed loop on known signals (no simulation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ctcs.sim import SimConfig, SimConfigError
from ctcs.sim.metrics import MetricError, fraction_true, mean_signed_error, rmse, summary


def test_rmse_of_a_sine_is_amplitude_over_sqrt2():
    t = np.linspace(0.0, 10.0, 100_001)[:-1]
    a = 0.003
    x = np.stack([a * np.sin(2 * np.pi * t), np.zeros_like(t), np.zeros_like(t)], axis=1)
    assert rmse(x, np.zeros(3)) == pytest.approx(a / math.sqrt(2), rel=1e-6)


def test_rmse_uses_the_euclidean_norm_per_sample():
    actual = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])
    assert rmse(actual, np.zeros((2, 3))) == pytest.approx(math.sqrt(25.0 / 2))
    assert rmse(np.array([1.0, -1.0]), 0.0) == pytest.approx(1.0)


def test_mean_signed_error_keeps_the_sign():
    v = np.full(100, 0.095)
    assert mean_signed_error(v, 0.1) == pytest.approx(-0.005)


def test_fraction_and_summary():
    assert fraction_true(np.array([True, False, True, True])) == 0.75
    s = summary(np.arange(1, 101, dtype=float))
    assert s["p50"] == pytest.approx(50.5) and s["max"] == 100.0
    assert s["p99"] == pytest.approx(99.01)
    assert summary(np.array([])) == {"p50": None, "p99": None, "max": None}


@pytest.mark.parametrize("bad", [np.array([]), np.array([np.nan, 1.0]), np.zeros((2, 2, 2))])
def test_metrics_reject_bad_signals(bad):
    with pytest.raises(MetricError):
        rmse(bad, 0.0)


def test_rmse_rejects_mismatched_shapes():
    with pytest.raises(MetricError):
        rmse(np.zeros((5, 3)), np.zeros((4, 3)))


@pytest.mark.parametrize("field,value", [("duration_s", 0.0), ("duration_s", math.nan),
                                         ("candidates_per_surface", 0), ("seed", -1),
                                         ("fall_height_fraction", 1.5)])
def test_sim_config_validates(field, value):
    with pytest.raises(SimConfigError, match=field):
        SimConfig(**{field: value})
