"""The Table I harness (SPEC §6): every requested method on conditions of the paper grid.

Per condition: one candidate set (its seed derived from (seed, grid index), so a condition's
candidates do not depend on which other conditions run), its exact T1 screening shared by the
methods through one :class:`~ctcs.selection.methods.ConditionRun`, and every method on it.
Ratios (speedup, agreement, objective gap) are therefore like-for-like within one run.

``jobs`` > 1 runs conditions in worker processes ("spawn" context); each worker builds its
:class:`~ctcs.capability.ExactEvaluator` once, with one thread — and so does a ``jobs`` = 1
run: with several threads the evaluator's warm starts follow the thread scheduling and exact
values vary from run to run in the last bits (~1e-13), with one they are bitwise
reproducible. Selections and objectives therefore do not depend on ``jobs``; only wall times
do. Use ``jobs`` to use the cores.
"""

from __future__ import annotations

import logging
import multiprocessing
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ctcs.bench.progress import ProgressLine
from ctcs.bench.records import ConditionRecord, MethodRecord
from ctcs.bench.report import BenchReport
from ctcs.candidates import generate_candidates
from ctcs.capability import ExactEvaluator
from ctcs.selection.methods import ConditionRun
from ctcs.selection.result import METHODS
from ctcs.task import paper_grid, preset

log = logging.getLogger(__name__)

MODES = ("sticking", "walking")


class BenchError(ValueError):
    """Bad benchmark settings (mode, conditions, methods, jobs): raised before any work."""


# ------------------------------------------------------------------------------ settings
def check_mode(mode: str) -> str:
    if mode not in MODES:
        raise BenchError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    return mode


