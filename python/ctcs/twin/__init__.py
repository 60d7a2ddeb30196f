"""The MuJoCo twin (SPEC §8): model generated from the robot description and the scene,
contact-consistent gravity compensation and the stand check."""

from __future__ import annotations

from ctcs.twin.model import (
    ROOT_JOINT,
    TIMESTEP_S,
    TwinBuildError,
    TwinModel,
    TwinParams,
    build_twin_model,
    build_twin_spec,
)
from ctcs.twin.stand import (
    ContactGravityCompensator,
    GravityCompensation,
    StandController,
    StandGains,
    StandReport,
    contact_gravity_compensation,
    run_stand_check,
)

__all__ = [
    "ContactGravityCompensator",
    "GravityCompensation",
    "StandController",
    "StandGains",
    "StandReport",
    "contact_gravity_compensation",
    "run_stand_check",
    "ROOT_JOINT",
    "TIMESTEP_S",
    "TwinBuildError",
    "TwinModel",
    "TwinParams",
    "build_twin_model",
    "build_twin_spec",
]
