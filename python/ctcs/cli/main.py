"""Entry point of the ``ctcs`` command.

Every command has ``--help``; ``--json`` prints exactly one JSON document on stdout;
progress and logs go to stderr; bad input exits non-zero with a one-line error.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

from ctcs.cli.args import add_task_args, add_trot_balance_arg, positive_int, seed, task_from_args

log = logging.getLogger("ctcs")

EXIT_BAD_INPUT = 2
EXIT_FAILURE = 1


class CliError(Exception):
    """A user-facing error: printed as one line, exit code EXIT_BAD_INPUT."""


def _emit(doc: dict[str, Any], as_json: bool, text: Callable[[dict[str, Any]], str]) -> None:
    if as_json:
        sys.stdout.write(json.dumps(doc, indent=2, sort_keys=False) + "\n")
    else:
        sys.stdout.write(text(doc) + "\n")


# ---------------------------------------------------------------------------------- model
def _cmd_model(args: argparse.Namespace) -> int:
    from ctcs.model import load_robot

    robot = load_robot()
    order = robot.joint_order
    doc = {
        "nq": robot.nq,
        "nv": robot.nv,
        "joint_names": list(robot.joint_names),
        "actuated_joints": list(order.actuated),
        "go2_wire_order": [order.leg_tree[i] for i in order.wire_from_tree],
        "total_mass_kg": robot.total_mass_kg,
        "frames": {
            "feet": list(robot.description.foot_frames),
            "end_effector": robot.model.frames[robot.ee_frame_id].name,
            "plate_face": robot.model.frames[robot.plate_face_frame_id].name,
            "plate_edge": robot.model.frames[robot.plate_edge_frame_id].name,
            "base": robot.model.frames[robot.base_frame_id].name,
        },
        "frame_names": list(robot.frame_names),
        "urdf": str(robot.urdf_path),
        "nominal_stand_q": robot.nominal_stand.tolist(),
    }

    def text(d: dict[str, Any]) -> str:
        lines = [
            f"composite robot: Go2 + NERO + plate   nq {d['nq']}   nv {d['nv']}   "
            f"mass {d['total_mass_kg']:.3f} kg",
            "joints (tree order): " + ", ".join(d["joint_names"]),
            "Go2 wire order:      " + ", ".join(d["go2_wire_order"]),
            "frames: " + ", ".join(f"{k}={v}" for k, v in d["frames"].items() if k != "feet")
            + ", feet=" + "/".join(d["frames"]["feet"]),
            f"urdf: {d['urdf']}",
        ]
        return "\n".join(lines)

    _emit(doc, args.json, text)
    return 0


# ---------------------------------------------------------------------------------- stand
def _cmd_stand(args: argparse.Namespace) -> int:
    from ctcs.twin.stand import run_stand_check

    if not args.duration > 0:
        raise CliError(f"--duration must be > 0 s, got {args.duration}")
    report = run_stand_check(duration_s=args.duration)
    doc = report.as_dict()

    def text(d: dict[str, Any]) -> str:
        return "twin stand check: " + "   ".join(
            f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in d.items())

    _emit(doc, args.json, text)
    return 0 if report.ok else EXIT_FAILURE


# ---------------------------------------------------------------------------------- tasks
# ---------------------------------------------------------------------------------- select
def _cmd_select(args: argparse.Namespace) -> int:
    from ctcs.selection import select

    task = task_from_args(args)
    log.info("select: %s, method %s", task.name or args.task, args.method)
    res = select(task, scene=args.scene, method=args.method,
                 candidates_per_surface=args.candidates_per_surface, seed=args.seed,
                 trot_balance=args.trot_balance)
    doc = res.to_dict()
    doc["task"] = task.to_dict()

    def text(d: dict[str, Any]) -> str:
        caps = ", ".join(f"{k} {v:.4g}" for k, v in d["capabilities"].items() if v is not None)
        t = d["timings_s"]
        c = d["counts"]
        return (f"{d['method']}: {d['status']}   surface {d['surface']}   J {d['objective']:.4f}\n"
                f"capabilities: {caps}\n"
                f"candidates {c['candidates']}, D1 {c['d1']}, exact {c['exact_evaluations']}, "
                f"LPs {c['lp_solves']}   time {t['total']:.3f} s (+ generation "
                f"{t['generation']:.3f} s)")

    _emit(doc, args.json, text)
    return 0


# ---------------------------------------------------------------------------------- evaluate
def _cmd_evaluate(args: argparse.Namespace) -> int:
    import numpy as np

    from ctcs.candidates import (REASON_NAMES, CandidateError, CandidateRealizer, RejectionReason,
                                 acquisition_cost)
    from ctcs.capability import EvalStatus, ExactEvaluator, objective
    from ctcs.scene import load_scene
    from ctcs.selection.context import make_candidates

    task = task_from_args(args)
    ev = ExactEvaluator(scene=load_scene(args.scene))
    if bool(args.candidates) == bool(args.sample):
        raise CliError("give exactly one of --candidates FILE.npz or --sample N")
    if args.candidates:
        try:
            data = np.load(args.candidates)
            names = [str(n) for n in data["surface_names"]]
            q = np.asarray(data["q"], dtype=float)
            sidx = np.asarray(data["surface_index"], dtype=int)
            theta = np.asarray(data["theta"], dtype=float) if "theta" in data else None
        except (OSError, KeyError, ValueError) as e:
            raise CliError(f"--candidates: cannot read {args.candidates}: {e}") from e
        unknown = [n for n in names if n not in ev.scene.names]
        if unknown:
            raise CliError(f"--candidates: unknown surface(s) {unknown}")
        if q.ndim != 2 or len(sidx) != len(q) or np.any(sidx < 0) or np.any(sidx >= len(names)):
            raise CliError("--candidates: q (N, 26) and surface_index (N,) into surface_names")
        surf = [names[i] for i in sidx]
    else:
        rng = np.random.default_rng(args.seed)
        cands = make_candidates(task, ev, max(1, int(np.ceil(args.sample / len(ev.scene.surfaces)))),
                                args.seed)
        pick = rng.permutation(len(cands))[: args.sample]
        q, theta = cands.q[pick], cands.theta[pick]
        surf = [cands.surface_names[i] for i in cands.surface_index[pick]]
    scene_idx = np.array([ev.scene.names.index(s) for s in surf], dtype=int)
    # A given configuration is evaluated only if it is a candidate (C1, C2, feet on the
    # ground, p_e^d, limits): the LP takes the contact and the stance for granted.
    try:
        reason = CandidateRealizer(task, ev.scene, robot=ev.robot).check(q, scene_idx)
    except CandidateError as exc:
        raise CliError(f"--candidates: {exc}") from exc
    ok = reason == RejectionReason.ACCEPTED
    e = ev.evaluate(task, q[ok], scene_idx[ok])
    if not ok.all():  # the rejected ones: every LP not evaluated, so not certified
        def scatter(a: np.ndarray, fill: Any) -> np.ndarray:
            full = np.full((len(q),) + a.shape[1:], fill, dtype=a.dtype)
            full[ok] = a
            return full
        e = dataclasses.replace(
            e, status=scatter(e.status, EvalStatus.NOT_EVALUATED), value=scatter(e.value, 0.0),
            margin=scatter(e.margin, 0.0), iterations=scatter(e.iterations, 0),
            phase1_iterations=scatter(e.phase1_iterations, 0))
    xi = e.capabilities().xi
    c_acq = acquisition_cost(q, task.q0)
    J = objective(xi, c_acq, task.weights)
    labels = [s.label for s in e.specs]
    rho = e.capabilities().rho
    caps = ("wrench", "reach", "mobility")

    def numbers(values: Any, known: bool) -> dict[str, float | None]:
        # null, never a silent zero: a capability that does not apply (mobility in sticking
        # mode) or was not computed (the candidate is not T1) has no value
        return dict(zip(caps, [None if not known or np.isnan(v) else float(v) for v in values]))

    out = []
    for i in range(len(q)):
        phases = []
        for p, ph in enumerate(e.phases):
            st = e.status[i, p]
            t1 = None if st[0] == EvalStatus.NOT_EVALUATED else bool(st[0] == EvalStatus.OPTIMAL)
            phases.append({
                "stance": list(ph),
                "t1": t1,   # null: not evaluated (an earlier phase already failed T1)
                "lp_status": {labels[l]: EvalStatus(int(st[l])).name.lower() for l in range(len(labels))},
                "reserves": {labels[l]: (None if st[l] == EvalStatus.NOT_EVALUATED
                                         else float(e.value[i, p, l])) for l in range(1, len(labels))},
                "rho": numbers(rho[i, p], bool(t1)),
            })
        out.append({
            "index": i, "surface": surf[i], "candidate_status": REASON_NAMES[int(reason[i])],
            "certified": bool(e.certified[i]),
            "xi": numbers(xi[i], bool(e.certified[i])),
            "objective": float(J[i]) if e.certified[i] else None, "c_acq": float(c_acq[i]),
            "phases": phases,
            **({"theta": [float(x) for x in theta[i]]} if theta is not None else {}),
        })
    doc = {"task": task.to_dict(), "count": len(out), "certified": int(e.certified.sum()),
           "not_candidates": int((~ok).sum()),
           "lp_solves": e.lp_solves, "seconds": e.seconds, "candidates": out}

    def text(d: dict[str, Any]) -> str:
        lines = [f"{d['count']} candidates, {d['certified']} certified, {d['not_candidates']} "
                 f"not candidates, {d['lp_solves']} LPs in "
                 f"{d['seconds']:.3f} s"]
        for c in d["candidates"]:
            x = c["xi"]
            line = f"{c['index']:4d} {c['surface']:<11} "
            if c["certified"]:
                line += (f"certified  wrench {x['wrench']:.3g}  reach {x['reach']:.3g}"
                         + (f"  mobility {x['mobility']:.3g}" if x["mobility"] is not None else "")
                         + f"  J {c['objective']:.4f}")
            elif c["candidate_status"] != "accepted":
                line += f"not a candidate: {c['candidate_status']}"
            else:
                failed = [f"{'+'.join(ph['stance'])}: {ph['lp_status']['T1']}" for ph in c["phases"]
                          if ph["t1"] is not True]
                line += "not T1     " + ", ".join(failed)
            lines.append(line)
        return "\n".join(lines)

    _emit(doc, args.json, text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ctcs",
        description="Capability-Tradeoff Contact Selection for a Go2 + NERO legged mobile "
        "manipulator: choose where to lean, track it, run the twin.",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging on stderr")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    m = sub.add_parser("model", help="the composite robot: nq, nv, joints, mass, frames")
    m.add_argument("--json", action="store_true", help="print one JSON document")
    m.set_defaults(func=_cmd_model)

    from ctcs.selection.result import METHODS

    sel = sub.add_parser("select", help="one selection: surface, configuration, capabilities")
    add_task_args(sel)
    sel.add_argument("--scene", metavar="FILE", help="scene file (default: the embedded default)")
    sel.add_argument("--method", default="ctcs", choices=METHODS)
    sel.add_argument("--candidates-per-surface", type=positive_int, default=None, metavar="N",
                     help="N per surface (default: configs/ctcs.yaml)")
    sel.add_argument("--seed", type=seed, default=0, metavar="S")
    add_trot_balance_arg(sel)
    sel.add_argument("--json", action="store_true", help="print one JSON document")
    sel.set_defaults(func=_cmd_select)

    ev = sub.add_parser("evaluate", help="exact capabilities of given or sampled candidates")
    add_task_args(ev)
    ev.add_argument("--scene", metavar="FILE", help="scene file (default: the embedded default)")
    ev.add_argument("--candidates", metavar="FILE.npz",
                    help="candidates: surface_names, surface_index (N,), q (N, 26) [, theta]")
    ev.add_argument("--sample", type=positive_int, metavar="N", help="sample N candidates")
    ev.add_argument("--seed", type=seed, default=0, metavar="S")
    ev.add_argument("--json", action="store_true", help="print one JSON document")
    ev.set_defaults(func=_cmd_evaluate)

    s = sub.add_parser("stand", help="twin check: PD + gravity compensation holds a stand")
    s.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    s.add_argument("--json", action="store_true", help="print one JSON document")
    s.set_defaults(func=_cmd_stand)

    from ctcs.cli.twin_cmd import add_parser as add_twin_parser

    from ctcs.cli.bench_cmd import add_parser as add_bench_parser
    from ctcs.cli.demo_cmd import add_parser as add_demo_parser

    add_twin_parser(sub)

    from ctcs.cli.bridge_cmd import add_parser as add_bridge_parser
    from ctcs.cli.controller_cmd import add_parser as add_controller_parser
    from ctcs.cli.remote_cmd import add_parser as add_remote_parser
    from ctcs.cli.up_cmd import add_parser as add_up_parser

    add_bridge_parser(sub)
    add_controller_parser(sub)
    add_up_parser(sub)
    add_remote_parser(sub)
    add_bench_parser(sub)
    add_demo_parser(sub)

    from ctcs.cli.sim_cmd import add_parser as add_sim_parser

    add_sim_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args))
    except (CliError, ValueError, KeyError, FileNotFoundError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
        sys.stderr.write(f"ctcs {args.command}: error: {msg}\n")
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
