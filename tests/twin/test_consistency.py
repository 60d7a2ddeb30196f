"""Pinocchio vs the MuJoCo twin: masses, inertias, kinematics, gravity, conventions (SPEC §1)."""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from ctcs.model import GO2_WIRE_ORDER
from ctcs.model.conventions import qpos_pin_to_mj, qvel_pin_to_mj
from ctcs.model.rotations import rpy_to_matrix
from ctcs.twin.model import EE_PAYLOAD_BODY

log = logging.getLogger(__name__)

FRAMES = ("FL_foot", "FR_foot", "RL_foot", "RR_foot", "plate_face", "plate_edge", "ee")
N_CONFIGS = 20


def _body_name(m: mujoco.MjModel, b: int) -> str:
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)


def _quat_mat(quat_wxyz: np.ndarray) -> np.ndarray:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat_wxyz, dtype=float))
    return R.reshape(3, 3)


def _mj_body_inertia_local(m: mujoco.MjModel, b: int) -> np.ndarray:
    """(3, 3) rotational inertia about the body's COM in the body frame [kg·m²]."""
    R = _quat_mat(m.body_iquat[b])
    return R @ np.diag(m.body_inertia[b]) @ R.T


def _urdf_inertials(text: str) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """link → (mass [kg], com (3,) [m], inertia about com (3, 3) [kg·m²]), link frame."""
    out = {}
    for link in ET.fromstring(text).iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            out[link.get("name")] = (0.0, np.zeros(3), np.zeros((3, 3)))
            continue
        o = inertial.find("origin")
        xyz = np.fromstring(o.get("xyz", "0 0 0"), sep=" ") if o is not None else np.zeros(3)
        rpy = np.fromstring(o.get("rpy", "0 0 0"), sep=" ") if o is not None else np.zeros(3)
        i = inertial.find("inertia").attrib
        I = np.array([[i["ixx"], i["ixy"], i["ixz"]],
                      [i["ixy"], i["iyy"], i["iyz"]],
                      [i["ixz"], i["iyz"], i["izz"]]], dtype=float)
        R = rpy_to_matrix(*rpy)
        out[link.get("name")] = (float(inertial.find("mass").get("value")), xyz, R @ I @ R.T)
    return out


def _set_q(twin, data, q_pin: np.ndarray) -> None:
    data.qpos[:] = qpos_pin_to_mj(q_pin)
    mujoco.mj_kinematics(twin.model, data)


def test_twin_has_no_meshes_and_keeps_every_link(robot, twin):
    m = twin.model
    assert m.nmesh == 0
    assert not np.any(m.geom_type == mujoco.mjtGeom.mjGEOM_MESH)
    links = {link.get("name") for link in ET.fromstring(robot.urdf_path.read_text()).iter("link")}
    bodies = {_body_name(m, b) for b in range(1, m.nbody)}
    # fusestatic off: no link was merged away; the one body the URDF lacks carries a hung load
    assert bodies == links | {EE_PAYLOAD_BODY}
    assert twin.ee_payload_kg == 0.0 == m.body_mass[m.body(EE_PAYLOAD_BODY).id]
    assert (m.nq, m.nv, m.nu) == (robot.nq, robot.nv, 19)


def test_total_mass_agrees(robot, twin):
    mj_mass = float(np.sum(twin.model.body_mass))
    rel = abs(mj_mass - robot.total_mass_kg) / robot.total_mass_kg
    log.info("total mass: MuJoCo %.9f kg, Pinocchio %.9f kg, rel. error %.1e", mj_mass,
             robot.total_mass_kg, rel)
    assert rel < 1e-9


def test_per_link_inertials_are_the_urdf_ones(robot, twin):
    """MuJoCo's URDF import changed no mass, COM or inertia tensor (balanceinertia,
    boundmass, boundinertia, inertiafromgeom all off)."""
    m = twin.model
    ref = _urdf_inertials(robot.urdf_path.read_text())
    for b in range(1, m.nbody):
        if _body_name(m, b) == EE_PAYLOAD_BODY:   # massless without a load
            continue
        mass, com, inertia = ref[_body_name(m, b)]
        assert m.body_mass[b] == pytest.approx(mass, rel=1e-12, abs=0.0)
        np.testing.assert_allclose(m.body_ipos[b], com, atol=1e-12)
        np.testing.assert_allclose(_mj_body_inertia_local(m, b), inertia, rtol=0, atol=1e-12)


