"""The Table I harness: report contents, metric properties, determinism, files, the CLI."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from ctcs.bench import BenchError, BenchReport, check_methods, pick_conditions, run_bench
from ctcs.selection.result import METHODS as ALL_METHODS

METHODS = ("exhaustive", "ctcs", "ground-only", "fixed-contact")
ROW_KEYS = {"certification_rate", "mean_objective", "selection_agreement",
            "runtime_s_per_condition", "speedup", "surface_selection_rate", "objective_gap_pct"}


@pytest.fixture(scope="module")
def evaluator():
    from ctcs.capability import ExactEvaluator

    return ExactEvaluator(threads=1)  # as run_bench's own: bitwise reproducible


@pytest.fixture(scope="module")
def report(tmp_path_factory, evaluator) -> BenchReport:
    return run_bench("sticking", 2, 60, METHODS, seed=0,
                     out_dir=tmp_path_factory.mktemp("bench"), progress=False,
                     evaluator=evaluator)


def _ctcs(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ctcs.cli.main", *args], capture_output=True,
                          text=True, timeout=120, check=False)


# ---------------------------------------------------------------------------- settings
def test_conditions_are_spread_evenly_and_validated():
    assert pick_conditions("sticking", "all") == list(range(196))
    assert pick_conditions("walking", 4) == [0, 49, 98, 147]
    assert pick_conditions("sticking", 196) == list(range(196))
    for bad in (0, 197, "3", 2.0, True):
        with pytest.raises(BenchError):
            pick_conditions("sticking", bad)
    with pytest.raises(BenchError):
        pick_conditions("running", 1)


def test_methods_are_validated():
    assert check_methods(None) == ALL_METHODS
    assert check_methods("ctcs,exhaustive,ctcs") == ("ctcs", "exhaustive")
    with pytest.raises(BenchError, match="bogus"):
        check_methods(["ctcs", "bogus"])


# ---------------------------------------------------------------------------- the report
def test_summary_has_the_table_keys(report):
    s = report.summary()
    assert s["mode"] == "sticking" and s["conditions"] == 2
    assert list(s["methods"]) == list(METHODS)
    surfaces = s["surfaces"]
    assert len(surfaces) == 9
    for m, row in s["methods"].items():
        assert set(row) == ROW_KEYS, m
        assert 0.0 <= row["certification_rate"] <= 1.0
        assert row["selection_agreement"] is None or 0.0 <= row["selection_agreement"] <= 1.0
        assert row["runtime_s_per_condition"] > 0.0 and row["speedup"] > 0.0
        assert set(row["surface_selection_rate"]) == set(surfaces)
        rates = list(row["surface_selection_rate"].values())
        assert all(0.0 <= r <= 1.0 for r in rates)
        if row["certification_rate"] > 0:
            assert sum(rates) == pytest.approx(1.0)
    avail = s["surface_availability_d1"]
    assert set(avail) == set(surfaces) and all(0.0 <= a <= 1.0 for a in avail.values())
    assert sum(avail.values()) == pytest.approx(1.0)
    assert all(0.0 <= p <= 1.0 for p in s["d1_pass_rate"].values())


def test_exhaustive_is_its_own_reference(report):
    row = report.summary()["methods"]["exhaustive"]
    assert row["certification_rate"] > 0, "the test conditions should be certifiable"
    assert row["selection_agreement"] == 1.0
    assert row["speedup"] == 1.0
    assert row["objective_gap_pct"] == 0.0


def test_baselines_never_certify_more_than_exhaustive(report):
    rows = report.summary()["methods"]
    for m in ("ground-only", "fixed-contact"):
        assert rows[m]["certification_rate"] <= rows["exhaustive"]["certification_rate"]
    for r in report.records:
        exh = r.methods["exhaustive"]
        for m in ("ground-only", "fixed-contact", "ctcs"):
            if r.methods[m].certified:  # a support contact never removes a T1 solution
                assert exh.certified, (r.preset, m)
        if exh.certified:  # Exhaustive is the exact argmax over D1
            assert r.methods["ctcs"].objective <= exh.objective + 1e-9
            assert r.methods["fixed-contact"].objective <= exh.objective + 1e-9


def test_records_are_consistent(report):
    for r in report.records:
        assert sum(r.candidates_per_surface.values()) == r.candidates
        assert sum(r.d1_per_surface.values()) == r.methods["exhaustive"].d1
        for s, n in r.d1_per_surface.items():
            assert 0 <= n <= r.candidates_per_surface[s]
        for x in r.methods.values():
            assert (x.surface is None) == (not x.certified) == (x.candidate_index is None)
            if not x.certified:
                assert x.objective == 0.0


def test_deterministic_for_a_seed_and_independent_of_jobs(report, tmp_path):
    again = run_bench("sticking", 2, 60, METHODS, seed=0, jobs=2, out_dir=tmp_path,
                      progress=False, plots=False)
    assert again.jobs == 2
    assert [r.seed for r in again.records] == [r.seed for r in report.records]
    for a, b in zip(report.records, again.records):
        assert a.preset == b.preset and a.d1_per_surface == b.d1_per_surface
        for m in METHODS:
            assert a.methods[m].selection() == b.methods[m].selection(), (a.preset, m)


def test_outputs_are_written(report):
    files = report.files
    for key in ("json", "csv", "md", "surfaces_png", "conditions_png"):
        assert files[key].is_file() and files[key].stat().st_size > 0, key
    doc = json.loads(files["json"].read_text())
    assert set(doc) == {"summary", "paper", "conditions"}
    assert len(doc["conditions"]) == 2
    back = BenchReport.from_dict(doc)
    assert back.summary()["methods"] == report.summary()["methods"]
    with files["csv"].open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * len(METHODS)
    md = files["md"].read_text()
    assert "Table I" in md and "3.17×" in md and "| ctcs |" in md
    assert files["surfaces_png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------------------- the CLI
def test_cli_bench_json(tmp_path):
    p = _ctcs("bench", "--mode", "sticking", "--conditions", "1", "--candidates-per-surface",
              "30", "--methods", "exhaustive,ctcs", "--out", str(tmp_path), "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["conditions"] == 1 and list(doc["methods"]) == ["exhaustive", "ctcs"]
    for row in doc["methods"].values():
        assert set(row) == ROW_KEYS
    assert (tmp_path / "bench.json").is_file()


@pytest.mark.parametrize("args", [
    ("--mode", "sticking", "--methods", "ctcs,bogus"),
    ("--mode", "running"),
    ("--mode", "sticking", "--conditions", "0"),
    ("--mode", "sticking", "--jobs", "two"),
])
def test_cli_bench_bad_input_is_one_line_exit_2(args):
    p = _ctcs("bench", *args)
    assert p.returncode == 2
    assert p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], p.stderr


# ---------------------------------------------------------------------------- the demo
def test_demo_compares_ctcs_with_exhaustive(tmp_path, evaluator):
    from ctcs.bench.demo import DEMO_TASKS, run_demo

    rep = run_demo(30, 0, tmp_path, progress=False, evaluator=evaluator)
    doc = rep.to_dict()
    assert [t["task"] for t in doc["tasks"]] == list(DEMO_TASKS)
    for t in doc["tasks"]:
        assert set(t["methods"]) == {"ctcs", "exhaustive"}
        assert t["speedup"] > 0 and isinstance(t["agreement"], bool)
        exh, ctcs = t["methods"]["exhaustive"], t["methods"]["ctcs"]
        assert ctcs["objective"] <= exh["objective"] + 1e-9
        assert sum(t["d1_per_surface"].values()) == exh["d1"]
    assert (tmp_path / "demo.png").read_bytes()[:4] == b"\x89PNG"
    json.dumps(doc)
    assert "paper/walking/2/30" in rep.text()
    assert doc["evaluator_threads"] == evaluator.threads
    assert f"exact evaluations on {evaluator.threads} thread(s)" in rep.text()
