"""Bad input is refused with a clear ValueError (TaskError, SceneError); infeasible LPs are
statuses, never exceptions (SPEC §5: "Infeasible and unbounded are statuses")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from ctcs import _core
from ctcs.capability import EvalStatus, LpKind, LpSpec
from ctcs.scene import load_scene
from ctcs.scene.scene import SceneError, default_scene_path
from ctcs.task import TaskError, TaskSpec, preset

T1 = LpSpec(LpKind.FEASIBILITY, 0, 1)
TASK = "paper/sticking/0/20"


# ----------------------------------------------------------------------------- q
def test_nan_in_q(evaluator, wall_candidate):
    task = preset(TASK)
    q = wall_candidate.q.copy()
    q[10] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        evaluator.evaluate(task, q[None], [0])
    with pytest.raises(ValueError, match="NaN"):
        evaluator.solve_one(task, q, 0, 0, T1)
    q[10] = np.inf
    with pytest.raises(ValueError):
        evaluator.evaluate(task, q[None], [0])
    with pytest.raises(ValueError):
        evaluator.solve_one(task, q, 0, 0, T1)


@pytest.mark.parametrize("shape", [(26,), (1, 25), (2, 27), (1, 1, 26)])
def test_evaluate_rejects_wrong_q_shape(evaluator, shape):
    q = np.zeros(shape)
    with pytest.raises(ValueError, match="shape"):
        evaluator.evaluate(preset(TASK), q, [0] * (shape[0] if len(shape) > 1 else 1))


@pytest.mark.parametrize("shape", [(25,), (27,), (1, 26), (2, 26)])
def test_solve_one_rejects_wrong_q_shape(evaluator, wall_candidate, shape):
    q = np.resize(wall_candidate.q, shape)
    with pytest.raises(ValueError):
        evaluator.solve_one(preset(TASK), q, 0, 0, T1)


# ----------------------------------------------------------------------------- surfaces
@pytest.mark.parametrize("bad", [9, 100, -1])
def test_surface_index_out_of_range(evaluator, scene, wall_candidate, bad):
    assert len(scene.surfaces) == 9
    task = preset(TASK)
    with pytest.raises(ValueError, match="surface_index"):
        evaluator.evaluate(task, wall_candidate.q[None], [bad])
    with pytest.raises(ValueError, match="surface_index"):
        evaluator.solve_one(task, wall_candidate.q, bad, 0, T1)


def test_surface_index_count_and_shape(evaluator, wall_candidate):
    task = preset(TASK)
    q = np.stack([wall_candidate.q] * 2)
    with pytest.raises(ValueError, match="surface_index"):
        evaluator.evaluate(task, q, [0])
    with pytest.raises(ValueError, match="surface_index"):
        evaluator.evaluate(task, q, np.zeros((2, 1), dtype=int))


@pytest.mark.parametrize("bad", [2, -1])
def test_phase_index_out_of_range(evaluator, wall_candidate, bad):
    """walking has phases 0 and 1; a negative index must not silently pick the last phase."""
    task = preset("paper/walking/0/20")
    with pytest.raises((ValueError, IndexError)):
        evaluator.solve_one(task, wall_candidate.q, 0, bad, T1)


def _scene_with_normal(tmp_path: Path, normal) -> Path:
    raw = yaml.safe_load(default_scene_path().read_text())
    raw["surfaces"][0]["normal"] = normal
    p = tmp_path / "scene.yaml"
    p.write_text(yaml.safe_dump(raw))
    return p


@pytest.mark.parametrize("normal", [[0.0, -2.0, 0.0], [0.0, -0.999, 0.0], [0.0, 0.0, 0.0]])
def test_non_unit_normal_in_a_scene(tmp_path, normal):
    with pytest.raises(SceneError, match="normal"):
        load_scene(_scene_with_normal(tmp_path, normal))
    assert issubclass(SceneError, ValueError)


def _core_args(evaluator, task, normal):
    return dict(robot_point=0, normal=np.asarray(normal, dtype=float), mu_static=0.9,
                mu_kinetic=0.5, present=True, walking=task.walking, ee_wrench=task.ee_wrench,
                base_velocity=task.base_velocity_mps, R_T=task.R_T, ell_w_m=task.ell_w_m,
                tau_s=task.tau_s)


def test_core_evaluate_rejects_a_non_unit_normal(evaluator, wall_candidate):
    task = preset(TASK)
    a = _core_args(evaluator, task, [0.0, -2.0, 0.0])
    with pytest.raises(ValueError, match="unit"):
        evaluator._core.evaluate(wall_candidate.q[None], np.array([0], dtype=np.int32),
                                 a["normal"][None], np.array([0.9]), np.array([0.5]),
                                 np.array([True]), task.walking, task.ee_wrench,
                                 task.base_velocity_mps, task.R_T, task.ell_w_m, task.tau_s, [15])


def test_core_solve_one_rejects_a_non_unit_normal(evaluator, wall_candidate):
    """The binding validates normals in evaluate; solve_one must do the same, otherwise
    the friction cone and the support force are scaled by |n| without a word."""
    task = preset(TASK)
    a = _core_args(evaluator, task, [0.0, -2.0, 0.0])
    with pytest.raises(ValueError, match="unit"):
        evaluator._core.solve_one(wall_candidate.q, stance=15, kind=0, axis=0, sign=1, **a)


def test_lp_limits_come_only_from_the_config(robot, scene):
    """LpLimits holds no numbers of its own (its values live in configs/ctcs.yaml): default-
    constructed it is NaN in every field, from the config it is set in every field, and an
    evaluator built with one field unset refuses it, naming the field."""
    from ctcs.capability.evaluator import lp_limits_from_config
    from ctcs.config import default_config

    names = [n for n, a in vars(_core.capability.LpLimits).items() if isinstance(a, property)]
    assert len(names) == 13
    assert all(np.isnan(getattr(_core.capability.LpLimits(), n)) for n in names)
    lim = lp_limits_from_config(default_config(), scene)
    assert all(np.isfinite(getattr(lim, n)) for n in names)
    for name in names[::4]:
        lim = lp_limits_from_config(default_config(), scene)
        setattr(lim, name, float("nan"))
        with pytest.raises(ValueError, match=name):
            _core.capability.Evaluator(str(robot.urdf_path), lim)


# ----------------------------------------------------------------------------- tasks
@pytest.mark.parametrize("name", [
    "paper/running/0/10", "paper/sticking/14/10", "paper/sticking/-1/10",
    "paper/sticking/0/-5", "paper/sticking/0/0", "paper/sticking/x/10", "paper/sticking/0",
    "lab/sticking/0/10", "", "paper/sticking/0/nan",
])
def test_unknown_preset(name):
    with pytest.raises(TaskError, match="preset"):
        preset(name)


@pytest.mark.parametrize("kwargs, field", [
    (dict(mode="sticking", ee_wrench=[np.nan, 0, 0, 0, 0, 0]), "ee_wrench"),
    (dict(mode="sticking", ee_wrench=[1.0, 0, 0]), "ee_wrench"),
    (dict(mode="hovering", ee_wrench=[0.0] * 6), "mode"),
    (dict(mode="sticking", ee_wrench=[0.0] * 6, base_velocity_mps=[0.1, 0, 0]), "base_velocity"),
    (dict(mode="walking", ee_wrench=[0.0] * 6, base_velocity_mps=[0.0, 0, 0]), "base_velocity"),
    (dict(mode="walking", ee_wrench=[0.0] * 6, base_velocity_mps=[0.1, 0, 0.1]), "base_velocity"),
    (dict(mode="sticking", ee_wrench=[0.0] * 6, tau_s=0.0), "tau_s"),
    (dict(mode="sticking", ee_wrench=[0.0] * 6, ell_w_m=-0.1), "ell_w_m"),
])
def test_bad_task(kwargs, field):
    with pytest.raises(TaskError, match=field):
        TaskSpec(**kwargs)


def test_core_rejects_bad_lp_selectors(evaluator, wall_candidate):
    task = preset(TASK)
    a = _core_args(evaluator, task, [0.0, -1.0, 0.0])
    for kind, axis, sign in ((4, 0, 1), (1, 6, 1), (2, 3, 1), (3, 1, 1), (1, 0, 0)):
        with pytest.raises(ValueError):
            evaluator._core.solve_one(wall_candidate.q, stance=15, kind=kind, axis=axis,
                                      sign=sign, **a)


# ----------------------------------------------------------------------------- statuses
def test_infeasible_lps_are_statuses(evaluator, candidates):
    """Every LP of an impossible task returns a status; none raises."""
    task = TaskSpec(mode="sticking", ee_wrench=[400.0, 0, 0, 0, 0, 0])
    cand = candidates[0]
    seen = set()
    for spec in evaluator.specs(False):
        for ground_only in (False, True):
            r = evaluator.solve_one(task, cand.q, cand.surface_index, 0, spec,
                                    ground_only=ground_only)
            st = EvalStatus(r["status"])
            seen.add(st)
            if spec.kind in (LpKind.FEASIBILITY, LpKind.REACH):   # t does not relieve the load
                assert st == EvalStatus.INFEASIBLE, spec.label
            assert r["dreserve_dq"].size == 0 or st == EvalStatus.OPTIMAL
    assert EvalStatus.INFEASIBLE in seen
    ev = evaluator.evaluate(task, np.stack([c.q for c in candidates]),
                            [c.surface_index for c in candidates])
    assert np.all(ev.status[:, :, 0] == EvalStatus.INFEASIBLE)


def _stance_rates(robot, q, task, phase) -> dict[int, float]:
    """Joint rates (by q index) of the stance legs with the base at v_b^d and feet still."""
    model, data = robot.model, robot.model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    v = np.zeros(6)
    v[:3] = data.oMi[1].rotation.T @ task.base_velocity_mps
    out = {}
    for leg in task.phases[phase]:
        iv = [robot.v_index(f"{leg}_{j}_joint") for j in ("hip", "thigh", "calf")]
        Jf = pin.getFrameJacobian(model, data, robot.frame_id(f"{leg}_foot"),
                                  pin.LOCAL_WORLD_ALIGNED)[:3]
        rates = -np.linalg.solve(Jf[:, iv], Jf[:, :6] @ v)
        out.update({i + 1: float(r) for i, r in zip(iv, rates)})
    return out


def test_required_rate_beyond_a_joint_limit_is_infeasible_at_assembly(robot, evaluator,
                                                                      wall_candidate):
    """Walking moves the stance legs: a stance joint at the limit it is driven toward
    cannot follow the base (q + τ q̇ leaves [q_min, q_max])."""
    task = preset("paper/walking/0/20")
    phase = 1
    model = robot.model
    q = None
    for iq in sorted(_stance_rates(robot, wall_candidate.q, task, phase)):
        for upper in (True, False):
            trial = wall_candidate.q.copy()
            trial[iq] = model.upperPositionLimit[iq] if upper else model.lowerPositionLimit[iq]
            rate = _stance_rates(robot, trial, task, phase)[iq]
            if (rate > 1e-3 if upper else rate < -1e-3):
                q = trial
                break
        if q is not None:
            break
    assert q is not None, "no stance joint is driven toward one of its limits"
    for spec in (T1, LpSpec(LpKind.WRENCH, 0, 1)):
        r = evaluator.solve_one(task, q, 0, phase, spec)
        assert r["status"] == EvalStatus.INFEASIBLE_AT_ASSEMBLY, spec.label
        assert r["dreserve_dq"].size == 0
    ev = evaluator.evaluate(task, q[None], [0])
    assert ev.status[0, phase, 0] == EvalStatus.INFEASIBLE_AT_ASSEMBLY
    assert not ev.certified[0]
    assert np.all(ev.capabilities().xi[0] == 0.0)
