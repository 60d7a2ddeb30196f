from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def robot():
    from ctcs.model import load_robot

    return load_robot()


@pytest.fixture(scope="session")
def core_model(robot):
    from ctcs.model import load_core_model

    return load_core_model(robot)


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)
