"""Candidate generation (SPEC §4): sample θ per surface, realise in C++, keep what passes.

Sampling is uniform in the box of :func:`ctcs.candidates.theta.theta_bounds`. Each surface
draws from its own stream, ``numpy.random.default_rng([seed, crc32(surface name)])``, and the
result is exactly "draw θ one by one until ``per_surface`` pass, or until
``max_tries_factor × per_surface`` draws": samples are realised in batches (both cores, in
C++), and the draws after the ``per_surface``-th acceptance are discarded uncounted. So the
candidates of a surface depend only on (task, scene, seed, surface, per_surface), not on the
batch sizes, the thread count or which other surfaces are generated.
"""

from __future__ import annotations

import logging
import math
import time
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ctcs.candidates.realization import (
    REASON_NAMES,
    CandidateError,
    CandidateRealizer,
    RejectionReason,
    default_threads,
)
from ctcs.candidates.theta import THETA_SIZE
from ctcs.config import Config, default_config
from ctcs.model import RobotModel
from ctcs.scene import Scene, load_scene
from ctcs.task import TaskSpec

_log = logging.getLogger(__name__)

#: Rejection reasons (every reason but "accepted"), in C++ enum order.
REJECTION_REASONS: tuple[str, ...] = tuple(n for n in REASON_NAMES if n != "accepted")


@dataclass(frozen=True)
class SurfaceCounts:
    """Generation statistics of one surface.

    generated: θ samples realised (up to the last one kept); accepted: candidates kept;
    rejected: reason → count (every reason of :data:`REJECTION_REASONS`, zeros included);
    shortfall: per_surface − accepted (> 0 when the sample budget ran out);
    skipped: why the surface was not sampled at all (walking, v_b^d not tangent), else None."""

    name: str
    generated: int
    accepted: int
    rejected: Mapping[str, int]
    shortfall: int
    skipped: str | None = None

    @property
    def acceptance_rate(self) -> float:
        return self.accepted / self.generated if self.generated else 0.0


@dataclass(frozen=True, eq=False)
class CandidateSet:
    """Candidates that pass C1, C2, joint limits and the IKs, grouped by surface.

    surface_names: the surfaces considered (those skipped included, with no candidates);
    surface_index: (N,) int, into surface_names; theta: (N, 19); q: (N, 26) (Pinocchio,
    quaternion xyzw); counts: per surface name; generation_time_s: wall time of the call [s]."""

    surface_names: tuple[str, ...]
    surface_index: np.ndarray
    theta: np.ndarray
    q: np.ndarray
    counts: Mapping[str, SurfaceCounts]
    generation_time_s: float
    per_surface: int
    seed: int
    mode: str

    def __len__(self) -> int:
        return int(self.surface_index.shape[0])

    def scene_index(self, scene_names: Sequence[str]) -> np.ndarray:
        """(N,) int: each candidate's surface as an index into ``scene_names`` (a scene's
        ``names``)."""
        names = list(scene_names)
        return np.array([names.index(self.surface_names[i]) for i in self.surface_index], dtype=int)

    def indices(self, surface: str) -> np.ndarray:
        """Indices of the candidates on one surface."""
        if surface not in self.surface_names:
            raise CandidateError(f"unknown surface '{surface}' (have {', '.join(self.surface_names)})")
        return np.flatnonzero(self.surface_index == self.surface_names.index(surface))

    @property
    def shortfall(self) -> dict[str, int]:
        """Surfaces that did not reach per_surface: name → missing candidates."""
        return {n: c.shortfall for n, c in self.counts.items() if c.shortfall > 0}

    def summary(self) -> str:
        """A table of counts per surface (one line each)."""
        lines = [f"{'surface':<12} {'generated':>9} {'accepted':>8} {'rate':>6}  rejections"]
        for n in self.surface_names:
            c = self.counts[n]
            if c.skipped:
                lines.append(f"{n:<12} skipped: {c.skipped}")
                continue
            rej = ", ".join(f"{k} {v}" for k, v in c.rejected.items() if v)
            lines.append(f"{n:<12} {c.generated:>9} {c.accepted:>8} {c.acceptance_rate:>6.1%}  {rej}")
        lines.append(f"{len(self)} candidates in {self.generation_time_s:.2f} s")
        return "\n".join(lines)

    def save_npz(self, path: str | Path) -> None:
        """Write surface_names, surface_index, theta, q (and per_surface, seed, mode) to .npz."""
        np.savez(path, surface_names=np.array(self.surface_names), surface_index=self.surface_index,
                 theta=self.theta, q=self.q, per_surface=self.per_surface, seed=self.seed,
                 mode=self.mode)


def _surface_rng(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(name.encode())])


