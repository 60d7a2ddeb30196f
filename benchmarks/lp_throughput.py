"""Directional-LP throughput of the exact evaluator on real default-scene candidates, one core,
against highspy solving the same LPs in the same run (a benchmark, not a test).

    python benchmarks/lp_throughput.py [--candidates-per-surface N] [--reference-lps K]
                                       [--repeats R] [--json]

Prints lps_per_s_per_core (the C++ evaluator: assembly + warm-started solves, 1 thread),
reference_lps_per_s (highspy on K of the same LPs, data passed once per LP) and their ratio.
Each is the best of R timed runs (timeit's convention: on a shared host the fastest run is the
one least disturbed by other processes); every run's figure and the median are reported too.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def _quiet_highs():
    """highspy.Highs() with its banner (written to fd 1 at construction) sent to stderr, so
    ``--json`` leaves one JSON document on stdout."""
    import highspy

    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        h = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    h.setOptionValue("output_flag", False)
    return h


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--candidates-per-surface", type=int, default=200)
    ap.add_argument("--reference-lps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5,
                    help="timed runs of each measurement (best is reported; 5 as timeit.repeat)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from ctcs.capability import ExactEvaluator
    from ctcs.selection.context import Condition, make_candidates
    from ctcs.task import preset

    ev = ExactEvaluator(threads=1)
    out: dict[str, dict] = {}
    for name in ("paper/sticking/2/30", "paper/walking/2/30"):
        task = preset(name)
        cands = make_candidates(task, ev, args.candidates_per_surface, 0)
        cond = Condition(task, cands, ev)
        e = ev.evaluate(task, cands.q, cond.scene_index)  # warm-up; the timed runs follow
        runs, walls = [], []
        for _ in range(max(1, args.repeats)):
            t0 = time.perf_counter()
            e = ev.evaluate(task, cands.q, cond.scene_index)
            walls.append(time.perf_counter() - t0)
            runs.append(e.lp_solves / walls[-1])
        kernel, wall = max(runs), min(walls)
        # The same LPs through highspy: a sample of (candidate, phase, LP) triples.
        rng = np.random.default_rng(0)
        specs = e.specs
        triples = [(int(i), int(p), specs[int(l)]) for i, p, l in zip(
            rng.integers(0, len(cands), args.reference_lps), rng.integers(0, e.status.shape[1], args.reference_lps),
            rng.integers(0, len(specs), args.reference_lps))]
        lps = [ev.solve_one(task, cands.q[i], int(cond.scene_index[i]), p, s) for i, p, s in triples]
        h = _quiet_highs()
        ref_runs = []
        for _ in range(max(1, args.repeats)):
            t0 = time.perf_counter()
            agree = _highs_pass(h, lps)
            ref_runs.append(len(lps) / (time.perf_counter() - t0))
        ref = max(ref_runs)
        out[task.mode] = {"candidates": len(cands), "lp_solves": e.lp_solves, "seconds": wall,
                          "lps_per_s_per_core": kernel, "reference_lps_per_s": ref,
                          "ratio": kernel / ref,
                          "runs_lps_per_s_per_core": runs, "median_lps_per_s_per_core": float(np.median(runs)),
                          "runs_reference_lps_per_s": ref_runs,
                          "reference_value_agreement": agree / max(1, sum(d["status"] in (0, 4) for d in lps))}
        print(f"{task.mode}: {kernel:,.0f} LP/s per core (best of {len(runs)}, median {np.median(runs):,.0f}) "
              f"vs highspy {ref:,.0f} LP/s (ratio {kernel / ref:.0f}x)", file=sys.stderr)
    summary = {"lps_per_s_per_core": min(v["lps_per_s_per_core"] for v in out.values()),
               "reference_lps_per_s": max(v["reference_lps_per_s"] for v in out.values()),
               "modes": out}
    summary["ratio"] = summary["lps_per_s_per_core"] / summary["reference_lps_per_s"]
    print(json.dumps(summary, indent=2) if args.json else
          f"lps_per_s_per_core {summary['lps_per_s_per_core']:.0f}  reference_lps_per_s "
          f"{summary['reference_lps_per_s']:.0f}  ratio {summary['ratio']:.1f}")


def _highs_pass(h, lps) -> int:
    """Solve every LP of ``lps`` (solve_one dicts) with highspy; returns how many optimal values
    agree with ours (1e-7 relative)."""
    import highspy

    agree = 0
    for d in lps:
        A = np.asarray(d["A"])
        m, n = A.shape
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = n, m
        lp.col_cost_ = np.asarray(d["c"])
        lp.col_lower_, lp.col_upper_ = np.asarray(d["col_lo"]), np.asarray(d["col_hi"])
        lp.row_lower_, lp.row_upper_ = np.asarray(d["row_lo"]), np.asarray(d["row_hi"])
        lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
        lp.a_matrix_.start_ = np.arange(0, m * n + 1, n, dtype=np.int32)
        lp.a_matrix_.index_ = np.tile(np.arange(n, dtype=np.int32), m)
        lp.a_matrix_.value_ = A.ravel()
        h.passModel(lp)
        h.run()
        if h.getModelStatus() == highspy.HighsModelStatus.kOptimal and d["status"] in (0, 4):
            agree += abs(h.getInfo().objective_function_value - float(np.dot(d["c"], d["x"]))) <= 1e-7 * (1 + abs(h.getInfo().objective_function_value))
    return agree


if __name__ == "__main__":
    main()
