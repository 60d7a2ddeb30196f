"""The controller loop (SPEC §7): the 10 Hz MPC and the 500 Hz tracking layer on one code path.

:class:`Controller` holds a C++ ``Mpc`` and a C++ ``Tracker``. :meth:`Controller.step` is called
at the control rate (500 Hz) with the measured state and returns the per-motor command; every
``replan_period_s`` it replans:

* lockstep mode (tests, simulated clock): the solve runs synchronously inside ``step`` with
  no wall-clock deadline (``loop.lockstep_deadline: none``), so a run is deterministic;
* real-time mode (robot): the solve runs on a worker thread with the deadline
  ``loop.solve_deadline_s``; ``step`` never waits for it and the tracker keeps using the last
  accepted plan. A solve past its deadline keeps the previous plan and is counted by the MPC;
  a replan time that finds the worker still busy is counted as ``replans_skipped``. The first
  plan has no deadline (nothing earlier to keep): :meth:`Controller.prime` solves it on the
  caller's thread before the loop starts; without a prime the first ``step`` solves it.
  The deadline holds on the controller's clock (the states' time stamps): when that clock runs
  slower than the wall clock (a command-paced twin on a loaded host), :meth:`set_clock_rate`
  stretches the wall-clock budget by the same factor; on the robot the rate is 1.

Both modes call the same methods in the same order (observation → solve → hand the accepted
plan to the tracker); only who waits differs.
"""

from __future__ import annotations

import itertools
import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ctcs import _core
from ctcs.control.config import ControllerConfig, default_controller_config
from ctcs.control.reference import make_reference

log = logging.getLogger(__name__)

MODES = ("lockstep", "realtime")
#: Lowest controller-clock rate [s per s of wall clock] :meth:`Controller.set_clock_rate` takes
#: (a solve's wall-clock budget is stretched at most 1 / MIN_CLOCK_RATE times).
MIN_CLOCK_RATE = 0.05

#: Solves whose times and iterations a controller keeps for its statistics (the latest ones:
#: 1000 s of solves at 10 Hz). A controller on the robot runs for hours; its history must not
#: grow, nor every status copy all of it (:meth:`Controller.recent_stats`).
SOLVE_HISTORY = 10_000


class ControllerError(ValueError):
    """Bad controller input (mode, state sizes, NaN); the message says which."""


@dataclass(frozen=True)
class ControllerStats:
    """Counters of one controller; solve times in seconds."""

    steps: int
    replans: int                 #: solves started
    solves: int                  #: solves finished (as counted by the MPC)
    deadline_misses: int
    failures: int
    cold_retries: int            #: solves whose warm start failed and that were run again cold
    #: controller time [s] at which a safe stop put the robot on four feet under the current
    #: reference (None: it did not; a new reference re-arms the stop)
    safe_stop_s: float | None
    replans_skipped: int         #: real-time only: replan times that found the worker busy
    replans_dropped: int         #: replans dropped on request (``step(..., replan=False)``)
    #: wall-clock time of each solve [s], the latest ones (at most ``SOLVE_HISTORY``)
    solve_times_s: tuple[float, ...]
    solve_cpu_times_s: tuple[float, ...]     #: CPU time of the solving thread, same solves [s]
    iterations: tuple[int, ...]              #: Ipopt iterations, same solves
    last_plan_status: str
    #: same solves: the fresh plan's ``Plan.foot_friction_use``, the share of the friction
    #: pyramid (μ_g/√2 per axis, the LPs' and the MPC's) that its first interval asks of its
    #: most-used stance foot, max(|f_x|, |f_y|)/(μ_g/√2 · f_z) (1: on the pyramid's edge, whose
    #: corners are on the Coulomb cone: any force error slips the foot); NaN for a solve without
    #: a fresh plan
    foot_friction_use: tuple[float, ...] = ()


#: A plan that asks a stance foot for this share of its friction pyramid or more has it on the
#: pyramid's edge, whose corners lie on the Coulomb cone (``Plan.foot_friction_use``).
FRICTION_EDGE = 0.99