def generate_candidates(task: TaskSpec, scene: Scene | None = None, *, per_surface: int | None = None,
                        seed: int = 0, surfaces: Sequence[str] | None = None,
                        threads: int | None = None, robot: RobotModel | None = None,
                        config: Config | None = None) -> CandidateSet:
    """Sample and realise candidates for ``task`` on every surface (or ``surfaces``).

    per_surface: candidates wanted per surface (default: configs ``candidates.per_surface``);
    seed: integer ≥ 0; threads: C++ worker threads (default: the CPUs available).
    A surface that runs out of samples (``max_tries_factor × per_surface``) reports its
    shortfall in ``counts``; nothing is raised. In walking mode, surfaces to which v_b^d is
    not tangent are skipped with a reason (and a TaskError is raised if it is tangent to
    none of the scene's surfaces)."""
    t0 = time.perf_counter()
    if not isinstance(task, TaskSpec):
        raise CandidateError(f"task: expected a TaskSpec, got {type(task).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise CandidateError(f"seed: expected an integer >= 0, got {seed!r}")
    config = config if config is not None else default_config()
    n_want = config.candidates.per_surface if per_surface is None else per_surface
    if isinstance(n_want, bool) or not isinstance(n_want, (int, np.integer)) or n_want < 1:
        raise CandidateError(f"per_surface: expected an integer >= 1, got {n_want!r}")
    n_want = int(n_want)
    scene = scene if scene is not None else load_scene()
    task.check_scene(scene)
    realizer = CandidateRealizer(task, scene, surfaces=surfaces, robot=robot, config=config)
    cfg = realizer.config.candidates
    budget = cfg.max_tries_factor * n_want
    threads = threads or default_threads()

    S = len(realizer.surfaces)
    active = [i for i, s in enumerate(realizer.surfaces) if s.name not in realizer.skipped]
    rngs = {i: _surface_rng(int(seed), realizer.surfaces[i].name) for i in active}
    bounds = {i: realizer.theta_bounds(i) for i in active}
    theta_parts: dict[int, list[np.ndarray]] = {i: [] for i in active}
    q_parts: dict[int, list[np.ndarray]] = {i: [] for i in active}
    reason_parts: dict[int, list[np.ndarray]] = {i: [] for i in active}
    drawn = dict.fromkeys(active, 0)
    accepted = dict.fromkeys(active, 0)
    rounds = 0
    while True:
        batch: list[tuple[int, int]] = []
        for i in active:
            need = n_want - accepted[i]
            left = budget - drawn[i]
            if need <= 0 or left <= 0:
                continue
            rate = accepted[i] / drawn[i] if drawn[i] else 1.0
            n = min(left, math.ceil(1.15 * need / max(rate, 0.02)) + 16)
            batch.append((i, n))
        if not batch:
            break
        rounds += 1
        thetas = []
        for i, n in batch:
            lo, hi = bounds[i]
            thetas.append(rngs[i].uniform(lo, hi, size=(n, THETA_SIZE)))
        theta = np.concatenate(thetas)
        index = np.concatenate([np.full(n, i, dtype=np.int32) for i, n in batch])
        res = realizer.realize(theta, index, threads=threads)
        start = 0
        for (i, n), th in zip(batch, thetas):
            sl = slice(start, start + n)
            start += n
            theta_parts[i].append(th)
            q_parts[i].append(res.q[sl])
            reason_parts[i].append(res.reason[sl])
            drawn[i] += n
            accepted[i] += int(np.count_nonzero(res.reason[sl] == RejectionReason.ACCEPTED))

    counts: dict[str, SurfaceCounts] = {}
    out_theta, out_q, out_index = [], [], []
    zero = dict.fromkeys(REJECTION_REASONS, 0)
    for i, s in enumerate(realizer.surfaces):
        if s.name in realizer.skipped:
            counts[s.name] = SurfaceCounts(s.name, 0, 0, MappingProxyType(dict(zero)), n_want,
                                           skipped=realizer.skipped[s.name])
            continue
        reason = np.concatenate(reason_parts[i]) if reason_parts[i] else np.zeros(0, np.uint8)
        ok = np.flatnonzero(reason == RejectionReason.ACCEPTED)
        # The prefix up to the n_want-th acceptance: sequential sampling, batch-independent.
        n_gen = int(ok[n_want - 1]) + 1 if len(ok) >= n_want else len(reason)
        keep = ok[:n_want]
        hist = np.bincount(reason[:n_gen], minlength=len(REASON_NAMES))
        rejected = {name: int(hist[k]) for k, name in enumerate(REASON_NAMES) if name != "accepted"}
        counts[s.name] = SurfaceCounts(s.name, n_gen, len(keep), MappingProxyType(rejected),
                                       n_want - len(keep))
        out_theta.append(np.concatenate(theta_parts[i])[keep])
        out_q.append(np.concatenate(q_parts[i])[keep])
        out_index.append(np.full(len(keep), i, dtype=np.int32))
        if len(keep) < n_want:
            _log.warning("candidates: %s reached %d of %d after %d samples", s.name, len(keep),
                         n_want, n_gen)

    def _stack(parts, shape):
        return np.concatenate(parts) if parts else np.zeros(shape)

    theta_all = _stack(out_theta, (0, THETA_SIZE))
    q_all = _stack(out_q, (0, realizer.robot.nq))
    index_all = _stack(out_index, (0,)).astype(np.int32)
    for a in (theta_all, q_all, index_all):
        a.setflags(write=False)
    elapsed = time.perf_counter() - t0
    _log.info("candidates: %d on %d surfaces in %.2f s (%d rounds, %d threads)", len(index_all), S,
              elapsed, rounds, threads)
    return CandidateSet(surface_names=realizer.surface_names, surface_index=index_all,
                        theta=theta_all, q=q_all, counts=MappingProxyType(counts),
                        generation_time_s=elapsed, per_surface=n_want, seed=int(seed),
                        mode=task.mode)
