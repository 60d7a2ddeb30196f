"""Fixtures of the capability tests: the evaluator and hand-made candidates against the
default scene's surfaces.

A candidate is (name, q (nq,), surface index). The wall candidate is the nominal stand moved
to the wall lane's stance point (plate face on the wall). Tables put the plate edge on the
table top and rails the plate face at the rail height, by moving the base vertically and
solving each leg's 3-joint inverse kinematics so that the feet stay on their footholds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from ctcs.capability import ExactEvaluator
from ctcs.model import RobotModel
from ctcs.scene import Scene, load_scene

_LEGS = ("FL", "FR", "RL", "RR")


@dataclass(frozen=True)
class Candidate:
    name: str
    q: np.ndarray          #: (nq,)
    surface_index: int


def _foot_positions(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    return np.array([robot.frame_position(q, f) for f in robot.foot_frame_ids])


def legs_to_footholds(robot: RobotModel, q: np.ndarray, feet_m: np.ndarray) -> np.ndarray:
    """q with each leg's hip/thigh/calf solved (Newton) so that its foot is at feet_m[i] (4, 3)."""
    q = q.copy()
    model, data = robot.model, robot.model.createData()
    for i, leg in enumerate(_LEGS):
        iq = [robot.q_index(f"{leg}_{j}_joint") for j in ("hip", "thigh", "calf")]
        iv = [robot.v_index(f"{leg}_{j}_joint") for j in ("hip", "thigh", "calf")]
        fid = robot.foot_frame_ids[i]
        for _ in range(50):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            err = feet_m[i] - data.oMf[fid].translation
            if np.linalg.norm(err) < 1e-12:
                break
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3, iv]
            q[iq] += np.linalg.solve(J, err)
        else:
            raise RuntimeError(f"leg IK did not converge for {leg}")
    return q


def candidate_on(robot: RobotModel, scene: Scene, surface_index: int) -> Candidate:
    """The nominal stand at the surface's stance point, the plate on the surface."""
    surf = scene.surfaces[surface_index]
    q = robot.nominal_stand.copy()
    q[0:2] = surf.stance_point_m[:2]
    feet = _foot_positions(robot, q)
    point = robot.frame_position(q, surf.robot_point)
    if surf.kind == "horizontal_top":
        dz = surf.params["height_m"] - point[2]       # plate edge on the table top
    elif surf.kind == "horizontal_bar":
        dz = surf.point_m[2] - point[2]               # plate face at the rail height
    else:
        dz = 0.0                                      # wall: face already on the wall
    q[2] += dz
    q = legs_to_footholds(robot, q, feet)
    return Candidate(surf.name, q, surface_index)


def perturbed(robot: RobotModel, cand: Candidate, rng: np.random.Generator,
              scale: float = 0.02) -> Candidate:
    """cand moved along a random tangent (base and joints), q ⊕ δ with δ ~ N(0, scale²)."""
    dq = rng.normal(scale=scale, size=robot.nv)
    return Candidate(cand.name + "~", pin.integrate(robot.model, cand.q, dq), cand.surface_index)


@pytest.fixture(scope="session")
def scene() -> Scene:
    return load_scene()


@pytest.fixture(scope="session")
def evaluator(robot, scene) -> ExactEvaluator:
    return ExactEvaluator(robot, scene, threads=1)


@pytest.fixture(scope="session")
def wall_candidate(robot, scene) -> Candidate:
    idx = scene.names.index("wall")
    q = robot.nominal_stand.copy()
    q[0:2] = scene.surface("wall").stance_point_m[:2]
    return Candidate("wall", q, idx)


@pytest.fixture(scope="session")
def candidates(robot, scene, wall_candidate) -> tuple[Candidate, ...]:
    """Wall (nominal and perturbed), two tables and two rails (deterministic)."""
    rng = np.random.default_rng(7)
    out = [wall_candidate, perturbed(robot, wall_candidate, rng)]
    for name in ("table_0.24", "table_0.28", "rail_0.265", "rail_0.31"):
        out.append(candidate_on(robot, scene, scene.names.index(name)))
    out.append(perturbed(robot, out[2], rng))
    return tuple(out)
