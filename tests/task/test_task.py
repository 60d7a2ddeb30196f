"""TaskSpec (SPEC §3, §10): validation, presets, the task frame."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ctcs.scene import load_scene
from ctcs.task import PAPER_DIRECTIONS, PAPER_MAGNITUDES_N, TaskError, TaskSpec, paper_grid, preset


def test_paper_grid_has_392_conditions():
    names = paper_grid("sticking") + paper_grid("walking")
    assert len(names) == 392 and len(set(names)) == 392
    assert len(PAPER_DIRECTIONS) == 14 and PAPER_MAGNITUDES_N == tuple(float(m) for m in range(5, 75, 5))
    for d in PAPER_DIRECTIONS:
        assert np.linalg.norm(d) == pytest.approx(1.0)


def test_presets():
    t = preset("paper/walking/7/35")
    s = 1 / math.sqrt(3)
    np.testing.assert_allclose(t.ee_wrench, [35 * s, 35 * s, -35 * s, 0, 0, 0])
    np.testing.assert_allclose(t.base_velocity_mps, [0.1, 0, 0])
    assert t.phases == (("FL", "RR"), ("FR", "RL"))
    t = preset("paper/sticking/1/5")
    np.testing.assert_allclose(t.ee_wrench, [-5, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(t.base_velocity_mps, 0)
    np.testing.assert_allclose(t.ee_position_m, [0.45, 0.0, 0.40])
    assert t.phases == (("FL", "FR", "RL", "RR"),)


@pytest.mark.parametrize("bad", ["paper/sticking/14/5", "paper/running/0/5", "paper/sticking/0/-5",
                                 "paper/sticking/x/5", "nope", "paper/sticking/0"])
def test_bad_presets(bad):
    with pytest.raises(TaskError, match="preset"):
        preset(bad)


def test_task_frame_is_a_rotation_with_x_along_the_force():
    for d in PAPER_DIRECTIONS:
        t = TaskSpec(mode="sticking", ee_wrench=[*(20 * np.array(d)), 0, 0, 0])
        R = t.R_T
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[0], d, atol=1e-12)
        Ti = t.T_ell_inv
        np.testing.assert_allclose(Ti[3:, 3:], t.ell_w_m * R.T)
    assert np.array_equal(TaskSpec(mode="sticking", ee_wrench=np.zeros(6)).R_T, np.eye(3))


def test_round_trip_json():
    t = preset("paper/walking/3/40")
    u = TaskSpec.from_json(json.dumps(t.to_dict()))
    np.testing.assert_array_equal(u.ee_wrench, t.ee_wrench)
    np.testing.assert_array_equal(u.base_velocity_mps, t.base_velocity_mps)
    assert u.weights == t.weights and u.mode == t.mode


@pytest.mark.parametrize("doc,needle", [
    ({"mode": "sticking", "ee_wrench": [0, 0, float("nan"), 0, 0, 0]}, "ee_wrench: contains NaN"),
    ({"mode": "sticking", "ee_wrench": [0, 0, 1]}, "ee_wrench: expected shape"),
    ({"mode": "hover", "ee_wrench": [0] * 6}, "mode"),
    ({"ee_wrench": [0] * 6}, "mode: missing"),
    ({"mode": "sticking", "ee_wrench": [0] * 6, "weights": {"reach": -1}}, "weights.reach"),
    ({"mode": "sticking", "ee_wrench": [0] * 6, "weights": {"speed": 1}}, "unknown key"),
    ({"mode": "sticking", "ee_wrench": [0] * 6, "base_velocity": [0.1, 0, 0]}, "zero in sticking"),
    ({"mode": "walking", "ee_wrench": [0] * 6, "base_velocity": [0, 0, 0]}, "non-zero"),
    ({"mode": "walking", "ee_wrench": [0] * 6, "base_velocity": [0.1, 0, 0.05]}, "horizontal"),
    ({"mode": "sticking", "ee_wrench": [0] * 6, "schema": "ctcs.task/2"}, "schema"),
    ({"mode": "sticking", "ee_wrench": [0] * 6, "colour": 1}, "unknown key"),
    ({"mode": "sticking", "ee_wrench": [0] * 6, "tau_s": 0}, "tau_s"),
])
def test_bad_tasks_are_rejected(doc, needle):
    with pytest.raises(TaskError, match=needle):
        TaskSpec.from_dict(doc)


def test_not_json_and_missing_file(tmp_path):
    with pytest.raises(TaskError, match="not valid JSON"):
        TaskSpec.from_json("{")
    with pytest.raises(TaskError, match="not found"):
        TaskSpec.from_file(tmp_path / "none.json")


def test_walking_velocity_must_be_tangent_to_a_surface():
    scene = load_scene()
    t = TaskSpec(mode="walking", ee_wrench=np.zeros(6), base_velocity_mps=[0.1, 0.0, 0.0])
    t.check_scene(scene)  # tangent to every surface of the default scene
    lateral = TaskSpec(mode="walking", ee_wrench=np.zeros(6), base_velocity_mps=[0.0, 0.1, 0.0])
    assert lateral.tangent_to(scene.surface("table_0.20").normal)  # a table top is tangent
    assert not lateral.tangent_to(scene.surface("wall").normal)
