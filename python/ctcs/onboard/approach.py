"""Whether the robot already stands at a selected stance (docs/protocols.md §7).

The onboard controller does not walk to a selected stance: on the robot a new reference is
applied where the robot stands. A stance far from it would have the MPC pull the base toward an
unreachable pose with the feet held, and plan support forces on a plate that touches nothing.
So, without the twin's placement, a task is refused (``approach_required``) unless every foot
and the base are within a horizontal tolerance of their places in the selected stance and the
plate's contact point is within a gap tolerance of the selected surface's plane.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ctcs.model.rotations import quat_xyzw_to_matrix, rpy_from_matrix


@dataclass(frozen=True)
class StanceMismatch:
    """How far the robot at q_now stands from a selected stance q_sel."""

    foot_offsets_m: np.ndarray  #: (4,) horizontal distance of each foot from its place in q_sel [m]
    base_offset_m: float        #: horizontal distance of the base from its place in q_sel [m]
    support_gap_m: float | None  #: |n·(p_c(q_now) − p_Π)| of the plate's contact point [m] (None: no support)

    @property
    def largest_offset_m(self) -> float:
        """The largest horizontal offset of a foot or the base [m]."""
        return float(max(self.base_offset_m, float(np.max(self.foot_offsets_m))))


def stance_mismatch(robot: Any, surface: Any | None, q_now: np.ndarray,
                    q_sel: np.ndarray) -> StanceMismatch:
    """Offsets of the robot at q_now (nq,) from the selected stance q_sel (nq,), both in the
    scene's world frame; surface: the selected :class:`ctcs.scene.Surface` (None: ground only)."""
    q_now, q_sel = robot.check_q(q_now), robot.check_q(q_sel)
    feet = np.array([np.linalg.norm((robot.frame_position(q_now, f) - robot.frame_position(q_sel, f))[:2])
                     for f in robot.description.foot_frames])
    base = float(np.linalg.norm((q_now[:3] - q_sel[:3])[:2]))
    gap = (None if surface is None
           else abs(surface.signed_distance_m(robot.frame_position(q_now, surface.robot_point))))
    return StanceMismatch(foot_offsets_m=feet, base_offset_m=base, support_gap_m=gap)


def stance_summary(q_sel: np.ndarray, surface_name: str | None) -> str:
    """Where the selected stance q_sel (nq,) puts the robot, for an operator bringing it there:
    base x, y [m] and yaw [deg] in the scene's world frame, and the support."""
    yaw_deg = np.degrees(rpy_from_matrix(quat_xyzw_to_matrix(np.asarray(q_sel[3:7], dtype=float)))[2])
    where = f"on {surface_name}" if surface_name is not None else "on the ground only"
    return (f"the selected stance has the base at x = {q_sel[0]:.3f} m, y = {q_sel[1]:.3f} m, "
            f"yaw {yaw_deg:.1f} deg, {where}")


def approach_refusal(m: StanceMismatch, offset_max_m: float | None,
                     support_gap_max_m: float | None) -> str | None:
    """Why the stance is not reached (a one-line reason), or None when it is. A None limit
    is not checked."""
    reasons = []
    if offset_max_m is not None and m.largest_offset_m > offset_max_m:
        reasons.append(f"a foot or the base is {m.largest_offset_m:.3f} m from its place in the "
                       f"selected stance (limit {offset_max_m:g} m)")
    if (support_gap_max_m is not None and m.support_gap_m is not None
            and m.support_gap_m > support_gap_max_m):
        reasons.append(f"the plate is {m.support_gap_m:.3f} m from the selected surface "
                       f"(limit {support_gap_max_m:g} m)")
    return "; ".join(reasons) or None
