"""Task specification (SPEC §3): TaskSpec, the task file, the paper grid presets."""

from __future__ import annotations

from ctcs.task.task import (
    PAPER_DIRECTIONS,
    PAPER_MAGNITUDES_N,
    TASK_SCHEMA,
    TaskError,
    TaskSpec,
    paper_grid,
    preset,
)

__all__ = ["PAPER_DIRECTIONS", "PAPER_MAGNITUDES_N", "TASK_SCHEMA", "TaskError", "TaskSpec",
           "paper_grid", "preset"]
