"""The controller loop (lockstep and real time on one code path), its configuration and the
reference builder."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from ctcs.control import (
    Controller,
    ControllerConfigError,
    ControllerError,
    ReferenceError,
    default_controller_config,
    load_controller_config,
    make_reference,
    reference_from_task,
)

from plan_checks import WALL


def _run(ctrl, q, v, duration_s, dt):
    cmds = []
    for i in range(int(round(duration_s / dt))):
        cmds.append(ctrl.step(i * dt, q, v))
    return cmds


def test_lockstep_is_deterministic_and_replans_at_10_hz(robot, cfg):
    q0 = robot.nominal_stand
    ref = make_reference(q0, ee_wrench=[0, 0, -15, 0, 0, 0])
    dt = cfg.loop.control_period_s
    runs = []
    for _ in range(2):
        ctrl = Controller(ref, mode="lockstep")
        cmds = _run(ctrl, q0, np.zeros(robot.nv), 0.25, dt)
        runs.append((cmds, ctrl.stats))
    (c1, s1), (c2, s2) = runs
    assert s1.replans == 3  # t = 0, 0.1, 0.2
    assert s1.steps == len(c1) == 125
    assert s1.deadline_misses == 0 and s1.failures == 0 and s1.replans_skipped == 0
    for a, b in zip(c1, c2):
        np.testing.assert_array_equal(a.tau_ff, b.tau_ff)
        np.testing.assert_array_equal(a.q_des, b.q_des)
    assert s1.iterations == s2.iterations
    assert all(c.status == "optimal" for c in c1)
    np.testing.assert_allclose(c1[-1].q_des, q0[7:], atol=2e-2)


def test_friction_use_is_reported_per_solve(robot, cfg):
    """ControllerStats.foot_friction_use: per solve, the most-used stance foot's share of its
    friction pyramid at the fresh plan's first interval — small on an unloaded stand, larger
    with the tool pushed sideways (the feet carry the push), NaN for a failed solve."""
    from ctcs.scene import load_scene

    q0 = robot.nominal_stand
    v0 = np.zeros(robot.nv)
    mu_axis = load_scene().ground_mu / math.sqrt(2.0)
    uses = []
    for wrench in ([0, 0, 0, 0, 0, 0], [0, 40, 0, 0, 0, 0]):
        ctrl = Controller(make_reference(q0, ee_wrench=wrench), mode="lockstep", config=cfg)
        ctrl.step(0.0, q0, v0)
        plan = ctrl.plan
        f = plan.foot_forces[0].reshape(4, 3)
        expect = max(max(abs(fx), abs(fy)) / (mu_axis * fz) for fx, fy, fz in f)
        (use,) = ctrl.stats.foot_friction_use
        assert use == pytest.approx(expect, rel=1e-12)
        uses.append(use)
    assert uses[0] < 0.05 and uses[1] > 5 * uses[0] + 0.1
    _fail_from_now_on(ctrl, robot, cfg)
    ctrl.step(0.1, q0, v0)
    assert ctrl.stats.failures == 1 and math.isnan(ctrl.stats.foot_friction_use[-1])


def test_a_plan_at_the_friction_edge_is_reported_once(robot, cfg, caplog):
    """paper/sticking/3/60's stance holds only with feet on the edge of their friction pyramid
    (tests/control/test_mpc.py): the controller warns once per reference, not per solve."""
    import ctcs
    from ctcs.control.controller import FRICTION_EDGE
    from ctcs.scene import load_scene
    from ctcs.task import preset

    scene = load_scene()
    task = preset("paper/sticking/3/60")
    sel = ctcs.select(task, scene=scene, candidates_per_surface=200, seed=0)
    q = np.asarray(sel.q, dtype=float)
    ref = reference_from_task(task, q, scene.surface(sel.surface), t_ref_s=0.0, config=cfg, robot=robot)
    v0 = np.zeros(robot.nv)
    with caplog.at_level("WARNING", logger="ctcs.control.controller"):
        ctrl = Controller(ref, mode="lockstep", config=cfg, ground_mu=scene.ground_mu)
        ctrl.step(0.0, q, v0)
        ctrl.step(0.1, q, v0)
    uses = ctrl.stats.foot_friction_use
    assert len(uses) == 2 and min(uses) >= FRICTION_EDGE
    assert sum("friction pyramid" in r.getMessage() for r in caplog.records) == 1


def _one_iteration(cfg):
    """cfg with Ipopt limited to one iteration: every solve fails."""
    return dataclasses.replace(cfg, mpc=dataclasses.replace(
        cfg.mpc, ipopt=dataclasses.replace(cfg.mpc.ipopt, max_iter=1)))


def _fail_from_now_on(ctrl, robot, cfg):
    """Replace the controller's MPC by one whose every solve fails (its reference the same)."""
    from ctcs import _core

    mpc = _core.mpc.Mpc(str(robot.urdf_path), _one_iteration(cfg).mpc_settings(robot))
    mpc.set_reference(ctrl.reference)
    ctrl.mpc = mpc


