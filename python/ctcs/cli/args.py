"""Argument parsing shared by the ``ctcs`` sub-commands: the task source (``--task`` /
``--preset``) and the number checks. Errors are ``ValueError`` subclasses, printed as one
line by the ``ctcs`` entry point (exit status 2)."""

from __future__ import annotations

import argparse
import math


class ArgumentValueError(ValueError):
    """A flag's value is wrong; the message names the flag."""


def add_task_args(p: argparse.ArgumentParser | argparse._MutuallyExclusiveGroup) -> None:
    """``--task FILE.json`` and ``--preset NAME`` on ``p``."""
    p.add_argument("--task", metavar="FILE.json", help="task file (SPEC §10 schema ctcs.task/1)")
    p.add_argument("--preset", metavar="NAME",
                   help="paper/<sticking|walking>/<direction 0-13>/<magnitude N>")


def add_trot_balance_arg(p: argparse.ArgumentParser) -> None:
    """--trot-balance / --no-trot-balance (default: configs/ctcs.yaml ctcs.trot_balance)."""
    p.add_argument("--trot-balance", action=argparse.BooleanOptionalAction, default=None,
                   help="walking: select the best candidate whose two trot phases balance over "
                   "a gait cycle (base accelerations a0 + a1 = 0; docs/formulation.md) "
                   "(default: configs/ctcs.yaml ctcs.trot_balance)")


def task_from_args(args: argparse.Namespace):
    """The TaskSpec of exactly one of ``args.task`` / ``args.preset``."""
    from ctcs.task import TaskSpec, preset

    if bool(getattr(args, "task", None)) == bool(getattr(args, "preset", None)):
        raise ArgumentValueError("give exactly one of --task FILE.json or --preset NAME")
    return TaskSpec.from_file(args.task) if args.task else preset(args.preset)


def int_at_least(text: str, flag: str, minimum: int) -> int:
    """int(text) ≥ minimum, or ArgumentValueError naming ``flag``."""
    try:
        v = int(text)
    except (TypeError, ValueError):
        raise ArgumentValueError(f"{flag}: expected an integer >= {minimum}, got {text!r}") from None
    if v < minimum:
        raise ArgumentValueError(f"{flag}: expected an integer >= {minimum}, got {v}")
    return v


# argparse ``type=`` callables (argparse reports their errors with the flag's name)
def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from e
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from e
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {v}")
    return v


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from e
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v