def pick_conditions(mode: str, conditions: str | int = "all") -> list[int]:
    """Grid indices into ``paper_grid(mode)``: "all" (the 196), or K spread evenly
    (index ⌊i·196/K⌋, i = 0…K−1: every (196/K)-th, deterministic)."""
    n = len(paper_grid(check_mode(mode)))
    if conditions == "all":
        return list(range(n))
    if isinstance(conditions, bool) or not isinstance(conditions, (int, np.integer)):
        raise BenchError(f"conditions: expected 'all' or an integer 1..{n}, got {conditions!r}")
    k = int(conditions)
    if not 1 <= k <= n:
        raise BenchError(f"conditions: expected 'all' or an integer 1..{n}, got {k}")
    return [i * n // k for i in range(k)]


def check_methods(methods: Sequence[str] | str | None) -> tuple[str, ...]:
    """None → every method of METHODS; else names (or "a,b,…"), duplicates dropped, in order."""
    if methods is None:
        return METHODS
    names = methods.split(",") if isinstance(methods, str) else list(methods)
    names = [str(m).strip() for m in names]
    out: list[str] = []
    for m in names:
        if m not in METHODS:
            raise BenchError(f"unknown method {m!r} (expected one of {', '.join(METHODS)})")
        if m not in out:
            out.append(m)
    if not out:
        raise BenchError("methods: give at least one method")
    return tuple(out)


def condition_seed(seed: int, grid_index: int) -> int:
    """The candidate seed of one condition: a 32-bit draw of SeedSequence([seed, grid_index])."""
    return int(np.random.SeedSequence([int(seed), int(grid_index)]).generate_state(1)[0])


# ------------------------------------------------------------------------------ one condition
def evaluate_condition(evaluator: ExactEvaluator, preset_name: str, *, seed: int,
                       candidates_per_surface: int | None, methods: Sequence[str],
                       grid_index: int = -1, trot_balance: bool | None = None) -> ConditionRecord:
    """Generate one candidate set for ``preset_name`` (candidate seed ``seed``), screen T1
    once, run every method on it; returns the record (D1 per surface with the support).
    trot_balance: the selection rule of ``ctcs.selection`` (None: configs default)."""
    task = preset(preset_name)
    cands = generate_candidates(task, evaluator.scene, per_surface=candidates_per_surface,
                                seed=int(seed), threads=evaluator.threads,
                                robot=evaluator.robot, config=evaluator.config)
    run = ConditionRun(task, cands, evaluator, trot_balance=trot_balance)
    t1 = run.condition().screen()
    names = cands.surface_names
    sidx = np.asarray(cands.surface_index, dtype=int)
    per_surface = np.bincount(sidx, minlength=len(names))
    d1 = np.bincount(sidx[np.asarray(t1, dtype=bool)], minlength=len(names))
    records = {m: MethodRecord.from_result(run.run(m)) for m in methods}
    return ConditionRecord(
        grid_index=int(grid_index), preset=preset_name, seed=int(seed), candidates=len(cands),
        candidates_per_surface={s: int(c) for s, c in zip(names, per_surface)},
        d1_per_surface={s: int(c) for s, c in zip(names, d1)},
        generation_s=float(cands.generation_time_s), methods=records)


# ------------------------------------------------------------------------------ workers
_WORKER: dict[str, ExactEvaluator] = {}


def _init_worker() -> None:
    _WORKER["evaluator"] = ExactEvaluator(threads=1)


def _worker_condition(job: tuple[str, int, int, int | None, tuple[str, ...], bool | None]
                      ) -> ConditionRecord:
    name, grid_index, seed, per_surface, methods, trot_balance = job
    return evaluate_condition(_WORKER["evaluator"], name, seed=seed,
                              candidates_per_surface=per_surface, methods=methods,
                              grid_index=grid_index, trot_balance=trot_balance)


# ------------------------------------------------------------------------------ the run
def run_bench(mode: str, conditions: str | int = "all", candidates_per_surface: int | None = None,
              methods: Sequence[str] | str | None = None, seed: int = 0, jobs: int = 1,
              out_dir: str | Path | None = None, progress: bool = True, *,
              evaluator: ExactEvaluator | None = None, write: bool = True,
              plots: bool = True, trot_balance: bool | None = None) -> BenchReport:
    """Run Table I for one mode and (write) save bench.json, bench.csv, table.md, PNGs.

    conditions: "all" or K (spread evenly over the grid); candidates_per_surface: N per
    surface (None: configs default); methods: names (None: all of METHODS); seed: integer
    ≥ 0; jobs: worker processes (1: in this process, with ``evaluator`` if given);
    out_dir: default ``out/bench/<mode>``; progress: a one-line counter on stderr;
    trot_balance: walking, the trot-balance selection rule for every method (None: configs
    ``ctcs.trot_balance``; docs/formulation.md)."""
    check_mode(mode)
    grid = paper_grid(mode)
    picked = pick_conditions(mode, conditions)
    meths = check_methods(methods)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise BenchError(f"seed: expected an integer >= 0, got {seed!r}")
    if candidates_per_surface is not None and (
            isinstance(candidates_per_surface, bool)
            or not isinstance(candidates_per_surface, (int, np.integer))
            or candidates_per_surface < 1):
        raise BenchError(f"candidates_per_surface: expected an integer >= 1 or None, "
                         f"got {candidates_per_surface!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise BenchError(f"jobs: expected an integer >= 1, got {jobs!r}")
    if evaluator is not None and jobs > 1:
        raise BenchError("evaluator: only with jobs=1 (workers build their own)")
    per_surface = None if candidates_per_surface is None else int(candidates_per_surface)
    jobs_list = [(grid[i], i, condition_seed(seed, i), per_surface, meths, trot_balance)
                 for i in picked]
    workers = min(int(jobs), len(jobs_list))
    log.info("bench %s: %d condition(s) x %d method(s), %s candidates per surface, seed %d, "
             "%d worker(s)", mode, len(jobs_list), len(meths),
             "default" if per_surface is None else per_surface, seed, workers)

    t0 = time.perf_counter()
    bar = ProgressLine(f"bench {mode}", len(jobs_list), enabled=progress)
    try:
        records = _run_jobs(jobs_list, workers, evaluator, bar)
    finally:
        bar.close()
    report = BenchReport(mode=mode, methods=meths, records=tuple(records),
                         candidates_per_surface=per_surface, seed=int(seed), jobs=workers,
                         wall_time_s=time.perf_counter() - t0, trot_balance=trot_balance)
    if write:
        out = Path("out") / "bench" / mode if out_dir is None else Path(out_dir)
        report = replace(report, files=report.write(out, plots=plots))
        log.info("bench %s: wrote %s", mode, ", ".join(str(p) for p in report.files.values()))
    return report


def _run_jobs(jobs_list: list[tuple[Any, ...]], workers: int, evaluator: ExactEvaluator | None,
              bar: ProgressLine) -> list[ConditionRecord]:
    if workers <= 1:
        # One thread, as in the workers: the evaluator's warm starts follow its thread
        # scheduling, so with more threads exact values vary run to run at ~1e-13.
        ev = evaluator if evaluator is not None else ExactEvaluator(threads=1)
        out = []
        for name, i, s, n, meths, tb in jobs_list:
            out.append(evaluate_condition(ev, name, seed=s, candidates_per_surface=n,
                                          methods=meths, grid_index=i, trot_balance=tb))
            bar.advance()
        return out
    ctx = multiprocessing.get_context("spawn")
    done: dict[int, ConditionRecord] = {}
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                             initializer=_init_worker) as pool:
        futures = {pool.submit(_worker_condition, job): job[1] for job in jobs_list}
        try:
            for fut in as_completed(futures):
                done[futures[fut]] = fut.result()
                bar.advance()
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return [done[job[1]] for job in jobs_list]


__all__ = ["BenchError", "MODES", "check_methods", "check_mode", "condition_seed",
           "evaluate_condition", "pick_conditions", "run_bench"]