def _check_stand(stand, ref, q, t_s):
    """The safe stop's reference: a four-foot stand at q, the tool where ref had it at t_s [s],
    with the task's wrench."""
    assert stand.gait.kind.name == "STAND"
    np.testing.assert_allclose(np.asarray(stand.base_velocity_mps), 0.0)
    np.testing.assert_allclose(np.asarray(stand.ee_wrench), np.asarray(ref.ee_wrench))
    np.testing.assert_allclose(np.asarray(stand.ee_position_m), np.asarray(ref.ee_position_at(t_s)), atol=1e-12)
    np.testing.assert_allclose(np.asarray(stand.q_ref), q, atol=1e-12)


@pytest.mark.parametrize("after", [1, 0])
def test_failed_solves_while_trotting_make_the_robot_stand_at_the_next_touchdown(robot, cfg, q_balanced, after):
    """The first plan is solved; every later solve fails. With the safe stop after one
    failure, the trot is replaced at the next half-period boundary by a four-foot stand at the
    measured configuration, the tool held where its reference was then, with the task's
    wrench; with 0 the trot goes on."""
    config = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, safe_stop_after_failures=after))
    ref = make_reference(q_balanced, mode="walking", base_velocity_mps=[0.1, 0, 0],
                         ee_wrench=[0, 0, -10, 0, 0, 0])
    ctrl = Controller(ref, mode="lockstep", config=config)
    dt = cfg.loop.control_period_s
    half = 0.5 * cfg.gait.trot_period_s
    v0 = np.zeros(robot.nv)
    stances = [list(ctrl.step(0.0, q_balanced, v0).stance)]
    assert ctrl.stats.failures == 0 and stances[0] == [True, False, False, True]
    _fail_from_now_on(ctrl, robot, cfg)
    stances += [list(ctrl.step(i * dt, q_balanced, v0).stance) for i in range(1, int(round(0.6 / dt)))]
    st = ctrl.stats
    assert st.failures >= 1
    if after == 0:
        assert st.safe_stop_s is None and ctrl.reference is ref
        assert stances[-1] != [True] * 4
        return
    # The solve at t = 0.1 s fails; the stand takes over when FR+RL land, at t = T/2.
    assert st.safe_stop_s == pytest.approx(half)
    k = int(round(half / dt))
    assert stances[k - 1] == [True, False, False, True] and all(s == [True] * 4 for s in stances[k:])
    _check_stand(ctrl.reference, ref, q_balanced, half)
    # A new task re-arms the stop.
    ctrl.set_reference(ref)
    assert ctrl.stats.safe_stop_s is None and ctrl.reference is ref


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_trot_whose_first_solve_fails_stands_before_its_first_step(robot, cfg, q_balanced, mode):
    """The trot's very first solve fails (every solve does): no foot has lifted yet, so the
    stand takes over at once, at that tick, instead of at the first touchdown."""
    ref = make_reference(q_balanced, mode="walking", base_velocity_mps=[0.1, 0, 0],
                         ee_wrench=[0, 0, -10, 0, 0, 0])
    v0 = np.zeros(robot.nv)
    with Controller(ref, mode=mode, config=_one_iteration(cfg)) as ctrl:
        cmd = ctrl.step(0.0, q_balanced, v0)
        assert ctrl.stats.failures == 1 and ctrl.stats.safe_stop_s == 0.0
        assert list(cmd.stance) == [True] * 4
        _check_stand(ctrl.reference, ref, q_balanced, 0.0)


