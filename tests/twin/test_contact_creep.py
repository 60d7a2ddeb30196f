"""Static friction holds in the twin: feet under a steady sideways load inside the friction
cone stay put (MuJoCo's soft friction creeps without the noslip post-solver)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ctcs.twin.model import TwinParams, build_twin_model
from ctcs.twin.stand import StandController

SETTLE_STEPS = 250        # 0.5 s at 2 ms
LOAD_STEPS = 1000         # 2 s
SIDE_FORCE_N = 30.0       # on the base, +y: a third of the feet's cone (μ 0.6 × ~150 N)


def _foot_drift_m(robot, scene, noslip_iterations: int) -> np.ndarray:
    tm = build_twin_model(robot, scene, params=TwinParams(noslip_iterations=noslip_iterations))
    m, d = tm.model, tm.make_data()
    tm.set_pin_state(d, robot.nominal_stand)
    mujoco.mj_forward(m, d)
    ctrl = StandController(robot, tm, robot.nominal_stand, mu=scene.ground_mu)
    for _ in range(SETTLE_STEPS):
        ctrl(d)
        mujoco.mj_step(m, d)
    f0 = d.xpos[tm.foot_body_ids, :2].copy()
    touching = 0
    for _ in range(LOAD_STEPS):
        ctrl(d)
        d.xfrc_applied[tm.base_body_id, :3] = (0.0, SIDE_FORCE_N, 0.0)
        mujoco.mj_step(m, d)
        touching += int(np.all(tm.foot_touch_N(d) > 1.0))
    assert touching > 0.95 * LOAD_STEPS, f"feet lifted: all four touching in {touching} steps"
    return np.linalg.norm(d.xpos[tm.foot_body_ids, :2] - f0, axis=1)


def test_feet_hold_a_sideways_load(robot, scene):
    default = TwinParams().noslip_iterations
    assert default > 0
    held = _foot_drift_m(robot, scene, default)
    # what remains is likely the foot sphere rolling (r 22 mm) as the legs deflect
    assert held.max() < 2.0e-3, f"feet moved {np.round(1e3 * held, 2)} mm"
    crept = _foot_drift_m(robot, scene, 0)
    assert crept.max() > 2.0 * held.max(), "without noslip the soft friction creeps"


def test_noslip_iterations_are_validated(robot, scene):
    with pytest.raises(ValueError, match="noslip_iterations"):
        build_twin_model(robot, scene, params=TwinParams(noslip_iterations=-1))
