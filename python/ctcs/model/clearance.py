"""The robot's links as oriented boxes, for clearance from the scene's solids (docs/candidates.md).

Each ``<collision>`` element of the composite URDF (the Go2's convex meshes, the NERO's
cylinders, each in its link's frame) becomes a box that contains it: a primitive's own box, a
mesh's smaller box of the two along its link's axes and along its principal axes, or two such
boxes around the halves of the mesh cut across that box's long axis where they are much
smaller (:func:`fit_mesh_boxes`). A box's separation from another box is exact by
the separating-axis test (cpp/include/ctcs/candidates/clearance.hpp). Three kinds of geometry
are treated apart:

* the feet: the cube around their contact sphere (``feet.radius_m`` of the assembly); they
  stand on the ground and must keep clear of every solid;
* the trunk (``base``): not checked; it lies between the legs and under the plate, which holds
  it off a wall or a table by design (SPEC §1);
* the support plate: not checked; it is the contact.

Units: metres.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ctcs.model.description import BASE_FRAME, PLATE_LINK
from ctcs.model.robot import RobotModel
from ctcs.model.rotations import rpy_to_matrix
from ctcs.paths import cache_dir


class ClearanceModelError(RuntimeError):
    """The URDF's collision geometry cannot be read or fitted."""


@dataclass(frozen=True)
class LinkBox:
    """An oriented box fixed in ``frame``: centre (3,) [m] and axes (3, 3) (columns, a
    rotation) in that frame, half extents (3,) [m] along the axes."""

    frame: str
    centre_m: tuple[float, float, float]
    axes: tuple[tuple[float, float, float], ...]
    half_extents_m: tuple[float, float, float]
    source: str   #: what it covers (mesh file name, "cylinder", "box", "foot sphere")

    def contains(self, points_m: np.ndarray, tol_m: float = 1e-12) -> np.ndarray:
        """(k,) bool: which points (k, 3) in ``frame`` lie in the box (within tol_m)."""
        local = (np.asarray(points_m, dtype=float) - np.array(self.centre_m)) @ np.array(self.axes)
        return np.all(np.abs(local) <= np.array(self.half_extents_m) + tol_m, axis=1)


def read_stl_vertices(path: str | Path) -> np.ndarray:
    """Vertices (3 per triangle, (3k, 3): rows 3i..3i+2 are triangle i) of a binary or ASCII
    STL file [file units]."""
    data = Path(path).read_bytes()
    if len(data) >= 84:
        count = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
        if 84 + 50 * count == len(data):
            rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
            return np.frombuffer(data, dtype=rec, count=count, offset=84)["v"].reshape(-1, 3)
    text = data.decode("ascii", errors="strict") if data.lstrip().startswith(b"solid") else ""
    rows = [ln.split()[1:4] for ln in text.splitlines() if ln.strip().startswith("vertex")]
    try:
        if rows:
            return np.array(rows, dtype=float)
    except ValueError:
        pass
    raise ClearanceModelError(f"{path}: not a binary or ASCII STL file")