def test_body_inertias_lump_to_pinocchio_joints(robot, twin, rng):
    """Each MuJoCo body maps by name to a Pinocchio BODY frame; summed per supporting
    joint, MuJoCo's spatial inertias equal Pinocchio's (6×6, world frame)."""
    m, d = twin.model, twin.make_data()
    pm, pd = robot.model, robot.model.createData()
    q = robot.random_configuration(rng)
    _set_q(twin, d, q)
    pin.forwardKinematics(pm, pd, q)
    summed = {j: pin.Inertia.Zero() for j in range(1, pm.njoints)}
    masses = {j: 0.0 for j in range(1, pm.njoints)}
    for b in range(1, m.nbody):
        name = _body_name(m, b)
        if name == EE_PAYLOAD_BODY:   # massless without a load; Pinocchio has no such frame
            continue
        assert pm.existFrame(name, pin.FrameType.BODY), name
        j = pm.frames[pm.getFrameId(name, pin.FrameType.BODY)].parentJoint
        weld = m.body_weldid[b]
        assert pm.names[j] == mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.body_jntadr[weld])
        R = d.ximat[b].reshape(3, 3)
        I_world = R @ np.diag(m.body_inertia[b]) @ R.T
        summed[j] += pin.Inertia(float(m.body_mass[b]), d.xipos[b].copy(), I_world)
        masses[j] += float(m.body_mass[b])
    for j in range(1, pm.njoints):
        assert masses[j] == pytest.approx(pm.inertias[j].mass, rel=1e-12), pm.names[j]
        ref = pd.oMi[j].act(pm.inertias[j])
        np.testing.assert_allclose(summed[j].matrix(), ref.matrix(), rtol=0, atol=1e-9,
                                   err_msg=pm.names[j])


def test_forward_kinematics_agrees(robot, twin, rng):
    """Positions and orientations of the feet, plate points and ee at random
    configurations (random base pose, joints within limits)."""
    m, d = twin.model, twin.make_data()
    pm, pd = robot.model, robot.model.createData()
    site = {f: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{f}_site") for f in FRAMES}
    pos_err = rot_err = 0.0
    for _ in range(N_CONFIGS):
        q = robot.random_configuration(rng)
        _set_q(twin, d, q)
        pin.framesForwardKinematics(pm, pd, q)
        for f in FRAMES:
            M = pd.oMf[pm.getFrameId(f)]
            b = twin.frame_body_ids[f]
            pos_err = max(pos_err, np.abs(d.xpos[b] - M.translation).max(),
                          np.abs(d.site_xpos[site[f]] - M.translation).max())
            rot_err = max(rot_err, np.abs(d.xmat[b].reshape(3, 3) - M.rotation).max(),
                          np.abs(d.site_xmat[site[f]].reshape(3, 3) - M.rotation).max())
        for i, fid in enumerate(robot.foot_frame_ids):
            g = twin.foot_geom_ids[i]
            pos_err = max(pos_err, np.abs(d.geom_xpos[g] - pd.oMf[fid].translation).max())
    log.info("FK over %d configurations: max position error %.2e m, rotation %.2e",
             N_CONFIGS, pos_err, rot_err)
    assert pos_err < 1e-6
    assert rot_err < 1e-6


def test_wrong_quaternion_convention_would_be_caught(robot, twin):
    m, d = twin.model, twin.make_data()
    pm, pd = robot.model, robot.model.createData()
    q = robot.nominal_stand.copy()
    axis = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    q[3:7] = np.concatenate([np.sin(0.4) * axis, [np.cos(0.4)]])  # 0.8 rad, xyzw
    pin.framesForwardKinematics(pm, pd, q)

    def error(qpos: np.ndarray) -> float:
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        return max(np.abs(d.xpos[twin.frame_body_ids[f]]
                          - pd.oMf[pm.getFrameId(f)].translation).max() for f in FRAMES)

    assert error(qpos_pin_to_mj(q)) < 1e-9
    assert error(q) > 1e-3  # xyzw fed to MuJoCo unconverted


def test_frame_velocities_agree(robot, twin, rng):
    """The free-joint velocity convention (qvel_pin_to_mj): frame twists agree."""
    m, d = twin.model, twin.make_data()
    pm, pd = robot.model, robot.model.createData()
    res = np.zeros(6)
    for _ in range(5):
        q = robot.random_configuration(rng)
        v = rng.normal(size=robot.nv)
        twin.set_pin_state(d, q, v)
        mujoco.mj_forward(m, d)
        pin.forwardKinematics(pm, pd, q, v)
        for f in FRAMES:
            ref = pin.getFrameVelocity(pm, pd, pm.getFrameId(f), pin.LOCAL_WORLD_ALIGNED)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, twin.frame_body_ids[f],
                                     res, 0)
            np.testing.assert_allclose(res[3:], ref.linear, atol=1e-9)
            np.testing.assert_allclose(res[:3], ref.angular, atol=1e-9)


