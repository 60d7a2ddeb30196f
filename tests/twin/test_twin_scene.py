"""The twin's environment: surface geometry from the scene, the friction rule, contact
parameters and the collision filter."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ctcs.twin import TwinParams, build_twin_model, build_twin_spec


def _box(twin, name: str) -> tuple[np.ndarray, np.ndarray]:
    g = twin.surface_geom_ids[name]
    m = twin.model
    assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
    assert m.geom_bodyid[g] == 0
    np.testing.assert_allclose(m.geom_quat[g], [1, 0, 0, 0])
    return m.geom_pos[g] - m.geom_size[g], m.geom_pos[g] + m.geom_size[g]


def test_surfaces_are_laid_out_per_the_scene(twin, scene):
    assert set(twin.surface_geom_ids) == set(scene.names) and len(scene.names) == 9
    for s in scene.surfaces:
        lo, hi = _box(twin, s.name)
        # The usable polygon lies on the box face that faces the robot.
        for v in s.polygon_m:
            assert np.all(v >= lo - 1e-12) and np.all(v <= hi + 1e-12)
        axis = int(np.argmax(np.abs(s.normal)))
        face = hi[axis] if s.normal[axis] > 0 else lo[axis]
        assert face == pytest.approx(s.point_m[axis], abs=1e-12)
        if s.kind == "horizontal_top":
            # the top slab overhangs a set-back pedestal (feet fit under the near edge)
            assert hi[2] == pytest.approx(s.params["height_m"]) and lo[2] > 0.1
            assert lo[1] == pytest.approx(s.stance_point_m[1] + s.params["offset_m"])
        elif s.kind == "vertical_plane":
            assert lo[2] == pytest.approx(0.0) and hi[2] == pytest.approx(s.params["top_m"])
        else:
            h, fh = s.params["height_m"], s.params["face_height_m"]
            np.testing.assert_allclose(hi - lo, [np.ptp(s.polygon_m[:, 0]), fh, fh])
            assert 0.5 * (lo[2] + hi[2]) == pytest.approx(h)
        # the twin's boxes are the scene's solids, which the candidates' clearance filter uses
        np.testing.assert_allclose(lo, s.solids_m[0][0], atol=1e-12)
        np.testing.assert_allclose(hi, s.solids_m[0][1], atol=1e-12)
        if s.kind == "horizontal_top":
            g = mujoco.mj_name2id(twin.model, mujoco.mjtObj.mjOBJ_GEOM, f"surface_{s.name}_pedestal")
            c, half = twin.model.geom_pos[g], twin.model.geom_size[g]
            np.testing.assert_allclose(c - half, s.solids_m[1][0], atol=1e-12)
            np.testing.assert_allclose(c + half, s.solids_m[1][1], atol=1e-12)


def test_rays_from_the_robot_side_hit_each_surface_plane(twin, scene):
    m, d = twin.model, twin.make_data()
    mujoco.mj_forward(m, d)
    geomid = np.zeros(1, dtype=np.int32)
    for s in scene.surfaces:
        start = s.point_m + 0.05 * s.normal
        dist = mujoco.mj_ray(m, d, start, -s.normal, None, 1, -1, geomid)
        assert geomid[0] == twin.surface_geom_ids[s.name]
        assert dist == pytest.approx(0.05, abs=1e-9)


def _pose_against(robot, surface, penetration_m: float = 0.001) -> np.ndarray:
    """Nominal stand moved so that the surface's robot point sits penetration_m inside the
    surface at the lane's stance point (centred on the face for horizontal normals)."""
    q = robot.nominal_stand.copy()
    q[0:3] = surface.stance_point_m
    p0 = robot.frame_position(q, surface.robot_point)
    shift = (-penetration_m - surface.signed_distance_m(p0)) * surface.normal
    if surface.kind != "horizontal_top":
        shift[2] += surface.point_m[2] - p0[2]
    q[0:3] += shift
    assert surface.contains(robot.frame_position(q, surface.robot_point))
    return q


@pytest.mark.parametrize("mode", ["static", "kinetic"])
def test_friction_rule_on_plate_contacts(robot, scene, twin, twin_kinetic, mode):
    """Plate–surface contacts use μ_static (sticking) or μ_kinetic (walking); the contact
    parameters come from the environment geom (priority)."""
    tm = twin if mode == "static" else twin_kinetic
    assert tm.support_friction == mode
    m, d = tm.model, tm.make_data()
    p = TwinParams()
    for s in scene.surfaces:
        tm.set_pin_state(d, _pose_against(robot, s))
        mujoco.mj_forward(m, d)
        pair = {tm.plate_geom_id, tm.surface_geom_ids[s.name]}
        hits = [d.contact[k] for k in range(d.ncon)
                if {d.contact[k].geom1, d.contact[k].geom2} == pair]
        assert hits, f"no plate contact with {s.name}"
        mu = s.mu_static if mode == "static" else s.mu_kinetic
        for c in hits:
            assert c.friction[0] == pytest.approx(mu)
            assert c.dim == 3
            np.testing.assert_allclose(c.solref, [p.contact_timeconst_s, p.contact_dampratio])
            np.testing.assert_allclose(c.solimp, p.contact_solimp)
            assert c.dist == pytest.approx(-0.001, abs=1e-9)


