"""The demo (SPEC §10 ``ctcs demo``): CTCS vs Exhaustive on one sticking and one walking task
of the embedded default scene, on one shared candidate set per task; a table and a plot."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ctcs.bench.harness import evaluate_condition
from ctcs.bench.progress import ProgressLine
from ctcs.bench.records import ConditionRecord
from ctcs.capability import ExactEvaluator

log = logging.getLogger(__name__)

DEMO_SCHEMA = "ctcs.demo/1"
DEMO_TASKS = ("paper/sticking/2/30", "paper/walking/2/30")
DEMO_METHODS = ("ctcs", "exhaustive")
DEMO_CANDIDATES_PER_SURFACE = 1000  #: the acceptance bench's density (CTCS's fixed costs dominate below ~500)


@dataclass(frozen=True, eq=False)
class DemoReport:
    """records: one per task (methods ctcs and exhaustive on the same candidates);
    plot: the PNG written (None if not written); evaluator_threads: the threads both methods'
    exact evaluations ran on (CTCS's own stages run on one)."""

    records: tuple[ConditionRecord, ...]
    candidates_per_surface: int
    seed: int
    plot: Path | None = None
    evaluator_threads: int = 1

    @staticmethod
    def compare(rec: ConditionRecord) -> dict[str, Any]:
        """speedup (Exhaustive runtime / CTCS runtime), agreement (same candidate or both
        uncertified), objective gap [%] of CTCS vs Exhaustive (None if Exhaustive's J is 0)."""
        c, e = rec.methods["ctcs"], rec.methods["exhaustive"]
        return {
            "speedup": e.runtime_s / c.runtime_s if c.runtime_s > 0 else None,
            "agreement": c.candidate_index == e.candidate_index,
            "objective_gap_pct": (100.0 * (c.objective - e.objective) / abs(e.objective)
                                  if e.objective != 0 else None),
        }

    def to_dict(self) -> dict[str, Any]:
        tasks = []
        for r in self.records:
            tasks.append({
                "task": r.preset, "mode": r.preset.split("/")[1], "seed": r.seed,
                "candidates": r.candidates, "generation_s": r.generation_s,
                "candidates_per_surface": dict(r.candidates_per_surface),
                "d1_per_surface": dict(r.d1_per_surface),
                "methods": {m: x.to_dict() for m, x in r.methods.items()},
                **self.compare(r),
            })
        return {"schema": DEMO_SCHEMA, "candidates_per_surface": self.candidates_per_surface,
                "seed": self.seed, "evaluator_threads": self.evaluator_threads, "tasks": tasks,
                "plot": None if self.plot is None else str(self.plot)}

    def text(self) -> str:
        head = (f"{'task':<22} {'method':<10} {'surface':<11} {'J':>8} {'wrench':>8} "
                f"{'reach':>7} {'mobility':>8} {'time [s]':>9} {'speedup':>8}  agreement")
        lines = [head, "-" * len(head)]
        for r in self.records:
            cmp_ = self.compare(r)
            for m in DEMO_METHODS:
                x = r.methods[m]
                caps = x.capabilities
                mob = caps.get("mobility")
                lines.append(
                    f"{r.preset:<22} {m:<10} {x.surface or '(none)':<11} {x.objective:>8.4f} "
                    f"{caps.get('wrench') or 0.0:>8.3f} {caps.get('reach') or 0.0:>7.4f} "
                    f"{'—' if mob is None else format(mob, '.4f'):>8} {x.runtime_s:>9.3f} "
                    + (f"{'1.00':>7}×  (reference)" if m == "exhaustive" else
                       f"{cmp_['speedup']:>7.2f}×  {'yes' if cmp_['agreement'] else 'no'}"
                       if cmp_["speedup"] is not None else f"{'—':>8}"))
        lines.append(f"{self.candidates_per_surface} candidates per surface, seed {self.seed}; "
                     "time = shared T1 screening + the method's own work (generation excluded)")
        lines.append(f"exact evaluations on {self.evaluator_threads} thread(s), CTCS's own stages "
                     "on one: for the per-core speedup of SPEC §9 run `ctcs bench`")
        if self.plot is not None:
            lines.append(f"plot: {self.plot}")
        return "\n".join(lines)


def run_demo(candidates_per_surface: int = DEMO_CANDIDATES_PER_SURFACE, seed: int = 0,
             out_dir: str | Path | None = "out/demo", *, tasks: Sequence[str] = DEMO_TASKS,
             progress: bool = True, evaluator: ExactEvaluator | None = None) -> DemoReport:
    """CTCS and Exhaustive on each of ``tasks`` (candidate seed ``seed``); writes demo.png in
    out_dir (None: no plot)."""
    ev = evaluator if evaluator is not None else ExactEvaluator()
    bar = ProgressLine("demo", len(tasks), enabled=progress)
    records = []
    try:
        for name in tasks:
            records.append(evaluate_condition(ev, name, seed=seed,
                                              candidates_per_surface=candidates_per_surface,
                                              methods=DEMO_METHODS))
            bar.advance()
    finally:
        bar.close()
    plot = None
    if out_dir is not None:
        from ctcs.bench.plots import plot_demo

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        plot = plot_demo(records, DEMO_METHODS, out / "demo.png")
        log.info("demo: wrote %s", plot)
    return DemoReport(tuple(records), int(candidates_per_surface), int(seed), plot,
                      evaluator_threads=int(ev.threads))
