"""Closed-loop simulation (SPEC §7, §9): the controller driving the MuJoCo twin in lockstep.

Main entry points: :func:`run_sim` / :class:`ClosedLoop` (one task, tracking metrics and MPC
timing as a :class:`SimResult`), :class:`SimConfig` (the closed loop's own settings), the
fault injections :class:`Push` and :class:`PlanDrop`, and :mod:`ctcs.sim.metrics`.

The loop (MuJoCo, the compiled controller) is imported on first use, so that importing
:mod:`ctcs.sim.config` (e.g. for the CLI's defaults) stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

from ctcs.sim.config import SimConfig, SimConfigError

_LOOP_NAMES = ("ClosedLoop", "PlanDrop", "Push", "SimError", "SimResult", "SimTrace", "run_sim",
               "select_start")

__all__ = ["SimConfig", "SimConfigError", *_LOOP_NAMES]


def __getattr__(name: str) -> Any:
    if name in _LOOP_NAMES:
        try:
            loop = importlib.import_module("ctcs.sim.loop")
        except AttributeError as e:  # would be reported as a missing name of ctcs.sim otherwise
            raise ImportError(f"ctcs.sim.loop failed to import: {e}") from e
        return getattr(loop, name)
    raise AttributeError(f"module 'ctcs.sim' has no attribute {name!r}")
