"""Throughput of the dense LP kernel on random LPs of the reduced whole-body shape, vs HiGHS.

Each problem is a feasibility LP (c = 0) followed by its directional LPs (maximise t plus an
eps-secondary cost on the forces), which differ from it only in c and in the column of t
(tests/lp/random_lps.py: directional_family). The kernel solves them through
``ctcs._core.lp.solve_batch``; HiGHS solves the same LPs in one Highs object per problem,
changing the cost and the t column in place so that it warm-starts from its previous basis.

Not a test: prints solves per second (wall clock and CPU time of this process) and the ratio.

    python benchmarks/lp_kernel_random.py [--problems 400] [--n 30] [--m-eq 8] [--m-in 120]
                                          [--directions 12] [--highs-problems 40] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "lp"))
from random_lps import directional_family  # noqa: E402

from ctcs._core import lp  # noqa: E402


def stack(fams):
    base = [np.stack([f.base[i] for f in fams]) for i in range(6)]
    V = len(fams[0].t_columns)
    vc = np.stack([np.tile(f.c_dir, (V, 1)) for f in fams])
    vcol = np.stack([f.t_columns for f in fams])
    return base, vc, vcol, fams[0].t_col


def time_kernel(fams, warm_start: str, threads: int, repeats: int, solutions: bool = True) -> dict:
    base, vc, vcol, t_col = stack(fams)
    best_wall = best_cpu = np.inf
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = lp.solve_batch(*base, variant_c=vc, variant_col=t_col, variant_col_values=vcol,
                             warm_start=warm_start, threads=threads, solutions=solutions)
        best_wall = min(best_wall, time.perf_counter() - w0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    solves = out.status.size
    return {
        "warm_start": warm_start,
        "threads": threads,
        "solutions": solutions,
        "solves": int(solves),
        "lp_per_s_wall": solves / best_wall,
        "lp_per_s_cpu": solves / best_cpu if threads == 1 else None,
        "mean_iterations_directional": float(out.iterations[:, 1:].mean()),
        "mean_iterations_feasibility": float(out.iterations[:, 0].mean()),
        "statuses": {n: int((out.status == i).sum()) for i, n in enumerate(lp.STATUS_NAMES)},
        "objective": out.objective,
    }


def highs_model(highspy, c, A, rl, rh, cl, ch):
    m, n = A.shape
    model = highspy.HighsLp()
    model.num_col_, model.num_row_ = n, m
    model.col_cost_, model.col_lower_, model.col_upper_ = c, cl, ch
    model.row_lower_, model.row_upper_ = rl, rh
    model.a_matrix_.format_ = highspy.MatrixFormat.kColwise  # column-wise: t's column is one block
    At = np.ascontiguousarray(A.T)
    model.a_matrix_.start_ = np.arange(0, m * n + 1, m, dtype=np.int32)
    model.a_matrix_.index_ = np.tile(np.arange(m, dtype=np.int32), n)
    model.a_matrix_.value_ = At.ravel()
    return model


def time_highs(fams) -> dict:
    import highspy

    objectives = []
    w0, c0 = time.perf_counter(), time.process_time()
    solves = 0
    for f in fams:
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("presolve", "off")
        h.passModel(highs_model(highspy, *f.base))
        h.run()
        row = [h.getInfo().objective_function_value]
        solves += 1
        n, m = f.base[1].shape[1], f.base[1].shape[0]
        idx = np.arange(n, dtype=np.int32)
        rows = np.arange(m, dtype=np.int32)
        for col in f.t_columns:
            h.changeColsCost(n, idx, f.c_dir)
            for i in rows:  # the new direction: t's column (warm start from the current basis)
                h.changeCoeff(int(i), f.t_col, float(col[i]))
            h.run()
            row.append(h.getInfo().objective_function_value)
            solves += 1
        objectives.append(row)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {"solves": solves, "lp_per_s_wall": solves / wall, "lp_per_s_cpu": solves / cpu,
            "objective": np.array(objectives)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problems", type=int, default=400, help="feasibility LPs (each + directions)")
    ap.add_argument("--n", type=int, default=30, help="structural columns (t included)")
    ap.add_argument("--m-eq", type=int, default=8, help="equality rows")
    ap.add_argument("--m-in", type=int, default=120, help="inequality rows")
    ap.add_argument("--directions", type=int, default=12, help="directional LPs per problem")
    ap.add_argument("--highs-problems", type=int, default=40, help="problems also solved by HiGHS")
    ap.add_argument("--repeats", type=int, default=3, help="kernel timings: best of")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    fams = [directional_family(rng, n=args.n, m_eq=args.m_eq, m_in=args.m_in, num_dirs=args.directions)
            for _ in range(args.problems)]
    runs = [time_kernel(fams, ws, 1, args.repeats) for ws in ("base", "previous", "none")]
    runs.append(time_kernel(fams, "base", 1, args.repeats, solutions=False))
    runs.append(time_kernel(fams, "base", 2, args.repeats))
    highs = time_highs(fams[: args.highs_problems])
    # same optima (HiGHS at its default tolerances)
    k_obj = runs[0]["objective"][: args.highs_problems]
    agree = float(np.max(np.abs(k_obj - highs["objective"]) / np.maximum(1.0, np.abs(highs["objective"]))))
    for r in runs:
        del r["objective"]
    del highs["objective"]
    one_core = runs[0]["lp_per_s_cpu"]  # warm from the feasibility basis, full solutions returned
    result = {
        "shape": {"n": args.n, "m_eq": args.m_eq, "m_in": args.m_in, "directions": args.directions},
        "problems": args.problems,
        "kernel": runs,
        "kernel_name": lp.Solver(1, 1).kernel_name,
        "highs": highs,
        "one_core_lp_per_s_cpu": one_core,
        "ratio_kernel_over_highs_cpu": one_core / highs["lp_per_s_cpu"],
        "max_rel_objective_difference_vs_highs": agree,
    }
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"random LPs: n={args.n}, {args.m_eq} eq + {args.m_in} ineq rows, "
          f"{args.problems} x (1 feasibility + {args.directions} directional); kernels: {result['kernel_name']}")
    for r in runs:
        cpu = f"{r['lp_per_s_cpu']:9.0f}" if r["lp_per_s_cpu"] else "        -"
        sol = "" if r["solutions"] else " (no x/y/z out)"
        print(f"  kernel warm={r['warm_start']:8s} threads={r['threads']}{sol}: {r['lp_per_s_wall']:9.0f} LP/s wall, "
              f"{cpu} LP/s cpu, {r['mean_iterations_directional']:.1f} it/directional LP")
    print(f"  HiGHS (warm, in place, {args.highs_problems} problems): {highs['lp_per_s_wall']:9.0f} LP/s wall, "
          f"{highs['lp_per_s_cpu']:9.0f} LP/s cpu")
    print(f"  ratio kernel/HiGHS (one core, cpu time): {result['ratio_kernel_over_highs_cpu']:.0f}x; "
          f"max rel. objective difference {agree:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
