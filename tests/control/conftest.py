"""Fixtures of the controller tests (checks of plans live in plan_checks.py)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def cfg():
    from ctcs.control import default_controller_config

    return default_controller_config()


@pytest.fixture(scope="session")
def q_balanced(robot):
    from ctcs.control import balanced_stand

    return balanced_stand(robot)


@pytest.fixture()
def make_mpc(robot, cfg):
    from ctcs import _core

    def make(**overrides):
        s = cfg.mpc_settings(robot)
        for k, v in overrides.items():
            setattr(s, k, v)
        return _core.mpc.Mpc(str(robot.urdf_path), s)

    return make
