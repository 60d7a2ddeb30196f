"""Short closed-loop runs of the controller on the MuJoCo twin (lockstep, simulated clock).

Bounds are on tracking, never on wall-clock time (timing lives in benchmarks/mpc_timing.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from ctcs.sim import ClosedLoop, PlanDrop, Push, SimError

pytestmark = pytest.mark.slow


def _loop(start, scene, robot, **kw):
    task, q, surface = start
    return ClosedLoop(task, q_start=q, surface=surface, scene=scene, robot=robot, **kw)


def _hung_mass_reading(r, task):
    """(RMS of the wrist sensor's force error, RMS of its difference from w − m a) [N], a the
    EE's acceleration by central second differences of the recorded EE positions (500 Hz)."""
    tr = r.trace
    dt = float(tr.t_s[1] - tr.t_s[0])
    p = tr.ee_position_m
    a = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt**2
    f = tr.ee_wrench_measured[1:-1, :3]
    w = np.asarray(task.ee_wrench[:3], dtype=float)
    rms = lambda e: float(np.sqrt(np.mean(np.sum(e**2, axis=1))))  # noqa: E731
    return rms(f - w), rms(f - (w - r.ee_payload_kg * a))


def test_sticking_holds_the_end_effector_under_load(sticking_start, scene, robot):
    r = _loop(sticking_start, scene, robot).run(2.0)
    assert not r.fell
    assert r.ee_position_rmse_m < 0.005
    assert r.support_contact_fraction >= 0.95
    assert r.support_normal_force_mean_N > 1.0       # it leans on the support
    assert r.support_slip_m is not None and r.support_slip_m < 0.005
    # The 20 N downward load is a hung 2.04 kg mass (SimConfig.ee_load "hung"): the wrist
    # sensor reads the load (force applied TO the EE, world axes) less the mass's m a.
    assert r.ee_payload_kg == pytest.approx(20.0 / 9.81)
    assert 1e-3 < r.force_rmse_N < 0.5
    err, resid = _hung_mass_reading(r, sticking_start[0])
    assert resid < 0.05 * err
    assert r.mpc_failures == 0 and r.solves == 20
    assert r.support_friction == "static"
    assert r.trot_balanced is None  # no trot


def test_table_stance_holds_a_sideways_pull(table_pull_start, scene, robot):
    """50 N pulling the EE away from the table (paper/sticking/12/50): the plate carries part of
    the pull on the table top by static friction (μ_s 0.6), planned inside the friction margin,
    and holds. (The table stance sticking/3/50 selected before the clearance filter slid 16 mm
    in 4 s when planned at the cone's edge, margin 1; this one holds either way.)"""
    from ctcs.control import default_controller_config

    task, q, surface = table_pull_start
    assert surface.startswith("table_")
    assert default_controller_config().mpc.support_friction_margin < 1.0
    loop = ClosedLoop(task, q_start=q, surface=surface, scene=scene, robot=robot)
    r = loop.run(3.0)
    assert not r.fell and r.mpc_failures == 0
    assert r.support_slip_m is not None and r.support_slip_m < 0.005
    assert r.support_normal_force_mean_N > 5.0
    assert r.ee_position_rmse_m < 0.005
    # the tracker's support force stays inside the margin's cone (inner pyramid of 0.7 μ_s)
    mu_plan = default_controller_config().mpc.support_friction_margin * scene.surface(surface).mu_static
    f = np.asarray(loop.controller.tracker.last_qp.support_force)
    n = scene.surface(surface).normal
    fn = f @ n
    assert fn > 0 and np.linalg.norm(f - fn * n) <= mu_plan * fn * (1 + 1e-6)


def test_walking_trots_along_the_surface(walking_start, scene, robot):
    loop = _loop(walking_start, scene, robot)
    r = loop.run(3.0)
    assert not r.fell
    assert r.support_friction == "kinetic"
    assert r.trot_balanced is True  # its trot phases balance over a cycle (ctcs.capability.trot)
    assert r.ee_position_rmse_m < 0.020
    assert r.base_velocity_mean_error_mps is not None
    assert abs(r.base_velocity_mean_error_mps) < 0.01
    tr = r.trace
    travel = tr.base_position_m[-1] - tr.base_position_m[0]
    assert travel[0] == pytest.approx(0.3, abs=0.03)        # 0.1 m/s for 3 s along +x
    assert r.support_contact_fraction >= 0.95               # the plate slides along the wall
    assert r.support_normal_force_mean_N > 5.0
    # The trot shakes the hung 2.04 kg load: the sensor's error is its m a, nothing else.
    err, resid = _hung_mass_reading(r, walking_start[0])
    assert err == pytest.approx(r.force_rmse_N, rel=0.05) and resid < 0.05 * err
    assert r.force_magnitude_rmse_N <= r.force_rmse_N + 1e-12


def test_holding_the_end_effector_in_world_quiets_the_hung_load(walking_start, scene, robot):
    """The tracker's defaults (the arm's accelerations weighted as the base's task and
    corrected toward the EE's world reference) against the joint-space tracking alone (the
    arm as lightly weighted as the legs, no EE feedback): over the same 3 s trot the EE moves
    less and so the hung mass's m a shakes the wrist sensor less."""
    import dataclasses

    from ctcs.control import default_controller_config

    base = default_controller_config()
    t = base.tracker
    assert t.ee_world_feedback and t.w_arm_acceleration > t.w_joint_acceleration
    joint_only = dataclasses.replace(base, tracker=dataclasses.replace(
        t, ee_world_feedback=False, w_arm_acceleration=t.w_joint_acceleration))
    held = _loop(walking_start, scene, robot).run(3.0)
    loose = _loop(walking_start, scene, robot, controller_config=joint_only).run(3.0)
    assert not held.fell and not loose.fell
    assert held.ee_position_rmse_m < 0.6 * loose.ee_position_rmse_m, (
        held.ee_position_rmse_m, loose.ee_position_rmse_m)
    assert held.force_rmse_N < 0.7 * loose.force_rmse_N, (held.force_rmse_N, loose.force_rmse_N)


def test_compensating_the_measured_base_acceleration_quiets_the_hung_load(walking_start, scene, robot):
    """walking/5/20 (2 kg hung on the tool): with the arm compensating the base's observed
    acceleration (tracker.ee_base_accel_observer_time_constant_s = 0.01 s; configured off,
    docs/controller.md) instead of only the desired one, the trot's base bobbing reaches the
    tool less: over the same 3 s the wrist sensor's force-magnitude error drops (0.82 → 0.47 N
    over 10 s) and the EE moves no more."""
    import dataclasses

    from ctcs.control import default_controller_config

    base = default_controller_config()
    assert base.tracker.ee_base_accel_observer_time_constant_s == 0.0
    on = dataclasses.replace(base, tracker=dataclasses.replace(
        base.tracker, ee_base_accel_observer_time_constant_s=0.01))
    on_r = _loop(walking_start, scene, robot, controller_config=on).run(3.0)
    off_r = _loop(walking_start, scene, robot).run(3.0)
    assert not on_r.fell and not off_r.fell
    assert on_r.force_magnitude_rmse_N < 0.75 * off_r.force_magnitude_rmse_N, (
        on_r.force_magnitude_rmse_N, off_r.force_magnitude_rmse_N)
    assert on_r.ee_position_rmse_m < 1.05 * off_r.ee_position_rmse_m


def test_a_safe_stop_keeps_a_failing_trot_up(failing_trot_start, scene, robot):
    """walking/5/60 on rail_0.22: the trot's first MPC solve fails. With the safe stop (the
    default) the robot stands at once, on a touchdown boundary, and stays up with the plate on
    the rail; without it, it trots on the failed plan and falls (at 2.05 s)."""
    import dataclasses

    from ctcs.control import default_controller_config

    cfg = default_controller_config()
    assert cfg.loop.safe_stop_after_failures >= 1
    stopped = _loop(failing_trot_start, scene, robot).run(4.0)
    assert stopped.safe_stop_s is not None and not stopped.fell
    half = 0.5 * cfg.gait.trot_period_s
    assert stopped.safe_stop_s / half == pytest.approx(round(stopped.safe_stop_s / half), abs=1e-6)
    tr = stopped.trace
    after = tr.t_s > stopped.safe_stop_s + 1.5  # it settles within ~1.5 s
    moved = np.linalg.norm(tr.base_position_m[-1] - tr.base_position_m[after][0])
    assert moved < 0.005                                            # and then stands [m]
    assert np.mean(tr.support_normal_force_N[after] > 1.0) > 0.9   # still leaning on the rail
    off = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, safe_stop_after_failures=0))
    going = _loop(failing_trot_start, scene, robot, controller_config=off).run(4.0)
    assert going.safe_stop_s is None and going.fell


