"""ctcs — Capability-Tradeoff Contact Selection for a Go2 + NERO legged mobile manipulator.

Main entry points: :func:`load_scene`, :func:`load_robot`.
"""

from __future__ import annotations

from ctcs.model import RobotModel, load_robot
from ctcs.scene import Scene, SceneError, Surface, load_scene

__version__ = "0.1.0"

__all__ = ["RobotModel", "Scene", "SceneError", "Surface", "__version__", "load_robot", "load_scene"]