def test_safe_stop_in_real_time(robot, cfg, q_balanced):
    """Real time: the failures of the worker's solves are counted, and the control thread puts
    the stand in force at the touchdown tick (a solve running then would defer it by a tick)."""
    ref = make_reference(q_balanced, mode="walking", base_velocity_mps=[0.1, 0, 0])
    dt = cfg.loop.control_period_s
    half = 0.5 * cfg.gait.trot_period_s
    v0 = np.zeros(robot.nv)
    with Controller(ref, mode="realtime", config=cfg) as ctrl:
        ctrl.step(0.0, q_balanced, v0)              # the first solve, on this thread: solved
        assert ctrl.stats.failures == 0
        _fail_from_now_on(ctrl, robot, cfg)
        for k in range(1, int(round(half / dt))):   # the trot goes on until the touchdown
            ctrl.step(k * dt, q_balanced, v0)
            assert ctrl.wait_idle(10.0)
        assert ctrl.stats.failures >= 1
        assert ctrl.stats.safe_stop_s is None and ctrl.reference is ref
        cmd = ctrl.step(half, q_balanced, v0)
        assert ctrl.stats.safe_stop_s == pytest.approx(half) and list(cmd.stance) == [True] * 4
        assert ctrl.reference.gait.kind.name == "STAND"


def test_missed_deadlines_while_trotting_also_stop_the_walk(robot, cfg, q_balanced):
    """Real time, a deadline no solve meets: after loop.safe_stop_after_missed_deadlines solves
    in a row without a plan, the robot stands at the next touchdown; one miss does not stop it."""
    n = cfg.loop.safe_stop_after_missed_deadlines
    assert n >= 2
    tight = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, solve_deadline_s=1e-6))
    ref = make_reference(q_balanced, mode="walking", base_velocity_mps=[0.1, 0, 0])
    period, dt = cfg.loop.replan_period_s, cfg.loop.control_period_s
    half = 0.5 * cfg.gait.trot_period_s
    v0 = np.zeros(robot.nv)
    with Controller(ref, mode="realtime", config=tight) as ctrl:
        ctrl.step(0.0, q_balanced, v0)  # the first plan has no deadline
        t = 0.0
        for k in range(1, n + 1):        # n misses at 0.1, 0.2, ... s
            t = k * period
            ctrl.step(t, q_balanced, v0)
            assert ctrl.wait_idle(10.0)
            if k < n:
                ctrl.step(t + dt, q_balanced, v0)
                assert ctrl._safe_stop_due_s is None
        assert ctrl.stats.deadline_misses == n
        touchdown = ref.gait.half_start(t) + half
        ctrl.step(touchdown, q_balanced, v0)
        assert ctrl.stats.safe_stop_s == pytest.approx(touchdown)
        assert ctrl.reference.gait.kind.name == "STAND"


