"""Entry point of the ``ctcs`` command.

Every command has ``--help``; ``--json`` prints exactly one JSON document on stdout;
progress and logs go to stderr; bad input exits non-zero with a one-line error.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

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

    s = sub.add_parser("stand", help="twin check: PD + gravity compensation holds a stand")
    s.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    s.add_argument("--json", action="store_true", help="print one JSON document")
    s.set_defaults(func=_cmd_stand)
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
