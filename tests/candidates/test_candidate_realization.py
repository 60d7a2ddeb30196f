"""Realised candidates against independent Pinocchio (Python) checks: C1, feet, EE, limits."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ctcs.candidates import REASON_NAMES, CandidateRealizer, RejectionReason
from ctcs.candidates.theta import ALONG, ARM, FEET, PITCH, ROLL, SECOND
from ctcs.model.rotations import quat_xyzw_to_matrix, rpy_to_matrix


def _fk(robot, q):
    pin.forwardKinematics(robot.model, robot.data, q)
    pin.updateFramePlacements(robot.model, robot.data)
    return robot.data.oMf


def _nominal_foot_offsets(robot) -> np.ndarray:
    """(4, 2): the nominal stand's feet relative to its base, computed here independently."""
    q0 = robot.nominal_stand
    return np.array([robot.frame_position(q0, f)[:2] - q0[:2] for f in robot.foot_frame_ids])


def test_every_surface_reaches_per_surface(candidates, scene):
    assert candidates.surface_names == scene.names
    assert len(candidates) == 150 * len(scene.surfaces)
    for name, c in candidates.counts.items():
        assert c.accepted == 150 and c.shortfall == 0 and c.skipped is None
        assert c.generated == c.accepted + sum(c.rejected.values())
        assert len(candidates.indices(name)) == 150
    assert candidates.q.shape == (len(candidates), 26)
    assert candidates.theta.shape == (len(candidates), 19)


def test_candidates_satisfy_c1_feet_ee_and_limits(candidates, scene, robot, sticking_task):
    model = robot.model
    offsets = _nominal_foot_offsets(robot)
    radius = robot.description.foot_radius_m
    margin = 0.05
    arm_q = slice(robot.q_index("nero_joint1"), robot.q_index("nero_joint7") + 1)
    for k in range(len(candidates)):
        q, th = candidates.q[k], candidates.theta[k]
        s = scene.surface(candidates.surface_names[candidates.surface_index[k]])
        oMf = _fk(robot, q)
        p_c = oMf[robot.frame_id(s.robot_point)].translation
        assert abs(s.signed_distance_m(p_c)) <= 1e-9
        assert s.contains(p_c)
        for i, fid in enumerate(robot.foot_frame_ids):
            foothold = s.stance_point_m[:2] + offsets[i] + th[FEET][2 * i:2 * i + 2]
            f = oMf[fid].translation
            np.testing.assert_allclose(f[:2], foothold, atol=1e-9)
            assert abs(f[2] - radius) <= 1e-9
        p_d = s.stance_point_m + s.support_rotation @ sticking_task.ee_position_m
        assert np.linalg.norm(oMf[robot.ee_frame_id].translation - p_d) <= 1e-8
        lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
        assert np.all(q[7:] >= lo) and np.all(q[7:] <= hi)
        assert np.all(q[arm_q] >= model.lowerPositionLimit[arm_q] + margin)
        assert np.all(q[arm_q] <= model.upperPositionLimit[arm_q] - margin)
        # Knee-backward branch, as in the nominal stand.
        for leg in ("FL", "FR", "RL", "RR"):
            assert q[robot.q_index(f"{leg}_calf_joint")] < 0


def test_base_pose_follows_theta(candidates, scene, robot):
    plate = {n: robot.frame_id(n) for n in ("plate_face", "plate_edge")}
    for k in range(0, len(candidates), 7):
        q, th = candidates.q[k], candidates.theta[k]
        s = scene.surface(candidates.surface_names[candidates.surface_index[k]])
        R = quat_xyzw_to_matrix(q[3:7])
        np.testing.assert_allclose(R, rpy_to_matrix(th[ROLL], th[PITCH], 0.0), atol=1e-12)
        assert q[0] == pytest.approx(s.stance_point_m[0] + th[ALONG], abs=1e-12)
        if s.kind == "vertical_plane":
            assert q[2] == pytest.approx(0.30 + th[SECOND], abs=1e-12)
        elif s.kind == "horizontal_bar":
            p_c = _fk(robot, q)[plate["plate_face"]].translation
            assert p_c[2] == pytest.approx(s.params["height_m"] + th[SECOND], abs=1e-12)
        else:
            assert q[1] == pytest.approx(s.stance_point_m[1] + th[SECOND], abs=1e-12)


def test_arm_solution_is_the_kkt_point_nearest_the_seed(candidates, robot):
    """q_a − q_s ∈ range(J_aᵀ) (stationarity of min ½‖q_a − q_s‖² on p_ee = p_d)."""
    iq = robot.q_index("nero_joint1")
    iv = robot.v_index("nero_joint1")
    for k in range(0, len(candidates), 11):
        q, th = candidates.q[k], candidates.theta[k]
        J = pin.computeFrameJacobian(robot.model, robot.data, q, robot.ee_frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)[:3, iv:iv + 7]
        e = q[iq:iq + 7] - th[ARM]
        lam = np.linalg.lstsq(J.T, -e, rcond=None)[0]
        assert np.linalg.norm(e + J.T @ lam) <= 1e-9


