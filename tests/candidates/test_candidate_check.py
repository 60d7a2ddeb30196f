"""``CandidateRealizer.check``: whether a given configuration q is a candidate (SPEC §4).

Two independent paths must agree: every q the realization q(θ) accepts passes the check of q
alone (FK of the assembled configuration, no θ). Each condition is then broken on its own,
by a displacement that leaves the conditions checked before it intact, and the check must
name it; the position tolerance (1 µm) is probed on both sides.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ctcs.candidates import CandidateError, CandidateRealizer, RejectionReason, generate_candidates
from ctcs.task import preset

PER_SURFACE = 6


@pytest.fixture(scope="module", params=["paper/sticking/2/20", "paper/walking/2/20"])
def case(request):
    task = preset(request.param)
    cands = generate_candidates(task, per_surface=PER_SURFACE, seed=5)
    realizer = CandidateRealizer(task)
    return task, cands, realizer


def test_every_realized_candidate_passes_the_check_of_its_q(case):
    _, cands, realizer = case
    reason = realizer.check(cands.q, cands.surface_index)
    assert reason.shape == (len(cands),)
    assert np.all(reason == RejectionReason.ACCEPTED), realizer.surface_names
    one = realizer.check(cands.q[0], int(cands.surface_index[0]))
    assert one == RejectionReason.ACCEPTED


def _first_on(cands, realizer, name):
    i = int(np.flatnonzero(cands.surface_index == realizer.surface_names.index(name))[0])
    return cands.q[i].copy(), int(cands.surface_index[i]), realizer.surfaces[cands.surface_index[i]]


@pytest.mark.parametrize("name", ["wall", "table_0.24", "rail_0.31"])
def test_the_plane_condition_holds_to_its_tolerance(case, name):
    """The whole robot moved along n_Π: 0.5 µm is contact, 2 µm is not (and the feet leave
    the ground as well, but C1 is checked first)."""
    _, cands, realizer = case
    q, si, s = _first_on(cands, realizer, name)
    for shift_m, expected in ((0.5e-6, RejectionReason.ACCEPTED), (2e-6, RejectionReason.C1_PLANE),
                              (-2e-6, RejectionReason.C1_PLANE)):
        moved = q.copy()
        moved[0:3] += shift_m * s.normal
        assert realizer.check(moved, si) == expected, (name, shift_m)


def test_leaving_the_region_and_the_walk(case):
    """Along the wall (x, tangent to every surface): past its end the point is outside A_Π;
    in walking mode, short of its end by less than the walk v_b^d T, the walk leaves it."""
    task, cands, realizer = case
    q, si, s = _first_on(cands, realizer, "wall")
    p_c = realizer.robot.frame_position(q, s.robot_point)
    x_max = float(s.polygon_m[:, 0].max())
    far = q.copy()
    far[0] += x_max - p_c[0] + 0.5
    assert realizer.check(far, si) == RejectionReason.C1_REGION
    if task.walking:
        walk_m = float(task.base_velocity_mps[0]) * realizer.config.task.walk_duration_s
        near_end = q.copy()
        near_end[0] += x_max - p_c[0] - 0.5 * walk_m
        assert realizer.check(near_end, si) == RejectionReason.C2_WALK


def test_a_lifted_foot_and_a_moved_arm(case):
    _, cands, realizer = case
    robot = realizer.robot
    q, si, _ = _first_on(cands, realizer, "wall")
    lifted = q.copy()
    lifted[robot.q_index("RR_calf_joint")] += 0.05
    assert realizer.check(lifted, si) == RejectionReason.FOOT_GROUND
    moved = q.copy()
    moved[robot.q_index("nero_joint1")] += 1e-3
    assert realizer.check(moved, si) == RejectionReason.ARM_IK
    # a null-space motion of the arm keeps the tool at p_e^d: still a candidate
    J = pin.computeFrameJacobian(robot.model, robot.data, q, robot.ee_frame_id,
                                 pin.LOCAL_WORLD_ALIGNED)
    iv = [robot.model.joints[robot.model.getJointId(f"nero_joint{k}")].idx_v for k in range(1, 8)]
    Ja = J[:3, iv]
    null = np.linalg.svd(Ja)[2][-1]           # unit null-space direction of the arm (7,)
    dq = np.zeros(robot.model.nv)
    dq[iv] = 1e-4 * null                      # 0.1 mrad: second-order drift ≪ 1 µm
    assert realizer.check(pin.integrate(robot.model, q, dq), si) == RejectionReason.ACCEPTED


def test_bad_configurations_are_clear_errors(case):
    _, cands, realizer = case
    q = cands.q[:2].copy()
    si = cands.surface_index[:2]
    with pytest.raises(CandidateError, match="shape"):
        realizer.check(q[:, :25], si)
    bad = q.copy()
    bad[1, 4] = np.nan
    with pytest.raises(CandidateError, match=r"NaN or inf in row\(s\) \[1\]"):
        realizer.check(bad, si)
    bad = q.copy()
    bad[0, 3:7] *= 1.01
    with pytest.raises(CandidateError, match="not unit"):
        realizer.check(bad, si)
    with pytest.raises(CandidateError, match="surface_index"):
        realizer.check(q, np.array([0, len(realizer.surfaces)]))
    with pytest.raises(CandidateError, match="surface_index"):
        realizer.check(q, np.array([0]))
