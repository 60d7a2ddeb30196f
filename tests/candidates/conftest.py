from __future__ import annotations

import numpy as np
import pytest

from ctcs.candidates import CandidateRealizer, generate_candidates
from ctcs.task import TaskSpec


@pytest.fixture(scope="session")
def scene():
    from ctcs.scene import load_scene

    return load_scene()


@pytest.fixture(scope="session")
def sticking_task() -> TaskSpec:
    return TaskSpec(mode="sticking", ee_wrench=[0.0, 0.0, -20.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="session")
def walking_task() -> TaskSpec:
    return TaskSpec(mode="walking", ee_wrench=[10.0, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="session")
def realizer(sticking_task, scene) -> CandidateRealizer:
    return CandidateRealizer(sticking_task, scene)


@pytest.fixture(scope="session")
def candidates(sticking_task, scene):
    return generate_candidates(sticking_task, scene, per_surface=150, seed=7)


@pytest.fixture()
def random_theta():
    """random_theta(realizer, surface_index, n, rng) → (n, 19) uniform in the sampling box."""

    def draw(realizer: CandidateRealizer, surface_index: int, n: int,
             rng: np.random.Generator) -> np.ndarray:
        lo, hi = realizer.theta_bounds(surface_index)
        return rng.uniform(lo, hi, size=(n, lo.size))

    return draw
