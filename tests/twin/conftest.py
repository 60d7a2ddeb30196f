from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def scene():
    from ctcs.scene import load_scene

    return load_scene()


@pytest.fixture(scope="session")
def twin(robot, scene):
    """The twin with static support friction (sticking tasks)."""
    from ctcs.twin import build_twin_model

    return build_twin_model(robot, scene, support_friction="static")


@pytest.fixture(scope="session")
def twin_kinetic(robot, scene):
    """The twin with kinetic support friction (walking tasks)."""
    from ctcs.twin import build_twin_model

    return build_twin_model(robot, scene, support_friction="kinetic")