def test_push_on_the_base_is_rejected(sticking_start, scene, robot):
    push = Push(start_s=0.5, duration_s=0.1, force_N=(0.0, -40.0, 0.0))  # 4 N·s, away from the support
    r = _loop(sticking_start, scene, robot, pushes=(push,)).run(2.5)
    assert not r.fell
    tr = r.trace
    err = np.linalg.norm(tr.ee_position_m - tr.ee_position_ref_m, axis=1)
    assert err[tr.t_s > 2.0].max() < 0.010   # back on target after the push


def test_push_while_walking_is_rejected(walking_start, scene, robot):
    push = Push(start_s=1.0, duration_s=0.1, force_N=(0.0, -30.0, 0.0))  # off the wall
    r = _loop(walking_start, scene, robot, pushes=(push,)).run(2.5)
    assert not r.fell
    tr = r.trace
    late = tr.t_s > 2.0
    err = np.linalg.norm(tr.ee_position_m - tr.ee_position_ref_m, axis=1)
    assert err[late].max() < 0.02
    assert np.mean(tr.support_normal_force_N[late] > 1.0) > 0.9  # back on the wall


@pytest.mark.parametrize("mode,drop_s", [("sticking", 1.0), ("walking", 0.3)])
def test_dropped_plans_degrade_gracefully(mode, drop_s, sticking_start, walking_start, scene, robot):
    start = sticking_start if mode == "sticking" else walking_start
    drop = PlanDrop(start_s=0.5, duration_s=drop_s)
    r = _loop(start, scene, robot, plan_drops=(drop,)).run(0.5 + drop_s + 1.0)
    assert not r.fell
    assert r.replans_dropped == round(drop_s / 0.1)
    assert r.ee_position_rmse_m < 0.03


