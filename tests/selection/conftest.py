from __future__ import annotations

import pytest

from ctcs.capability import ExactEvaluator
from ctcs.selection.context import make_candidates
from ctcs.selection.methods import ConditionRun
from ctcs.task import preset

PER_SURFACE = 24  # small problems: 9 surfaces × 24 candidates


@pytest.fixture(scope="session")
def evaluator():
    return ExactEvaluator(threads=1)


@pytest.fixture(scope="session")
def sticking_run(evaluator):
    task = preset("paper/sticking/5/20")
    return ConditionRun(task, make_candidates(task, evaluator, PER_SURFACE, 11), evaluator)


@pytest.fixture(scope="session")
def walking_run(evaluator):
    task = preset("paper/walking/2/25")
    return ConditionRun(task, make_candidates(task, evaluator, PER_SURFACE, 12), evaluator)