def test_generalized_gravity_agrees(robot, twin, rng):
    """MuJoCo qfrc_bias at zero velocity = Pinocchio g(q), mapped by the duality of
    qvel_pin_to_mj (qvel = T v ⇒ g_pin = Tᵀ g_mj)."""
    m, d = twin.model, twin.make_data()
    pm, pd = robot.model, robot.model.createData()
    worst = 0.0
    for _ in range(10):
        q = robot.random_configuration(rng)
        twin.set_pin_state(d, q)
        mujoco.mj_forward(m, d)
        T = np.column_stack([qvel_pin_to_mj(q, e) for e in np.eye(robot.nv)])
        g_pin = pin.computeGeneralizedGravity(pm, pd, q)
        worst = max(worst, float(np.abs(T.T @ d.qfrc_bias - g_pin).max()))
        # Unconverted, the base rows would differ (a non-trivial base rotation).
        assert np.abs(d.qfrc_bias[:3] - g_pin[:3]).max() > 1e-3
    log.info("generalized gravity: max |g_mj − g_pin| = %.2e", worst)
    assert worst < 1e-8


def test_joint_order_maps(robot, twin):
    m = twin.model
    jo = robot.joint_order
    assert twin.joint_names == jo.actuated == tuple(robot.model.names[2:])
    mj_order = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(1, m.njnt))
    assert mj_order == jo.actuated  # MuJoCo's joint order is the tree order
    np.testing.assert_array_equal(twin.joint_qpos_adr, [robot.q_index(n) for n in jo.actuated])
    np.testing.assert_array_equal(twin.joint_dof_adr, [robot.v_index(n) for n in jo.actuated])
    for i, name in enumerate(jo.actuated):
        a = twin.actuator_ids[i]
        assert m.actuator_trnid[a, 0] == twin.joint_ids[i]
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, twin.joint_ids[i]) == name
    # Go2 wire order FR, FL, RR, RL and its round trip.
    leg_tree = np.array(jo.leg_tree)
    assert tuple(jo.legs_tree_to_wire(leg_tree)) == GO2_WIRE_ORDER
    assert GO2_WIRE_ORDER[:3] == ("FR_hip_joint", "FR_thigh_joint", "FR_calf_joint")
    assert [n[:2] for n in GO2_WIRE_ORDER[::3]] == ["FR", "FL", "RR", "RL"]
    x = np.arange(12.0)
    np.testing.assert_array_equal(jo.legs_wire_to_tree(jo.legs_tree_to_wire(x)), x)
    np.testing.assert_array_equal(jo.legs_tree_to_wire(jo.legs_wire_to_tree(x)), x)
    wire_act = twin.actuator_ids[jo.leg_indices][jo.wire_from_tree]
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in wire_act]
    assert names == [f"{n}_motor" for n in GO2_WIRE_ORDER]


def test_actuators_are_torque_motors_with_urdf_limits(robot, twin):
    m = twin.model
    expected = {"hip": 23.7, "thigh": 23.7, "calf": 45.43}
    arm = [24.0, 24.0, 18.0, 18.0, 8.0, 8.0, 8.0]
    for i, name in enumerate(twin.joint_names):
        a = twin.actuator_ids[i]
        lim = arm[int(name[-1]) - 1] if name.startswith("nero") else expected[name.split("_")[1]]
        np.testing.assert_allclose(m.actuator_ctrlrange[a], [-lim, lim])
        np.testing.assert_allclose(m.actuator_forcerange[a], [-lim, lim])
        assert m.actuator_ctrllimited[a] and m.actuator_forcelimited[a]
        assert m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        assert m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
        assert m.actuator_gainprm[a, 0] == 1.0 and m.actuator_gear[a, 0] == 1.0
        assert twin.torque_limit_Nm[i] == lim


def test_nominal_stand_feet_touch_the_ground(robot, twin):
    d = twin.make_data()
    _set_q(twin, d, robot.nominal_stand)
    z = d.geom_xpos[twin.foot_geom_ids, 2] - twin.model.geom_size[twin.foot_geom_ids, 0]
    np.testing.assert_allclose(z, 0.0, atol=1e-12)
    np.testing.assert_allclose(twin.model.geom_size[twin.foot_geom_ids, 0],
                               robot.description.foot_radius_m)
