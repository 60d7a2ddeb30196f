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


@pytest.fixture(scope="session")
def cli_json():
    """Run ``ctcs <argv> --json`` in this process (exit code 0 expected) → its JSON document."""
    import contextlib
    import io
    import json

    from ctcs.cli.main import main

    def run(*argv: str) -> dict:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert main([*argv, "--json"]) == 0
        return json.loads(buf.getvalue())

    return run
