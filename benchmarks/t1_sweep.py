"""How many sampled candidates pass T1, per load direction and magnitude of the paper grid
(a survey script, not a test): the share of D0 that becomes D1.

    python benchmarks/t1_sweep.py [--mode sticking|walking] [--candidates-per-surface N]
                                  [--directions 0,2,5] [--magnitudes 10,20,50] [--seed S] [--json]

Per (direction, magnitude): candidates generated (N per surface, every surface of the default
scene), how many are certified (T1 in every phase), per surface, and the weakest ρ_wrench [N]
among the certified ones.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def _ints(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=("sticking", "walking"), default="sticking")
    ap.add_argument("--candidates-per-surface", type=int, default=12)
    ap.add_argument("--directions", type=_ints, default=list(range(14)))
    ap.add_argument("--magnitudes", type=_ints, default=[10, 20, 30, 40, 50, 70])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.candidates_per_surface < 1:
        ap.error("--candidates-per-surface must be >= 1")

    from ctcs.capability import ExactEvaluator
    from ctcs.scene import load_scene
    from ctcs.selection.context import make_candidates
    from ctcs.task import preset

    ev = ExactEvaluator(scene=load_scene())
    rows = []
    for d in args.directions:
        for mag in args.magnitudes:
            name = f"paper/{args.mode}/{d}/{mag}"
            task = preset(name)
            c = make_candidates(task, ev, args.candidates_per_surface, args.seed)
            e = ev.evaluate(task, c.q, c.scene_index(ev.scene.names))
            xi = e.capabilities().xi
            per_surface = {c.surface_names[s]: [int(e.certified[c.surface_index == s].sum()),
                                                int((c.surface_index == s).sum())]
                           for s in range(len(c.surface_names))}
            rows.append({"preset": name, "candidates": int(len(c.q)),
                         "certified": int(e.certified.sum()), "per_surface": per_surface,
                         "min_rho_wrench_N": (float(np.min(xi[e.certified, 0]))
                                              if e.certified.any() else None)})
            print(f"{name}: {rows[-1]['certified']}/{rows[-1]['candidates']} certified",
                  file=sys.stderr, flush=True)
    doc = {"mode": args.mode, "candidates_per_surface": args.candidates_per_surface,
           "seed": args.seed, "rows": rows}
    if args.json:
        print(json.dumps(doc))
        return
    mags = args.magnitudes
    print("direction " + " ".join(f"{m:>8d}N" for m in mags))
    for d in args.directions:
        cells = [r for r in rows if r["preset"].split("/")[2] == str(d)]
        print(f"{d:9d} " + " ".join(f"{r['certified']:>4d}/{r['candidates']:<4d}" for r in cells))


if __name__ == "__main__":
    main()