def test_an_applied_load_reads_exactly(sticking_start, scene, robot):
    """SimConfig.ee_load "applied": the load is a massless external wrench, so the wrist
    sensor reads it exactly; the hung mass is what makes force_rmse_N a measurement."""
    from ctcs.sim import SimConfig

    r = _loop(sticking_start, scene, robot, config=SimConfig(ee_load="applied")).run(0.5)
    assert r.ee_payload_kg == 0.0 and r.force_rmse_N < 1e-9
    assert not r.fell and r.ee_position_rmse_m < 0.005


def test_lockstep_is_deterministic(sticking_start, scene, robot):
    a = _loop(sticking_start, scene, robot).run(0.3)
    b = _loop(sticking_start, scene, robot).run(0.3)
    assert np.array_equal(a.trace.ee_position_m, b.trace.ee_position_m)
    assert np.array_equal(a.trace.base_velocity_mps, b.trace.base_velocity_mps)


def test_bad_setup_is_rejected(sticking_start, scene, robot):
    task, q, surface = sticking_start
    with pytest.raises(SimError, match="unknown surface"):
        ClosedLoop(task, q_start=q, surface="no_such_surface", scene=scene, robot=robot)
    with pytest.raises(SimError, match="q_start"):
        ClosedLoop(task, q_start=q[:10], surface=surface, scene=scene, robot=robot)
    with pytest.raises(SimError, match="both"):
        ClosedLoop(task, q_start=q, scene=scene, robot=robot)
    with pytest.raises(SimError, match="push"):
        Push(start_s=0.0, duration_s=-1.0, force_N=(0.0, 0.0, 0.0))


def test_landing_at_the_plans_foothold_keeps_a_heavy_walk_going(wall_walk_70_start, scene, robot):
    """walking/0/70 on the wall: with the swing landing where the MPC's plan puts the foot
    (tracker.swing_target_from_plan, the default) the trot walks 3 s without a failed solve,
    the EE within a few mm and the plate on the wall; landing at the Raibert point instead,
    the stance legs' plan refers to footholds the feet are not on, the MPC fails (from 1.3 s)
    and the robot falls (1.78 s) despite the safe stop."""
    import dataclasses

    from ctcs.control import default_controller_config

    cfg = default_controller_config()
    assert cfg.tracker.swing_target_from_plan
    walked = _loop(wall_walk_70_start, scene, robot).run(3.0)
    assert not walked.fell and walked.mpc_failures == 0 and walked.safe_stop_s is None
    assert walked.ee_position_rmse_m < 0.005 and walked.support_contact_fraction > 0.8  # 1.4 mm, 89 %
    raibert = dataclasses.replace(cfg, tracker=dataclasses.replace(cfg.tracker, swing_target_from_plan=False))
    fell = _loop(wall_walk_70_start, scene, robot, controller_config=raibert).run(3.0)
    assert fell.mpc_failures >= 1 and fell.fell
