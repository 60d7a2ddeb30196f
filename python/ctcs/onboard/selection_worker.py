"""Selection off the control thread: ``ctcs.selection.select`` in a child process.

A selection is seconds of Python and C++ work; in the controller's process it would share
the GIL with the 500 Hz loop. :class:`SelectionWorker` runs it in one long-lived child
(``spawn`` start method: no fork of a process that holds zenoh threads). Requests are
served one at a time; a request that takes longer than its timeout kills and restarts the
child and raises :class:`SelectionTimeout`. The child exits by itself when its parent goes
away (its pipe closes).
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import threading
import time
from dataclasses import dataclass
from typing import Any

__all__ = ["SelectionFailed", "SelectionOutcome", "SelectionTimeout", "SelectionWorker"]

log = logging.getLogger(__name__)


#: The largest niceness increment (POSIX: 0..19).
MAX_NICE = 19


class SelectionFailed(RuntimeError):
    """The selection raised in the worker (the message carries the worker's error)."""


class SelectionTimeout(RuntimeError):
    """The selection did not finish within its timeout (the worker was restarted)."""


@dataclass(frozen=True)
class SelectionOutcome:
    """One selection: ``result`` (``SelectionResult.to_dict()`` plus ``task``), the worker's
    compute time ``seconds`` [s] and the round trip ``wall_s`` [s] seen by the caller."""

    result: dict[str, Any]
    seconds: float
    wall_s: float


def _worker_main(conn: Any, warmup: bool, nice: int) -> None:  # runs in the child
    import logging as _logging
    import os

    _logging.basicConfig(level=_logging.WARNING)
    if nice:
        os.nice(nice)   # below the real-time loops of the parent, the bridges and the twin
    from ctcs.selection import select
    from ctcs.task import TaskSpec, preset

    if warmup:  # load the evaluator and candidate machinery once
        try:
            select(preset("paper/sticking/5/20"), candidates_per_surface=2, seed=0)
        except Exception:  # noqa: BLE001 - the first real request reports problems
            pass
    conn.send(("ready", None, 0.0))
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return
        if request is None:
            return
        task_doc, method, n, seed = request
        t0 = time.perf_counter()
        try:
            task = TaskSpec.from_dict(task_doc)
            res = select(task, method=method, candidates_per_surface=n, seed=seed)
            doc = res.to_dict()
            doc["task"] = task.to_dict()
            conn.send(("ok", doc, time.perf_counter() - t0))
        except Exception as e:  # noqa: BLE001 - reported to the caller
            conn.send(("error", f"{type(e).__name__}: {e}", time.perf_counter() - t0))


class SelectionWorker:
    """A selection child process (see the module docstring).

    Args:
        warmup: run one tiny selection at start so the first real one is not slower.
        nice: niceness increment of the child (0: the parent's priority).
    """

    def __init__(self, *, warmup: bool = True, nice: int = 0) -> None:
        if type(nice) is not int or not 0 <= nice <= MAX_NICE:
            raise ValueError(f"SelectionWorker: nice must be an int in 0..{MAX_NICE}, "
                             f"got {nice!r}")
        self._ctx = mp.get_context("spawn")
        self._warmup = warmup
        self._nice = nice
        self._lock = threading.Lock()
        self._proc: Any = None
        self._conn: Any = None
        self._ready = False
        self.requests = 0
        self.restarts = 0
        self._start()

    def _start(self) -> None:
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_worker_main, args=(child, self._warmup, self._nice),
                                 name="ctcs-selection", daemon=True)
        proc.start()
        child.close()
        self._proc, self._conn, self._ready = proc, parent, False

    def _wait_ready(self, deadline: float) -> None:
        if self._ready:
            return
        while not self._conn.poll(0.05):
            if not self._proc.is_alive():
                raise SelectionFailed("selection worker died while starting")
            if time.monotonic() > deadline:
                raise SelectionTimeout("selection worker did not start in time")
        kind, _, _ = self._conn.recv()
        self._ready = kind == "ready"

    @property
    def pid(self) -> int | None:
        """The child's process id (None once closed)."""
        return None if self._proc is None else self._proc.pid

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait until the child has started (and warmed up); True if it has."""
        with self._lock:
            try:
                self._wait_ready(time.monotonic() + timeout_s)
            except (SelectionTimeout, SelectionFailed):
                return False
            return True

    def select(self, task_doc: dict[str, Any], *, method: str, candidates_per_surface: int,
               seed: int, timeout_s: float) -> SelectionOutcome:
        """One selection for the task document ``task_doc`` (validated by the caller).

        Raises:
            SelectionTimeout: not done within ``timeout_s`` [s] (worker restarted).
            SelectionFailed: the selection raised (e.g. the task does not fit the scene).
        """
        with self._lock:
            t0 = time.monotonic()
            deadline = t0 + timeout_s
            self._wait_ready(deadline)
            self.requests += 1
            self._conn.send((task_doc, method, candidates_per_surface, seed))
            while not self._conn.poll(0.05):
                if not self._proc.is_alive() or time.monotonic() > deadline:
                    dead = not self._proc.is_alive()
                    self._restart()
                    if dead:
                        raise SelectionFailed("selection worker died")
                    raise SelectionTimeout(f"selection took longer than {timeout_s:g} s")
            kind, payload, seconds = self._conn.recv()
            wall = time.monotonic() - t0
        if kind != "ok":
            raise SelectionFailed(str(payload))
        return SelectionOutcome(payload, float(seconds), wall)

    def _restart(self) -> None:
        self.restarts += 1
        log.warning("selection worker: restarting")
        self._kill()
        self._start()

    def _kill(self) -> None:
        if self._proc is None:
            return
        try:
            self._conn.close()
        except OSError:
            pass
        self._proc.terminate()
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=5.0)
        self._proc = None

    def close(self) -> None:
        """Stop the child (idempotent)."""
        if self._proc is None:
            return
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        self._proc.join(timeout=2.0)
        self._kill()
