"""The composite robot: description (files → composite URDF), Pinocchio model, joint orders."""

from __future__ import annotations

from ctcs.model.description import (
    AssemblyError,
    RobotDescription,
    composite_urdf_path,
    default_assembly_path,
    load_description,
)
from ctcs.model.joint_order import GO2_WIRE_ORDER, JointOrder
from ctcs.model.robot import NQ, NV, RobotModel, build_robot, load_core_model, load_robot

__all__ = [
    "AssemblyError",
    "GO2_WIRE_ORDER",
    "JointOrder",
    "RobotDescription",
    "RobotModel",
    "composite_urdf_path",
    "default_assembly_path",
    "load_description",
    "load_robot",
    "load_core_model",
    "build_robot",
    "NQ",
    "NV",
]
