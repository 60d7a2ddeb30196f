"""Contact-consistent gravity compensation and the twin stand check."""

from __future__ import annotations

import logging

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from ctcs.twin import (
    ContactGravityCompensator,
    StandController,
    StandReport,
    contact_gravity_compensation,
    run_stand_check,
)

log = logging.getLogger(__name__)
G = 9.81


@pytest.fixture(scope="module")
def stand_report(robot, scene, twin) -> StandReport:
    return run_stand_check(5.0, robot=robot, scene=scene, twin=twin)


def _perturbed_stand(robot, rng: np.random.Generator) -> np.ndarray:
    """Nominal stand with small base roll/pitch and joint offsets."""
    q = robot.nominal_stand.copy()
    rpy = rng.uniform(-0.1, 0.1, 3)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(rpy)).coeffs()  # xyzw
    q[7:] += rng.uniform(-0.05, 0.05, 19)
    return q


def test_compensation_balances_the_base_rows(robot, scene, rng):
    comp = ContactGravityCompensator(robot, mu=scene.ground_mu)
    for q in [robot.nominal_stand] + [_perturbed_stand(robot, rng) for _ in range(5)]:
        gc = comp(q)
        assert gc.is_optimal, gc.status
        assert np.abs(gc.base_residual).max() < 1e-6
        f = gc.foot_forces_N
        assert f[:, 2].sum() == pytest.approx(robot.total_mass_kg * G, rel=1e-6)
        assert np.all(f[:, 2] >= -1e-9)
        assert np.all(np.abs(f[:, :2]) <= scene.ground_mu * f[:, 2:3] + 1e-6)


def test_compensation_matches_rnea_with_foot_forces(robot, scene, rng):
    """Independent path: RNEA at zero velocity and acceleration with the foot forces as
    external forces gives zero base wrench and the feed-forward torques."""
    m, d = robot.model, robot.model.createData()
    q = _perturbed_stand(robot, rng)
    gc = contact_gravity_compensation(robot, q, mu=scene.ground_mu)
    pin.framesForwardKinematics(m, d, q)
    fext = pin.StdVec_Force()
    for _ in range(m.njoints):
        fext.append(pin.Force.Zero())
    r = robot.description.foot_radius_m
    for fid, f in zip(robot.foot_frame_ids, gc.foot_forces_N):
        c = d.oMf[fid].translation - np.array([0.0, 0.0, r])  # contact point, world
        j = m.frames[fid].parentJoint
        fext[j] += d.oMi[j].actInv(pin.Force(f, np.cross(c, f)))
    tau = pin.rnea(m, d, q, np.zeros(m.nv), np.zeros(m.nv), fext)
    assert np.abs(tau[:6]).max() < 1e-6
    np.testing.assert_allclose(tau[6:], gc.tau_Nm, atol=1e-6)


def test_compensation_reports_an_impossible_stance(robot, scene):
    gc = contact_gravity_compensation(robot, robot.nominal_stand, (False, False, False, True),
                                      mu=scene.ground_mu)
    assert not gc.is_optimal
    with pytest.raises(ValueError):
        ContactGravityCompensator(robot, (False,) * 4, mu=scene.ground_mu)
    with pytest.raises(ValueError):
        ContactGravityCompensator(robot, mu=-1.0)


def test_stand_holds_for_five_seconds(stand_report):
    r = stand_report
    log.info("stand check: %s", r.as_dict())
    assert r.ok, r
    assert r.duration_s == pytest.approx(5.0)
    assert r.base_height_drift_m < 0.02
    assert r.max_tilt_rad < 0.05
    assert r.qp_failures == 0
    assert r.real_time_factor > 0


def test_feet_stay_in_contact(stand_report):
    assert stand_report.feet_contact_fraction > 0.99
    assert stand_report.min_foot_touch_N > 5.0


def test_feed_forward_carries_the_weight(robot, scene, twin):
    """After 1 s of standing the measured foot forces carry m·g, match the compensation's
    forces and the joints sit on their references; PD alone sags by centimetres."""
    m = twin.model
    results = {}
    for use_ff in (True, False):
        d = twin.make_data()
        twin.set_pin_state(d, robot.nominal_stand)
        mujoco.mj_forward(m, d)
        ctrl = StandController(robot, twin, robot.nominal_stand, mu=scene.ground_mu)
        for _ in range(500):
            tau = ctrl(d)
            if not use_ff:
                d.ctrl[twin.actuator_ids] = tau - ctrl.last.tau_Nm
            mujoco.mj_step(m, d)
        err = np.abs(d.qpos[twin.joint_qpos_adr] - robot.nominal_stand[7:]).max()
        sag = robot.nominal_stand[2] - d.qpos[2]
        results[use_ff] = (err, sag)
        if use_ff:
            F = twin.foot_contact_forces(d)
            np.testing.assert_allclose(F.sum(axis=0), [0, 0, robot.total_mass_kg * G], atol=0.05)
            np.testing.assert_allclose(F[:, 2], twin.foot_touch_N(d), rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(F, ctrl.last.foot_forces_N, atol=0.1)
            # IMU at rest: specific force +g along the (level) imu z axis.
            np.testing.assert_allclose(twin.sensor(d, "imu_acc"), [0, 0, G], atol=0.02)
    log.info("joint error / sag after 1 s: with ff %.1e rad / %.1e m, PD only %.1e rad / %.1e m",
             *results[True], *results[False])
    assert results[True][0] < 1e-3 and results[True][1] < 1e-3
    assert results[False][0] > 100 * results[True][0]
