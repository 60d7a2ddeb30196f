"""The onboard selection worker: a child process at the configured niceness that answers
selections and reports failures as typed errors."""

from __future__ import annotations

import os

import pytest

from ctcs.onboard.selection_worker import SelectionFailed, SelectionWorker


def _nice_of(pid: int) -> int:
    return os.getpriority(os.PRIO_PROCESS, pid)


def test_worker_runs_niced_and_selects():
    from ctcs.task import preset

    w = SelectionWorker(warmup=False, nice=7)
    try:
        assert w.wait_ready(120.0)
        assert _nice_of(w.pid) == min(19, _nice_of(os.getpid()) + 7)
        out = w.select(preset("paper/sticking/5/20").to_dict(), method="ctcs",
                       candidates_per_surface=3, seed=0, timeout_s=120.0)
        assert out.result["status"] in ("selected", "no_certified_candidate")
        assert out.wall_s >= out.seconds > 0
        with pytest.raises(SelectionFailed, match="TaskError|mode"):
            w.select({"mode": "flying"}, method="ctcs", candidates_per_surface=3, seed=0,
                     timeout_s=60.0)
    finally:
        w.close()


@pytest.mark.parametrize("nice", [-1, 20, 1.5])
def test_bad_niceness_is_refused(nice):
    with pytest.raises(ValueError, match="nice"):
        SelectionWorker(warmup=False, nice=nice)
