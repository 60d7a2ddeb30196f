"""Clearance of the robot's links from the scene's solids (docs/candidates.md, "Clearance").

Three independent paths: the link boxes contain the URDF's collision geometry (points sampled
inside each convex mesh, cylinder and foot sphere); the separating-axis separation of a box
from a solid agrees with coal's signed distance (GJK/EPA) where both are exact, and bounds it
from below elsewhere; and every accepted candidate keeps the URDF's own collision meshes
(Pinocchio's geometry model, coal distances) and foot spheres out of every solid.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import defaultdict

import coal
import numpy as np
import pinocchio as pin
import pytest

from ctcs import _core
from ctcs.candidates import CandidateError, CandidateRealizer, RejectionReason, generate_candidates
from ctcs.config import default_config
from ctcs.model import load_robot
from ctcs.model.clearance import ClearanceModelError, read_stl_vertices, robot_link_boxes
from ctcs.model.rotations import quat_xyzw_to_matrix, rpy_to_matrix
from ctcs.scene import load_scene
from ctcs.task import preset

sep = _core.candidates.box_separation_m


def _random_rotation(rng) -> np.ndarray:
    return quat_xyzw_to_matrix(rng.normal(size=4))


def _coal_distance(c, R, half, lo, hi) -> float:
    a, b = coal.Box(*(2 * half)), coal.Box(*(hi - lo))
    res = coal.DistanceResult()
    return coal.distance(a, coal.Transform3s(R, c), b,
                         coal.Transform3s(np.eye(3), 0.5 * (lo + hi)), coal.DistanceRequest(), res)


def test_separation_agrees_with_coal():
    """Disjoint: 0 < SAT separation ≤ coal's distance (equal when a face axis separates them,
    as for an axis-aligned pair); overlapping: both give minus the same penetration depth."""
    rng = np.random.default_rng(3)
    lo, hi = np.array([-0.3, -0.2, -0.1]), np.array([0.3, 0.2, 0.1])
    n_over = n_apart = 0
    for _ in range(400):
        c = rng.uniform(-0.5, 0.5, 3)
        R = _random_rotation(rng)
        half = rng.uniform(0.01, 0.15, 3)
        s, d = sep(c, R, half, lo, hi), _coal_distance(c, R, half, lo, hi)
        if d > 1e-9:
            n_apart += 1
            assert 0.0 < s <= d + 1e-9
        elif d < -1e-6:
            n_over += 1
            assert s == pytest.approx(d, abs=1e-6)
    assert n_over > 50 and n_apart > 50
    for _ in range(200):  # axis-aligned: the largest per-axis gap; coal: their norm
        c, half = rng.uniform(-0.6, 0.6, 3), rng.uniform(0.01, 0.15, 3)
        gaps = np.maximum(lo - (c + half), (c - half) - hi)
        s, d = sep(c, np.eye(3), half, lo, hi), _coal_distance(c, np.eye(3), half, lo, hi)
        assert s == pytest.approx(gaps.max(), abs=1e-12)
        if gaps.max() > 1e-6:
            assert d == pytest.approx(np.linalg.norm(np.maximum(gaps, 0.0)), abs=1e-7)


def _collision_shapes(urdf_path):
    """(link, label) → points sampled inside that <collision> element, in the link frame."""
    rng = np.random.default_rng(0)
    out = defaultdict(list)
    for link in ET.parse(urdf_path).getroot().iter("link"):
        for col in link.findall("collision"):
            shape = next(iter(col.find("geometry")))
            o = col.find("origin")
            xyz = np.array([float(x) for x in (o.get("xyz") if o is not None else "0 0 0").split()])
            rpy = [float(x) for x in (o.get("rpy") if o is not None else "0 0 0").split()]
            if shape.tag == "mesh":
                v = read_stl_vertices(shape.get("filename"))
                # convex combinations of a few vertices: points inside the convex hull
                w = rng.dirichlet(np.ones(4), size=3000)
                pts = np.einsum("kj,kjd->kd", w, v[rng.integers(0, len(v), (3000, 4))])
                pts = np.vstack([v, pts])
                label = shape.get("filename").rsplit("/", 1)[-1]
            elif shape.tag == "cylinder":
                r, h = float(shape.get("radius")), float(shape.get("length"))
                ang, rad = rng.uniform(0, 2 * np.pi, 3000), r * np.sqrt(rng.uniform(0, 1, 3000))
                pts = np.column_stack([rad * np.cos(ang), rad * np.sin(ang),
                                       rng.uniform(-h / 2, h / 2, 3000)])
                label = "cylinder"
            else:
                continue
            out[(link.get("name"), label)].append(pts @ rpy_to_matrix(*rpy).T + xyz)
    return {k: np.vstack(v) for k, v in out.items()}


def test_link_boxes_contain_the_collision_geometry():
    robot = load_robot()
    boxes = robot_link_boxes(robot)
    by_element = defaultdict(list)
    for b in boxes:
        by_element[(b.frame, b.source)].append(b)
    shapes = _collision_shapes(robot.urdf_path)
    skipped = {"base", "support_plate", *robot.description.foot_frames}
    covered = 0
    for (link, label), pts in shapes.items():
        if link in skipped:
            continue
        inside = np.zeros(len(pts), dtype=bool)
        for b in by_element[(link, label)]:
            inside |= b.contains(pts, tol_m=1e-9)
        assert inside.all(), f"{link} {label}: {int((~inside).sum())} points outside its boxes"
        covered += 1
    assert covered == 16   # 14 Go2 leg meshes (hips of the rear legs only) + 2 NERO cylinders
    rng = np.random.default_rng(1)
    r = robot.description.foot_radius_m
    ball = rng.normal(size=(2000, 3))
    ball *= r * rng.uniform(0, 1, (2000, 1)) ** (1 / 3) / np.linalg.norm(ball, axis=1, keepdims=True)
    for b in boxes:
        if b.source == "foot sphere":
            assert b.contains(ball, tol_m=1e-12).all()


def _urdf_geometry_distance(robot, scene, q_all) -> np.ndarray:
    """Least coal distance [m] of the URDF's collision geometry (legs, arm) and of the foot
    spheres from every scene solid, per configuration."""
    m = robot.model
    gm = pin.buildGeomFromUrdf(m, str(robot.urdf_path), pin.GeometryType.COLLISION)
    skip = ("base", "support_plate", *robot.description.foot_frames)
    mine = [i for i, g in enumerate(gm.geometryObjects)
            if not any(g.name.startswith(s + "_") for s in skip)]
    for f in robot.description.foot_frames:
        fid = m.getFrameId(f)
        mine.append(gm.addGeometryObject(pin.GeometryObject(
            f"{f}_sphere", m.frames[fid].parentJoint, fid, m.frames[fid].placement,
            coal.Sphere(robot.description.foot_radius_m))))
    env = [gm.addGeometryObject(pin.GeometryObject(
        f"solid_{s.name}_{k}", 0, 0, pin.SE3(np.eye(3), 0.5 * (lo + hi)), coal.Box(*(hi - lo))))
        for s in scene.surfaces for k, (lo, hi) in enumerate(s.solids_m)]
    for i in mine:
        for e in env:
            gm.addCollisionPair(pin.CollisionPair(i, e))
    gd, d = gm.createData(), m.createData()
    out = []
    for q in q_all:
        pin.computeDistances(m, d, gm, gd, q)
        out.append(min(r.min_distance for r in gd.distanceResults))
    return np.array(out)


@pytest.mark.parametrize("name", ["paper/sticking/2/20", "paper/walking/9/30"])
def test_accepted_candidates_keep_the_urdf_geometry_out_of_the_solids(name):
    task, scene, robot = preset(name), load_scene(), load_robot()
    cands = generate_candidates(task, scene, per_surface=12, seed=11)
    realizer = CandidateRealizer(task, scene)
    own = realizer.link_clearance_m(cands.q)
    exact = _urdf_geometry_distance(robot, scene, cands.q)
    margin = default_config().candidates.clearance_m
    assert np.all(own >= margin)
    assert np.all(exact >= -1e-9), [cands.surface_names[i] for i in cands.surface_index[exact < 0]]
    # the boxes are conservative: never closer than the geometry they contain ...
    assert np.all(own <= exact + 1e-9)
    # ... and the tables' candidates do come close to the margin (the filter is active)
    on_tables = np.array([cands.surface_names[i].startswith("table") for i in cands.surface_index])
    assert own[on_tables].min() < margin + 0.01


def test_the_filter_rejects_exactly_what_is_closer_than_clearance_m():
    """Realization and the check of q agree, at a stricter threshold, on which candidates the
    filter rejects: exactly those whose link clearance is below it."""
    task, scene = preset("paper/sticking/2/20"), load_scene()
    cands = generate_candidates(task, scene, per_surface=20, seed=3)
    base = default_config()
    strict = base.__class__(**{**base.__dict__, "candidates": base.candidates.__class__(
        **{**base.candidates.__dict__, "clearance_m": 0.03})})
    r = CandidateRealizer(task, scene, config=strict)
    assert base.candidates.clearance_m < 0.03
    close = r.link_clearance_m(cands.q) < 0.03
    assert 0 < close.sum() < len(close)
    reason = r.check(cands.q, cands.surface_index)
    np.testing.assert_array_equal(reason == RejectionReason.CLEARANCE, close)
    assert np.all(reason[~close] == RejectionReason.ACCEPTED)
    re = r.realize(cands.theta, cands.surface_index)
    np.testing.assert_array_equal(re.reason, reason)


def test_bad_clearance_input():
    task = preset("paper/sticking/2/20")
    r = CandidateRealizer(task)
    with pytest.raises(CandidateError):
        r.link_clearance_m(np.full(r.robot.nq, np.nan))
    with pytest.raises(CandidateError):
        r.link_clearance_m(np.zeros((2, 5)))
    robot = r.robot
    spec = _core.candidates.ClearanceSpec()
    box = _core.candidates.LinkBoxSpec()
    box.frame, box.axes = "FL_thigh", 2.0 * np.eye(3)
    spec.links = [box]
    from ctcs.candidates.realization import _surface_spec, realizer_settings
    args = (str(robot.urdf_path), robot.nominal_stand, [_surface_spec(s, task, r.config)
                                                         for s in r.scene.surfaces[:1]],
            realizer_settings(r.config, robot), list(robot.description.foot_frames), "ee")
    with pytest.raises(ValueError, match="rotation"):
        _core.candidates.Realizer(*args, spec)
    box.axes, box.frame = np.eye(3), "no_such_frame"
    spec.links = [box]
    with pytest.raises(ValueError, match="unknown frame"):
        _core.candidates.Realizer(*args, spec)


def test_the_twin_sees_the_same_overlaps():
    """MuJoCo's box–box collision of the twin's link boxes and the realizer's separating-axis
    test agree: samples the filter rejects touch a solid in the twin, accepted ones do not."""
    import mujoco

    from ctcs.twin.model import build_twin_model

    task, scene = preset("paper/sticking/2/20"), load_scene()
    r = CandidateRealizer(task, scene)
    si = r.surface_names.index("table_0.20")
    lo, hi = r.theta_bounds(si)
    th = lo + (hi - lo) * np.random.default_rng(4).random((300, 19))
    re = r.realize(th, si, complete=True)
    tm = build_twin_model(r.robot, scene)
    d = tm.make_data()
    deep = overlap = clear = 0
    sep_all = r.link_clearance_m(re.q)
    for q, reason, s in zip(re.q, re.reason, sep_all):
        if reason not in (RejectionReason.ACCEPTED, RejectionReason.CLEARANCE):
            continue
        tm.set_pin_state(d, q)
        mujoco.mj_forward(tm.model, d)
        touching = tm.link_contacts(d) > 0
        if s < -1e-3:       # overlapping by more than a millimetre
            assert touching
            deep += 1
        elif s > 1e-3:      # clear by a millimetre (the boxes' separation bounds the distance)
            assert not touching
            clear += 1
        overlap += reason == RejectionReason.CLEARANCE
    assert deep > 20 and clear > 20 and overlap >= deep


def _pyramid_triangles(length_m: float = 0.3, half_base_m: float = 0.05) -> np.ndarray:
    """A square pyramid along z (apex at z = length): a convex mesh whose box halves are much
    smaller than its one box."""
    h = half_base_m
    base = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])
    apex = np.array([0.0, 0.0, length_m])
    tris = [[base[0], base[2], base[1]], [base[0], base[3], base[2]]]
    tris += [[base[i], base[(i + 1) % 4], apex] for i in range(4)]
    return np.array(tris)


def test_a_mesh_cut_in_two_stays_covered(tmp_path):
    """The two-box fit of a tapering convex mesh contains every point inside the mesh (the cut's
    edge crossings belong to both halves), and an ASCII STL reads as its binary twin."""
    from ctcs.model.clearance import fit_mesh_boxes

    tri = _pyramid_triangles()
    boxes = fit_mesh_boxes(tri)
    assert len(boxes) == 2
    one = np.prod(2 * np.ptp(tri.reshape(-1, 3), axis=0) / 2)
    assert sum(np.prod(2 * b[2]) for b in boxes) < 0.8 * one
    rng = np.random.default_rng(2)
    v = tri.reshape(-1, 3)
    pts = np.einsum("kj,kjd->kd", rng.dirichlet(np.ones(5), size=20000),
                    v[rng.integers(0, len(v), (20000, 5))])
    inside = np.zeros(len(pts), dtype=bool)
    for c, axes, half in boxes:
        inside |= np.all(np.abs((pts - c) @ axes) <= half + 1e-12, axis=1)
    assert inside.all()
    ascii_stl = tmp_path / "pyramid.stl"
    ascii_stl.write_text("solid p\n" + "".join(
        "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in t)
        + "endloop\nendfacet\n" for t in tri) + "endsolid p\n")
    np.testing.assert_allclose(read_stl_vertices(ascii_stl), tri.reshape(-1, 3))
    (tmp_path / "junk.stl").write_bytes(b"\x00" * 10)
    (tmp_path / "bad.stl").write_text("solid b\nvertex 0 zero 0\nendsolid b\n")
    for name in ("junk.stl", "bad.stl"):
        with pytest.raises(ClearanceModelError, match="not a binary or ASCII STL"):
            read_stl_vertices(tmp_path / name)


def test_the_fitted_boxes_are_cached_on_disk(tmp_path, monkeypatch):
    """The boxes read back from the cache equal the fitted ones; a damaged cache file is
    fitted again and rewritten."""
    import ctcs.model.clearance as clearance

    monkeypatch.setenv("CTCS_CACHE_DIR", str(tmp_path))
    robot = load_robot()
    skip = ("base", "support_plate")
    fitted = clearance._fitted_links(str(robot.urdf_path), skip)
    (cache,) = tmp_path.glob("ctcs_link_boxes_*.json")
    assert clearance._fitted_links(str(robot.urdf_path), skip) == fitted
    cache.write_text("{not json")
    assert clearance._fitted_links(str(robot.urdf_path), skip) == fitted
    assert clearance.boxes_from_urdf(robot.urdf_path, skip_links=set(skip)) == fitted
