"""Contact selection (SPEC §6): CTCS, ablations, baselines, and :func:`select`."""

from __future__ import annotations

from ctcs.selection.api import select
from ctcs.selection.methods import ConditionRun, MethodError
from ctcs.selection.result import METHODS, SelectionResult, SelectionStatus

__all__ = ["METHODS", "ConditionRun", "MethodError", "SelectionResult", "SelectionStatus", "select"]
