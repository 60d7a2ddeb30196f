"""Scene files (configs/scenes/*.yaml) → frozen, validated :class:`Scene`.

A surface Π = (p_Π, n_Π, A_Π, μ_s, μ_k, robot point): p_Π a reference point on the
surface [m], n_Π the unit normal pointing toward the robot, A_Π the usable region as a
convex polygon in the surface plane (world frame, (k, 3) [m]). Every lane also has a
*support frame*: origin at its nominal stance point on the ground, x along the surface,
z up, the surface on the robot's left (+y).

Kinds (what the file gives → what is derived):

* ``vertical_plane`` (wall): face at ``offset_m`` along +y of the stance point, usable
  from ``bottom_m`` to ``top_m`` above the ground; normal horizontal, toward the robot.
* ``horizontal_top`` (table): top at ``height_m``, near edge at ``offset_m``, usable
  ``depth_m`` deep; normal up.
* ``horizontal_bar`` (rail): vertical face at ``offset_m``, ``face_height_m`` tall
  centred on ``height_m``; normal horizontal, toward the robot.

Solids. Each surface is the face of a body the robot must not pass through:
:attr:`Surface.solids_m` gives it as axis-aligned boxes, from the file's ``solids`` block
(one set of sizes for the scene): a wall is a slab ``wall_thickness_m`` thick behind its face,
from the ground to its top; a table is its top (``table_top_thickness_m`` thick, over the
usable region) on a pedestal that starts ``table_pedestal_setback_m`` behind the near edge (the
feet fit under the overhang); a rail is a bar of square section (``face_height_m``). The twin
collides with these boxes and the candidates keep their links clear of them (docs/candidates.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ctcs.model.description import ROBOT_POINTS
from ctcs.paths import configs_dir

SCENE_SCHEMA = "ctcs.scene/1"
SURFACE_KINDS = ("vertical_plane", "horizontal_top", "horizontal_bar")
#: Keys of the scene's ``solids`` block [m].
SOLID_KEYS = ("wall_thickness_m", "table_top_thickness_m", "table_pedestal_setback_m")
_KIND_KEYS = {
    "vertical_plane": ("bottom_m", "top_m"),
    "horizontal_top": ("height_m", "depth_m"),
    "horizontal_bar": ("height_m", "face_height_m"),
}
_NORMAL_TOL = 1e-9


class SceneError(ValueError):
    """A scene file is malformed; the message names the offending key."""


def _arr(x: Any, shape: tuple[int, ...]) -> np.ndarray:
    a = np.array(x, dtype=float)
    a.setflags(write=False)
    assert a.shape == shape
    return a


@dataclass(frozen=True, eq=False)
class Surface:
    """One planar support surface; arrays are read-only."""

    name: str
    kind: str
    normal: np.ndarray          #: n_Π (3,), unit, toward the robot
    point_m: np.ndarray         #: p_Π (3,) [m], a point of the surface plane (polygon centre)
    polygon_m: np.ndarray       #: A_Π vertices (k, 3) [m], counter-clockwise about n_Π
    mu_static: float            #: μ_s, static friction coefficient
    mu_kinetic: float           #: μ_k, kinetic friction coefficient (μ_k ≤ μ_s)
    robot_point: str            #: "plate_face" or "plate_edge"
    stance_point_m: np.ndarray  #: support frame origin (3,) [m], on the ground
    params: dict[str, float]    #: the kind's size parameters from the file [m]
    #: the body behind the face as axis-aligned boxes ((lower (3,), upper (3,)) [m], world):
    #: the surface's own box first (wall slab, table top, rail bar), then a table's pedestal
    solids_m: tuple[tuple[np.ndarray, np.ndarray], ...] = ()

    @property
    def support_rotation(self) -> np.ndarray:
        """World rotation of the support frame (3, 3): x along the surface (world x), z up."""
        return np.eye(3)

    @property
    def tangents(self) -> np.ndarray:
        """Two unit tangent directions (2, 3) spanning the surface plane (first: along x)."""
        t1 = np.array([1.0, 0.0, 0.0])
        t2 = np.cross(self.normal, t1)
        return np.stack([t1, t2 / np.linalg.norm(t2)])

    def signed_distance_m(self, p_m: np.ndarray) -> float:
        """n_Π·(p − p_Π) [m]: zero on the plane, positive on the robot's side."""
        return float(self.normal @ (np.asarray(p_m, dtype=float) - self.point_m))

    def contains(self, p_m: np.ndarray, margin_m: float = 0.0) -> bool:
        """Whether the projection of p onto the plane lies in A_Π shrunk by margin_m [m]."""
        p = np.asarray(p_m, dtype=float)
        k = len(self.polygon_m)
        for i in range(k):
            a, b = self.polygon_m[i], self.polygon_m[(i + 1) % k]
            inward = np.cross(self.normal, b - a)
            inward /= np.linalg.norm(inward)
            if inward @ (p - a) < margin_m:
                return False
        return True


