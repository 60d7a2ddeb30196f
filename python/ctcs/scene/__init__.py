"""Support surfaces around the robot (SPEC §2): validated, frozen scene data."""

from __future__ import annotations

from ctcs.scene.scene import (
    SURFACE_KINDS,
    Scene,
    SceneError,
    Surface,
    default_scene_path,
    load_scene,
)

__all__ = ["SURFACE_KINDS", "Scene", "SceneError", "Surface", "default_scene_path", "load_scene"]
