"""The candidate parameter vector θ (SPEC §4) and its sampling bounds.

θ ∈ R¹⁹, one layout for every surface (the C++ twin is cpp/include/ctcs/candidates/theta.hpp):

======== ===================================================================== =========
index    meaning                                                               unit
======== ===================================================================== =========
0–6      q_s: arm posture seed, nero_joint1..7 (the arm IK's redundancy target) rad
7        base offset along the surface's first tangent t1 (world x)            m
8        offset along the second tangent t2 = n × t1: vertical surfaces         m
         (t2 = z) the base height (wall: from ``nominal_base_height_m``) or the
         contact point's height (rails: from the rail's ``height_m``);
         horizontal tops (t2 = y) the base's lateral position (from the stance y)
9, 10    base roll, pitch (yaw 0: the robot faces +x, the surface on its left)  rad
11–18    foothold offsets (dx, dy) of FL, FR, RL, RR from the nominal           m
         footholds (the nominal stand's feet relative to its base, placed at
         the lane's stance point)
======== ===================================================================== =========

The base's coordinate along the normal n_Π is not a parameter: C1 fixes it in closed form.
Bounds come from configs/ctcs.yaml ``candidates``; the arm seed spans nominal ± the
half-width, clipped to the joint limits shrunk by ``arm_limit_margin_rad``.
"""

from __future__ import annotations

import numpy as np

from ctcs.config import CandidateConfig
from ctcs.scene import Surface

THETA_SIZE = 19
ARM = slice(0, 7)       #: q_s [rad]
ALONG = 7               #: base offset along t1 [m]
SECOND = 8              #: offset along t2 [m]
ROLL = 9                #: [rad]
PITCH = 10              #: [rad]
FEET = slice(11, 19)    #: (dx, dy) × FL, FR, RL, RR [m]
FOOT_ORDER = ("FL", "FR", "RL", "RR")

THETA_NAMES: tuple[str, ...] = (
    *(f"arm_seed_{i}_rad" for i in range(1, 8)),
    "base_along_m", "base_second_m", "roll_rad", "pitch_rad",
    *(f"{leg}_{axis}_m" for leg in FOOT_ORDER for axis in ("dx", "dy")),
)
assert len(THETA_NAMES) == THETA_SIZE


def theta_bounds(surface: Surface, config: CandidateConfig, arm_nominal_rad: np.ndarray,
                 arm_lower_rad: np.ndarray, arm_upper_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sampling box (lo, hi), each (19,), of θ for one surface.

    arm_nominal_rad, arm_lower_rad, arm_upper_rad: (7,) nominal arm posture and joint limits."""
    lo = np.empty(THETA_SIZE)
    hi = np.empty(THETA_SIZE)
    hw, m = config.arm_seed_halfwidth_rad, config.arm_limit_margin_rad
    lo[ARM] = np.maximum(arm_nominal_rad - hw, arm_lower_rad + m)
    hi[ARM] = np.minimum(arm_nominal_rad + hw, arm_upper_rad - m)
    lo[ALONG], hi[ALONG] = config.base_along_m
    vertical = surface.kind != "horizontal_top"
    lo[SECOND], hi[SECOND] = config.base_height_offset_m if vertical else config.base_lateral_m
    lo[ROLL], hi[ROLL] = config.roll_rad
    lo[PITCH], hi[PITCH] = config.pitch_rad
    lo[FEET][0::2], hi[FEET][0::2] = config.foot_dx_m
    lo[FEET][1::2], hi[FEET][1::2] = config.foot_dy_m
    if np.any(lo > hi):
        bad = [THETA_NAMES[i] for i in np.flatnonzero(lo > hi)]
        raise ValueError(f"candidates: empty sampling range for {bad} on '{surface.name}'")
    return lo, hi