@dataclass(frozen=True, eq=False)
class Scene:
    name: str
    ground_mu: float                 #: μ_g, foot–ground friction
    surfaces: tuple[Surface, ...]
    x_start_m: float
    length_m: float
    source_path: Path | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.surfaces)

    def surface(self, name: str) -> Surface:
        for s in self.surfaces:
            if s.name == name:
                return s
        raise KeyError(f"unknown surface '{name}' (scene '{self.name}' has {', '.join(self.names)})")


def default_scene_path() -> Path:
    return configs_dir() / "scenes" / "default.yaml"


def _req(d: Any, key: str, where: str) -> Any:
    if not isinstance(d, dict):
        raise SceneError(f"{where}: expected a mapping")
    if key not in d:
        raise SceneError(f"{where}.{key}: missing key")
    return d[key]


def _num(d: Any, key: str, where: str, *, lo: float | None = None, positive: bool = False) -> float:
    v = _req(d, key, where)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SceneError(f"{where}.{key}: expected a finite number, got {v!r}")
    if positive and not v > 0:
        raise SceneError(f"{where}.{key}: must be > 0, got {v}")
    if lo is not None and v < lo:
        raise SceneError(f"{where}.{key}: must be >= {lo}, got {v}")
    return float(v)


def _rect(centre: np.ndarray, u: np.ndarray, half_u: float, w: np.ndarray, half_w: float,
          normal: np.ndarray) -> np.ndarray:
    corners = [centre + su * half_u * u + sw * half_w * w
               for su, sw in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    poly = np.array(corners)
    # Order counter-clockwise about the normal.
    if np.cross(poly[1] - poly[0], poly[2] - poly[1]) @ normal < 0:
        poly = poly[::-1].copy()
    return poly


def _solids(kind: str, poly: np.ndarray, normal: np.ndarray, params: dict[str, float],
            sizes: dict[str, float]) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """The surface's body as axis-aligned boxes (module docstring, "Solids")."""
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    if kind == "horizontal_top":
        h = params["height_m"]
        top = (np.array([lo[0], lo[1], h - sizes["table_top_thickness_m"]]),
               np.array([hi[0], hi[1], h]))
        pedestal = (np.array([lo[0], lo[1] + sizes["table_pedestal_setback_m"], 0.0]),
                    np.array([hi[0], hi[1], h - sizes["table_top_thickness_m"]]))
        boxes = [top] if pedestal[0][1] >= pedestal[1][1] else [top, pedestal]
    else:  # the normal is −y (checked by the caller): the body lies at larger y than the face
        axis = int(np.argmax(np.abs(normal)))
        depth = (sizes["wall_thickness_m"] if kind == "vertical_plane" else params["face_height_m"])
        face = float(poly[0, axis])
        lo, hi = lo.copy(), hi.copy()
        lo[axis], hi[axis] = sorted((face, face - math.copysign(depth, normal[axis])))
        if kind == "vertical_plane":
            lo[2] = 0.0
        boxes = [(lo, hi)]
    return tuple((_arr(a, (3,)), _arr(b, (3,))) for a, b in boxes)


def _surface(raw: Any, i: int, layout: dict[str, float], sizes: dict[str, float]) -> Surface:
    where = f"surfaces[{i}]"
    name = str(_req(raw, "name", where))
    where = f"surfaces[{i}] ({name})"
    kind = _req(raw, "kind", where)
    if kind not in SURFACE_KINDS:
        raise SceneError(f"{where}.kind: unknown kind {kind!r} (expected one of {SURFACE_KINDS})")
    n_raw = _req(raw, "normal", where)
    try:
        n = np.array(n_raw, dtype=float)
    except (TypeError, ValueError) as e:
        raise SceneError(f"{where}.normal: expected 3 numbers, got {n_raw!r}") from e
    if n.shape != (3,) or not np.all(np.isfinite(n)):
        raise SceneError(f"{where}.normal: expected 3 finite numbers, got {n_raw!r}")
    if abs(np.linalg.norm(n) - 1.0) > _NORMAL_TOL:
        raise SceneError(f"{where}.normal: must be a unit vector, |n| = {np.linalg.norm(n):.6g}")
    horizontal_normal = abs(n[2]) < _NORMAL_TOL and abs(n[0]) < _NORMAL_TOL
    if kind == "horizontal_top" and not np.allclose(n, [0, 0, 1], atol=_NORMAL_TOL):
        raise SceneError(f"{where}.normal: a horizontal_top must have normal [0, 0, 1]")
    if kind != "horizontal_top" and not (horizontal_normal and n[1] < 0):
        raise SceneError(f"{where}.normal: a {kind} left of the robot must face it: [0, -1, 0]")
    mu_s = _num(raw, "mu_static", where, lo=0.0)
    mu_k = _num(raw, "mu_kinetic", where, lo=0.0)
    if mu_k > mu_s:
        raise SceneError(f"{where}.mu_kinetic: must not exceed mu_static ({mu_k} > {mu_s})")
    robot_point = _req(raw, "robot_point", where)
    if robot_point not in ROBOT_POINTS:
        raise SceneError(f"{where}.robot_point: unknown plate point {robot_point!r} "
                         f"(expected one of {ROBOT_POINTS})")
    lane_y = _num(raw, "lane_y_m", where)
    offset = _num(raw, "offset_m", where, positive=True)
    params = {k: _num(raw, k, where, positive=True) for k in _KIND_KEYS[kind]}
    params["offset_m"] = offset
    extra = set(raw) - {"name", "kind", "normal", "mu_static", "mu_kinetic", "robot_point",
                        "lane_y_m", "offset_m", *_KIND_KEYS[kind]}
    if extra:
        raise SceneError(f"{where}: unknown key(s) {sorted(extra)}")

    x0, length, xs = layout["x_start_m"], layout["length_m"], layout["stance_x_m"]
    cx = x0 + 0.5 * length
    ex = np.array([1.0, 0.0, 0.0])
    if kind == "vertical_plane":
        lo, hi = params["bottom_m"], params["top_m"]
        if hi <= lo:
            raise SceneError(f"{where}.top_m: must exceed bottom_m ({hi} <= {lo})")
        centre = np.array([cx, lane_y + offset, 0.5 * (lo + hi)])
        poly = _rect(centre, ex, 0.5 * length, np.array([0.0, 0, 1]), 0.5 * (hi - lo), n)
    elif kind == "horizontal_top":
        h, depth = params["height_m"], params["depth_m"]
        centre = np.array([cx, lane_y + offset + 0.5 * depth, h])
        poly = _rect(centre, ex, 0.5 * length, np.array([0.0, 1, 0]), 0.5 * depth, n)
    else:
        h, fh = params["height_m"], params["face_height_m"]
        centre = np.array([cx, lane_y + offset, h])
        poly = _rect(centre, ex, 0.5 * length, np.array([0.0, 0, 1]), 0.5 * fh, n)
    if not (x0 <= xs <= x0 + length):
        raise SceneError(f"layout.stance_x_m: {xs} is outside the surfaces [{x0}, {x0 + length}]")
    return Surface(
        name=name, kind=kind, normal=_arr(n, (3,)), point_m=_arr(centre, (3,)),
        polygon_m=_arr(poly, (4, 3)), mu_static=mu_s, mu_kinetic=mu_k, robot_point=robot_point,
        stance_point_m=_arr([xs, lane_y, 0.0], (3,)), params=params,
        solids_m=_solids(kind, poly, n, params, sizes),
    )


def load_scene(path: str | Path | None = None) -> Scene:
    """Load and validate a scene file (default: the embedded configs/scenes/default.yaml).

    Raises :class:`SceneError` naming the offending key."""
    p = Path(path) if path is not None else default_scene_path()
    if not p.is_file():
        raise SceneError(f"scene file not found: {p}")
    try:
        raw = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise SceneError(f"{p}: not valid YAML ({e})") from e
    if not isinstance(raw, dict):
        raise SceneError(f"{p}: expected a mapping at top level")
    schema = raw.get("schema", SCENE_SCHEMA)
    if schema != SCENE_SCHEMA:
        raise SceneError(f"schema: unsupported {schema!r} (this ctcs reads {SCENE_SCHEMA!r})")
    ground = _req(raw, "ground", "scene")
    ground_mu = _num(ground, "mu", "ground", positive=True)
    lay = _req(raw, "layout", "scene")
    layout = {k: _num(lay, k, "layout") for k in ("x_start_m", "length_m", "stance_x_m")}
    if layout["length_m"] <= 0:
        raise SceneError(f"layout.length_m: must be > 0, got {layout['length_m']}")
    sol = _req(raw, "solids", "scene")
    sizes = {k: _num(sol, k, "solids", positive=True) for k in SOLID_KEYS}
    extra = set(sol) - set(SOLID_KEYS)
    if extra:
        raise SceneError(f"solids: unknown key(s) {sorted(extra)}")
    raw_surfaces = _req(raw, "surfaces", "scene")
    if not isinstance(raw_surfaces, list) or not raw_surfaces:
        raise SceneError("scene.surfaces: expected a non-empty list")
    surfaces = tuple(_surface(s, i, layout, sizes) for i, s in enumerate(raw_surfaces))
    names = [s.name for s in surfaces]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise SceneError(f"surfaces: duplicate name(s) {sorted(dup)}")
    return Scene(name=str(raw.get("name", p.stem)), ground_mu=ground_mu, surfaces=surfaces,
                 x_start_m=layout["x_start_m"], length_m=layout["length_m"], source_path=p)
