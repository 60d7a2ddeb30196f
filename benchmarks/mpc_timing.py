"""MPC solve time (a benchmark, not a test): closed loop in the MuJoCo twin, both modes.

    python benchmarks/mpc_timing.py [--json] [--duration S] [--preset NAME ...]
    python benchmarks/mpc_timing.py --open-loop [--json] [--solves N] [--scenario NAME ...] [--set KEY=VALUE ...]

Closed loop (default): for each preset (default paper/sticking/5/20 and paper/walking/5/20)
the CTCS selection picks the configuration (``SimConfig`` defaults), then ``ctcs.sim`` runs
the 10 Hz MPC and the 500 Hz tracker on the twin in lockstep for ``--duration`` simulated
seconds (default 10). Every solve is timed on the wall clock (no deadline in lockstep, so the
plan is identical to an undisturbed run); printed per preset: solve time p50 / p95 / p99 / max
[ms] over all solves (the first, cold one included), the share over 50 ms, the solves slower
than ``loop.solve_deadline_s`` (what real time would have counted as deadline misses),
iterations (median / max), the tracking metrics and the real-time factor of the run.

Open loop (``--open-loop``, the development benchmark): each scenario replays the receding
horizon without a simulator: at every replan (every ``loop.replan_period_s``) the observation
is the previous plan's prediction at that time perturbed by Gaussian noise (base position
σ = 3 mm, joints σ = 0.01 rad, velocities σ = 0.03), then the MPC solves with no deadline.
Solve 0 of each scenario is cold, the rest are warm. Printed per scenario: wall-clock solve
time p50 / p99 / max [ms] (warm solves), the solving thread's CPU time p50 / p99
(insensitive to other processes on the machine), the cold solve, iterations (median / max),
the status counts, and the 500 Hz tracker's time per tick (p50 / p99 over 250 ticks on the
last plan). ``--set`` overrides MpcSettings fields (tuning), e.g. ``--set ipopt_tol=1e-3``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter

import numpy as np

SCENARIOS = ("stand", "stand_push_wall", "trot", "trot_slide_wall")


def _reference(name: str, robot, q_stand, q_balanced):
    from ctcs.control import make_reference

    wall = dict(support_frame="plate_face", support_normal=[0.0, -1.0, 0.0], mu_static=0.9, mu_kinetic=0.5)
    if name == "stand":
        return q_stand, make_reference(q_stand, robot=robot)
    if name == "stand_push_wall":  # the EE is pushed toward the wall (+y): the plate helps
        return q_stand, make_reference(q_stand, ee_wrench=[0.0, 30.0, -10.0, 0.0, 0.0, 0.0],
                                       support="sticking", robot=robot, **wall)
    if name == "trot":
        return q_balanced, make_reference(q_balanced, mode="walking", base_velocity_mps=[0.1, 0.0, 0.0],
                                          robot=robot)
    if name == "trot_slide_wall":
        return q_balanced, make_reference(q_balanced, mode="walking", base_velocity_mps=[0.1, 0.0, 0.0],
                                          ee_wrench=[0.0, 20.0, 0.0, 0.0, 0.0, 0.0], support="sliding",
                                          robot=robot, **wall)
    raise SystemExit(f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)})")


def run(name: str, solves: int, overrides: dict[str, float], seed: int = 0) -> dict:
    from ctcs import _core
    from ctcs.control import balanced_stand, default_controller_config
    from ctcs.model import load_robot

    robot = load_robot()
    cfg = default_controller_config()
    settings = cfg.mpc_settings(robot)
    for k, v in overrides.items():
        if not hasattr(settings, k):
            raise SystemExit(f"--set: MpcSettings has no field {k!r}")
        setattr(settings, k, type(getattr(settings, k))(v))
    q0, ref = _reference(name, robot, robot.nominal_stand, balanced_stand(robot))
    mpc = _core.mpc.Mpc(str(robot.urdf_path), settings)
    mpc.set_reference(ref)
    rng = np.random.default_rng(seed)
    period = cfg.loop.replan_period_s
    q, v = q0.copy(), np.zeros(robot.nv)
    v[0:3] = ref.base_velocity_mps
    times, cpu, iters, status = [], [], [], []
    for i in range(solves):
        t = i * period
        qn = q.copy()
        qn[0:3] += rng.normal(0.0, 0.003, 3)
        qn[7:] += rng.normal(0.0, 0.01, robot.nv - 6)
        vn = v + rng.normal(0.0, 0.03, robot.nv)
        mpc.set_observation(t, qn, vn)
        c0 = time.thread_time()
        plan = mpc.solve()
        cpu.append(time.thread_time() - c0)
        times.append(plan.solve_time_s)
        iters.append(plan.iterations)
        status.append(plan.status)
        accepted = mpc.plan
        k = min(int(round(period / accepted.dt_s)), accepted.knots - 1)
        q, v = accepted.q[k].copy(), accepted.v[k].copy()
    # The 500 Hz tracking layer on the last plan: 250 ticks (0.5 s) of measured = planned state.
    tracker = _core.mpc.Tracker(str(robot.urdf_path), cfg.tracker_settings(robot))
    tracker.set_reference(ref)
    plan = mpc.plan
    tracker.set_plan(plan)
    tick = cfg.loop.control_period_s
    ticks = []
    for j in range(250):
        t = plan.t0_s + j * tick
        k = min(int(j * tick / plan.dt_s), plan.knots - 1)
        c0 = time.perf_counter()
        tracker.update(t, plan.q[k], plan.v[k])
        ticks.append(time.perf_counter() - c0)
    ticks_ms = np.array(ticks[1:]) * 1e3
    warm = np.array(times[1:]) * 1e3
    warm_cpu = np.array(cpu[1:]) * 1e3
    return {
        "scenario": name,
        "solves": solves,
        "nlp_variables_rows": list(mpc.nlp_size),
        "cold_ms": times[0] * 1e3,
        "p50_ms": float(np.percentile(warm, 50)),
        "p95_ms": float(np.percentile(warm, 95)),
        "p99_ms": float(np.percentile(warm, 99)),
        "share_over_50ms": float(np.mean(warm > 50.0)),
        "max_ms": float(warm.max()),
        "cpu_p50_ms": float(np.percentile(warm_cpu, 50)),
        "cpu_p99_ms": float(np.percentile(warm_cpu, 99)),
        "iterations_median": float(np.median(iters[1:])),
        "iterations_max": int(max(iters[1:])),
        "iterations_cold": int(iters[0]),
        "status": dict(Counter(status)),
        "tracker_p50_ms": float(np.percentile(ticks_ms, 50)),
        "tracker_p99_ms": float(np.percentile(ticks_ms, 99)),
    }


def _cpu_stat() -> list[int] | None:
    """Aggregate /proc/stat CPU jiffies (Linux), for the hypervisor steal share of the run."""
    try:
        with open("/proc/stat") as f:
            return [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None


def _steal_share(before: list[int] | None) -> float | None:
    after = _cpu_stat()
    if before is None or after is None or len(after) < 8:
        return None
    d = [a - b for a, b in zip(after, before)]
    return d[7] / max(sum(d), 1)


CLOSED_LOOP_PRESETS = ("paper/sticking/5/20", "paper/walking/5/20")


def closed_loop(presets: list[str], duration_s: float) -> list[dict]:
    from ctcs.control import default_controller_config
    from ctcs.sim import ClosedLoop
    from ctcs.task import preset

    budget = default_controller_config().loop.solve_deadline_s
    rows = []
    for name in presets:
        loop = ClosedLoop(preset(name))
        res = loop.run(duration_s, keep_trace=False)
        st = loop.controller.stats
        t = np.asarray(st.solve_times_s) * 1e3
        it = np.asarray(st.iterations)
        cpu = np.asarray(st.solve_cpu_times_s) * 1e3
        rows.append({
            "preset": name, "mode": res.mode, "surface": res.surface,
            "simulated_s": res.duration_s, "fell": res.fell, "solves": int(t.size),
            "p50_ms": float(np.percentile(t, 50)), "p95_ms": float(np.percentile(t, 95)),
            "p99_ms": float(np.percentile(t, 99)), "max_ms": float(t.max()),
            "cold_ms": float(t[0]), "share_over_50ms": float(np.mean(t > 50.0)),
            "cpu_p50_ms": float(np.percentile(cpu, 50)), "cpu_p99_ms": float(np.percentile(cpu, 99)),
            "cpu_max_ms": float(cpu.max()),
            "solves_over_deadline": int(np.count_nonzero(t > 1e3 * budget)),
            "deadline_s": budget,
            "iterations_median": float(np.median(it)), "iterations_max": int(it.max()),
            "mpc_failures": res.mpc_failures,
            "ee_position_rmse_m": res.ee_position_rmse_m,
            "base_velocity_mean_error_mps": res.base_velocity_mean_error_mps,
            "support_contact_fraction": res.support_contact_fraction,
            "real_time_factor": res.real_time_factor,
        })
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--open-loop", action="store_true",
                    help="the open-loop replay scenarios instead of the closed loop in the twin")
    ap.add_argument("--duration", type=float, default=10.0, help="closed loop: simulated s per preset")
    ap.add_argument("--preset", nargs="*", default=list(CLOSED_LOOP_PRESETS),
                    help="closed loop: task presets (default: one sticking, one walking)")
    ap.add_argument("--solves", type=int, default=100, help="solves per scenario (default 100)")
    ap.add_argument("--scenario", nargs="*", default=list(SCENARIOS), choices=SCENARIOS)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="MpcSettings overrides")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    t0_stat = _cpu_stat()
    if not args.open_loop:
        if not (args.duration > 0):
            raise SystemExit("--duration must be > 0")
        rows = closed_loop(args.preset, args.duration)
        doc = {"benchmark": "mpc_timing", "kind": "closed_loop", "cpu_count": os.cpu_count(),
               "load_average_1min": os.getloadavg()[0], "steal_share": _steal_share(t0_stat),
               "duration_s": args.duration, "runs": rows,
               "p99_ms_worst_run": max(r["p99_ms"] for r in rows), "wall_s": time.perf_counter() - t0}
        if args.json:
            print(json.dumps(doc, indent=2))
            return
        steal = "n/a" if doc["steal_share"] is None else f"{100 * doc['steal_share']:.1f} %"
        print(f"closed loop, {args.duration:g} s per preset; load average {doc['load_average_1min']:.2f} "
              f"on {doc['cpu_count']} cores, CPU steal {steal}")
        for r in rows:
            print(f"{r['preset']:>22} ({r['surface']}): {r['solves']} solves  p50 {r['p50_ms']:6.1f}  "
                  f"p95 {r['p95_ms']:6.1f}  p99 {r['p99_ms']:6.1f}  max {r['max_ms']:6.1f} ms "
                  f"({100 * r['share_over_50ms']:.1f} % > 50 ms, {r['solves_over_deadline']} over the "
                  f"{1e3 * r['deadline_s']:.0f} ms deadline)  cpu p50 {r['cpu_p50_ms']:.1f} p99 "
                  f"{r['cpu_p99_ms']:.1f} ms  it. median {r['iterations_median']:.0f} "
                  f"max {r['iterations_max']}  RTF {r['real_time_factor']:.2f}")
        return
    overrides = dict(kv.split("=", 1) for kv in args.set)
    rows = [run(s, args.solves, overrides, args.seed) for s in args.scenario]
    all_warm = {"p99_ms_worst_scenario": max(r["p99_ms"] for r in rows)}
    doc = {"benchmark": "mpc_timing", "cpu_count": os.cpu_count(), "load_average_1min": os.getloadavg()[0],
           "steal_share": _steal_share(t0_stat),
           "overrides": overrides, "scenarios": rows, **all_warm, "wall_s": time.perf_counter() - t0}
    if args.json:
        print(json.dumps(doc, indent=2))
        return
    steal = "n/a" if doc["steal_share"] is None else f"{100 * doc['steal_share']:.1f} %"
    print(f"load average {doc['load_average_1min']:.2f} on {doc['cpu_count']} cores, CPU steal {steal}; "
          f"overrides {overrides}")
    for r in rows:
        print(f"{r['scenario']:>16}: p50 {r['p50_ms']:6.1f}  p95 {r['p95_ms']:6.1f}  p99 {r['p99_ms']:6.1f}  "
              f"max {r['max_ms']:6.1f} ms ({100 * r['share_over_50ms']:.1f} % > 50 ms)"
              f"  (cpu p50 {r['cpu_p50_ms']:.1f} p99 {r['cpu_p99_ms']:.1f}; cold {r['cold_ms']:.1f} ms, {r['iterations_cold']} it)  it. median "
              f"{r['iterations_median']:.0f} max {r['iterations_max']}  {r['status']}  "
              f"tracker p50 {r['tracker_p50_ms']:.2f} p99 {r['tracker_p99_ms']:.2f} ms")


if __name__ == "__main__":
    main()
