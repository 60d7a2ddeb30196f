"""``ctcs demo``: the main job on the embedded default scene (SPEC §10; docs/bench.md).

CTCS and Exhaustive on one sticking and one walking task (paper/sticking/2/30,
paper/walking/2/30), each pair on one shared candidate set; prints a short table (or one
JSON document with ``--json``) and writes ``demo.png`` to ``--out``. Progress on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys

from ctcs.bench.demo import DEMO_CANDIDATES_PER_SURFACE
from ctcs.cli.args import int_at_least

def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``demo`` on the ``ctcs`` sub-command parsers; returns its parser."""
    p = subparsers.add_parser(
        "demo", help="select for one sticking and one walking task, compare with Exhaustive, plot",
        description="On the embedded default scene: CTCS vs Exhaustive on paper/sticking/2/30 "
        "and paper/walking/2/30 (same candidates per task); prints surface, objective, "
        "capabilities, runtime, speedup and agreement, and writes demo.png.")
    p.add_argument("--candidates-per-surface", metavar="N",
                   default=str(DEMO_CANDIDATES_PER_SURFACE),
                   help=f"candidates per surface (default {DEMO_CANDIDATES_PER_SURFACE})")
    p.add_argument("--seed", metavar="S", default="0",
                   help="candidate seed, integer >= 0 (default 0)")
    p.add_argument("--out", metavar="DIR", default="out/demo",
                   help="output directory of demo.png (default out/demo)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run_demo_command)
    return p


def run_demo_command(args: argparse.Namespace) -> int:
    """Handler of ``ctcs demo``: returns the exit code (0)."""
    per_surface = int_at_least(args.candidates_per_surface, "--candidates-per-surface", 1)
    seed = int_at_least(args.seed, "--seed", 0)
    from ctcs.bench.demo import run_demo

    report = run_demo(per_surface, seed, args.out, progress=True)
    if args.json:
        sys.stdout.write(json.dumps(report.to_dict(), indent=2) + "\n")
    else:
        sys.stdout.write(report.text() + "\n")
    return 0
