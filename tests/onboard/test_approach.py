"""The onboard controller's approach check: on the robot a task is refused unless the robot
already stands at the selected stance (ctcs.onboard.approach; docs/protocols.md §7)."""

from __future__ import annotations

import numpy as np
import pytest

from ctcs.onboard.approach import approach_refusal, stance_mismatch, stance_summary
from ctcs.onboard.config import load_onboard_config


@pytest.fixture(scope="module")
def wall_stance():
    """(surface, q) of a selected stance: a small CTCS selection for a 20 N pull toward the wall."""
    import ctcs
    from ctcs.task import preset

    scene = ctcs.load_scene()
    res = ctcs.select(preset("paper/sticking/2/20"), scene, candidates_per_surface=20, seed=0)
    assert res.status == "selected"
    return scene.surface(res.surface), np.asarray(res.q)


def _limits():
    c = load_onboard_config().controller
    return c.approach_offset_max_m, c.approach_support_gap_max_m


def test_the_selected_stance_itself_is_reached(robot, wall_stance):
    surface, q = wall_stance
    m = stance_mismatch(robot, surface, q, q)
    np.testing.assert_allclose(m.foot_offsets_m, 0.0, atol=1e-12)
    assert m.base_offset_m == 0.0
    # C1: the selected stance has its contact point on the surface's plane.
    assert m.support_gap_m == pytest.approx(0.0, abs=1e-6)
    assert approach_refusal(m, *_limits()) is None


def test_a_robot_standing_elsewhere_is_refused(robot, wall_stance):
    """The whole robot 0.5 m back along the wall: every foot and the base are 0.5 m off, the
    plate is still at the plane's distance (the translation is along the wall)."""
    surface, q = wall_stance
    t = 0.5 * surface.tangents[0]
    q_now = q.copy()
    q_now[:3] += t
    m = stance_mismatch(robot, surface, q_now, q)
    np.testing.assert_allclose(m.foot_offsets_m, np.linalg.norm(t[:2]), atol=1e-9)
    assert m.base_offset_m == pytest.approx(np.linalg.norm(t[:2]), abs=1e-12)
    assert m.support_gap_m == pytest.approx(0.0, abs=1e-6)
    why = approach_refusal(m, *_limits())
    assert why is not None and "0.500 m from its place" in why and "plate" not in why
    assert approach_refusal(m, None, _limits()[1]) is None  # a switched-off limit is not checked


def test_a_plate_off_its_surface_is_refused(robot, wall_stance):
    """The robot 5 cm away from the wall along its normal: a small offset, but the plate
    touches nothing."""
    surface, q = wall_stance
    q_now = q.copy()
    q_now[:3] += 0.05 * surface.normal
    m = stance_mismatch(robot, surface, q_now, q)
    assert m.support_gap_m == pytest.approx(0.05, abs=1e-6)
    offset_max, gap_max = _limits()
    assert m.largest_offset_m <= offset_max
    why = approach_refusal(m, offset_max, gap_max)
    assert why is not None and "the plate is 0.050 m from the selected surface" in why
    # Ground only: no plate check.
    assert stance_mismatch(robot, None, q_now, q).support_gap_m is None


def test_the_controller_process_refuses_a_task_away_from_where_the_robot_stands(robot):
    """The real OnboardProcess (`ctcs controller`) without --twin (a zenoh session on a free loopback port, the
    selection worker process): its estimate stands the robot at the scene's start, far from
    every support, so a task's selected stance is refused with approach_required and nothing
    is switched (the twin's placement path is the e2e stack's, tests/e2e)."""
    import socket

    from firmware_bridge.remote.messages import RemoteError

    from ctcs.onboard.process import OnboardProcess
    from ctcs.task import preset

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = OnboardProcess(load_onboard_config(), zenoh_endpoint=f"tcp/127.0.0.1:{port}")
    try:
        proc._q_est = robot.nominal_stand.copy()   # what leg odometry anchored at the start reads
        with pytest.raises(RemoteError) as e:
            proc._handle_task(preset("paper/sticking/2/20").to_dict())
        assert e.value.code == "approach_required"
        assert "from its place in the selected stance" in str(e.value)
        assert "the selected stance has the base at x = " in str(e.value)
        assert proc._pending is None and proc._task_seq == 0
    finally:
        proc.close()


def test_the_stance_summary_names_the_base_pose(robot):
    """Base x, y and yaw of the stance: a quaternion of yaw 30 deg about z reads 30.0 deg."""
    q = robot.nominal_stand.copy()
    q[:2] = [1.25, -0.5]
    q[3:7] = [0.0, 0.0, np.sin(np.radians(15.0)), np.cos(np.radians(15.0))]  # x y z w
    s = stance_summary(q, "wall")
    assert s == "the selected stance has the base at x = 1.250 m, y = -0.500 m, yaw 30.0 deg, on wall"
    assert stance_summary(q, None).endswith("on the ground only")
