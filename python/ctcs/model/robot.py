"""The composite robot on Pinocchio (Python): model, frames, nominal stand.

The C++ twin of this class is ``ctcs._core.RobotModel``; both load the same composite URDF
(:func:`ctcs.model.description.composite_urdf_path`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

from ctcs.model.description import (
    BASE_FRAME,
    EE_FRAME,
    PLATE_EDGE_FRAME,
    PLATE_FACE_FRAME,
    RobotDescription,
    composite_urdf_path,
    load_description,
)
from ctcs.model.joint_order import NERO_JOINTS, JointOrder

NQ = 26  #: configuration size: base position (3) + quaternion xyzw (4) + 19 joints
NV = 25  #: velocity size: base twist (6) + 19 joints


@dataclass
class RobotModel:
    """Constant Pinocchio model plus a scratch data (``data``); not thread safe."""

    description: RobotDescription
    urdf_path: Path
    model: pin.Model
    data: pin.Data = field(repr=False)
    joint_order: JointOrder
    foot_frame_ids: tuple[int, int, int, int]
    ee_frame_id: int
    plate_face_frame_id: int
    plate_edge_frame_id: int
    base_frame_id: int

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def total_mass_kg(self) -> float:
        return float(sum(i.mass for i in self.model.inertias))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names with DoF in model order, root_joint first."""
        return tuple(self.model.names[1:])

    @property
    def frame_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.model.frames)

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise KeyError(f"unknown frame '{name}'")
        return int(self.model.getFrameId(name))

    def check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise ValueError(f"q must have shape ({self.nq},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("q contains NaN or inf")
        return q

    def frame_position(self, q: np.ndarray, frame: str | int) -> np.ndarray:
        """World position (3,) [m] of a frame at configuration q (nq,)."""
        fid = self.frame_id(frame) if isinstance(frame, str) else frame
        pin.forwardKinematics(self.model, self.data, self.check_q(q))
        return pin.updateFramePlacement(self.model, self.data, fid).translation.copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Generalized gravity g(q) (nv,) [N, N·m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.check_q(q)).copy()

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A random configuration within joint limits; base position in [-1, 1]³ m, base
        orientation uniform on SO(3)."""
        lo = self.model.lowerPositionLimit[7:]
        hi = self.model.upperPositionLimit[7:]
        q = np.empty(self.nq)
        q[0:3] = rng.uniform(-1.0, 1.0, 3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        q[7:] = rng.uniform(lo, hi)
        return q

    @functools.cached_property
    def nominal_stand(self) -> np.ndarray:
        """q0: the nominal stand at the world origin, feet on the ground (nq,)."""
        raw = yaml.safe_load(self.description.source_path.read_text())["nominal_stand"]
        q = pin.neutral(self.model)
        for leg, angles in raw["leg_hip_thigh_calf_rad"].items():
            for j, a in zip(("hip", "thigh", "calf"), angles):
                q[self.q_index(f"{leg}_{j}_joint")] = float(a)
        for i, a in enumerate(raw["arm_rad"]):
            q[self.q_index(f"nero_joint{i + 1}")] = float(a)
        foot_z = [self.frame_position(q, f)[2] for f in self.foot_frame_ids]
        q[2] = -min(foot_z) + self.description.foot_radius_m
        return q

    @functools.cached_property
    def arm_q_indices(self) -> np.ndarray:
        """Indices into q of the NERO joints J1..J7 (7,)."""
        return np.array([self.q_index(n) for n in NERO_JOINTS], dtype=int)

    @functools.cached_property
    def arm_v_indices(self) -> np.ndarray:
        """Indices into v of the NERO joints J1..J7 (7,)."""
        return np.array([self.v_index(n) for n in NERO_JOINTS], dtype=int)

    def q_index(self, joint: str) -> int:
        """Index into q of a 1-DoF joint."""
        if not self.model.existJointName(joint):
            raise KeyError(f"unknown joint '{joint}'")
        return int(self.model.joints[self.model.getJointId(joint)].idx_q)

    def v_index(self, joint: str) -> int:
        """Index into v of a 1-DoF joint."""
        if not self.model.existJointName(joint):
            raise KeyError(f"unknown joint '{joint}'")
        return int(self.model.joints[self.model.getJointId(joint)].idx_v)


def build_robot(description: RobotDescription | None = None) -> RobotModel:
    d = description if description is not None else load_description()
    path = composite_urdf_path(d)
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    if model.nq != NQ or model.nv != NV:
        raise RuntimeError(f"composite model has nq={model.nq}, nv={model.nv}; expected {NQ}, {NV}")

    def fid(name: str) -> int:
        if not model.existFrame(name):
            raise RuntimeError(f"composite model lacks frame '{name}'")
        return int(model.getFrameId(name))

    return RobotModel(
        description=d,
        urdf_path=path,
        model=model,
        data=model.createData(),
        joint_order=JointOrder(tuple(model.names[2:])),
        foot_frame_ids=tuple(fid(f) for f in d.foot_frames),  # type: ignore[arg-type]
        ee_frame_id=fid(EE_FRAME),
        plate_face_frame_id=fid(PLATE_FACE_FRAME),
        plate_edge_frame_id=fid(PLATE_EDGE_FRAME),
        base_frame_id=fid(BASE_FRAME),
    )


@functools.lru_cache(maxsize=1)
def load_robot() -> RobotModel:
    """The default composite robot (configs/robot/assembly.yaml), built once per process."""
    return build_robot()


def load_core_model(robot: RobotModel | None = None):
    """The C++ model (``ctcs._core.RobotModel``) built from the same composite URDF."""
    from ctcs import _core

    r = robot if robot is not None else load_robot()
    return _core.RobotModel(str(r.urdf_path))
