"""Twin sensors: wrist force/torque, IMU, foot touch."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ctcs.model.conventions import quat_xyzw_to_wxyz


def test_sensor_layout(robot, twin):
    m = twin.model
    dims = {"ee_force": 3, "ee_torque": 3, "imu_quat": 4, "imu_gyro": 3, "imu_acc": 3,
            **{f"{f}_touch": 1 for f in robot.description.foot_frames}}
    assert {k: s.stop - s.start for k, s in twin.sensor_slices.items()} == dims
    assert sum(dims.values()) == m.nsensordata
    # The F/T site is the ee frame, the IMU site the Go2 imu link.
    assert m.site_bodyid[twin.ee_site_id] == twin.frame_body_ids["ee"]
    assert m.site_bodyid[twin.imu_site_id] == twin.frame_body_ids["imu"]
    np.testing.assert_allclose(m.site_pos[[twin.ee_site_id, twin.imu_site_id]], 0.0)
    with pytest.raises(KeyError):
        twin.sensor(twin.make_data(), "nope")


def test_wrist_ft_sensor_reads_the_applied_ee_wrench(robot, twin, rng):
    m, d = twin.model, twin.make_data()
    for _ in range(3):
        q = robot.random_configuration(rng)
        twin.set_pin_state(d, q, rng.normal(size=robot.nv))
        w = rng.normal(size=6) * np.array([20, 20, 20, 2, 2, 2])
        twin.set_ee_wrench(d, w)
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(twin.measured_ee_wrench(d), w, atol=1e-9)
    with pytest.raises(ValueError):
        twin.set_ee_wrench(d, np.zeros(5))


def test_hung_load_is_the_applied_load_at_rest_and_a_mass_in_motion(robot, scene, twin, rng):
    """The "hung" realisation of a load (ctcs.loads): at rest the robot feels exactly the
    applied wrench (same generalised forces); its mass matrix gains the payload's
    m Jpᵀ Jp + Jωᵀ I Jω; in motion the wrist sensor reads w − m a, a the ee origin's world
    acceleration, here by central differences of the site's velocity along the motion."""
    from ctcs.loads import hung_mass_kg
    from ctcs.twin import TwinParams, build_twin_model

    w = np.array([6.0, -4.0, -20.0, 0.5, -0.3, 0.2])
    m_p = hung_mass_kg(w)
    assert m_p == pytest.approx(20.0 / 9.81)
    hung = build_twin_model(robot, scene, support_friction="static", ee_payload_kg=m_p)
    assert hung.ee_payload_kg == pytest.approx(m_p) and twin.ee_payload_kg == 0.0
    assert (hung.model.nbody, hung.model.nv, hung.model.nsensordata) == (
        twin.model.nbody, twin.model.nv, twin.model.nsensordata)
    r = TwinParams().ee_payload_radius_m
    site = hung.ee_site_id
    for _ in range(3):
        q = robot.random_configuration(rng)
        q[2] = 5.0   # airborne: no contacts, the motion is the free dynamics
        da, dh = twin.make_data(), hung.make_data()
        for t, d in ((twin, da), (hung, dh)):
            t.set_pin_state(d, q)
            t.set_ee_wrench(d, w)
            mujoco.mj_forward(t.model, d)
        np.testing.assert_allclose(dh.qfrc_smooth, da.qfrc_smooth, atol=1e-9)
        Ma, Mh = (np.zeros((twin.model.nv,) * 2) for _ in range(2))
        mujoco.mj_fullM(twin.model, da, Ma)
        mujoco.mj_fullM(hung.model, dh, Mh)
        Jp, Jr = np.zeros((3, hung.model.nv)), np.zeros((3, hung.model.nv))
        mujoco.mj_jacSite(hung.model, dh, Jp, Jr, site)
        np.testing.assert_allclose(Mh - Ma, m_p * Jp.T @ Jp + 0.4 * m_p * r**2 * Jr.T @ Jr,
                                   atol=1e-9)

        # In motion: sensor vs w − m a, a by central differences of the site velocity.
        v = rng.normal(size=robot.nv) * 0.3
        hung.set_pin_state(dh, q, v)
        mujoco.mj_forward(hung.model, dh)
        qpos, qvel, qacc = dh.qpos.copy(), dh.qvel.copy(), dh.qacc.copy()
        f_meas = hung.measured_ee_wrench(dh)[:3]
        h = 1e-6
        vel = []
        for sgn in (1.0, -1.0):
            d = hung.make_data()
            d.qpos[:] = qpos
            mujoco.mj_integratePos(hung.model, d.qpos, sgn * qvel, h)
            d.qvel[:] = qvel + sgn * h * qacc
            mujoco.mj_forward(hung.model, d)
            out = np.zeros(6)
            mujoco.mj_objectVelocity(hung.model, d, mujoco.mjtObj.mjOBJ_SITE, site, out, 0)
            vel.append(out[3:])
        a = (vel[0] - vel[1]) / (2 * h)
        scale = np.linalg.norm(m_p * a) + 1.0
        np.testing.assert_allclose(f_meas, w[:3] - m_p * a, atol=1e-4 * scale)
        assert np.linalg.norm(f_meas - w[:3]) > 0.1     # the motion is felt


