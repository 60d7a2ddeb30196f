"""The onboard stack (docs/protocols.md §7): the controller process, its leg odometry,
selection off the control thread, and the stack's configuration (configs/onboard.yaml).

Heavy modules (the controller, zenoh) are imported by :mod:`ctcs.onboard.process` only.
"""

from __future__ import annotations

from ctcs.onboard.config import OnboardConfig, OnboardConfigError, load_onboard_config

__all__ = ["OnboardConfig", "OnboardConfigError", "load_onboard_config"]
