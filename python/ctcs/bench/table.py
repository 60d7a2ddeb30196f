"""Table I as markdown, with the paper's figures beside this run's (SPEC §6).

The paper's figures come from its machine and its model (5000 candidates per surface, the
196 conditions of a mode); only the ratios measured within one run are comparable."""

from __future__ import annotations

from typing import Any

#: Paper figures (Table I) per mode and method; a missing key is not reported by the paper.
PAPER_TABLE_I: dict[str, dict[str, dict[str, float]]] = {
    "sticking": {
        "exhaustive": {"certification_rate": 0.918, "mean_objective": 3.5428,
                       "runtime_s_per_condition": 124.0, "speedup": 1.0},
        "ctcs": {"certification_rate": 0.918, "mean_objective": 3.5419,
                 "selection_agreement": 0.956, "runtime_s_per_condition": 39.1, "speedup": 3.17},
        "ground-only": {"certification_rate": 0.684},
        "fixed-contact": {"certification_rate": 0.485},
    },
    "walking": {
        "exhaustive": {"certification_rate": 0.918, "runtime_s_per_condition": 157.0,
                       "speedup": 1.0},
        "ctcs": {"certification_rate": 0.918, "selection_agreement": 1.0,
                 "runtime_s_per_condition": 62.1, "speedup": 2.53},
        "ground-only": {"certification_rate": 0.653},
        "fixed-contact": {"certification_rate": 0.418},
    },
}

_DASH = "—"


def _pct(v: float | None) -> str:
    return _DASH if v is None else f"{100.0 * v:.1f} %"


def _num(v: float | None, fmt: str) -> str:
    return _DASH if v is None else format(v, fmt)


def _speed(v: float | None) -> str:
    return _DASH if v is None else f"{v:.2f}×"


def _gap(v: float | None) -> str:
    return _DASH if v is None else f"{v:+.3f} %"


def markdown_table(summary: dict[str, Any]) -> str:
    """Table I (this run | paper) and the per-surface table of one bench summary."""
    mode = summary["mode"]
    paper = PAPER_TABLE_I.get(mode, {})
    rows = summary["methods"]
    cps = summary["candidates_per_surface"]
    lines = [
        f"## Table I — {mode}",
        "",
        f"{summary['conditions']} condition(s) of the paper grid, "
        f"{'configs default' if cps is None else cps} candidates per surface, seed "
        f"{summary['seed']}, {summary['jobs']} worker process(es). Runtime per condition = "
        "shared exact T1 screening + the method's own work; candidate generation "
        f"({summary['generation_s_per_condition']:.2f} s per condition) is shared and excluded. "
        "Speedup = Σ Exhaustive runtime / Σ method runtime, measured in this run.",
        "",
        "| method | certified | mean J | agreement | runtime / cond. [s] | speedup | ΔJ vs Exh. "
        "| paper: certified | paper: mean J | paper: agreement | paper: runtime [s] "
        "| paper: speedup |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for m, r in rows.items():
        p = paper.get(m, {})
        lines.append(
            f"| {m} | {_pct(r['certification_rate'])} | {_num(r['mean_objective'], '.4f')} "
            f"| {_pct(r['selection_agreement'])} | {_num(r['runtime_s_per_condition'], '.3f')} "
            f"| {_speed(r['speedup'])} | {_gap(r['objective_gap_pct'])} "
            f"| {_pct(p.get('certification_rate'))} | {_num(p.get('mean_objective'), '.4f')} "
            f"| {_pct(p.get('selection_agreement'))} "
            f"| {_num(p.get('runtime_s_per_condition'), '.1f')} | {_speed(p.get('speedup'))} |")
    surfaces = summary["surfaces"]
    avail = summary["surface_availability_d1"]
    passr = summary["d1_pass_rate"]
    head = " | ".join(f"selected: {m}" for m in rows)
    lines += [
        "",
        f"### Surfaces — {mode}",
        "",
        "D1 availability = the surface's share of D1, averaged over conditions; D1 pass rate = "
        "share of the surface's candidates in D1; selected = share of a method's certified "
        "conditions that select the surface.",
        "",
        f"| surface | D1 availability | D1 pass rate | {head} |",
        "|---|---:|---:|" + "---:|" * len(rows),
    ]
    for s in surfaces:
        sel = " | ".join(_pct(rows[m]["surface_selection_rate"].get(s, 0.0)) for m in rows)
        lines.append(f"| {s} | {_pct(avail[s])} | {_pct(passr[s])} | {sel} |")
    lines += ["", "Paper figures: the paper's machine and model (5000 candidates per surface, "
              "196 conditions per mode); compare ratios, not seconds."]
    return "\n".join(lines)
