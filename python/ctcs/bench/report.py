"""The result of one benchmark run and its files (bench.json, bench.csv, table.md, PNGs)."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ctcs.bench.metrics import (
    d1_availability,
    d1_pass_rate,
    method_rows,
    method_work,
    surfaces_of,
)
from ctcs.bench.records import ConditionRecord
from ctcs.bench.table import PAPER_TABLE_I, markdown_table

BENCH_SCHEMA = "ctcs.bench/1"

CSV_COLUMNS = ("grid_index", "preset", "seed", "method", "status", "certified", "objective",
               "surface", "candidate_index", "runtime_s", "exact_evaluations", "lp_solves",
               "d1", "candidates", "generation_s", "wrench", "reach", "mobility")


@dataclass(frozen=True, eq=False)
class BenchReport:
    """One run of the Table I harness on one mode.

    methods: in the order requested; records: one per condition, in grid order;
    candidates_per_surface: None = configs default; wall_time_s: the whole run [s];
    files: what :meth:`write` produced (name → path), when run_bench wrote them;
    trot_balance: the selection rule as run_bench was asked for it (None: configs default)."""

    mode: str
    methods: tuple[str, ...]
    records: tuple[ConditionRecord, ...]
    candidates_per_surface: int | None
    seed: int
    jobs: int
    wall_time_s: float
    files: dict[str, Path] = field(default_factory=dict)
    trot_balance: bool | None = None

    @property
    def surfaces(self) -> list[str]:
        return surfaces_of(self.records)

    def summary(self) -> dict[str, Any]:
        """Rows per method (exactly the Table I keys), per-surface rates, run settings."""
        surfaces = self.surfaces
        rows = method_rows(self.records, self.methods, surfaces)
        return {
            "schema": BENCH_SCHEMA,
            "mode": self.mode,
            "conditions": len(self.records),
            "candidates_per_surface": self.candidates_per_surface,
            "seed": self.seed,
            "jobs": self.jobs,
            "trot_balance": self.trot_balance,
            "methods": {m: r.to_dict() for m, r in rows.items()},
            "surfaces": surfaces,
            "surface_availability_d1": d1_availability(self.records, surfaces),
            "d1_pass_rate": d1_pass_rate(self.records, surfaces),
            "generation_s_per_condition": float(np.mean([r.generation_s for r in self.records])),
            "candidates_per_condition": float(np.mean([r.candidates for r in self.records])),
            "work": {m: w.to_dict() for m, w in method_work(self.records, self.methods).items()},
            "wall_time_s": self.wall_time_s,
        }

    def to_dict(self) -> dict[str, Any]:
        """bench.json: the summary, the paper's figures, and every condition's record."""
        return {"summary": self.summary(), "paper": PAPER_TABLE_I.get(self.mode, {}),
                "conditions": [r.to_dict() for r in self.records]}

    def markdown(self) -> str:
        return markdown_table(self.summary())

    def csv_rows(self) -> list[dict[str, Any]]:
        rows = []
        for r in self.records:
            for m in self.methods:
                x = r.methods[m]
                caps = x.capabilities
                rows.append({
                    "grid_index": r.grid_index, "preset": r.preset, "seed": r.seed, "method": m,
                    "status": x.status, "certified": int(x.certified), "objective": x.objective,
                    "surface": x.surface or "", "candidate_index":
                    "" if x.candidate_index is None else x.candidate_index,
                    "runtime_s": x.runtime_s, "exact_evaluations": x.exact_evaluations,
                    "lp_solves": x.lp_solves, "d1": x.d1, "candidates": r.candidates,
                    "generation_s": r.generation_s,
                    **{k: ("" if caps.get(k) is None else caps[k])
                       for k in ("wrench", "reach", "mobility")},
                })
        return rows

    def write(self, out_dir: str | Path, *, plots: bool = True) -> dict[str, Path]:
        """Write bench.json, bench.csv, table.md and (plots) surfaces.png, conditions.png."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files = {"json": out / "bench.json", "csv": out / "bench.csv", "md": out / "table.md"}
        summary = self.summary()
        doc = {"summary": summary, "paper": PAPER_TABLE_I.get(self.mode, {}),
               "conditions": [r.to_dict() for r in self.records]}  # = to_dict(), summary once
        files["json"].write_text(json.dumps(doc, indent=2) + "\n")
        with files["csv"].open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
            w.writeheader()
            w.writerows(self.csv_rows())
        files["md"].write_text(markdown_table(summary) + "\n")
        if plots:
            from ctcs.bench.plots import plot_conditions, plot_surfaces

            files["surfaces_png"] = plot_surfaces(summary, out / "surfaces.png")
            files["conditions_png"] = plot_conditions(self.records, self.methods, self.mode,
                                                      out / "conditions.png")
        return files

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> BenchReport:
        """Read back a bench.json document."""
        s = doc["summary"]
        return cls(mode=s["mode"], methods=tuple(s["methods"]),
                   records=tuple(ConditionRecord.from_dict(r) for r in doc["conditions"]),
                   candidates_per_surface=s["candidates_per_surface"], seed=int(s["seed"]),
                   jobs=int(s["jobs"]), wall_time_s=float(s["wall_time_s"]),
                   trot_balance=s.get("trot_balance"))