def test_hanging_a_mass_at_run_time_is_compiling_with_it(robot, scene, twin):
    """TwinModel.hang_ee_payload on a copy gives the mass, inertia and MuJoCo's derived
    constants that MuJoCo's compiler gives a spec whose ee_payload body has that mass (a solid
    sphere); the original stays massless."""
    from ctcs.twin import TwinParams, build_twin_spec
    from ctcs.twin.model import EE_PAYLOAD_BODY

    m_p = 3.7
    spec = build_twin_spec(robot, scene, support_friction="static")
    body = spec.body(EE_PAYLOAD_BODY)
    body.mass = m_p
    body.inertia = [0.4 * m_p * TwinParams().ee_payload_radius_m ** 2] * 3
    spec.geom(EE_PAYLOAD_BODY).rgba = [0.3, 0.3, 0.35, 1.0]
    compiled = spec.compile()
    hung = twin.copy()
    hung.hang_ee_payload(m_p)
    assert twin.ee_payload_kg == 0.0 and hung.ee_payload_kg == m_p
    a, b = hung.model, compiled
    for name in ("body_mass", "body_inertia", "body_subtreemass", "body_invweight0",
                 "dof_invweight0", "actuator_acc0", "geom_rgba"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12,
                                   err_msg=name)
    hung.hang_ee_payload(0.0)
    np.testing.assert_allclose(hung.model.dof_invweight0, twin.model.dof_invweight0, rtol=1e-12)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="payload mass"):
            hung.hang_ee_payload(bad)


def test_imu_in_free_fall(robot, twin, rng):
    """Airborne at rest: accelerometer reads 0 (free fall), framequat is the base
    quaternion (imu link not rotated), gyro reads the base angular velocity (base frame)."""
    m, d = twin.model, twin.make_data()
    q = robot.random_configuration(rng)
    q[2] = 5.0  # far above everything: no contact
    twin.set_pin_state(d, q)
    mujoco.mj_forward(m, d)
    assert d.ncon == 0
    np.testing.assert_allclose(twin.sensor(d, "imu_acc"), 0.0, atol=1e-9)
    quat = twin.sensor(d, "imu_quat")
    ref = quat_xyzw_to_wxyz(q[3:7])
    assert min(np.abs(quat - ref).max(), np.abs(quat + ref).max()) < 1e-12
    v = np.zeros(robot.nv)
    v[3:6] = rng.normal(size=3)  # body-frame angular velocity (Pinocchio)
    twin.set_pin_state(d, q, v)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(twin.sensor(d, "imu_gyro"), v[3:6], atol=1e-12)


def test_touch_sensors_see_only_their_foot(robot, twin):
    m, d = twin.model, twin.make_data()
    q = robot.nominal_stand.copy()
    q[2] -= 0.002
    twin.set_pin_state(d, q)
    mujoco.mj_forward(m, d)
    touch = twin.foot_touch_N(d)
    F = twin.foot_contact_forces(d)
    assert np.all(touch > 0)
    np.testing.assert_allclose(F[:, 2], touch, rtol=1e-9)
    q[2] += 0.1  # lifted
    twin.set_pin_state(d, q)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(twin.foot_touch_N(d), 0.0)
    np.testing.assert_allclose(twin.foot_contact_forces(d), 0.0)
