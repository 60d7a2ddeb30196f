"""The controller (SPEC §7): 10 Hz whole-body MPC (C++, Ipopt) and 500 Hz tracking (C++, proxsuite).

Main entry points: :class:`Controller` (lockstep or real-time loop), :func:`make_reference` /
:func:`reference_from_task` (the MPC reference), :func:`load_controller_config`
(configs/controller.yaml). The compiled classes live in ``ctcs._core.mpc`` (``Mpc``,
``Tracker``, ``Plan``, ``MotorCommand``).
"""

from __future__ import annotations

from ctcs.control.config import (
    ControllerConfig,
    ControllerConfigError,
    default_controller_config,
    load_controller_config,
)
from ctcs.control.controller import Controller, ControllerError, ControllerStats
from ctcs.control.reference import (
    ReferenceError,
    balanced_stand,
    make_reference,
    reference_from_task,
)

__all__ = [
    "Controller",
    "ControllerConfig",
    "ControllerConfigError",
    "ControllerError",
    "ControllerStats",
    "ReferenceError",
    "balanced_stand",
    "default_controller_config",
    "load_controller_config",
    "make_reference",
    "reference_from_task",
]
