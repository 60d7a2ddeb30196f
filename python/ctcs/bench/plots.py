"""PNG figures of a benchmark run (matplotlib, Agg canvas; no pyplot global state)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ctcs.bench.records import ConditionRecord


def _figure(width_in: float, height_in: float, **kw: Any) -> Figure:
    fig = Figure(figsize=(width_in, height_in), layout="constrained", **kw)
    FigureCanvasAgg(fig)
    return fig


def plot_surfaces(summary: dict[str, Any], path: Path) -> Path:
    """Grouped bars per surface: share of D1 vs each method's selection rate."""
    surfaces = summary["surfaces"]
    methods = list(summary["methods"])
    series = [("D1 availability", [summary["surface_availability_d1"][s] for s in surfaces])]
    series += [(f"selected: {m}", [summary["methods"][m]["surface_selection_rate"].get(s, 0.0)
                                   for s in surfaces]) for m in methods]
    fig = _figure(max(7.0, 0.9 * len(surfaces) + 2.0), 4.0)
    ax = fig.add_subplot()
    x = np.arange(len(surfaces))
    width = 0.8 / len(series)
    for k, (label, values) in enumerate(series):
        ax.bar(x + (k - (len(series) - 1) / 2) * width, values, width, label=label,
               color="0.6" if k == 0 else None)
    ax.set_xticks(x, surfaces, rotation=30, ha="right")
    ax.set_ylabel("share")
    ax.set_ylim(0.0, 1.0)
    ax.set_title(f"{summary['mode']}: surface availability in D1 vs selection rate "
                 f"({summary['conditions']} conditions)")
    ax.legend(fontsize="small")
    fig.savefig(path, dpi=120)
    return path


def plot_conditions(records: Sequence[ConditionRecord], methods: Sequence[str], mode: str,
                    path: Path) -> Path:
    """Objective J (0 when uncertified) and runtime [s] per condition, per method."""
    fig = _figure(9.0, 6.0)
    ax_j, ax_t = fig.subplots(2, 1, sharex=True)
    x = np.arange(len(records))
    markers = "osD^v<>"
    for k, m in enumerate(methods):
        j = [r.methods[m].objective for r in records]
        t = [r.methods[m].runtime_s for r in records]
        style = dict(marker=markers[k % len(markers)], markersize=4, linewidth=0.8, label=m)
        ax_j.plot(x, j, **style)
        ax_t.plot(x, t, **style)
    ax_j.set_ylabel("objective J (0: uncertified)")
    ax_j.set_title(f"{mode}: objective and runtime per condition")
    ax_j.legend(fontsize="small", ncol=min(4, len(methods)))
    ax_t.set_ylabel("runtime [s]")
    if all(r.methods[m].runtime_s > 0 for r in records for m in methods):
        ax_t.set_yscale("log")
    ax_t.set_xlabel("condition (direction/magnitude N)")
    if len(records) <= 24:
        ax_t.set_xticks(x, [r.preset.split("/", 2)[2] for r in records], rotation=60,
                        ha="right", fontsize="x-small")
    fig.savefig(path, dpi=120)
    return path


def plot_demo(records: Sequence[ConditionRecord], methods: Sequence[str], path: Path) -> Path:
    """Per task (one row): objective J and runtime per method, and D1 size per surface with
    each method's selected surface marked."""
    fig = _figure(13.0, 3.6 * len(records))
    axes = fig.subplots(len(records), 3, squeeze=False)
    colors = [f"C{k}" for k in range(len(methods))]
    for row, r in zip(axes, records):
        ax_j, ax_t, ax_s = row
        recs = [r.methods[m] for m in methods]
        ax_j.bar(methods, [x.objective for x in recs], color=colors)
        ax_j.set_ylabel("objective J")
        ax_j.set_title(f"{r.preset}: objective")
        for k, x in enumerate(recs):
            ax_j.annotate(f"{x.objective:.4f}" if x.certified else "none", (k, x.objective),
                          ha="center", va="bottom", fontsize="small")
        ax_t.bar(methods, [x.runtime_s for x in recs], color=colors)
        ax_t.set_ylabel("runtime [s]")
        ax_t.set_title("runtime (shared screening + own work)")
        for k, x in enumerate(recs):
            ax_t.annotate(f"{x.runtime_s:.2f} s", (k, x.runtime_s), ha="center", va="bottom",
                          fontsize="small")
        surfaces = list(r.candidates_per_surface)
        d1 = [r.d1_per_surface[s] for s in surfaces]
        selected = {x.surface for x in recs if x.surface is not None}
        ax_s.bar(surfaces, d1, color=["C3" if s in selected else "0.65" for s in surfaces])
        for k, m in enumerate(methods):
            s = r.methods[m].surface
            if s is not None:
                i = surfaces.index(s)
                ax_s.plot([i], [d1[i] * (1.04 + 0.08 * k) + 1], marker="v", color=colors[k],
                          linestyle="none", label=f"{m}: {s}")
        ax_s.set_ylabel("D1 members")
        ax_s.set_title(f"D1 per surface ({r.candidates} candidates)")
        ax_s.tick_params(axis="x", labelrotation=45, labelsize="small")
        if selected:
            ax_s.legend(fontsize="small")
    fig.savefig(path, dpi=110)
    return path