def fit_box(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The box (centre (3,), axes (3, 3) columns, half extents (3,)) that contains the points,
    the smaller of the one along their frame's axes and the one along their principal axes."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0 or not np.all(np.isfinite(p)):
        raise ClearanceModelError("fit_box: expected finite points (k, 3)")
    c = p.mean(axis=0)
    pca = np.linalg.svd(p - c, full_matrices=True)[2].T   # columns: principal directions
    if np.linalg.det(pca) < 0:
        pca[:, 2] *= -1.0
    best = None
    for axes in (np.eye(3), pca):
        local = p @ axes
        lo, hi = local.min(axis=0), local.max(axis=0)
        box = (axes @ (0.5 * (lo + hi)), axes, 0.5 * (hi - lo))
        if best is None or _volume(box) < _volume(best):
            best = box
    return best


def _volume(box: tuple[np.ndarray, np.ndarray, np.ndarray]) -> float:
    return float(np.prod(2.0 * box[2]))


def _clip(tri: np.ndarray, u: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Points of the triangles (k, 3, 3) on each side of the plane u·x = s, with the points where
    their edges cross it on both sides: for a convex mesh, the vertices of its two halves."""
    d = tri @ u - s                                  # (k, 3)
    cuts = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        x = d[:, i] * d[:, j] < 0
        w = (d[x, i] / (d[x, i] - d[x, j]))[:, None]
        cuts.append(tri[x, i] + w * (tri[x, j] - tri[x, i]))
    v, dv = tri.reshape(-1, 3), d.reshape(-1)
    c = np.vstack(cuts)
    return np.vstack([v[dv <= 0], c]), np.vstack([v[dv >= 0], c])


def fit_mesh_boxes(triangles: np.ndarray,
                   min_gain: float = 0.8) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Boxes that together contain a convex mesh (triangles (k, 3, 3)): one :func:`fit_box`,
    or two, if cutting the mesh across its principal axis gives halves whose boxes have less
    than ``min_gain`` × the one box's volume (the best of 20 cuts). Each half keeps its edges'
    crossings of the cut, so its box contains that half of the hull."""
    tri = np.asarray(triangles, dtype=float)
    pts = tri.reshape(-1, 3)
    one = fit_box(pts)
    u = one[1][:, int(np.argmax(one[2]))]   # the box's long axis
    t = pts @ u
    best: tuple[float, list] | None = None
    for s in np.linspace(t.min(), t.max(), 22)[1:-1]:
        halves = [fit_box(h) for h in _clip(tri, u, float(s))]
        vol = sum(_volume(h) for h in halves)
        if best is None or vol < best[0]:
            best = (vol, halves)
    if best is not None and best[0] < min_gain * _volume(one):
        return best[1]
    return [one]


def _geometry_points(geom: ET.Element, where: str) -> tuple[np.ndarray, str]:
    """Points of one URDF <geometry> in its element frame whose box contains the shape, and a
    label. Meshes: their triangles' vertices (3 rows per triangle)."""
    shape = next(iter(geom), None)
    if shape is None:
        raise ClearanceModelError(f"{where}: empty <geometry>")
    try:
        if shape.tag == "mesh":
            fn = shape.get("filename", "")
            scale = np.array([float(x) for x in shape.get("scale", "1 1 1").split()])
            return read_stl_vertices(fn) * scale, Path(fn).name
        if shape.tag == "cylinder":   # its bounding box's corners
            r, h = float(shape.get("radius")), 0.5 * float(shape.get("length"))
            return _corners(np.array([r, r, h])), "cylinder"
        if shape.tag == "box":
            return _corners(0.5 * np.array([float(x) for x in shape.get("size").split()])), "box"
        if shape.tag == "sphere":
            return _corners(np.full(3, float(shape.get("radius")))), "sphere"
    except (TypeError, ValueError, OSError) as e:
        raise ClearanceModelError(f"{where}: cannot read <{shape.tag}>: {e}") from e
    raise ClearanceModelError(f"{where}: unsupported geometry <{shape.tag}>")


def _corners(half: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return signs * half


def boxes_from_urdf(urdf_path: str | Path, *, skip_links: set[str]) -> tuple[LinkBox, ...]:
    """Boxes around every <collision> element of the URDF's links (except ``skip_links``):
    one per primitive, one or two per convex mesh (:func:`fit_mesh_boxes`)."""
    root = ET.parse(urdf_path).getroot()
    out = []
    fitted: dict[tuple[bytes, bytes, bytes], list] = {}
    for link in root.iter("link"):
        name = link.get("name", "")
        if name in skip_links:
            continue
        for k, col in enumerate(link.findall("collision")):
            where = f"link '{name}' collision {k}"
            geom = col.find("geometry")
            if geom is None:
                raise ClearanceModelError(f"{where}: no <geometry>")
            pts, label = _geometry_points(geom, where)
            origin = col.find("origin")
            R, xyz = np.eye(3), np.zeros(3)
            if origin is not None:
                xyz = np.array([float(x) for x in origin.get("xyz", "0 0 0").split()])
                R = rpy_to_matrix(*[float(x) for x in origin.get("rpy", "0 0 0").split()])
            if label.endswith(".stl") or label.endswith(".STL"):
                # the Go2 uses each mesh file on two legs: fit it once
                key = (pts.tobytes(), R.tobytes(), xyz.tobytes())
                if key not in fitted:
                    fitted[key] = fit_mesh_boxes((pts @ R.T + xyz).reshape(-1, 3, 3))
                fits = fitted[key]
            else:  # a primitive: its own box, exactly
                fits = [(xyz, R, np.abs(pts[-1]))]
            for c, axes, half in fits:
                out.append(LinkBox(name, tuple(map(float, c)), tuple(map(tuple, axes.tolist())),
                                   tuple(map(float, half)), label))
    return tuple(out)


def _cache_key(urdf_path: str) -> str:
    """Digest of the URDF text and of every mesh file it names (the fit depends on nothing else
    but the skipped links, which are part of the cache file's name)."""
    h = hashlib.sha256(Path(urdf_path).read_bytes())
    for mesh in ET.parse(urdf_path).getroot().iter("mesh"):
        fn = Path(mesh.get("filename", ""))
        h.update(str(fn).encode())
        h.update(fn.read_bytes() if fn.is_file() else b"missing")
    return h.hexdigest()[:16]


def _fitted_links(urdf_path: str, skip: tuple[str, ...]) -> tuple[LinkBox, ...]:
    """:func:`boxes_from_urdf`, cached on disk (``ctcs.paths.cache_dir``): every process of the
    onboard stack needs the same boxes, and fitting them takes ~0.7 s."""
    key = hashlib.sha256("\0".join(skip).encode()).hexdigest()[:8]
    path = cache_dir() / f"ctcs_link_boxes_{_cache_key(urdf_path)}_{key}.json"
    if path.is_file():
        try:
            return tuple(LinkBox(b["frame"], tuple(b["centre_m"]), tuple(map(tuple, b["axes"])),
                                 tuple(b["half_extents_m"]), b["source"])
                         for b in json.loads(path.read_text()))
        except (ValueError, KeyError, TypeError):
            pass   # a damaged cache file is fitted again and rewritten
    boxes = boxes_from_urdf(urdf_path, skip_links=set(skip))
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps([dataclasses.asdict(b) for b in boxes]))
    tmp.replace(path)
    return boxes


@functools.lru_cache(maxsize=4)
def _robot_boxes(urdf_path: str, foot_frames: tuple[str, ...],
                 foot_radius_m: float) -> tuple[LinkBox, ...]:
    links = _fitted_links(urdf_path, tuple(sorted({BASE_FRAME, PLATE_LINK, *foot_frames})))
    eye = tuple(map(tuple, np.eye(3).tolist()))
    feet = tuple(LinkBox(f, (0.0, 0.0, 0.0), eye, (foot_radius_m,) * 3, "foot sphere")
                 for f in foot_frames)
    return links + feet


def robot_link_boxes(robot: RobotModel) -> tuple[LinkBox, ...]:
    """The links of the composite robot as boxes (module docstring), in URDF order, then the
    four foot spheres' cubes."""
    d = robot.description
    return _robot_boxes(str(robot.urdf_path), tuple(d.foot_frames), float(d.foot_radius_m))
