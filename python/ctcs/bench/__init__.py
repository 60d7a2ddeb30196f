"""The Table I benchmark harness (SPEC §6, §10 ``ctcs bench``): methods on the paper grid,
metrics per method, tables and plots."""

from __future__ import annotations

from ctcs.bench.harness import (
    BenchError,
    check_methods,
    condition_seed,
    evaluate_condition,
    pick_conditions,
    run_bench,
)
from ctcs.bench.metrics import MethodRow
from ctcs.bench.records import ConditionRecord, MethodRecord
from ctcs.bench.report import BENCH_SCHEMA, BenchReport
from ctcs.bench.table import PAPER_TABLE_I

__all__ = ["BENCH_SCHEMA", "PAPER_TABLE_I", "BenchError", "BenchReport", "ConditionRecord",
           "MethodRecord", "MethodRow", "check_methods", "condition_seed", "evaluate_condition",
           "pick_conditions", "run_bench"]