def test_realtime_worker_hands_over_plans_and_counts_misses(robot, cfg):
    q0 = robot.nominal_stand
    ref = make_reference(q0)
    dt = cfg.loop.control_period_s
    with Controller(ref, mode="realtime") as ctrl:
        first = ctrl.step(0.0, q0, np.zeros(robot.nv))
        # The first plan is solved inside step (the tracker never runs without a plan) ...
        assert first.status == "optimal"
        assert ctrl.stats.solves == 1 and ctrl.plan.fresh
        # ... later ones on the worker: step returns at once with the last accepted plan.
        period = cfg.loop.replan_period_s
        cmd = ctrl.step(period, q0, np.zeros(robot.nv))
        assert cmd.status == "optimal"
        assert ctrl.wait_idle(10.0)
        ctrl.step(period + dt, q0, np.zeros(robot.nv))
        assert ctrl.stats.solves == 2 and ctrl.stats.replans == 2
    # A deadline no solve can meet: the first plan has none (nothing earlier to keep) and is
    # solved; every later solve is counted as missed and the first plan stays in force.
    tight = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, solve_deadline_s=1e-6))
    with Controller(ref, mode="realtime", config=tight) as ctrl:
        for i in range(3):
            ctrl.step(i * cfg.loop.replan_period_s, q0, np.zeros(robot.nv))
            assert ctrl.wait_idle(10.0)
        st = ctrl.stats
        assert st.deadline_misses == 2 and st.solves == 3
        assert st.last_plan_status == "deadline_missed"
        assert ctrl.plan.status != "hold" and ctrl.plan.t0_s == 0.0


def test_clock_rate_stretches_the_wall_clock_deadline(robot, cfg):
    """The deadline holds on the controller's clock: at rate r (controller-clock s per wall s)
    a solve gets solve_deadline_s / r of wall clock, r clipped to [MIN_CLOCK_RATE, 1]."""
    from ctcs.control.controller import MIN_CLOCK_RATE

    base = cfg.loop.solve_deadline_s
    with Controller(make_reference(robot.nominal_stand), mode="realtime") as ctrl:
        assert ctrl.solve_deadline_s == base
        ctrl.set_clock_rate(0.25)
        assert ctrl.solve_deadline_s == pytest.approx(4 * base)
        ctrl.set_clock_rate(3.0)                     # a twin catching up: never shorter
        assert ctrl.solve_deadline_s == base
        ctrl.set_clock_rate(1e-6)
        assert ctrl.solve_deadline_s == pytest.approx(base / MIN_CLOCK_RATE)
        for bad in (0.0, -1.0, math.nan, math.inf, "fast"):
            with pytest.raises(ControllerError, match="clock rate"):
                ctrl.set_clock_rate(bad)
        assert ctrl.solve_deadline_s == pytest.approx(base / MIN_CLOCK_RATE)   # unchanged


def test_prime_solves_the_first_plan_off_the_loop(robot, cfg):
    q0 = robot.nominal_stand
    ref = make_reference(q0)
    tight = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, solve_deadline_s=1e-6))
    with Controller(ref, mode="realtime", config=tight) as ctrl:
        ctrl.prime(0.0, q0, np.zeros(robot.nv))
        assert ctrl.stats.solves == 1 and ctrl.stats.deadline_misses == 0
        assert ctrl.plan.fresh and ctrl.plan.t0_s == 0.0
        # the first step does not solve again (the next replan is one period later) ...
        cmd = ctrl.step(0.01, q0, np.zeros(robot.nv))
        assert cmd.status == "optimal" and ctrl.stats.replans == 1
        # ... and the next replan goes to the worker (and misses this deadline)
        ctrl.step(cfg.loop.replan_period_s, q0, np.zeros(robot.nv))
        assert ctrl.wait_idle(10.0)
        assert ctrl.stats.replans == 2 and ctrl.stats.deadline_misses == 1
    with pytest.raises(ControllerError, match="NaN"):
        Controller(ref, mode="realtime").prime(0.0, q0, np.full(robot.nv, np.nan))


