"""Twin sensors: wrist force/torque, IMU, foot touch."""

from __future__ import annotations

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
