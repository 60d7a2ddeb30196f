"""ctcs — Capability-Tradeoff Contact Selection for a Go2 + NERO legged mobile manipulator.

Main entry points: :func:`load_scene`, :class:`TaskSpec` (and :func:`preset`),
:func:`select` (one selection, a typed :class:`SelectionResult`), :func:`load_robot`.
"""

from __future__ import annotations

from ctcs.model import RobotModel, load_robot
from ctcs.scene import Scene, SceneError, Surface, load_scene
from ctcs.selection import METHODS, SelectionResult, SelectionStatus, select
from ctcs.task import TaskError, TaskSpec, preset

__version__ = "0.1.0"

__all__ = ["METHODS", "RobotModel", "Scene", "SceneError", "SelectionResult", "SelectionStatus",
           "Surface", "TaskError", "TaskSpec", "__version__", "load_robot", "load_scene", "preset",
           "select"]