def test_controller_rejects_bad_input(robot):
    q0 = robot.nominal_stand
    ref = make_reference(q0)
    with pytest.raises(ControllerError, match="mode"):
        Controller(ref, mode="fast")
    ctrl = Controller(ref)
    with pytest.raises(ControllerError, match=r"q: expected shape \(26,\)"):
        ctrl.step(0.0, q0[:20], np.zeros(robot.nv))
    with pytest.raises(ControllerError, match="NaN"):
        ctrl.step(0.0, q0, np.full(robot.nv, np.nan))
    with pytest.raises(ControllerError, match="t_s"):
        ctrl.step(math.nan, q0, np.zeros(robot.nv))


def test_config_loads_and_validates(tmp_path, cfg):
    assert cfg.mpc.horizon_knots * cfg.mpc.dt_s == pytest.approx(cfg.mpc.horizon_s)
    assert cfg.loop.lockstep_deadline_s == math.inf
    assert cfg.loop.replan_period_s == pytest.approx(0.1) and cfg.loop.control_period_s == pytest.approx(0.002)
    raw = yaml.safe_load(cfg.source_path.read_text())
    bad = dict(raw, mpc=dict(raw["mpc"], dt_s=-0.05))
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(ControllerConfigError, match="mpc.dt_s"):
        load_controller_config(p)
    bad = dict(raw, tracker={k: v for k, v in raw["tracker"].items() if k != "leg_kp_Nm_per_rad"})
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(ControllerConfigError, match="tracker.leg_kp_Nm_per_rad: missing"):
        load_controller_config(p)
    for bad_margin in (0.0, 1.5):
        bad = dict(raw, mpc=dict(raw["mpc"], support_friction_margin=bad_margin))
        p.write_text(yaml.safe_dump(bad))
        with pytest.raises(ControllerConfigError, match="mpc.support_friction_margin"):
            load_controller_config(p)
    bad = dict(raw, gait=dict(raw["gait"], trot_period=0.5))
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(ControllerConfigError, match="unknown key"):
        load_controller_config(p)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.mpc.dt_s = 1.0  # type: ignore[misc]


def _numeric_fields(settings) -> dict[str, float | int]:
    """The number-valued fields of a bound settings struct (pybind properties)."""
    names = [n for n, a in vars(type(settings)).items() if isinstance(a, property)]
    return {n: getattr(settings, n) for n in names
            if isinstance(getattr(settings, n), (int, float)) and not isinstance(getattr(settings, n), bool)}


UNSET_INT = -(2 ** 31)  # kUnsetInt in cpp/include/ctcs/mpc/types.hpp


def _is_unset(x) -> bool:
    return (isinstance(x, float) and math.isnan(x)) or x == UNSET_INT


@pytest.mark.parametrize("kind", ["mpc", "tracker"])
def test_settings_values_come_only_from_the_config(robot, cfg, kind):
    """The C++ settings structs hold no numbers of their own: a default-constructed one is
    unset in every numeric field, the configured one is set in every field, and a controller
    part built from a struct with one field unset refuses it, naming the field."""
    from ctcs import _core

    cls, build, make = {
        "mpc": (_core.mpc.MpcSettings, cfg.mpc_settings, _core.mpc.Mpc),
        "tracker": (_core.mpc.TrackerSettings, cfg.tracker_settings, _core.mpc.Tracker),
    }[kind]
    blank = _numeric_fields(cls())
    assert len(blank) > 20 and all(_is_unset(x) for x in blank.values()), blank
    configured = build(robot)
    values = _numeric_fields(configured)
    assert values.keys() == blank.keys()
    assert not [n for n, x in values.items() if _is_unset(x)]
    make(str(robot.urdf_path), configured)  # accepted
    for name in sorted(values)[::7]:
        s = build(robot)
        setattr(s, name, getattr(cls(), name))
        with pytest.raises(ValueError, match=name):
            make(str(robot.urdf_path), s)


