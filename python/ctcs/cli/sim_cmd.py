"""``ctcs sim``: closed loop (MPC + tracker) in the MuJoCo twin, lockstep (SPEC §7, §9, §10).

Selects the support configuration for the task (CTCS, ``--candidates-per-surface``,
``--seed``; or a ``--q0`` file from ``ctcs select --json``), then runs the controller on the
twin on a simulated clock and prints the tracking metrics and MPC timing (one JSON document
with ``--json``; definitions in docs/controller.md). Exit status 0 when the robot stays up,
1 when it falls, 2 on bad input. Heavy imports happen in the handler, so ``ctcs --help``
stays fast.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any

from ctcs.cli.args import (
    add_task_args,
    add_trot_balance_arg,
    positive_float,
    positive_int,
    seed,
    task_from_args,
)

log = logging.getLogger(__name__)


class SimCliError(ValueError):
    """Bad input: printed as one line by the ``ctcs`` entry point (exit status 2)."""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``sim`` on the ``ctcs`` sub-command parsers; returns its parser."""
    from ctcs.loads import EE_LOADS
    from ctcs.sim.config import SimConfig

    d = SimConfig()
    p = subparsers.add_parser(
        "sim", help="closed loop in the MuJoCo twin: tracking metrics and MPC timing",
        description="Select the support configuration for a task, then run the 10 Hz MPC and "
        "the 500 Hz tracker on the MuJoCo twin in lockstep (simulated clock, deterministic) "
        "with the task's end-effector load. Prints fell, force/EE/velocity errors, support "
        "contact fraction, MPC solve times and the real-time factor.")
    src = p.add_mutually_exclusive_group()
    add_task_args(src)
    p.add_argument("--scene", metavar="FILE", help="scene file (default: the embedded default)")
    p.add_argument("--duration", type=positive_float, default=d.duration_s, metavar="S",
                   help=f"simulated time [s] (default {d.duration_s:g})")
    p.add_argument("--q0", metavar="FILE.json",
                   help="skip the selection: a `ctcs select --json` result (candidate q and "
                   "surface) to track")
    p.add_argument("--candidates-per-surface", type=positive_int, default=d.candidates_per_surface,
                   metavar="N", help=f"selection: candidates per surface (default {d.candidates_per_surface})")
    p.add_argument("--seed", type=seed, default=d.seed, metavar="S",
                   help=f"selection: sampling seed (default {d.seed})")
    add_trot_balance_arg(p)
    p.add_argument("--ee-load", choices=EE_LOADS, default=d.ee_load,
                   help="the task's end-effector load in the twin: 'hung' — its downward part "
                   "a mass hung on the end effector, whose inertia the arm and the wrist sensor "
                   "feel; 'applied' — all of it a massless external wrench (default "
                   f"{d.ee_load})")
    p.add_argument("--video", metavar="FILE.gif",
                   help="render the run offscreen to an animated GIF (OpenGL: EGL unless MUJOCO_GL says otherwise)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run)
    return p


def _load_q0(path: str) -> tuple[Any, str]:
    import numpy as np

    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise SimCliError(f"--q0: cannot read {path}: {e}") from None
    try:
        q = np.asarray(doc["candidate"]["q"], dtype=float)
        surface = str(doc["surface"])
    except (KeyError, TypeError, ValueError):
        raise SimCliError(f"--q0: {path} is not a `ctcs select --json` result with a candidate") from None
    return q, surface


def _text(d: dict[str, Any]) -> str:
    def f(x: Any, scale: float = 1.0, fmt: str = ".3g") -> str:
        return "n/a" if x is None else format(x * scale, fmt)

    s = d["mpc_solve_s"]
    lines = [
        f"{d['mode']} on {d['surface']} (support friction {d['support_friction']}, "
        f"mu {d['support_mu']:g}), {d['duration_s']:.3g} s simulated, "
        + ("FELL at %.3g s" % d["fell_at_s"] if d["fell"] else "stayed up")
        + ("" if d["safe_stop_s"] is None else
           f" (the MPC failed while trotting: safe stop, standing from {d['safe_stop_s']:.3g} s)"),
        f"EE position RMSE {f(d['ee_position_rmse_m'], 1e3)} mm   force RMSE "
        f"{f(d['force_rmse_N'])} N (magnitude {f(d['force_magnitude_rmse_N'])} N, "
        f"{f(d['ee_payload_kg'])} kg hung)   base velocity mean error "
        f"{f(d['base_velocity_mean_error_mps'])} m/s",
        f"support contact {f(d['support_contact_fraction'], 100, '.1f')} %   mean normal force "
        f"{f(d['support_normal_force_mean_N'])} N"
        + ("" if d["trot_balanced"] is None else
           "   trot phases balance over a cycle: " + ("yes" if d["trot_balanced"] else "NO")),
        f"MPC solve p50 {f(s['p50'], 1e3)} ms  p99 {f(s['p99'], 1e3)} ms  max {f(s['max'], 1e3)} ms   "
        f"solves {d['solves']}  deadline misses {d['deadline_misses']}  failures {d['mpc_failures']} "
        f"(cold retries {d['mpc_cold_retries']})   "
        f"real-time factor {f(d['real_time_factor'])}",
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.video and "mujoco" not in sys.modules:
        # Offscreen rendering needs a GL backend; EGL works headless. It must be chosen before
        # MuJoCo is first imported (an explicit MUJOCO_GL wins).
        os.environ.setdefault("MUJOCO_GL", "egl")
    from ctcs.scene import load_scene
    from ctcs.sim import SimConfig, run_sim
    task = task_from_args(args)
    if args.video:
        from ctcs.sim.loop import check_video_path

        check_video_path(args.video)
    scene = load_scene(args.scene)
    cfg = SimConfig(duration_s=args.duration, candidates_per_surface=args.candidates_per_surface,
                    seed=args.seed, ee_load=args.ee_load, trot_balance=args.trot_balance)
    q0, surface = _load_q0(args.q0) if args.q0 else (None, None)
    log.info("sim: %s, %.3g s", task.name or args.task, args.duration)
    res = run_sim(task, duration_s=args.duration, scene=scene, config=cfg, q_start=q0,
                  surface=surface, video=args.video)
    doc = res.to_dict()
    doc["task"] = task.to_dict()
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        sys.stdout.write(_text(doc) + "\n")
    return 1 if res.fell else 0
