"""``ctcs.select``: one selection for one task."""

from __future__ import annotations

import functools

from ctcs.candidates import CandidateSet
from ctcs.capability import ExactEvaluator
from ctcs.scene import Scene, load_scene
from ctcs.selection.context import make_candidates
from ctcs.selection.methods import ConditionRun, MethodError
from ctcs.selection.result import METHODS, SelectionResult
from ctcs.task import TaskError, TaskSpec


@functools.lru_cache(maxsize=4)
def _evaluator_for(scene_path: str | None) -> ExactEvaluator:
    return ExactEvaluator(scene=load_scene(scene_path))


def select(task: TaskSpec, scene: Scene | str | None = None, method: str = "ctcs",
           candidates_per_surface: int | None = None, seed: int = 0, *,
           candidates: CandidateSet | None = None,
           evaluator: ExactEvaluator | None = None,
           trot_balance: bool | None = None) -> SelectionResult:
    """Select a support surface and whole-body configuration for ``task``.

    scene: a Scene, a scene file path, or None (the embedded default scene);
    method: one of :data:`~ctcs.selection.result.METHODS`;
    candidates_per_surface: N per surface (default: configs/ctcs.yaml);
    seed: candidate sampling seed; candidates: reuse a candidate set (then N and seed are
    ignored); trot_balance: walking, take the best candidate whose two trot phases balance
    over a gait cycle (:mod:`ctcs.capability.trot`; None: configs ``ctcs.trot_balance``).
    Returns a :class:`SelectionResult`; an uncertifiable task is a status, not an
    exception. Bad input raises TaskError / ValueError before any work."""
    if not isinstance(task, TaskSpec):
        raise TaskError(f"task: expected a TaskSpec, got {type(task).__name__}")
    if method not in METHODS:
        raise MethodError(f"unknown method {method!r} (expected one of {', '.join(METHODS)})")
    if evaluator is None:
        if isinstance(scene, Scene):
            evaluator = ExactEvaluator(scene=scene)
        else:
            evaluator = _evaluator_for(None if scene is None else str(scene))
    task.check_scene(evaluator.scene)
    cands = candidates if candidates is not None else make_candidates(
        task, evaluator, candidates_per_surface, seed)
    return ConditionRun(task, cands, evaluator, trot_balance=trot_balance).run(method)
