"""Bad input is rejected with a clear error before any work."""

from __future__ import annotations

import numpy as np
import pytest

from ctcs import _core
from ctcs.candidates import CandidateError, CandidateRealizer, generate_candidates
from ctcs.candidates.realization import realizer_settings
from ctcs.config import default_config


def test_nan_theta(realizer):
    th = realizer.nominal_theta()
    th[8] = np.nan
    with pytest.raises(CandidateError, match="NaN"):
        realizer.realize(th, 0)
    with pytest.raises(CandidateError, match="NaN"):
        realizer.sensitivity(th, 0)


@pytest.mark.parametrize("shape", [(18,), (3, 18), (2, 3, 19), ()])
def test_wrong_theta_shape(realizer, shape):
    with pytest.raises(CandidateError, match="theta: expected shape"):
        realizer.realize(np.zeros(shape), 0)


def test_surface_index(realizer):
    th = np.stack([realizer.nominal_theta()] * 3)
    with pytest.raises(CandidateError, match=r"surface_index: values must be in \[0, 9\)"):
        realizer.realize(th, [0, 1, 9])
    with pytest.raises(CandidateError, match="expected shape"):
        realizer.realize(th, [0, 1])
    with pytest.raises(CandidateError, match="integers"):
        realizer.realize(th, [0.0, 1.0, 2.0])


def test_unknown_surface(sticking_task, scene):
    with pytest.raises(CandidateError, match="unknown surface.*'floor'"):
        generate_candidates(sticking_task, scene, surfaces=["wall", "floor"], per_surface=5)
    with pytest.raises(CandidateError, match="sequence of surface names"):
        CandidateRealizer(sticking_task, scene, surfaces="wall")


@pytest.mark.parametrize("kw, match", [
    ({"per_surface": 0}, "per_surface"),
    ({"per_surface": 2.5}, "per_surface"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
])
def test_bad_generation_arguments(sticking_task, scene, kw, match):
    with pytest.raises(CandidateError, match=match):
        generate_candidates(sticking_task, scene, **kw)


def test_not_a_task(scene):
    with pytest.raises(CandidateError, match="TaskSpec"):
        generate_candidates({"mode": "sticking"}, scene)


def test_core_binding_validates_shapes(realizer):
    core = realizer._core
    with pytest.raises(ValueError, match=r"theta must have shape \(N, 19\)"):
        core.realize(np.zeros((2, 18)), np.zeros(2, dtype=np.int32), 1, False)
    with pytest.raises(ValueError, match="surface_index must have shape"):
        core.realize(np.zeros((2, 19)), np.zeros(3, dtype=np.int32), 1, False)
    with pytest.raises(ValueError, match="out of range"):
        core.sensitivity(np.zeros((1, 19)), np.array([42], dtype=np.int32), 1)


def test_core_realizer_rejects_a_bad_surface(robot):
    s = _core.candidates.SurfaceSpec()
    s.name = "tilted"
    s.normal = np.array([0.0, 0.0, 2.0])
    s.polygon_m = np.eye(3)
    s.robot_point = "plate_edge"
    with pytest.raises(ValueError, match="unit vector"):
        _core.candidates.Realizer(str(robot.urdf_path), robot.nominal_stand, [s],
                                  realizer_settings(default_config(), robot),
                                  list(robot.description.foot_frames), "ee",
                                  _core.candidates.ClearanceSpec())


@pytest.mark.parametrize("field", ["leg_extension_max", "clearance_m"])
def test_core_realizer_rejects_unset_settings(robot, field):
    """The C++ struct carries no values of its own: left unset, the realizer refuses it."""
    settings = realizer_settings(default_config(), robot)
    setattr(settings, field, getattr(_core.candidates.RealizerSettings(), field))
    assert np.isnan(getattr(settings, field))
    with pytest.raises(ValueError, match=field):
        _core.candidates.Realizer(str(robot.urdf_path), robot.nominal_stand, [],
                                  settings, list(robot.description.foot_frames), "ee",
                                  _core.candidates.ClearanceSpec())
