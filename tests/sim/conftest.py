"""Fixtures of the closed-loop tests: one selection per mode, shared by the session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def scene():
    from ctcs.scene import load_scene

    return load_scene()


def _start(name: str, scene):
    from ctcs.sim import SimConfig, select_start
    from ctcs.task import preset

    task = preset(name)
    q, surface = select_start(task, scene, SimConfig())
    return task, q, surface


@pytest.fixture(scope="session")
def sticking_start(scene):
    """(task, q, surface) for paper/sticking/5/20 (20 N down on the EE)."""
    return _start("paper/sticking/5/20", scene)


@pytest.fixture(scope="session")
def walking_start(scene):
    """(task, q, surface) for paper/walking/5/20."""
    return _start("paper/walking/5/20", scene)


@pytest.fixture(scope="session")
def failing_trot_start(scene):
    """(task, q, surface) for paper/walking/5/60 (60 N down at the tool while walking along
    rail_0.22; the trot's first MPC solve fails)."""
    return _start("paper/walking/5/60", scene)


@pytest.fixture(scope="session")
def wall_walk_70_start(scene):
    """(task, q, surface) for paper/walking/0/70 (70 N along the walk, on the wall)."""
    return _start("paper/walking/0/70", scene)


@pytest.fixture(scope="session")
def table_pull_start(scene):
    """(task, q, surface) for paper/sticking/12/50 (50 N pulling the EE back, up and away from
    the support; selected on table_0.20)."""
    return _start("paper/sticking/12/50", scene)
