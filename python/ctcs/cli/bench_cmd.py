"""``ctcs bench``: the Table I harness (SPEC §6, §10; docs/bench.md).

Runs the requested methods on conditions of one mode's paper grid, prints the markdown
Table I (or, with ``--json``, the summary as one JSON document) on stdout, writes
bench.json, bench.csv, table.md and PNG plots to ``--out``; progress goes to stderr.
Every flag is validated in the handler so that bad input is one line on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys

from ctcs.cli.args import add_trot_balance_arg, int_at_least

_DEFAULT_OUT = "out/bench/<mode>"


class BenchCliError(ValueError):
    """Bad input: printed as one line by the ``ctcs`` entry point (exit 2)."""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``bench`` on the ``ctcs`` sub-command parsers; returns its parser."""
    from ctcs.selection.result import METHODS

    p = subparsers.add_parser(
        "bench", help="the Table I harness: rows per method, surface rates, plots",
        description="Run selection methods on conditions of the paper grid (SPEC §3) of one "
        "mode on shared candidate sets; report certification rate, mean objective, "
        "agreement with Exhaustive, runtime and speedup (measured in this run), surface "
        "rates; write bench.json, bench.csv, table.md and plots.")
    p.add_argument("--mode", metavar="sticking|walking", default=None,
                   help="task mode of the grid (required)")
    p.add_argument("--conditions", metavar="all|K", default="all",
                   help="all 196 conditions of the mode, or K spread evenly (default all)")
    p.add_argument("--candidates-per-surface", metavar="N", default=None,
                   help="candidates per surface (default: configs/ctcs.yaml)")
    p.add_argument("--methods", metavar="M[,M...]", default=None,
                   help=f"comma-separated, from {', '.join(METHODS)} (default: all)")
    p.add_argument("--seed", metavar="S", default="0", help="base seed, integer >= 0 (default 0)")
    p.add_argument("--jobs", metavar="J", default="1",
                   help="worker processes running conditions in parallel (default 1)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help=f"output directory (default {_DEFAULT_OUT})")
    add_trot_balance_arg(p)
    p.add_argument("--json", action="store_true",
                   help="print the summary (rows per method, surface rates) as one JSON document")
    p.set_defaults(func=run_bench_command)
    return p


def run_bench_command(args: argparse.Namespace) -> int:
    """Handler of ``ctcs bench``: returns the exit code (0)."""
    from ctcs.bench import BenchError, check_methods, pick_conditions, run_bench

    if args.mode is None:
        raise BenchCliError("--mode: give sticking or walking")
    if args.mode not in ("sticking", "walking"):
        raise BenchCliError(f"--mode: expected sticking or walking, got {args.mode!r}")
    conditions: str | int = ("all" if args.conditions == "all"
                             else int_at_least(args.conditions, "--conditions", 1))
    per_surface = (None if args.candidates_per_surface is None
                   else int_at_least(args.candidates_per_surface, "--candidates-per-surface", 1))
    seed = int_at_least(args.seed, "--seed", 0)
    jobs = int_at_least(args.jobs, "--jobs", 1)
    try:
        methods = check_methods(args.methods)
    except BenchError as e:
        raise BenchCliError(f"--methods: {e}") from None
    try:
        pick_conditions(args.mode, conditions)
    except BenchError as e:
        raise BenchCliError(f"--{e}") from None

    report = run_bench(args.mode, conditions, per_surface, methods, seed=seed, jobs=jobs,
                       out_dir=args.out, progress=True, trot_balance=args.trot_balance)
    if args.json:
        sys.stdout.write(json.dumps(report.summary(), indent=2) + "\n")
    else:
        sys.stdout.write(report.markdown() + "\n")
    return 0