class Controller:
    """MPC + tracker. ``reference``: a ``ctcs._core.mpc.Reference`` (see
    :func:`ctcs.control.make_reference`); ``mode``: "lockstep" or "realtime"."""

    def __init__(self, reference: Any, *, mode: str = "lockstep",
                 config: ControllerConfig | None = None, robot: Any | None = None,
                 ground_mu: float | None = None) -> None:
        from ctcs import _core
        from ctcs.model import load_robot

        if mode not in MODES:
            raise ControllerError(f"mode: must be one of {MODES}, got {mode!r}")
        self.mode = mode
        self.config = config if config is not None else default_controller_config()
        self.robot = robot if robot is not None else load_robot()
        urdf = str(self.robot.urdf_path)
        self.mpc = _core.mpc.Mpc(urdf, self.config.mpc_settings(self.robot, ground_mu))
        self.tracker = _core.mpc.Tracker(urdf, self.config.tracker_settings(self.robot, ground_mu))
        self._lock = threading.Lock()
        self._pending: Any | None = None   # plan handed over by the worker
        self._request: tuple[float, np.ndarray, np.ndarray, float] | None = None
        self._clock_rate = 1.0             # controller-clock s per wall s (set_clock_rate)
        self._wake = threading.Condition(self._lock)
        self._busy = False
        self._stop = False
        self._worker: threading.Thread | None = None
        self._next_replan = -math.inf
        self._steps = 0
        self._replans = 0
        self._skipped = 0
        self._dropped = 0
        self._times: deque[float] = deque(maxlen=SOLVE_HISTORY)
        self._cpu: deque[float] = deque(maxlen=SOLVE_HISTORY)
        self._iters: deque[int] = deque(maxlen=SOLVE_HISTORY)
        self._friction_use: deque[float] = deque(maxlen=SOLVE_HISTORY)
        self._last_status = "hold"
        self._counts = (0, 0, 0, 0)       # (solves, deadline misses, failures, cold retries), read from the MPC
        self._accepted: Any | None = None  # copy of the MPC's current plan after the last solve
        self._first_solved = False         # a first solve ran (prime, or step's synchronous one)
        self._worker_error: BaseException | None = None
        self._failures_in_row = 0                # MPC solves in a row that failed (not at a deadline)
        self._misses_in_row = 0                  # ... that stopped at their deadline without a plan
        self._safe_stop_due_s: float | None = None  # a safe stop waits for this touchdown [s]
        self._safe_stop_s: float | None = None      # when the stand reference took over [s]
        self._ticks_on_reference = 0  # tracker updates since the reference was set (0: no foot has lifted)
        self._friction_edge_logged = False  # a plan at FRICTION_EDGE was reported under this reference
        self.reference = reference
        self.set_reference(reference)
        if mode == "realtime":
            self._worker = threading.Thread(target=self._work, name="ctcs-mpc", daemon=True)
            self._worker.start()

    # ------------------------------------------------------------------ public API
    def set_reference(self, reference: Any) -> None:
        """New reference for both layers (e.g. after an online reselection)."""
        with self._lock:
            if self._busy:
                raise ControllerError("set_reference: a solve is running; call between replans")
            self.mpc.set_reference(reference)
        self.tracker.set_reference(reference)
        self.reference = reference
        self._failures_in_row = self._misses_in_row = 0
        self._safe_stop_due_s = None   # a new task cancels a pending stop and re-arms it
        self._safe_stop_s = None
        self._ticks_on_reference = 0
        self._friction_edge_logged = False
        self._next_replan = -math.inf  # replan at the next step

    def prime(self, t_s: float, q: np.ndarray, v: np.ndarray) -> None:
        """Solve the first plan now, on the calling thread, from (t_s [s], q (nq,), v (nv,)),
        without a wall-clock deadline (no earlier plan exists that a late one would be dropped
        for), and hand it to the tracker; the next replan falls due one period later.

        Real-time users call it before the first :meth:`step`, from the thread that builds the
        controller, so that the control loop never waits for a (cold, slow) first solve; a
        controller that was not primed solves its first plan inside :meth:`step`."""
        q, v = self._check_inputs(t_s, q, v)
        self._replans += 1
        self._solve_now(t_s, q, v, self.config.loop.lockstep_deadline_s)
        self._next_replan = t_s + self.config.loop.replan_period_s

    def set_clock_rate(self, rate: float) -> None:
        """Real time: the controller's clock (the t_s handed to :meth:`step`) advances ``rate``
        seconds per second of wall clock. Each later solve gets the wall-clock deadline
        ``loop.solve_deadline_s / rate``, so that a plan is due before the next replan on the
        controller's clock, not on the wall clock. Clipped to [MIN_CLOCK_RATE, 1]; a
        non-finite or non-positive rate raises ControllerError."""
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
            raise ControllerError(f"clock rate must be a finite number > 0, got {rate!r}")
        self._clock_rate = min(1.0, max(MIN_CLOCK_RATE, float(rate)))

    @property
    def solve_deadline_s(self) -> float:
        """The wall-clock budget [s] of the next real-time solve (see set_clock_rate)."""
        return self.config.loop.solve_deadline_s / self._clock_rate

    def step(self, t_s: float, q: np.ndarray, v: np.ndarray, *, replan: bool = True):
        """One control tick at t_s [s] with q (nq,), v (nv,) → ``ctcs._core.mpc.MotorCommand``
        (19 motors, tree order).

        replan: False drops a replan that falls due at this tick (fault injection: a lost
        or late plan); it is counted in ``stats.replans_dropped`` and the tracker keeps the
        last accepted plan."""
        q, v = self._check_inputs(t_s, q, v)
        if self._worker_error is not None:
            raise RuntimeError("MPC worker failed") from self._worker_error
        self._steps += 1
        self._safe_stop_if_due(t_s, q)
        if t_s >= self._next_replan - 1e-9:
            period = self.config.loop.replan_period_s
            # On the 10 Hz grid from the first replan; after a gap, restart the grid at t_s.
            nxt = self._next_replan + period
            self._next_replan = nxt if t_s < nxt - 1e-9 else t_s + period
            if replan:
                self._replan(t_s, q, v)
            else:
                self._dropped += 1
        if self.mode == "realtime":
            with self._lock:
                plan, self._pending = self._pending, None
            if plan is not None:
                self.tracker.set_plan(plan)
        if self._ticks_on_reference == 0:
            self._safe_stop_if_due(t_s, q)  # the trot's first solve failed: stand before any foot lifts
        self._ticks_on_reference += 1
        return self.tracker.update(t_s, q, v)

    @property
    def stats(self) -> ControllerStats:
        """Counters, and the times and iterations of the latest ``SOLVE_HISTORY`` solves."""
        return self.recent_stats(SOLVE_HISTORY)

    def recent_stats(self, solves: int) -> ControllerStats:
        """:attr:`stats` with the times and iterations of the latest ``solves`` solves only
        (what a status at 20 Hz reads: it copies those, not the whole history)."""
        if isinstance(solves, bool) or not isinstance(solves, int) or solves < 0:
            raise ControllerError(f"solves must be an integer >= 0, got {solves!r}")

        def tail(d: deque) -> tuple:
            return tuple(itertools.islice(reversed(d), solves))[::-1]

        # Counters are copied from the MPC by the thread that ran the solve, so reading them
        # never touches the MPC while a solve is running.
        with self._lock:
            solves_done, misses, failures, retries = self._counts
            return ControllerStats(
                steps=self._steps, replans=self._replans, solves=solves_done,
                deadline_misses=misses, failures=failures, cold_retries=retries,
                safe_stop_s=self._safe_stop_s,
                replans_skipped=self._skipped, replans_dropped=self._dropped,
                solve_times_s=tail(self._times), solve_cpu_times_s=tail(self._cpu),
                iterations=tail(self._iters), last_plan_status=self._last_status,
                foot_friction_use=tail(self._friction_use))

    @property
    def plan(self):
        """The MPC's current (last accepted) plan after the last finished solve (None before)."""
        with self._lock:
            return self._accepted

    def wait_idle(self, timeout_s: float = 5.0) -> bool:
        """Real-time mode: wait until no solve is running (tests, shutdown)."""
        with self._wake:
            return self._wake.wait_for(lambda: not self._busy and self._request is None, timeout_s)

    def close(self) -> None:
        """Stop the worker thread (real-time mode)."""
        if self._worker is None:
            return
        with self._wake:
            self._stop = True
            self._wake.notify_all()
        self._worker.join(timeout=5.0)
        self._worker = None

    def __enter__(self) -> Controller:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    def _check_inputs(self, t_s: float, q: np.ndarray,
                      v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) as checked float arrays; t_s must be finite."""
        q = self._check(q, self.robot.nq, "q")
        v = self._check(v, self.robot.nv, "v")
        if not math.isfinite(t_s):
            raise ControllerError("t_s: must be finite")
        return q, v

    @staticmethod
    def _check(x: np.ndarray, n: int, name: str) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape != (n,):
            raise ControllerError(f"{name}: expected shape ({n},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ControllerError(f"{name}: contains NaN or inf")
        return a

    def _record(self, t_s: float, plan: Any, accepted: Any, cpu_s: float, solver_status: str) -> None:
        """Bookkeeping after the solve observed at t_s [s] (caller holds the lock in real-time
        mode)."""
        self._counts = (self.mpc.solves, self.mpc.deadline_misses, self.mpc.failures,
                        self.mpc.cold_retries)
        self._accepted = accepted
        self._times.append(plan.solve_time_s)
        self._cpu.append(cpu_s)
        self._iters.append(plan.iterations)
        use = plan.foot_friction_use if plan.fresh else math.nan
        self._friction_use.append(use)
        if use >= FRICTION_EDGE and not self._friction_edge_logged:
            self._friction_edge_logged = True
            log.warning("MPC plan at t=%.3f s asks a stance foot for %.0f %% of its friction pyramid: "
                        "the stance is at its friction limit and a foot may slip "
                        "(reported once per reference)", t_s, 100 * use)
        self._last_status = plan.status
        if not plan.fresh:
            log.warning("MPC solve at t=%.3f s: %s (Ipopt: %s; %.1f ms, %d iterations); keeping the "
                        "previous plan of t=%.3f s", t_s, plan.status, solver_status,
                        1e3 * plan.solve_time_s, plan.iterations, plan.t0_s)
        if plan.status == "failed":
            self._failures_in_row += 1
        elif plan.status == "deadline_missed":
            self._misses_in_row += 1
        elif plan.fresh:
            self._failures_in_row = self._misses_in_row = 0
        loop = self.config.loop
        due = ((loop.safe_stop_after_failures and self._failures_in_row >= loop.safe_stop_after_failures)
               or (loop.safe_stop_after_missed_deadlines
                   and self._misses_in_row >= loop.safe_stop_after_missed_deadlines))
        gait = self.reference.gait
        if (due and self._safe_stop_due_s is None and self._safe_stop_s is None
                and gait.kind == _core.mpc.GaitKind.TROT):
            # Stand when the swinging pair lands: the end of the current half period; or at once
            # when the trot has not run a tick yet (its first solve failed: all four feet are down).
            started = self._ticks_on_reference > 0
            self._safe_stop_due_s = gait.half_start(t_s) + 0.5 * gait.period_s if started else t_s
            log.warning("MPC without a plan while trotting (%d failure(s), %d missed deadline(s) in "
                        "a row): the robot stands %s, t=%.3f s (safe stop)",
                        self._failures_in_row, self._misses_in_row,
                        "at the next touchdown" if started else "before its first step",
                        self._safe_stop_due_s)

    def _safe_stop_if_due(self, t_s: float, q: np.ndarray) -> None:
        """Put a scheduled safe stop in force once its time (t_s [s]) has come."""
        if self._safe_stop_due_s is not None and t_s >= self._safe_stop_due_s - 1e-9:
            self._try_safe_stop(t_s, q)

    def _try_safe_stop(self, t_s: float, q: np.ndarray) -> None:
        """Replace the trot by a four-foot stand where the robot is: the measured q, the tool
        held at p_e^d(t_s) with the task's wrench, the support (if any) held sticking inside
        ``mpc.support_friction_margin`` · μ_k (the least friction it offers). Real time: waits
        for a running solve to finish (retried at the next tick)."""
        with self._lock:
            if self._busy or self._request is not None:
                return
        ref = self.reference
        sc = ref.support
        kw: dict[str, Any] = {}
        if sc.mode != _core.mpc.SupportMode.NONE:
            kw = dict(support="sticking", support_frame=sc.frame, support_normal=np.asarray(sc.normal),
                      support_point_m=(None if not np.all(np.isfinite(sc.point_m))
                                       else np.asarray(sc.point_m)),
                      mu_static=self.config.mpc.support_friction_margin * sc.mu_kinetic,
                      mu_kinetic=sc.mu_kinetic)
        stand = make_reference(q, mode="sticking", ee_wrench=np.asarray(ref.ee_wrench),
                               ee_position_m=np.asarray(ref.ee_position_at(t_s)), t_ref_s=t_s,
                               config=self.config, robot=self.robot, **kw)
        self.set_reference(stand)
        self._safe_stop_due_s = None
        self._safe_stop_s = t_s
        log.warning("safe stop at t=%.3f s: standing on four feet", t_s)

    def _solve_now(self, t_s: float, q: np.ndarray, v: np.ndarray, deadline_s: float) -> None:
        """One solve on the calling thread; its accepted plan goes to the tracker."""
        with self._lock:
            if self._busy:
                raise ControllerError("a solve is running on the worker")
            self.mpc.set_observation(t_s, q, v)
            c0 = time.thread_time()
            plan = self.mpc.solve(deadline_s)
            cpu = time.thread_time() - c0
            accepted = self.mpc.plan
            self._record(t_s, plan, accepted, cpu, self.mpc.last_solver_status)
            self._first_solved = True
        self.tracker.set_plan(accepted)

    def _replan(self, t_s: float, q: np.ndarray, v: np.ndarray) -> None:
        self._replans += 1
        # Real time: a controller that was not primed solves its very first plan in step(),
        # without a deadline, so the tracker never runs without one (a plan-less start let a
        # leaning stance sag ~1 cm before the worker's first plan arrived). Once only: a failed
        # first solve does not stall every later tick.
        if self.mode == "lockstep" or not self._first_solved:
            self._solve_now(t_s, q, v, self.config.loop.lockstep_deadline_s)
            return
        with self._wake:
            if self._busy or self._request is not None:
                self._skipped += 1
                return
            self._request = (t_s, q.copy(), v.copy(), self.solve_deadline_s)
            self._wake.notify_all()

    def _work(self) -> None:
        while True:
            with self._wake:
                self._wake.wait_for(lambda: self._stop or self._request is not None)
                if self._stop:
                    return
                t_s, q, v, deadline_s = self._request  # type: ignore[misc]
                self._request = None
                self._busy = True
            try:
                self.mpc.set_observation(t_s, q, v)
                c0 = time.thread_time()
                plan = self.mpc.solve(deadline_s)
                cpu = time.thread_time() - c0
                accepted = self.mpc.plan
                solver_status = self.mpc.last_solver_status
                counts = (self.mpc.solves, self.mpc.deadline_misses, self.mpc.failures,
                          self.mpc.cold_retries)
            except BaseException as e:  # surfaced by the next step()
                with self._wake:
                    self._worker_error = e
                    self._busy = False
                    self._wake.notify_all()
                return
            with self._wake:
                self._record(t_s, plan, accepted, cpu, solver_status)
                self._counts = counts
                self._pending = accepted
                self._busy = False
                self._wake.notify_all()
