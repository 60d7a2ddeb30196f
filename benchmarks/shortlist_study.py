"""How the exact optimum ranks under CTCS's predicted objective Ĵ, per task condition (a
survey script, not a test): the data for choosing the shortlist rule (SPEC §6 step 6).

    python benchmarks/shortlist_study.py [--mode sticking|walking] [--candidates-per-surface N]
                                         [--seed S] [--conditions all|K] [--jobs J] --out F.npz

Per condition of the paper grid (candidate seed as in ``ctcs bench``): CTCS runs up to its
ranking, then every D1 member is evaluated exactly (Exhaustive). Saved per condition: Ĵ and
the exact J over D1, which members were exact before the shortlist, and the exact-evaluation
time per candidate [s]. Prints the agreement a fixed shortlist of n members would reach.
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ctcs.bench.harness import condition_seed, pick_conditions
from ctcs.candidates import generate_candidates
from ctcs.capability import ExactEvaluator
from ctcs.selection.ctcs import Ctcs
from ctcs.selection.methods import ConditionRun
from ctcs.task import paper_grid, preset

_EV: dict[str, ExactEvaluator] = {}


def _init() -> None:
    _EV["ev"] = ExactEvaluator(threads=1)


def study_condition(job: tuple[str, int, int, int]) -> dict:
    name, grid_index, seed, per_surface = job
    ev = _EV["ev"]
    task = preset(name)
    cands = generate_candidates(task, ev.scene, per_surface=per_surface, seed=seed, threads=1,
                                robot=ev.robot, config=ev.config)
    cond = ConditionRun(task, cands, ev).condition()
    algo = Ctcs(cond, ev.config.ctcs)
    t0 = time.perf_counter()
    algo.run()
    ctcs_s = time.perf_counter() - t0
    d1 = cond.d1
    n_before = cond.exact_evaluations
    t0 = time.perf_counter()
    cond.exact(d1)
    rest_s = time.perf_counter() - t0
    n_rest = cond.exact_evaluations - n_before
    J = cond.objective_of(cond.exact_xi(d1), d1) if len(d1) else np.zeros(0)
    # per D1 member: its group and the metric distance to the group's anchor (0: exact group)
    pos = {int(i): k for k, i in enumerate(d1)}
    group = np.full(len(d1), -1)
    dist = np.zeros(len(d1))
    for gid, g in enumerate(algo.groups):
        k = np.array([pos[int(m)] for m in g.members], dtype=int)
        group[k] = gid
        if g.anchor is not None:
            a = int(np.flatnonzero(g.members == g.anchor.index)[0])
            dist[k] = np.linalg.norm(g.X - g.X[a], axis=1)
    return {"grid_index": grid_index, "group": group, "dist": dist, "preset": name, "seed": seed, "d1": d1,
            "j_hat": algo.j_hat, "j": J,
            "exact_before": algo.exact_before_shortlist,
            "ctcs_s": ctcs_s, "s_per_exact": rest_s / max(n_rest, 1)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", default="sticking", choices=("sticking", "walking"))
    ap.add_argument("--candidates-per-surface", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--conditions", default="all")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    conds = a.conditions if a.conditions == "all" else int(a.conditions)
    grid = paper_grid(a.mode)
    jobs = [(grid[i], i, condition_seed(a.seed, i), a.candidates_per_surface)
            for i in pick_conditions(a.mode, conds)]
    out: list[dict] = []
    with ProcessPoolExecutor(max_workers=a.jobs, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_init) as pool:
        for k, r in enumerate(pool.map(study_condition, jobs), 1):
            out.append(r)
            print(f"\r{k}/{len(jobs)}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    np.savez_compressed(a.out, records=np.array(out, dtype=object), mode=a.mode,
                        seed=a.seed, candidates_per_surface=a.candidates_per_surface)
    ranks = []
    for r in out:
        if len(r["d1"]) == 0:
            continue
        order = np.argsort(-r["j_hat"], kind="stable")
        best = int(np.argmax(r["j"]))
        # already exact (an anchor, a probe, ...): found whatever the shortlist
        ranks.append(-1 if r["exact_before"][best] else int(np.flatnonzero(order == best)[0]))
    ranks = np.array(ranks)
    for n in (250, 500, 600, 750, 1000, 1500):
        print(f"n_short {n:5d}: optimum inside the shortlist in {np.mean(ranks < n):.3f} "
              f"of {len(ranks)} certified conditions")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