def test_feet_use_the_ground_friction(robot, scene, twin_kinetic):
    tm = twin_kinetic
    m, d = tm.model, tm.make_data()
    q = robot.nominal_stand.copy()
    q[2] -= 0.001
    tm.set_pin_state(d, q)
    mujoco.mj_forward(m, d)
    feet = set(tm.foot_geom_ids.tolist())
    foot_contacts = [d.contact[k] for k in range(d.ncon)
                     if {d.contact[k].geom1, d.contact[k].geom2} & feet]
    assert len(foot_contacts) == 4
    for c in foot_contacts:
        assert tm.ground_geom_id in (c.geom1, c.geom2)
        assert c.friction[0] == pytest.approx(scene.ground_mu)
        assert c.dim == 3


def _collides(m: mujoco.MjModel, a: int, b: int) -> bool:
    """MuJoCo's contype/conaffinity rule for a geom pair."""
    return bool((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a]))


def test_by_surface_plate_contact_meets_each_surface_with_its_point(robot, scene):
    """plate_contact="by_surface": each surface meets the plate geometry ``ctcs sim`` gives it —
    the face pad (apex at plate_face) the wall, the box the rails, the edge pad (apex at
    plate_edge) the table tops; all three meet the ground and the table pedestals."""
    tm = build_twin_model(robot, scene, plate_contact="by_surface")
    m = tm.model
    gid = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)  # noqa: E731
    face, edge, box = gid("plate_face_pad"), gid("plate_edge_pad"), tm.plate_geom_id
    assert set(tm.plate_contact_geom_ids) == {box, face, edge} and tm.plate_contact_geom_id == face
    meets = {"vertical_plane": face, "horizontal_bar": box, "horizontal_top": edge}
    for s in scene.surfaces:
        g = tm.surface_geom_ids[s.name]
        for plate in (box, face, edge):
            assert _collides(m, plate, g) == (plate == meets[s.kind]), (s.name, plate)
        for foot in tm.foot_geom_ids:
            assert _collides(m, int(foot), g)
    pedestals = [gid(f"surface_{s.name}_pedestal") for s in scene.surfaces if s.kind == "horizontal_top"]
    for g in (tm.ground_geom_id, *pedestals):
        assert all(_collides(m, plate, g) for plate in (box, face, edge))
    assert not any(_collides(m, a, b) for a in (box, face, edge) for b in (box, face, edge))
    # each pad's apex is its contact point
    d = tm.make_data()
    tm.set_pin_state(d, robot.nominal_stand)
    mujoco.mj_forward(m, d)
    for pad, frame in ((face, "plate_face"), (edge, "plate_edge")):
        b_ = tm.frame_body_ids[frame]
        apex = d.geom_xpos[pad] + m.geom_size[pad, 0] * d.xmat[b_].reshape(3, 3)[:, 2]
        np.testing.assert_allclose(apex, d.xpos[b_], atol=1e-12)


def test_options_and_collision_filter(robot, twin):
    m = twin.model
    assert m.opt.timestep == pytest.approx(0.002)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -9.81])
    colliding = {int(g) for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]}
    robot_geoms = {*twin.foot_geom_ids.tolist(), twin.plate_geom_id, twin.trunk_geom_id}
    env_geoms = {twin.ground_geom_id, *twin.surface_geom_ids.values()}
    env_geoms |= {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"surface_{n}_pedestal")
                  for n in twin.surface_geom_ids if n.startswith("table")}
    links = set(twin.link_box_geom_ids)
    assert len(links) == 16   # the legs' and the arm's boxes of ctcs.model.clearance, feet apart
    assert colliding == robot_geoms | env_geoms | links
    # the link boxes meet every surface's solid, not the ground, not the robot
    solids = env_geoms - {twin.ground_geom_id}
    assert all(_collides(m, a, b) for a in links for b in solids)
    assert not any(_collides(m, a, twin.ground_geom_id) for a in links)
    assert not any(_collides(m, a, b) for a in links for b in robot_geoms | links)
    for g in robot_geoms:
        assert m.geom_priority[g] == 0
    for g in env_geoms:
        assert m.geom_priority[g] == 1
    # robot never collides with itself, every robot geom with every environment geom
    assert not any(_collides(m, a, b) for a in robot_geoms for b in robot_geoms)
    assert not any(_collides(m, a, b) for a in env_geoms for b in env_geoms)
    assert all(_collides(m, a, b) for a in robot_geoms for b in env_geoms)
    np.testing.assert_allclose(m.geom_size[twin.plate_geom_id],
                               0.5 * np.array(robot.description.plate.size_m))
    assert m.geom_friction[twin.ground_geom_id, 0] == pytest.approx(0.6)


def test_build_validates_arguments(robot, scene):
    with pytest.raises(ValueError):
        build_twin_spec(robot, scene, support_friction="sliding")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        build_twin_spec(robot, scene, timestep_s=0.0)
    tm = build_twin_model(robot, scene, timestep_s=0.001)
    assert tm.model.opt.timestep == pytest.approx(0.001)
    with pytest.raises(ValueError):
        tm.joint_qpos_adr[0] = 3  # read-only index maps
