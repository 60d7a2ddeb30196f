"""The default scene (SPEC §2) and validation of bad scene files."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from ctcs.scene import SceneError, default_scene_path, load_scene

SPEC_TABLE = {
    "wall": ("vertical_plane", 0.9, 0.5, "plate_face"),
    **{f"table_{h}": ("horizontal_top", 0.6, 0.35, "plate_edge") for h in ("0.20", "0.24", "0.28", "0.32")},
    **{f"rail_{h}": ("horizontal_bar", 0.5, 0.15, "plate_face") for h in ("0.22", "0.265", "0.31", "0.355")},
}


def test_default_scene_matches_spec():
    s = load_scene()
    assert len(s.surfaces) == 9
    assert set(s.names) == set(SPEC_TABLE)
    assert s.ground_mu == 0.6
    for surf in s.surfaces:
        kind, mu_s, mu_k, point = SPEC_TABLE[surf.name]
        assert (surf.kind, surf.mu_static, surf.mu_kinetic, surf.robot_point) == (kind, mu_s, mu_k, point)
        assert np.linalg.norm(surf.normal) == pytest.approx(1.0)
        # 5 m long, parallel to world x.
        xs = surf.polygon_m[:, 0]
        assert xs.max() - xs.min() == pytest.approx(5.0)
        # polygon lies in the plane and p_Π is inside A_Π
        for v in surf.polygon_m:
            assert surf.signed_distance_m(v) == pytest.approx(0.0, abs=1e-12)
        assert surf.contains(surf.point_m)
        if surf.kind != "vertical_plane":
            h = float(surf.name.split("_")[1])
            assert surf.point_m[2] == pytest.approx(h)
    wall = s.surface("wall")
    zs = wall.polygon_m[:, 2]
    assert (zs.min(), zs.max()) == pytest.approx((0.05, 1.0))
    np.testing.assert_allclose(wall.normal, [0, -1, 0])


def test_surfaces_are_on_the_left_of_their_stance_point():
    for surf in load_scene().surfaces:
        assert surf.signed_distance_m(surf.stance_point_m) > 0 or surf.kind == "horizontal_top"
        assert surf.point_m[1] > surf.stance_point_m[1]
        assert surf.stance_point_m[2] == 0.0


def test_contains_and_frozen():
    wall = load_scene().surface("wall")
    assert wall.contains([1.5, 0.2, 0.3])
    assert not wall.contains([1.5, 0.2, 1.2])
    assert not wall.contains([0.4, 0.2, 0.3])
    assert not wall.contains([0.52, 0.2, 0.3], margin_m=0.05)
    with pytest.raises(ValueError):
        wall.normal[0] = 1.0
    with pytest.raises(AttributeError):
        wall.mu_static = 2.0  # type: ignore[misc]


def test_solids_lie_behind_their_faces():
    """Each surface's body: its face is a face of its first box, the box lies on the far side
    of the face (away from the robot), and nothing of it is in front of the plane."""
    sc = load_scene()
    for surf in sc.surfaces:
        (lo, hi), *rest = surf.solids_m
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])
        d = [surf.signed_distance_m(c) for c in corners]
        assert max(d) == pytest.approx(0.0, abs=1e-12) and min(d) < -0.02
        for v in surf.polygon_m:  # the usable region is on the box's face
            assert np.all(v >= lo - 1e-12) and np.all(v <= hi + 1e-12)
        if surf.kind == "horizontal_top":
            (plo, phi), = rest   # the pedestal: under the top, set back from the near edge
            assert phi[2] == pytest.approx(lo[2]) and plo[2] == 0.0
            assert plo[1] - lo[1] == pytest.approx(0.25)
        else:
            assert rest == []
    wall = sc.surface("wall")
    assert wall.solids_m[0][0][2] == 0.0 and wall.solids_m[0][1][1] - 0.2 == pytest.approx(0.10)


def test_unknown_surface_name():
    with pytest.raises(KeyError, match="unknown surface 'nope'"):
        load_scene().surface("nope")


def _write(tmp_path, mutate):
    raw = yaml.safe_load(default_scene_path().read_text())
    mutate(raw)
    p = tmp_path / "scene.yaml"
    p.write_text(yaml.safe_dump(raw))
    return p


@pytest.mark.parametrize("mutate,needle", [
    (lambda r: r["surfaces"][0].pop("mu_static"), r"surfaces\[0\] \(wall\)\.mu_static: missing key"),
    (lambda r: r["surfaces"][1].__setitem__("mu_static", -0.1), r"surfaces\[1\] \(table_0\.20\)\.mu_static"),
    (lambda r: r["surfaces"][1].__setitem__("mu_kinetic", 0.9), r"mu_kinetic: must not exceed"),
    (lambda r: r["surfaces"][0].__setitem__("normal", [0, -2, 0]), r"\(wall\)\.normal: must be a unit"),
    (lambda r: r["surfaces"][0].__setitem__("normal", [0, 1, 0]), r"\(wall\)\.normal"),
    (lambda r: r["surfaces"][1].__setitem__("normal", [0, -1, 0]), r"\(table_0\.20\)\.normal"),
    (lambda r: r["surfaces"][2].__setitem__("robot_point", "plate_corner"), r"robot_point: unknown plate point"),
    (lambda r: r["surfaces"][2].__setitem__("kind", "cylinder"), r"kind: unknown kind"),
    (lambda r: r["surfaces"][3].__setitem__("height_m", float("nan")), r"height_m: expected a finite"),
    (lambda r: r["surfaces"][3].__setitem__("colour", "red"), r"unknown key"),
    (lambda r: r["surfaces"][4].__setitem__("name", "wall"), r"duplicate name"),
    (lambda r: r["ground"].pop("mu"), r"ground\.mu: missing key"),
    (lambda r: r["layout"].__setitem__("stance_x_m", 9.0), r"layout\.stance_x_m"),
    (lambda r: r.__setitem__("schema", "ctcs.scene/9"), r"schema: unsupported"),
    (lambda r: r.pop("solids"), r"scene\.solids: missing key"),
    (lambda r: r["solids"].__setitem__("wall_thickness_m", 0.0), r"solids\.wall_thickness_m: must be > 0"),
    (lambda r: r["solids"].__setitem__("table_legs_m", 0.1), r"solids: unknown key"),
])
def test_bad_scene_names_the_key(tmp_path, mutate, needle):
    with pytest.raises(SceneError, match=needle):
        load_scene(_write(tmp_path, mutate))


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(SceneError, match="not found"):
        load_scene(tmp_path / "none.yaml")
    p = tmp_path / "bad.yaml"
    p.write_text("surfaces: [\n")
    with pytest.raises(SceneError, match="not valid YAML"):
        load_scene(p)
