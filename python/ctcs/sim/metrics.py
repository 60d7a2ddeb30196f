"""Tracking metrics of a closed-loop run (definitions with units in docs/controller.md).

Pure functions on recorded signals, so that they can be checked on known signals:

* :func:`rmse` — root mean square of the per-sample Euclidean error norm;
* :func:`mean_signed_error` — mean of a scalar error signal (signed);
* :func:`fraction_true` — share of samples for which a flag holds;
* :func:`summary` — p50 / p99 / max of a sample (solve times).
"""

from __future__ import annotations

import math

import numpy as np


class MetricError(ValueError):
    """A metric was given an empty or malformed signal."""


def _array(x: np.ndarray, name: str, ndim: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim not in ndim:
        raise MetricError(f"{name}: expected {' or '.join(f'{n}-D' for n in ndim)}, got shape {a.shape}")
    if a.shape[0] == 0:
        raise MetricError(f"{name}: empty signal")
    if not np.all(np.isfinite(a)):
        raise MetricError(f"{name}: contains NaN or inf")
    return a


def rmse(actual: np.ndarray, desired: np.ndarray) -> float:
    """sqrt(mean_k ‖actual_k − desired_k‖²).

    actual, desired: (T,) or (T, d) samples in the same unit; desired may also be one
    sample (d,) broadcast over time. Returns the RMS error in that unit."""
    a = _array(actual, "actual", (1, 2))
    d = np.asarray(desired, dtype=float)
    try:
        e = a - d
    except ValueError as exc:
        raise MetricError(f"desired: shape {d.shape} does not match actual {a.shape}") from exc
    if not np.all(np.isfinite(e)):
        raise MetricError("desired: contains NaN or inf")
    e2 = e**2 if e.ndim == 1 else np.sum(e**2, axis=1)
    return float(math.sqrt(np.mean(e2)))


def mean_signed_error(actual: np.ndarray, desired: float | np.ndarray) -> float:
    """mean_k (actual_k − desired_k) of a scalar signal (T,) (signed, the signal's unit)."""
    a = _array(actual, "actual", (1,))
    return float(np.mean(a - np.asarray(desired, dtype=float)))


def fraction_true(flags: np.ndarray) -> float:
    """Share in [0, 1] of samples (T,) that are true."""
    f = np.asarray(flags)
    if f.ndim != 1 or f.size == 0:
        raise MetricError(f"flags: expected a non-empty 1-D array, got shape {f.shape}")
    return float(np.count_nonzero(f) / f.size)


def summary(samples: np.ndarray) -> dict[str, float | None]:
    """{"p50", "p99", "max"} of a 1-D sample (linear-interpolated percentiles; None when
    the sample is empty), in the sample's unit."""
    s = np.asarray(samples, dtype=float).ravel()
    if s.size == 0:
        return {"p50": None, "p99": None, "max": None}
    return {"p50": float(np.percentile(s, 50)), "p99": float(np.percentile(s, 99)),
            "max": float(np.max(s))}
