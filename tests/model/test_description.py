"""The robot description: composite model shape, NERO figures, plate frames, joint order."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from ctcs.model import GO2_WIRE_ORDER, AssemblyError, JointOrder, load_description
from ctcs.model.conventions import qpos_mj_to_pin, qpos_pin_to_mj, quat_wxyz_to_xyzw, quat_xyzw_to_wxyz
from ctcs.model.description import composite_urdf_path
from ctcs.model.rotations import matrix_to_quat_xyzw, quat_xyzw_to_matrix


def test_composite_model_shape(robot):
    assert (robot.nq, robot.nv) == (26, 25)
    assert 19.0 < robot.total_mass_kg < 24.0
    assert robot.joint_names[0] == "root_joint"
    assert len(robot.joint_order.actuated) == 19


def test_go2_comes_from_the_installed_package(robot):
    d = robot.description
    assert "example-robot-data" in str(d.go2_urdf_path) or "example_robot_data" in str(d.go2_urdf_path)
    assert d.go2_urdf_path.is_file()
    text = robot.urdf_path.read_text()
    assert "package://" not in text  # resolved to the installed files


def test_go2_limits_match_spec(robot):
    m = robot.model
    for name in GO2_WIRE_ORDER:
        iq, iv = robot.q_index(name), robot.v_index(name)
        lo, hi = m.lowerPositionLimit[iq], m.upperPositionLimit[iq]
        tau, vel = m.effortLimit[iv], m.velocityLimit[iv]
        if "hip" in name:
            assert (lo, hi, tau, vel) == pytest.approx((-1.0472, 1.0472, 23.7, 30.1))
        elif "thigh" in name and name.startswith("F"):
            assert (lo, hi, tau, vel) == pytest.approx((-1.5708, 3.4907, 23.7, 30.1))
        elif "thigh" in name:
            assert (lo, hi, tau, vel) == pytest.approx((-0.5236, 4.5379, 23.7, 30.1))
        else:
            assert (lo, hi, tau, vel) == pytest.approx((-2.7227, -0.83776, 45.43, 15.7))


def test_nero_arm_figures(robot):
    """NERO: 7 joints, ~4.6 kg, limits and drive limits from the public figures."""
    m = robot.model
    go2_mass_kg = 16.085  # example-robot-data 6.0.0 Go2
    arm_total = robot.total_mass_kg - go2_mass_kg - robot.description.plate.mass_kg
    assert arm_total == pytest.approx(4.6289, abs=1e-3)  # ~4.6 kg (NERO_FACTS: 4.58 + flange)
    moving = sum(m.inertias[m.getJointId(f"nero_joint{i}")].mass for i in range(1, 8))
    assert moving == pytest.approx(3.5643, abs=1e-3)  # 3.52 kg + the flange lumped on link7
    effort = [24, 24, 18, 18, 8, 8, 8]
    lower = [-2.70526, -1.74, -2.75, -1.01, -2.75, -0.73, -1.5707963]
    upper = [2.70526, 1.74, 2.75, 2.14, 2.75, 0.95, 1.5707963]
    for i in range(7):
        j = f"nero_joint{i + 1}"
        assert m.effortLimit[robot.v_index(j)] == pytest.approx(effort[i])
        assert m.velocityLimit[robot.v_index(j)] == pytest.approx(3.0)
        assert m.lowerPositionLimit[robot.q_index(j)] == pytest.approx(lower[i])
        assert m.upperPositionLimit[robot.q_index(j)] == pytest.approx(upper[i])


def test_nero_zero_pose_geometry():
    """At q = 0 the arm points up: wrist at 0.71801 m, mounting face at 0.74901 m."""
    import pinocchio as pin

    d = load_description()
    m = pin.buildModelFromUrdf(str(d.arm.urdf_path))
    data = m.createData()
    pin.framesForwardKinematics(m, data, np.zeros(m.nq))
    face = data.oMf[m.getFrameId("nero_flange_link")]
    wrist = data.oMf[m.getFrameId("nero_link5")]
    np.testing.assert_allclose(face.translation, [0, 0, 0.74901], atol=1e-6)
    np.testing.assert_allclose(wrist.translation, [0, 0, 0.71801], atol=1e-6)


def test_plate_frames(robot):
    """plate_face at 0.20 m left of the trunk centre line, normal +y; plate_edge below it;
    the left feet (sphere radius included) stay inside the plate's outer face."""
    q = robot.nominal_stand
    base = robot.frame_position(q, "base")
    face = robot.frame_position(q, "plate_face") - base
    edge = robot.frame_position(q, "plate_edge") - base
    assert face[1] == pytest.approx(0.20)
    assert edge[2] == pytest.approx(face[2] - 0.05)
    import pinocchio as pin

    pin.framesForwardKinematics(robot.model, robot.data, q)
    n_face = robot.data.oMf[robot.plate_face_frame_id].rotation[:, 2]
    n_edge = robot.data.oMf[robot.plate_edge_frame_id].rotation[:, 2]
    np.testing.assert_allclose(n_face, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(n_edge, [0, 0, -1], atol=1e-12)
    for f in ("FL_foot", "RL_foot"):
        y = robot.frame_position(q, f)[1] - base[1]
        assert y + robot.description.foot_radius_m < face[1]


def test_nominal_stand_feet_on_ground(robot):
    q = robot.nominal_stand
    for f in robot.foot_frame_ids:
        assert robot.frame_position(q, f)[2] == pytest.approx(robot.description.foot_radius_m, abs=1e-12)


def test_wire_order_mapping(robot):
    order = robot.joint_order
    tree = np.array(order.leg_tree)
    wire = order.legs_tree_to_wire(tree)
    assert tuple(wire) == GO2_WIRE_ORDER
    assert tuple(order.legs_wire_to_tree(wire)) == tuple(tree)
    x = np.arange(12.0)
    np.testing.assert_array_equal(order.legs_wire_to_tree(order.legs_tree_to_wire(x)), x)
    # Slot 0 on the wire is FR hip; the tree starts with FL.
    assert wire[0] == "FR_hip_joint" and tree[0] == "FL_hip_joint"
    with pytest.raises(ValueError):
        order.legs_tree_to_wire(np.zeros(11))
    with pytest.raises(ValueError):
        JointOrder(tuple(order.actuated[:-1]))


def test_quaternion_conventions(rng):
    for _ in range(10):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        np.testing.assert_allclose(quat_wxyz_to_xyzw(quat_xyzw_to_wxyz(q)), q)
        R = quat_xyzw_to_matrix(q)
        q2 = matrix_to_quat_xyzw(R)
        np.testing.assert_allclose(quat_xyzw_to_matrix(q2), R, atol=1e-12)
    q = np.arange(26.0)
    mj = qpos_pin_to_mj(q)
    assert tuple(mj[3:7]) == (6.0, 3.0, 4.0, 5.0)
    np.testing.assert_array_equal(qpos_mj_to_pin(mj), q)


def test_composite_urdf_is_cached_and_stable():
    p1 = composite_urdf_path()
    p2 = composite_urdf_path()
    assert p1 == p2 and p1.is_file()


@pytest.mark.parametrize("mutate,needle", [
    (lambda d: d["plate"].pop("mass_kg"), "plate.mass_kg: missing"),
    (lambda d: d["plate"].__setitem__("mass_kg", -1.0), "plate.mass_kg"),
    (lambda d: d["plate"].__setitem__("size_m", [0.3, 0.1]), "plate.size_m"),
    (lambda d: d["arm"].__setitem__("urdf", "missing.urdf"), "arm.urdf"),
    (lambda d: d["go2"].__setitem__("distribution", "no-such-dist"), "go2.distribution"),
    (lambda d: d["feet"].__setitem__("frames", ["a", "b"]), "feet.frames"),
])
def test_bad_assembly_names_the_key(tmp_path, mutate, needle):
    src = load_description().source_path
    raw = yaml.safe_load(src.read_text())
    mutate(raw)
    (tmp_path / "nero.urdf").write_text(load_description().arm.urdf_path.read_text())
    bad = tmp_path / "assembly.yaml"
    bad.write_text(yaml.safe_dump(raw))
    with pytest.raises(AssemblyError, match=needle.replace(".", r"\.")):
        load_description(bad)


def test_rotation_helpers_agree_with_pinocchio():
    """quat_xyzw_to_matrix / matrix_to_quat_xyzw against Pinocchio's quaternion (an
    independent path), the w >= 0 convention, the half-turn branches, and a zero quaternion."""
    import pinocchio as pin

    rng = np.random.default_rng(7)
    for _ in range(500):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R_pin = pin.Quaternion(q[3], q[0], q[1], q[2]).toRotationMatrix()
        np.testing.assert_allclose(quat_xyzw_to_matrix(q), R_pin, atol=1e-14)
        np.testing.assert_allclose(quat_xyzw_to_matrix(3.0 * q), R_pin, atol=1e-14)  # normalises
        np.testing.assert_allclose(matrix_to_quat_xyzw(R_pin), q if q[3] >= 0 else -q, atol=1e-14)
    for axis in range(3):   # half turns: trace -1, the diagonal branch
        R = -np.eye(3)
        R[axis, axis] = 1.0
        expected = np.zeros(4)
        expected[axis] = 1.0
        np.testing.assert_array_equal(matrix_to_quat_xyzw(R), expected)
    assert np.isnan(quat_xyzw_to_matrix([0.0, 0.0, 0.0, 0.0])).all()
    with pytest.raises(ValueError):
        matrix_to_quat_xyzw(np.eye(4))