def test_region_filter_matches_surface_contains(realizer, scene, robot, rng, random_theta):
    """C++'s polygon test agrees with Surface.contains on samples across the region's border."""
    for i, s in enumerate(realizer.surfaces):
        th = random_theta(realizer, i, 60, rng)
        res = realizer.realize(th, i, complete=True)
        for q, r in zip(res.q, res.reason):
            # the base pose (hence p_c) is always built, whatever fails later
            p_c = _fk(robot, q)[robot.frame_id(s.robot_point)].translation
            assert (r == RejectionReason.C1_REGION) == (not s.contains(p_c))


def test_generation_is_reproducible_and_sequential(sticking_task, scene):
    from ctcs.candidates import generate_candidates

    kw = dict(surfaces=["wall", "rail_0.31"], seed=3)
    a = generate_candidates(sticking_task, scene, per_surface=40, threads=2, **kw)
    b = generate_candidates(sticking_task, scene, per_surface=40, threads=1, **kw)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.counts == b.counts
    # Sequential sampling: a longer run starts with the shorter one, per surface, and a
    # surface's candidates do not depend on which other surfaces are generated.
    c = generate_candidates(sticking_task, scene, per_surface=80, **kw)
    for name in kw["surfaces"]:
        np.testing.assert_array_equal(c.theta[c.indices(name)][:40], a.theta[a.indices(name)])
    only = generate_candidates(sticking_task, scene, per_surface=40, surfaces=["rail_0.31"], seed=3)
    np.testing.assert_array_equal(only.theta, a.theta[a.indices("rail_0.31")])
    other = generate_candidates(sticking_task, scene, per_surface=40, surfaces=["wall"], seed=4)
    assert not np.array_equal(other.theta, a.theta[a.indices("wall")])


def test_shortfall_is_reported_not_raised(sticking_task, scene):
    import dataclasses

    from ctcs.candidates import generate_candidates
    from ctcs.config import default_config

    cfg = default_config()
    tight = dataclasses.replace(cfg, candidates=dataclasses.replace(cfg.candidates,
                                                                    max_tries_factor=1))
    cs = generate_candidates(sticking_task, scene, per_surface=200, surfaces=["table_0.32"],
                             config=tight)
    c = cs.counts["table_0.32"]
    assert c.generated == 200 and 0 < c.accepted < 200 and c.shortfall == 200 - c.accepted
    assert cs.shortfall == {"table_0.32": c.shortfall}
    assert len(cs) == c.accepted


def test_walking_c2_rejects_contacts_that_leave_the_region(scene, robot, rng):
    """Walking backwards (−x) for 10 s moves the contact 1 m toward the surfaces' start edge:
    samples whose p_c − 1 m falls off A_Π are rejected with c2_walk, the others are not."""
    from ctcs.task import TaskSpec

    task = TaskSpec(mode="walking", ee_wrench=[0.0] * 6, base_velocity_mps=[-0.1, 0.0, 0.0])
    walk = CandidateRealizer(task, scene, surfaces=["wall", "table_0.24", "rail_0.265"])
    shift = task.base_velocity_mps * 10.0  # configs task.walk_duration_s
    n_c2 = 0
    for i, s in enumerate(walk.surfaces):
        lo, hi = walk.theta_bounds(i)
        th = rng.uniform(lo, hi, size=(80, 19))
        res = walk.realize(th, i, complete=True)
        for q, r in zip(res.q, res.reason):
            p_c = _fk(robot, q)[robot.frame_id(s.robot_point)].translation
            if not s.contains(p_c):
                assert r == RejectionReason.C1_REGION
                continue
            leaves = not s.contains(p_c + shift)
            assert (r == RejectionReason.C2_WALK) == leaves
            n_c2 += leaves
    assert n_c2 > 20  # about half of the samples leave the region


def test_walking_skips_surfaces_not_tangent_to_the_velocity(scene):
    from ctcs.candidates import generate_candidates
    from ctcs.task import TaskSpec

    # 0.03 m/s across the table: its plate edge stays on the 0.5 m deep top over the 10 s walk
    task = TaskSpec(mode="walking", ee_wrench=[0.0] * 6, base_velocity_mps=[0.1, 0.03, 0.0])
    cs = generate_candidates(task, scene, per_surface=20, surfaces=["wall", "table_0.20"])
    assert "not tangent" in cs.counts["wall"].skipped
    assert cs.counts["wall"].accepted == 0 and cs.counts["wall"].generated == 0
    assert cs.counts["table_0.20"].accepted == 20
    assert set(cs.surface_index.tolist()) == {1}


def test_default_walking_task_is_tangent_everywhere(walking_task, scene):
    from ctcs.candidates import generate_candidates

    cs = generate_candidates(walking_task, scene, per_surface=10, surfaces=["wall", "table_0.28"])
    assert all(c.skipped is None and c.accepted == 10 for c in cs.counts.values())


def test_reason_names_come_from_cpp():
    from ctcs import _core

    assert REASON_NAMES == tuple(_core.candidates.REASON_NAMES)
    assert REASON_NAMES[0] == "accepted"
    for name in ("c1_region", "c2_walk", "leg_ik", "arm_ik", "leg_limits", "arm_limits"):
        assert getattr(RejectionReason, name.upper()) == REASON_NAMES.index(name)
