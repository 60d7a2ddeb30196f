"""Closed-loop outcome of the selections over the task grid (a benchmark, not a test).

    python benchmarks/closed_loop_sweep.py [--json] [--modes M ...] [--directions K ...]
        [--magnitudes N ...] [--duration S] [--jobs J] [--set SECTION[.SUB].KEY=VALUE ...]
        [--trot-balance] [--out FILE]

For every condition ``paper/<mode>/<direction>/<magnitude>`` this runs what ``ctcs sim`` runs
(the ``SimConfig`` defaults: CTCS selection with 200 candidates per surface, seed 0, the
downward load hung as a mass) for ``--duration`` simulated seconds (default 4) and records
the surface, whether and when the robot fell, the EE position RMSE [mm], the share of ticks
with the plate on its support, the wrist's force-magnitude RMSE [N], the MPC failures, when a
safe stop stood the robot up, and (walking) whether the selection's trot phases balance over a
cycle (``ctcs.capability.trot``).

A condition is *held* when the robot did not fall, the EE RMSE is below ``HELD_EE_RMSE_MM``
and the plate touched its support in at least ``HELD_CONTACT_SHARE`` of the ticks. Printed
per mode: runs, conditions without a certified selection, falls, held, falls per magnitude,
and the median EE RMSE of the runs that did not fall.

``--set`` overrides a field of configs/controller.yaml for the run (A/B comparisons), e.g.
``--set tracker.ee_world_feedback=false --set tracker.w_arm_acceleration=0.01`` (the tracker
before 2026-12-24). ``--out`` writes one JSON line per condition. Runs are deterministic
(lockstep), so the figures do not depend on the machine's load; ``--jobs`` only sets how
many run at once (default 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time
from collections import Counter
from multiprocessing import Pool

#: A run is "held" below this EE position RMSE [mm] ...
HELD_EE_RMSE_MM = 10.0
#: ... and with the plate on its support in at least this share of the ticks.
HELD_CONTACT_SHARE = 0.5

MODES = ("sticking", "walking")
MAGNITUDES_N = (5, 10, 20, 30, 40, 50, 60, 70)


def _controller_config(overrides: list[str]):
    """configs/controller.yaml with ``SECTION[.SUB].KEY=VALUE`` overrides (e.g.
    ``mpc.ipopt.max_iter=200``), each VALUE read as the type of the field it replaces
    (true/false for switches)."""
    from ctcs.control import default_controller_config

    def replaced(node, path: list[str], raw: str, item: str):
        name, rest = path[0], path[1:]
        if name not in {f.name for f in dataclasses.fields(node)}:
            raise SystemExit(f"--set {item}: no field {name!r} in {type(node).__name__}")
        old = getattr(node, name)
        if rest:
            if not dataclasses.is_dataclass(old):
                raise SystemExit(f"--set {item}: {name!r} is a value, not a section")
            return dataclasses.replace(node, **{name: replaced(old, rest, raw, item)})
        if dataclasses.is_dataclass(old):
            raise SystemExit(f"--set {item}: {name!r} is a section; name one of its fields")
        kind = type(old)
        try:
            if kind is bool:
                value: object = {"true": True, "false": False}[raw.strip().lower()]
            else:
                value = kind(raw)
        except (KeyError, ValueError):
            raise SystemExit(f"--set {item}: expected a {kind.__name__}, got {raw!r}") from None
        return dataclasses.replace(node, **{name: value})

    cfg = default_controller_config()
    for item in overrides:
        key, sep, raw = item.partition("=")
        path = key.split(".")
        if not sep or len(path) < 2 or not all(path):
            raise SystemExit(f"--set: expected SECTION.KEY=VALUE with a section of "
                             f"configs/controller.yaml, got {item!r}")
        cfg = replaced(cfg, path, raw, item)
    return cfg


def _run(job: tuple[str, float, float, list[str], bool | None]) -> dict:
    name, magnitude_N, duration_s, overrides, trot_balance = job
    from ctcs.sim import ClosedLoop, SimConfig, SimError
    from ctcs.task import preset

    t0 = time.perf_counter()
    try:
        r = ClosedLoop(preset(name), config=SimConfig(trot_balance=trot_balance),
                       controller_config=_controller_config(overrides)).run(
            duration_s, keep_trace=False).to_dict()
    except SimError as e:   # no certified selection for this condition
        return {"name": name, "magnitude_N": magnitude_N, "error": str(e),
                "wall_s": time.perf_counter() - t0}
    held = (not r["fell"] and r["ee_position_rmse_m"] * 1e3 < HELD_EE_RMSE_MM
            and r["support_contact_fraction"] >= HELD_CONTACT_SHARE)
    return {"name": name, "magnitude_N": magnitude_N, "surface": r["surface"], "fell": r["fell"], "fell_at_s": r["fell_at_s"],
            "held": held, "ee_rmse_mm": r["ee_position_rmse_m"] * 1e3,
            "contact_share": r["support_contact_fraction"],
            "force_magnitude_rmse_N": r["force_magnitude_rmse_N"],
            "mpc_failures": r["mpc_failures"], "trot_balanced": r["trot_balanced"],
            "safe_stop_s": r["safe_stop_s"],
            "foot_friction_use_max": r["foot_friction_use"]["max"],
            "link_contact_share": r["link_contact_fraction"],
            "wall_s": time.perf_counter() - t0}


def _summary(rows: list[dict], mode: str) -> dict:
    rs = [r for r in rows if f"/{mode}/" in r["name"]]
    ran = [r for r in rs if "error" not in r]
    standing = [r["ee_rmse_mm"] for r in ran if not r["fell"]]
    falls = Counter(r["magnitude_N"] for r in ran if r["fell"])
    from ctcs.control.controller import FRICTION_EDGE

    edge = [r for r in ran if (r["foot_friction_use_max"] or 0.0) >= FRICTION_EDGE]
    return {"conditions": len(rs), "no_certified_selection": len(rs) - len(ran), "ran": len(ran),
            "fell": sum(r["fell"] for r in ran), "held": sum(r["held"] for r in ran),
            "falls_by_magnitude_N": {f"{k:g}": falls.get(k, 0)
                                     for k in sorted({r["magnitude_N"] for r in ran})},
            "ee_rmse_mm_median_not_fallen": statistics.median(standing) if standing else None,
            "fallen": sorted(r["name"] for r in ran if r["fell"]),
            "safe_stops": sum(r["safe_stop_s"] is not None for r in ran),
            # walking: the falls among the selections whose trot phases balance over a cycle
            # (ctcs.capability.trot) and among those whose phases do not
            "fell_of_trot_balanced": _ratio(ran, True), "fell_of_trot_unbalanced": _ratio(ran, False),
            # [falls, runs] among the runs whose plans put a stance foot on the edge of its
            # friction pyramid (ControllerStats.foot_friction_use ≥ FRICTION_EDGE)
            "fell_of_friction_edge": [sum(r["fell"] for r in edge), len(edge)]}


def _ratio(ran: list[dict], balanced: bool) -> list[int] | None:
    """[falls, runs] among the runs with trot_balanced == balanced (None in sticking)."""
    rs = [r for r in ran if r.get("trot_balanced") is balanced]
    return [sum(r["fell"] for r in rs), len(rs)] if any(r.get("trot_balanced") is not None for r in ran) else None


def main(argv: list[str] | None = None) -> int:
    from ctcs.cli.args import add_trot_balance_arg

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    ap.add_argument("--directions", nargs="+", type=int, default=list(range(14)))
    ap.add_argument("--magnitudes", nargs="+", type=float, default=list(MAGNITUDES_N),
                    help="load magnitudes [N]")
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per run")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    add_trot_balance_arg(ap)
    ap.add_argument("--out", help="one JSON line per condition")
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    a = ap.parse_args(argv)
    if not a.duration > 0 or a.jobs < 1:
        ap.error("--duration must be > 0 and --jobs >= 1")
    _controller_config(a.set)              # fail early on a bad --set
    jobs = [(f"paper/{m}/{k}/{f:g}", f, a.duration, a.set, a.trot_balance)
            for m in a.modes for k in a.directions for f in a.magnitudes]
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    t0 = time.perf_counter()
    rows: list[dict] = []
    out = open(a.out, "w") if a.out else None
    with Pool(a.jobs) as pool:
        for i, row in enumerate(pool.imap_unordered(_run, jobs)):
            rows.append(row)
            if out:
                out.write(json.dumps(row) + "\n")
                out.flush()
            print(f"[{i + 1}/{len(jobs)}] {row['name']}: "
                  + (row["error"] if "error" in row else
                     f"{'FELL' if row['fell'] else 'held' if row['held'] else 'not held'}, "
                     f"EE {row['ee_rmse_mm']:.2f} mm, contact {row['contact_share']:.0%}"),
                  file=sys.stderr)
    if out:
        out.close()
    doc = {"benchmark": "closed_loop_sweep", "duration_s": a.duration, "set": a.set,
           "trot_balance": a.trot_balance,
           "held_ee_rmse_mm": HELD_EE_RMSE_MM, "held_contact_share": HELD_CONTACT_SHARE,
           "modes": {m: _summary(rows, m) for m in a.modes}, "wall_s": time.perf_counter() - t0}
    if a.json:
        print(json.dumps(doc))
    else:
        for m, s in doc["modes"].items():
            print(f"{m}: {s['ran']} of {s['conditions']} conditions ran ({s['no_certified_selection']} "
                  f"without a certified selection); fell {s['fell']}, held {s['held']}; falls by "
                  f"magnitude {s['falls_by_magnitude_N']}; EE RMSE median "
                  f"{s['ee_rmse_mm_median_not_fallen']:.2f} mm (runs that did not fall); "
                  f"{s['safe_stops']} safe stops"
                  + ("" if s["fell_of_trot_balanced"] is None else
                     f"; fell {s['fell_of_trot_balanced'][0]} of {s['fell_of_trot_balanced'][1]} whose trot "
                     f"phases balance, {s['fell_of_trot_unbalanced'][0]} of "
                     f"{s['fell_of_trot_unbalanced'][1]} whose phases do not"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