def test_reference_from_task_and_bad_references(robot):
    from ctcs.scene import load_scene
    from ctcs.task import TaskSpec

    scene = load_scene()
    wall = scene.surface("wall")
    task = TaskSpec(mode="walking", ee_wrench=[0, 20, 0, 0, 0, 0])
    ref = reference_from_task(task, robot.nominal_stand, wall)
    assert ref.support.mode.name == "SLIDING" and ref.support.frame == "plate_face"
    assert ref.support.mu_kinetic == wall.mu_kinetic
    assert ref.gait.kind.name == "TROT"
    np.testing.assert_allclose(ref.ee_position_m, wall.stance_point_m + task.ee_position_m)
    np.testing.assert_allclose(ref.base_velocity_mps, [0.1, 0, 0])
    stick = reference_from_task(TaskSpec(mode="sticking", ee_wrench=np.zeros(6)), robot.nominal_stand, wall)
    assert stick.support.mode.name == "STICKING" and stick.gait.kind.name == "STAND"
    margin = default_controller_config().mpc.support_friction_margin
    assert 0 < margin < 1
    assert stick.support.mu_static == pytest.approx(margin * wall.mu_static, rel=1e-15)
    with pytest.raises(ReferenceError, match="support_normal"):
        make_reference(robot.nominal_stand, support="sticking")
    with pytest.raises(ReferenceError, match="mu_static: required"):
        make_reference(robot.nominal_stand, support="sticking", **dict(WALL, mu_static=None))
    with pytest.raises(ReferenceError, match="mu_kinetic: required"):
        make_reference(robot.nominal_stand, support="sliding", **dict(WALL, mu_kinetic=None))
    with pytest.raises(ReferenceError, match="unknown frame 'plate_back'"):
        make_reference(robot.nominal_stand, support="sticking", **dict(WALL, support_frame="plate_back"))
    with pytest.raises(ReferenceError, match="q_ref"):
        make_reference(np.zeros(5))
    with pytest.raises(ReferenceError, match="ee_wrench"):
        make_reference(robot.nominal_stand, ee_wrench=[0, 0, np.inf, 0, 0, 0])


def test_two_controllers_solve_at_once_in_one_process(robot):
    """Ipopt's sequential MUMPS keeps global state: concurrent solves crashed the onboard
    process (a new controller primed while the previous one's worker solved). Solves are
    serialised by a process-wide lock; both controllers get their plans."""
    import threading

    q0 = robot.nominal_stand
    ctrls = [Controller(make_reference(q0)) for _ in range(2)]
    errors: list[BaseException] = []

    def run(c: Controller) -> None:
        try:
            for i in range(3):
                c.prime(0.1 * i, q0, np.zeros(robot.nv))
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=run, args=(c,)) for c in ctrls]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60.0)
    assert not errors, errors
    for c in ctrls:
        assert c.stats.solves == 3 and c.stats.failures == 0 and c.plan.fresh


def test_solve_history_is_bounded_and_its_tail_is_the_latest(robot, cfg, monkeypatch):
    """A controller on the robot runs for hours at 10 Hz: it keeps the latest SOLVE_HISTORY
    solves, and recent_stats(n) gives the latest n of them (what the 20 Hz status copies)."""
    import ctcs.control.controller as controller_module

    monkeypatch.setattr(controller_module, "SOLVE_HISTORY", 4)
    q0 = robot.nominal_stand
    ctrl = Controller(make_reference(q0), mode="lockstep")
    _run(ctrl, q0, np.zeros(robot.nv), 0.65, cfg.loop.control_period_s)   # 7 replans
    full = ctrl.stats
    assert full.replans == full.solves == 7
    assert len(full.solve_times_s) == len(full.solve_cpu_times_s) == len(full.iterations) == 4
    tail = ctrl.recent_stats(2)
    assert tail.iterations == full.iterations[-2:]
    assert tail.solve_times_s == full.solve_times_s[-2:]
    assert tail.solves == full.solves and tail.steps == full.steps
    assert ctrl.recent_stats(0).solve_times_s == ()
    for bad in (-1, 1.5, True):
        with pytest.raises(ControllerError, match="solves"):
            ctrl.recent_stats(bad)
