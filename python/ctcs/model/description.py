"""Robot description: the assembly file (configs/robot/assembly.yaml) and the composite URDF.

The Go2 URDF is found at run time inside the installed ``example-robot-data`` distribution
(never copied into this repository); the NERO arm URDF is the project's own
(``configs/robot/nero.urdf``). :func:`composite_urdf_path` merges both with the support
plate into one URDF file in the cache; Pinocchio (Python and C++) and the MuJoCo twin load
that same file, so there is exactly one description of the robot.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ctcs.paths import cache_dir, configs_dir

#: Names of the frames the rest of the project relies on.
EE_FRAME = "ee"
PLATE_LINK = "support_plate"
PLATE_FACE_FRAME = "plate_face"
PLATE_EDGE_FRAME = "plate_edge"
BASE_FRAME = "base"
ROBOT_POINTS = (PLATE_FACE_FRAME, PLATE_EDGE_FRAME)


class AssemblyError(ValueError):
    """The assembly file is malformed; the message names the offending key."""


@dataclass(frozen=True)
class ArmMount:
    urdf_path: Path
    parent_link: str
    mount_xyz_m: tuple[float, float, float]
    mount_rpy_rad: tuple[float, float, float]
    ee_parent_link: str
    ee_xyz_m: tuple[float, float, float]


@dataclass(frozen=True)
class PlateSpec:
    parent_link: str
    size_m: tuple[float, float, float]        #: box extent along base x, y, z [m]
    centre_xyz_m: tuple[float, float, float]  #: plate centre in the base frame [m]
    mass_kg: float
    face_offset_m: tuple[float, float, float]  #: plate_face relative to the centre [m]
    edge_offset_m: tuple[float, float, float]  #: plate_edge relative to the centre [m]

    def inertia_kgm2(self) -> tuple[float, float, float]:
        """Principal inertia (ixx, iyy, izz) [kg·m²] of the solid box about its centre."""
        a, b, c = self.size_m
        m = self.mass_kg
        return (m * (b * b + c * c) / 12.0, m * (a * a + c * c) / 12.0, m * (a * a + b * b) / 12.0)


@dataclass(frozen=True)
class RobotDescription:
    """Everything needed to build the composite robot; loaded by :func:`load_description`."""

    source_path: Path
    go2_urdf_path: Path
    package_share_dir: Path  #: directory that resolves ``package://`` URIs of the Go2 URDF
    base_link: str
    arm: ArmMount
    plate: PlateSpec
    foot_frames: tuple[str, str, str, str]  #: tree names FL, FR, RL, RR
    foot_radius_m: float

    def composite_urdf(self) -> str:
        """The composite URDF text (Go2 + NERO + plate + named frames)."""
        return _assemble(self)


def default_assembly_path() -> Path:
    return configs_dir() / "robot" / "assembly.yaml"


def _vec3(d: dict[str, Any], key: str, where: str) -> tuple[float, float, float]:
    v = _req(d, key, where)
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError) as e:
        raise AssemblyError(f"{where}.{key}: expected 3 numbers, got {v!r}") from e
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise AssemblyError(f"{where}.{key}: expected 3 finite numbers, got {v!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _req(d: dict[str, Any], key: str, where: str) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise AssemblyError(f"{where}.{key}: missing key")
    return d[key]


def _go2_urdf(distribution: str, relative: str) -> tuple[Path, Path]:
    """Locate the Go2 URDF inside an installed distribution; returns (urdf, share dir)."""
    try:
        files = importlib.metadata.files(distribution) or []
    except importlib.metadata.PackageNotFoundError as e:
        raise AssemblyError(f"go2.distribution: '{distribution}' is not installed") from e
    for f in files:
        if str(f).replace("\\", "/").endswith(relative):
            urdf = Path(str(f.locate())).resolve()
            # package://<distribution-share-name>/<relative> resolves against the share dir.
            share_dir = urdf.parents[len(Path(relative).parts)]
            return urdf, share_dir
    raise AssemblyError(f"go2.urdf: '{relative}' not found in distribution '{distribution}'")


def load_description(path: str | Path | None = None) -> RobotDescription:
    """Read and validate the assembly file (default: configs/robot/assembly.yaml)."""
    p = Path(path) if path is not None else default_assembly_path()
    try:
        raw = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise AssemblyError(f"{p}: not valid YAML ({e})") from e
    if not isinstance(raw, dict):
        raise AssemblyError(f"{p}: expected a mapping at top level")
    go2 = _req(raw, "go2", "assembly")
    urdf, share = _go2_urdf(str(_req(go2, "distribution", "go2")), str(_req(go2, "urdf", "go2")))
    arm = _req(raw, "arm", "assembly")
    arm_urdf = (p.parent / str(_req(arm, "urdf", "arm"))).resolve()
    if not arm_urdf.is_file():
        raise AssemblyError(f"arm.urdf: file not found: {arm_urdf}")
    plate = _req(raw, "plate", "assembly")
    mass = float(_req(plate, "mass_kg", "plate"))
    size = _vec3(plate, "size_m", "plate")
    if not (mass > 0 and math.isfinite(mass)):
        raise AssemblyError(f"plate.mass_kg: must be > 0, got {mass}")
    if min(size) <= 0:
        raise AssemblyError(f"plate.size_m: every extent must be > 0, got {size}")
    feet = _req(raw, "feet", "assembly")
    frames = tuple(str(f) for f in _req(feet, "frames", "feet"))
    if len(frames) != 4:
        raise AssemblyError(f"feet.frames: expected 4 foot frames, got {frames}")
    radius = float(_req(feet, "radius_m", "feet"))
    if not radius > 0:
        raise AssemblyError(f"feet.radius_m: must be > 0, got {radius}")
    return RobotDescription(
        source_path=p.resolve(),
        go2_urdf_path=urdf,
        package_share_dir=share,
        base_link=str(_req(go2, "base_link", "go2")),
        arm=ArmMount(
            urdf_path=arm_urdf,
            parent_link=str(_req(arm, "parent_link", "arm")),
            mount_xyz_m=_vec3(arm, "mount_xyz_m", "arm"),
            mount_rpy_rad=_vec3(arm, "mount_rpy_rad", "arm"),
            ee_parent_link=str(_req(arm, "ee_parent_link", "arm")),
            ee_xyz_m=_vec3(arm, "ee_xyz_m", "arm"),
        ),
        plate=PlateSpec(
            parent_link=str(_req(plate, "parent_link", "plate")),
            size_m=size,
            centre_xyz_m=_vec3(plate, "centre_xyz_m", "plate"),
            mass_kg=mass,
            face_offset_m=_vec3(plate, "face_offset_m", "plate"),
            edge_offset_m=_vec3(plate, "edge_offset_m", "plate"),
        ),
        foot_frames=frames,  # type: ignore[arg-type]
        foot_radius_m=radius,
    )


def _fmt(v: tuple[float, ...] | list[float]) -> str:
    return " ".join(repr(float(x)) for x in v)


def _fixed_joint(name: str, parent: str, child: str, xyz, rpy=(0.0, 0.0, 0.0)) -> ET.Element:
    j = ET.Element("joint", name=name, type="fixed")
    ET.SubElement(j, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    return j


def _assemble(d: RobotDescription) -> str:
    go2 = ET.parse(d.go2_urdf_path).getroot()
    go2.set("name", "ctcs_go2_nero")
    # Resolve package:// URIs so the file is self-contained for any consumer.
    for mesh in go2.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn.startswith("package://"):
            mesh.set("filename", str(d.package_share_dir / fn[len("package://"):]))
    links = {link.get("name") for link in go2.iter("link")}
    for needed, key in ((d.base_link, "go2.base_link"), (d.arm.parent_link, "arm.parent_link"),
                        (d.plate.parent_link, "plate.parent_link")):
        if needed not in links:
            raise AssemblyError(f"{key}: link '{needed}' is not in the Go2 URDF")

    arm = ET.parse(d.arm.urdf_path).getroot()
    arm_links = [e for e in arm if e.tag == "link"]
    arm_root = arm_links[0].get("name")
    if d.arm.ee_parent_link not in {e.get("name") for e in arm_links}:
        raise AssemblyError(f"arm.ee_parent_link: link '{d.arm.ee_parent_link}' not in the arm URDF")
    go2.append(_fixed_joint("nero_mount_joint", d.arm.parent_link, arm_root,
                            d.arm.mount_xyz_m, d.arm.mount_rpy_rad))
    for e in arm:
        if e.tag in ("link", "joint"):
            go2.append(e)
    go2.append(ET.Element("link", name=EE_FRAME))
    go2.append(_fixed_joint("ee_joint", d.arm.ee_parent_link, EE_FRAME, d.arm.ee_xyz_m))

    # Support plate: a solid box (brackets lumped in), with collision and visual boxes.
    pl = d.plate
    plate = ET.Element("link", name=PLATE_LINK)
    inertial = ET.SubElement(plate, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(pl.mass_kg))
    ixx, iyy, izz = pl.inertia_kgm2()
    ET.SubElement(inertial, "inertia", ixx=repr(ixx), ixy="0", ixz="0", iyy=repr(iyy), iyz="0",
                  izz=repr(izz))
    for tag in ("visual", "collision"):
        g = ET.SubElement(plate, tag)
        ET.SubElement(g, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(ET.SubElement(g, "geometry"), "box", size=_fmt(pl.size_m))
    go2.append(plate)
    go2.append(_fixed_joint("support_plate_joint", pl.parent_link, PLATE_LINK, pl.centre_xyz_m))
    # plate_face: z along the outward normal (+y of the base); plate_edge: z pointing down.
    go2.append(ET.Element("link", name=PLATE_FACE_FRAME))
    go2.append(_fixed_joint("plate_face_joint", PLATE_LINK, PLATE_FACE_FRAME, pl.face_offset_m,
                            (-math.pi / 2, 0.0, 0.0)))
    go2.append(ET.Element("link", name=PLATE_EDGE_FRAME))
    go2.append(_fixed_joint("plate_edge_joint", PLATE_LINK, PLATE_EDGE_FRAME, pl.edge_offset_m,
                            (math.pi, 0.0, 0.0)))
    ET.indent(go2)
    header = ("<?xml version=\"1.0\"?>\n<!-- Generated by ctcs.model.description from "
              f"{d.source_path.name}; do not edit. -->\n")
    return header + ET.tostring(go2, encoding="unicode") + "\n"


def composite_urdf_path(description: RobotDescription | None = None) -> Path:
    """Write the composite URDF into the cache (content-addressed) and return its path."""
    d = description if description is not None else load_description()
    text = d.composite_urdf()
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = cache_dir() / f"ctcs_robot_{digest}.urdf"
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_suffix(f".tmp{np.random.randint(1 << 30)}")
        tmp.write_text(text)
        tmp.replace(path)
    return path
