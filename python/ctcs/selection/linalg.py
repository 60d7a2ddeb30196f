"""Dense products that stay on the calling thread.

CTCS's own stages run on one thread beside the evaluator's (or beside a second bench worker).
OpenBLAS runs a product a @ b on one thread only when m·n·k is below 2^18 (its
GEMM_MULTITHREAD_THRESHOLD 4 × SMP_THRESHOLD_MIN 65536); above, it starts its own threads,
which then spin on the same two cores: with two bench workers that cost CTCS ~15 % of its
time (docs/performance.md, session 15). Row blocks below the threshold give the same sums.
"""

from __future__ import annotations

import numpy as np

#: Largest m·n·k that OpenBLAS keeps on the calling thread.
ONE_THREAD_GEMM_FLOPS = 1 << 18


def matmul_one_thread(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b (n, k) × (k, m), in row blocks small enough for OpenBLAS to keep on this thread."""
    n, k = a.shape
    rows = max(1, ONE_THREAD_GEMM_FLOPS // max(1, k * b.shape[1]) - 1)
    if n <= rows:
        return a @ b
    return np.concatenate([a[i:i + rows] @ b for i in range(0, n, rows)])
