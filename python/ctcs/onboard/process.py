"""``ctcs controller``: the onboard process (docs/protocols.md §7).

:class:`OnboardProcess` runs the controller (real-time mode) against the bridges and
serves the remote API under ``ctcs/<robot>/``:

* inputs: ``ctcs/<robot>/go2/lowstate`` (``LowState_`` relayed by ``ctcs bridge go2``),
  ``ctcs/<robot>/nero/state`` (relayed by ``ctcs bridge nero``), the bridges' status;
* outputs: ``ctcs/<robot>/go2/lowcmd`` (legs, every control tick), ``ctcs/<robot>/nero/cmd``
  (arm targets every ``arm_command_period_s``; enable / estop);
* remote API (:class:`firmware_bridge.remote.RemoteServer`): ``select`` (query: task →
  selection result), ``task`` (put: reselection, then the controller switches to the new
  reference without stopping; the ack carries the outcome), ``estop``, ``status``
  (published every ``status_period_s``, 20 Hz).

Threads: the control loop (one thread, 500 Hz: a tick on each new Go2 state, and at the
latest one control period after the previous tick, so the loop runs on the state stream when
it flows and on the wall clock when it does not — the watchdogs keep ticking); the status
publisher; the remote server's worker (select/task requests, one at a time); zenoh's
callback threads (latest state, estop flag). Selection runs in a child process
(:class:`~ctcs.onboard.selection_worker.SelectionWorker`), so it never holds the control
loop's GIL. The controller's MPC solves on its own worker thread (``Controller`` real-time).

Modes (status ``mode``): ``starting`` (no state yet) → ``standing`` (holding the start
configuration, no support) → ``placing`` (twin only: the twin is put at the selected
stance) → ``tracking`` (the selected support and task); ``estop`` (latched until restart:
damping to the legs, 0x150 stop to the arm) and ``watchdog`` (relayed state older than
``state_timeout_s``: damping; latched until the next accepted ``task`` put once state is
fresh again).

Time base: the controller's clock is the Go2's ``tick`` [ms] of the newest state (the
twin's simulated time), so the MPC and the physics agree even when the twin runs slower
than real time; the watchdogs use the wall clock.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from ctcs.onboard.config import OnboardConfig
from ctcs.onboard.estimator import LegOdometry
from ctcs.onboard.selection_worker import SelectionFailed, SelectionTimeout, SelectionWorker
from firmware_bridge.bridges.go2_link import Go2Link
from firmware_bridge.bridges.relay import RelayPayloadError, encode_relay, float_list, parse_relay, relay_keys
from firmware_bridge.codecs.errors import CodecError
from firmware_bridge.codecs.unitree_go import (
    LowStateMotors,
    decode_lowstate_motors,
    encode_lowcmd,
    encode_lowcmd_motors,
)
from firmware_bridge.remote import RemoteServer
from firmware_bridge.remote.messages import RemoteError
from firmware_bridge.transports.zenoh_transport import BytesPublisher, BytesSubscriber, open_session

__all__ = ["OnboardProcess", "TWIN_LOAD_KEY", "TWIN_PLACE_KEY", "with_commanded_arm"]

log = logging.getLogger(__name__)

#: Window [s of wall clock] over which the controller's clock rate (Go2 ticks per wall second)
#: is measured for :meth:`ctcs.control.Controller.set_clock_rate`.
CLOCK_RATE_WINDOW_S = 0.5
#: Latest MPC solves the status's solve statistics (mean, p99, median iterations) cover.
STATUS_SOLVES = 200
#: Twin-only keys (``ctcs twin``): the end-effector load and the placement.
TWIN_LOAD_KEY = "ctcs/twin/load"
TWIN_PLACE_KEY = "ctcs/twin/place"

_MODES = ("starting", "standing", "placing", "tracking", "estop", "watchdog")


def _finite_or_none(x: Any) -> Any:
    """A JSON-safe copy: non-finite floats become None, numpy values plain Python."""
    if isinstance(x, dict):
        return {str(k): _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite_or_none(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return _finite_or_none(x.tolist())
    return x


@dataclass
class _Go2Sample:
    msg: LowStateMotors
    stamp_s: float   # wall clock of receipt [s]


@dataclass
class _NeroSample:
    q_rad: list[float]
    dq_rad_s: list[float] | None
    stamp_s: float   # wall clock of receipt [s]
    estop: bool | None


@dataclass
class _Switch:
    """A new task and its selection, handed from the task handler to the control loop."""

    seq: int
    task: Any
    result: dict[str, Any]
    received_s: float
    done: threading.Event
    controller: Any = None
    reference: Any = None
    retired: Any = None      # the controller it replaced: closed by the task handler, since
                             # joining its MPC worker (mid-solve) would stall the control loop
    reselection_s: float | None = None   # put received → new controller in force [s]
    error: str | None = None


class OnboardProcess:
    """The onboard controller process (see the module docstring).

    Args:
        config: configs/onboard.yaml.
        robot_id: the ``<robot>`` key chunk (default: the config's).
        zenoh_endpoint: the stack endpoint to connect to (default: the config's).
        twin: use the twin-only keys (placement at the selected stance, the task's load).
        q_start: configuration (nq,) the robot starts at (default: the nominal stand).
    """

    def __init__(self, config: OnboardConfig, *, robot_id: str | None = None,
                 zenoh_endpoint: str | None = None, twin: bool = False,
                 q_start: np.ndarray | None = None) -> None:
        from ctcs.control import default_controller_config
        from ctcs.model import load_robot
        from ctcs.scene import load_scene

        self.config = config
        self.settings = config.controller
        self.robot_id = robot_id or config.robot_id
        self.twin = twin
        self.robot = load_robot()
        self.scene = load_scene()
        self.ctrl_config = default_controller_config()
        self.control_period_s = float(self.ctrl_config.loop.control_period_s)
        self.q_start = (self.robot.nominal_stand.copy() if q_start is None
                        else self.robot.check_q(q_start).copy())
        self.estimator = LegOdometry(self.robot, self.settings.stance_force_min_N)
        self.keys = relay_keys(self.robot_id)
        order = self.robot.joint_order
        self._leg_idx = order.leg_indices
        self._arm_idx = order.arm_indices
        self._wire_from_tree = order.wire_from_tree
        self._leg_q_idx = np.array([self.robot.q_index(n) for n in order.leg_tree])
        self._damping = encode_lowcmd(
            Go2Link.damping_command(config.go2_bridge["damping_kd_Nms_per_rad"]))

        self._lock = threading.Lock()
        self._state_arrived = threading.Condition(self._lock)   # notified by _on_lowstate
        self._stop = threading.Event()
        self._go2: _Go2Sample | None = None
        self._nero: _NeroSample | None = None
        self._bridge_status: dict[str, dict[str, Any]] = {}
        self._count: Counter[str] = Counter()
        self._estop = False
        self._estop_reason: str | None = None
        self._estop_sent = 0.0
        self._mode = "starting"
        self._watchdog_reason: str | None = None
        self._watchdog_trips = 0
        self._rearm_s = -math.inf
        self._rearm_grace_s = 2.0 * max(config.go2_bridge["status_period_s"],
                                        config.nero_bridge["status_period_s"])
        self._pending: _Switch | None = None
        self._task_seq = 0
        self._active: dict[str, Any] | None = None      # the accepted task + selection
        self._reselection_last_s: float | None = None   # put → tracking of the last task [s]
        self._reselection_count = 0
        self._snapshot: dict[str, Any] = {}
        self._q_est: np.ndarray | None = None
        self._controller: Any = None
        self._reference: Any = None
        self._placing: tuple[_Switch, np.ndarray, float] | None = None
        self._t0_tick_ms: int | None = None
        self._last_arm_s = -math.inf
        self._arm_cmd: tuple[np.ndarray, np.ndarray] | None = None  # last (q, q̇) sent, J1..J7
        self._loop = {"ticks": 0, "late_ticks": 0, "max_tick_s": 0.0,
                      "max_command_gap_s": 0.0, "command_gaps_over_timeout": 0,
                      "clock_rate": 1.0, "repeated_commands": 0}
        # (state, controller, leg payload) of the last computed command: a tick without a new
        # state repeats it
        self._last_computed: tuple[_Go2Sample, Any, bytes] | None = None
        self._snapshot_s = -math.inf     # when the tracking errors were last taken
        self._rate_ref: tuple[int, float] | None = None   # (Go2 tick [ms], its receipt [s])
        self._last_lowcmd_s: float | None = None
        self._command_timeout_s = float(config.go2_bridge["command_timeout_s"])

        self._start_controller()   # before any state arrives: the first tick stays cheap
        self.selector = SelectionWorker(warmup=True, nice=self.settings.selection.nice)
        self.session = open_session(config.zenoh_config(zenoh_endpoint))
        self._entities: list[Any] = []
        try:
            self._lowcmd_pub = BytesPublisher(self.session, self.keys.go2_lowcmd)
            self._nero_pub = BytesPublisher(self.session, self.keys.nero_cmd)
            self._go2_ctl_pub = BytesPublisher(self.session, self.keys.go2_ctl)
            self._entities += [self._lowcmd_pub, self._nero_pub, self._go2_ctl_pub]
            if twin:
                self._load_pub = BytesPublisher(self.session, TWIN_LOAD_KEY)
                self._place_pub = BytesPublisher(self.session, TWIN_PLACE_KEY)
                self._entities += [self._load_pub, self._place_pub]
            self._entities.append(BytesSubscriber(self.session, self.keys.go2_lowstate,
                                                  self._on_lowstate))
            self._entities.append(BytesSubscriber(self.session, self.keys.nero_state,
                                                  self._on_nero_state))
            for key, name in ((self.keys.go2_status, "go2"), (self.keys.nero_status, "nero")):
                self._entities.append(BytesSubscriber(
                    self.session, key, lambda p, n=name: self._on_bridge_status(n, p)))
            self.server = RemoteServer(self.session, self.robot_id, select=self._handle_select,
                                       task=self._handle_task, estop=self._handle_estop,
                                       status=self._handle_status,
                                       queue_size=self.settings.remote_queue_size)
        except BaseException:
            self.close()
            raise
        self._threads: list[threading.Thread] = []

    # ------------------------------------------------------------------ zenoh inputs
    def _on_lowstate(self, payload: bytes) -> None:
        try:
            msg = decode_lowstate_motors(payload)
        except CodecError:
            with self._lock:
                self._count["lowstate_dropped"] += 1
            return
        with self._lock:
            self._go2 = _Go2Sample(msg, time.monotonic())
            self._count["lowstate_received"] += 1
            self._state_arrived.notify_all()

    def _on_nero_state(self, payload: bytes) -> None:
        try:
            doc = parse_relay(payload, ("nero_state",))
            q = float_list(doc, "q_rad", 7)
            dq = None if doc.get("dq_rad_s") is None else float_list(doc, "dq_rad_s", 7)
        except RelayPayloadError:
            with self._lock:
                self._count["nero_state_dropped"] += 1
            return
        estop = doc.get("estop")
        with self._lock:
            self._nero = _NeroSample(q, dq, time.monotonic(),
                                     estop if isinstance(estop, bool) else None)
            self._count["nero_state_received"] += 1

    def _on_bridge_status(self, name: str, payload: bytes) -> None:
        try:
            doc = parse_relay(payload, ("bridge_status",))
        except RelayPayloadError:
            return
        doc.pop("schema", None)
        doc.pop("kind", None)
        doc["received_s"] = time.monotonic()
        with self._lock:
            self._bridge_status[name] = doc

    # ------------------------------------------------------------------ remote handlers
    def _task_spec(self, task_doc: dict[str, Any]) -> Any:
        from ctcs.task import TaskSpec

        task = TaskSpec.from_dict(task_doc)   # TaskError (ValueError) -> "rejected"
        task.check_scene(self.scene)
        return task

    def _select(self, task: Any) -> Any:
        sel = self.settings.selection
        try:
            return self.selector.select(task.to_dict(), method=sel.method,
                                        candidates_per_surface=sel.candidates_per_surface,
                                        seed=sel.seed, timeout_s=sel.timeout_s)
        except SelectionTimeout as e:
            raise RemoteError(str(e), code="selection_timeout") from None
        except SelectionFailed as e:
            raise RemoteError(str(e), code="selection_failed") from None

    def _handle_select(self, task_doc: dict[str, Any]) -> dict[str, Any]:
        task = self._task_spec(task_doc)
        out = self._select(task)
        with self._lock:
            self._count["select_queries"] += 1
        result = _finite_or_none(out.result)
        result["selection_s"] = round(out.wall_s, 6)
        return result

    def _handle_task(self, task_doc: dict[str, Any]) -> dict[str, Any]:
        received = time.monotonic()
        with self._lock:
            if self._estop:
                raise RemoteError("e-stop latched: restart `ctcs controller` to resume",
                                  code="estop_latched")
            q_now = None if self._q_est is None else self._q_est.copy()
        task = self._task_spec(task_doc)
        if task.q0 is None and q_now is not None:
            task = task.with_(q0=q_now)   # acquisition cost from where the robot is
        out = self._select(task)
        result = _finite_or_none(out.result)
        if result.get("status") != "selected" or result.get("candidate", {}).get("q") is None:
            raise RemoteError(f"no certified selection ({result.get('status')}); "
                              "the previous task stays in force", code="not_selected")
        if not self.twin and q_now is not None:
            self._check_approach(q_now, result)
        try:
            ctrl, ref = self._build_controller(task, result)
        except ValueError as e:
            raise RemoteError(f"reference: {e}", code="rejected") from None
        with self._lock:
            self._task_seq += 1
            switch = _Switch(self._task_seq, task, result, received, threading.Event(),
                             controller=ctrl, reference=ref)
            self._pending = switch
        try:
            self._await_switch(switch)
        finally:
            if switch.retired is not None:   # set by the control loop when it swapped
                switch.retired.close()
                switch.retired = None
        reselection_s = switch.reselection_s
        assert reselection_s is not None
        return {"task_seq": switch.seq, "surface": result["surface"],
                "q": result["candidate"]["q"],
                "objective": result["objective"], "selection_s": round(out.wall_s, 6),
                "reselection_s": round(reselection_s, 6), "mode": self.mode}

    def _check_approach(self, q_now: np.ndarray, result: dict[str, Any]) -> None:
        """On the robot: refuse a selected stance the robot does not already stand at (this
        controller does not walk there; RemoteError ``approach_required``)."""
        from ctcs.onboard.approach import approach_refusal, stance_mismatch, stance_summary

        surface = None if result.get("surface") is None else self.scene.surface(result["surface"])
        q_sel = np.asarray(result["candidate"]["q"], dtype=float)
        why = approach_refusal(stance_mismatch(self.robot, surface, q_now, q_sel),
                               self.settings.approach_offset_max_m,
                               self.settings.approach_support_gap_max_m)
        if why is not None:
            raise RemoteError(f"{why}; {stance_summary(q_sel, result.get('surface'))}: the "
                              "controller does not walk to a stance; bring the robot there and "
                              "send the task again (the previous task stays in force)",
                              code="approach_required")

    def _await_switch(self, switch: _Switch) -> None:
        """Wait until the control loop took ``switch`` and confirmed it (RemoteError if not)."""
        if not switch.done.wait(self.settings.apply_timeout_s):
            with self._lock:
                taken = self._pending is not switch
                if not taken:
                    self._pending = None
            if not taken:
                switch.controller.close()
                raise RemoteError("the control loop did not take the new reference in time",
                                  code="apply_timeout")
            switch.done.wait(self.settings.place_timeout_s + 1.0)  # taken: placing
        if switch.error is not None:
            if switch.controller is not None:   # never swapped in
                switch.controller.close()
            raise RemoteError(switch.error, code="apply_failed")
        if not switch.done.is_set():
            raise RemoteError("the new reference was taken but not confirmed in time",
                              code="apply_timeout")

    def _handle_estop(self) -> dict[str, Any]:
        with self._lock:
            first = not self._estop
            self._estop = True
            self._estop_reason = self._estop_reason or "remote"
        if first:
            log.warning("e-stop requested over ctcs/%s/estop", self.robot_id)
        self._send_estop()
        return {"estop": True, "latched": True}

    def _handle_status(self) -> dict[str, Any]:
        now = time.monotonic()
        with self._lock:
            snap = dict(self._snapshot)
            go2, nero = self._go2, self._nero
            bridges = {k: dict(v) for k, v in self._bridge_status.items()}
            counts = dict(self._count)
            active = self._active
            resel_last, resel_count = self._reselection_last_s, self._reselection_count
            estop, reason = self._estop, self._estop_reason
            mode, wd_reason, wd_trips = self._mode, self._watchdog_reason, self._watchdog_trips
            loop = dict(self._loop)
        for b in bridges.values():
            b["status_age_s"] = round(now - b.pop("received_s"), 6)
        go2_age = None if go2 is None else now - go2.stamp_s
        nero_age = None if nero is None else now - nero.stamp_s
        timeout = self.settings.state_timeout_s
        fresh = (go2_age is not None and go2_age < timeout
                 and nero_age is not None and nero_age < timeout)
        doc: dict[str, Any] = {
            "mode": mode,
            "robot": self.robot_id,
            "twin": self.twin,
            "task_seq": None if active is None else active["seq"],
            "surface": None if active is None else active["surface"],
            "task": None if active is None else active["task"],
            "selection": None if active is None else active["selection"],
            "reselection_s": {"last": resel_last, "count": resel_count},
            "estop": {"active": estop, "reason": reason},
            "watchdog": {
                "tripped": mode == "watchdog", "reason": wd_reason, "trips": wd_trips,
                "state_fresh": fresh,
                "go2_state_age_s": None if go2_age is None else round(go2_age, 6),
                "nero_state_age_s": None if nero_age is None else round(nero_age, 6),
                "bridges": bridges,
            },
            "loop": loop,
            "counters": counts,
            **snap,
        }
        return _finite_or_none(doc)

    # ------------------------------------------------------------------ outputs
    def _send_estop(self) -> None:
        self._put_lowcmd(self._damping)
        self._nero_pub.put(encode_relay("estop"))

    def _put_lowcmd(self, payload: bytes) -> None:
        """Publish one leg command; the longest wall-clock gap between two of them, and the
        gaps longer than the Go2 bridge's ``command_timeout_s`` (which damps the legs on the
        robot, as the twin's firmware does after 50 ms), go to the status ``loop``."""
        now = time.monotonic()
        last, self._last_lowcmd_s = self._last_lowcmd_s, now
        self._lowcmd_pub.put(payload)
        if last is None:
            return
        gap = now - last
        with self._lock:
            self._loop["max_command_gap_s"] = max(self._loop["max_command_gap_s"], gap)
            if gap > self._command_timeout_s:
                self._loop["command_gaps_over_timeout"] += 1
        if gap > self._command_timeout_s:
            log.warning("%.0f ms between two leg commands (the Go2 bridge damps after %.0f ms)",
                        1e3 * gap, 1e3 * self._command_timeout_s)

    def _send_command(self, cmd: Any, now: float) -> bytes:
        """Publish the legs' command (and the arm targets when due); returns the leg payload."""
        q = np.asarray(cmd.q_des)
        dq = np.asarray(cmd.qd_des)
        kp = np.asarray(cmd.kp)
        kd = np.asarray(cmd.kd)
        tau = np.asarray(cmd.tau_ff)
        legs = self._leg_idx
        w = self._wire_from_tree

        def wire(x: np.ndarray) -> list[float]:
            return x[legs][w].tolist()

        payload = encode_lowcmd_motors(wire(q), wire(dq), wire(kp), wire(kd), wire(tau))
        self._put_lowcmd(payload)
        if now - self._last_arm_s >= self.settings.arm_command_period_s - 1e-9:
            self._last_arm_s = now
            self._nero_pub.put(encode_relay("targets", q_rad=q[self._arm_idx].tolist()))
        return payload

    # ------------------------------------------------------------------ control loop
    @property
    def mode(self) -> str:
        with self._lock:
            return self._mode

    def _set_mode(self, mode: str) -> None:
        assert mode in _MODES
        with self._lock:
            if self._mode != mode:
                log.info("mode %s -> %s", self._mode, mode)
            self._mode = mode

    def _stand_reference(self) -> Any:
        from ctcs.control import make_reference

        return make_reference(self.q_start, mode="sticking", support="none",
                              config=self.ctrl_config, robot=self.robot)

    def _start_controller(self) -> None:
        from ctcs.control import Controller

        self._reference = self._stand_reference()
        self._controller = Controller(self._reference, mode="realtime", config=self.ctrl_config,
                                      robot=self.robot, ground_mu=self.scene.ground_mu)
        self._controller.set_clock_rate(self._loop["clock_rate"])
        # the first plan now (the loop's clock starts at 0 with the first state)
        self._controller.prime(0.0, self.q_start, np.zeros(self.robot.nv))

    def _tracking_errors(self, q: np.ndarray, cmd: Any, t_s: float) -> dict[str, Any]:
        """Tracking errors of estimate q at controller time t_s [s] against the reference at
        t_s: the base and the end-effector target move at the task's base velocity from the
        reference's t_ref_s (walking; still in sticking tasks). The reference is the one in
        force: after a safe stop, the stand (docs/controller.md)."""
        ref = self._controller.reference
        q_ref = np.asarray(ref.q_ref)
        ee = self.robot.frame_position(q, "ee")
        joints_err = (q[7:] - q_ref[7:])
        st = self._controller.recent_stats(STATUS_SOLVES)
        times, cpu, iters = (np.array(st.solve_times_s), np.array(st.solve_cpu_times_s),
                             np.array(st.iterations))
        use = np.array(st.foot_friction_use, dtype=float)
        use = use[np.isfinite(use)]
        return {
            "tracking": {
                "base_height_m": float(q[2]),
                "base_position_error_m": float(np.linalg.norm(q[:3] - ref.base_position_at(t_s))),
                "joint_rms_error_rad": float(np.sqrt(np.mean(joints_err ** 2))),
                "ee_position_error_m": float(np.linalg.norm(ee - ref.ee_position_at(t_s))),
                "stance": self.estimator.stance.tolist(),
                "command_status": str(cmd.status),
            },
            "solve": {
                "solves": st.solves, "deadline_misses": st.deadline_misses,
                "failures": st.failures, "cold_retries": st.cold_retries, "safe_stop_s": st.safe_stop_s,
                "replans_skipped": st.replans_skipped,
                "last_s": float(times[-1]) if len(times) else None,
                "mean_s": float(times.mean()) if len(times) else None,
                "p99_s": float(np.quantile(times, 0.99)) if len(times) else None,
                # CPU time of the solving thread: wall ≫ CPU means the solver waited for a core
                "cpu_mean_s": float(cpu.mean()) if len(cpu) else None,
                "cpu_p99_s": float(np.quantile(cpu, 0.99)) if len(cpu) else None,
                "iterations_median": float(np.median(iters)) if len(iters) else None,
                "last_plan_status": st.last_plan_status,
                # share of its friction pyramid the plans ask of their most-used stance foot
                # (1: on the edge, a foot may slip; ControllerStats.foot_friction_use)
                "foot_friction_use_last": float(use[-1]) if len(use) else None,
                "foot_friction_use_max": float(use.max()) if len(use) else None,
            },
        }

    def _build_controller(self, task: Any, result: dict[str, Any]) -> tuple[Any, Any]:
        """A new (controller, reference) for a selection (runs on the task handler's thread:
        a fresh controller never hands a plan made for the previous reference to the
        tracker)."""
        from ctcs.control import Controller, reference_from_task

        q_c = np.asarray(result["candidate"]["q"], dtype=float)
        surface = self.scene.surface(result["surface"])
        ref = reference_from_task(task, q_c, surface, t_ref_s=self._t_now_s,
                                  config=self.ctrl_config, robot=self.robot,
                                  support_plane=self.settings.support_plane)
        ctrl = Controller(ref, mode="realtime", config=self.ctrl_config, robot=self.robot,
                          ground_mu=self.scene.ground_mu)
        with self._lock:
            ctrl.set_clock_rate(self._loop["clock_rate"])
        # The first (cold) plan is solved here, not in the control loop: from the stance the
        # twin is placed at, or on the robot from the current estimate, at rest.
        with self._lock:
            q_now = None if self._q_est is None else self._q_est.copy()
        q_prime = q_c if self.twin or q_now is None else q_now
        ctrl.prime(self._t_now_s, q_prime, np.zeros(self.robot.nv))
        return ctrl, ref

    def _apply_switch(self, sw: _Switch, now: float) -> None:
        """Swap in the switch's controller; with the twin, place it at the new stance."""
        sw.retired = self._controller
        self._controller, self._reference = sw.controller, sw.reference
        self._arm_cmd = None   # the new controller starts from the measured arm
        sw.controller = None
        q_c = np.asarray(sw.result["candidate"]["q"], dtype=float)
        if self.twin:
            self._load_pub.put(encode_relay_twin_load(sw.task.ee_wrench, sw.task.support_friction))
            self._place_pub.put(encode_place(q_c))
            self._placing = (sw, q_c, now + self.settings.place_timeout_s)
            self._set_mode("placing")
        else:
            self._finish_switch(sw, now)

    def _finish_switch(self, sw: _Switch, now: float) -> None:
        sel = sw.result
        task_doc = sw.task.to_dict()
        task_doc.pop("q0", None)
        with self._lock:
            self._active = {
                "seq": sw.seq, "surface": sel["surface"], "task": task_doc,
                "selection": {k: sel.get(k) for k in ("status", "method", "objective",
                                                      "capabilities", "timings_s", "counts")}
                | {"candidates_per_surface": self.settings.selection.candidates_per_surface,
                   "seed": self.settings.selection.seed},
            }
            self._mode = "tracking"
            self._snapshot = {}   # tracking errors of the new reference from the next tick on
            # in the same critical section as the task's seq, so no status shows the new task
            # without its reselection time
            sw.reselection_s = now - sw.received_s
            self._reselection_last_s = sw.reselection_s
            self._reselection_count += 1
        sw.done.set()
        log.info("task %d: tracking %s (%.3f s after the put)", sw.seq, sel["surface"],
                 sw.reselection_s)

    @property
    def _t_now_s(self) -> float:
        with self._lock:
            go2 = self._go2
        if go2 is None or self._t0_tick_ms is None:
            return 0.0
        return self._t_of(go2)

    def _t_of(self, go2: _Go2Sample) -> float:
        """The controller's clock [s] at a state sample: its Go2 ``tick`` [ms] since the first."""
        return (int(go2.msg.tick) - (self._t0_tick_ms or 0)) / 1000.0

    def _controller_state(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state handed to the controller (``controller.arm_state``)."""
        if self.settings.arm_state != "commanded":
            return q, v
        return with_commanded_arm(q, v, self._arm_cmd, self.robot.arm_q_indices,
                                  self.robot.arm_v_indices)

    def _tick(self, now: float) -> None:
        with self._lock:
            go2, nero = self._go2, self._nero
            estop = self._estop
            mode = self._mode
            pending, self._pending = self._pending, None
            # a bridge's own (latched) watchdog counts too; statuses received up to two of
            # the bridge's status periods after our last rearm may predate it: ignored
            tripped = sorted(n for n, b in self._bridge_status.items()
                             if b.get("stale")
                             and b["received_s"] > self._rearm_s + self._rearm_grace_s)
        timeout = self.settings.state_timeout_s
        state_fresh = (go2 is not None and nero is not None
                       and now - go2.stamp_s < timeout and now - nero.stamp_s < timeout)
        fresh = state_fresh and not tripped
        if pending is not None and (estop or mode in ("starting", "estop")):
            pending.error = "e-stop latched" if estop else "no state from the bridges yet"
            pending.done.set()
            pending = None
        if estop:
            self._set_mode("estop")
            if now - self._estop_sent >= 0.1:  # keep the damping and the arm stop in force
                self._estop_sent = now
                self._send_estop()
            return
        if mode == "starting":
            if not fresh:
                return
            self._t0_tick_ms = int(go2.msg.tick)
            self.estimator.anchor(self.q_start)
            self._nero_pub.put(encode_relay("enable"))
            self._set_mode("standing")
            mode = "standing"
        if mode == "watchdog":
            if pending is not None and state_fresh:   # an operator's new task re-arms
                with self._lock:
                    self._rearm_s = now
                self._go2_ctl_pub.put(encode_relay("rearm"))
                self._nero_pub.put(encode_relay("rearm"))
                self._nero_pub.put(encode_relay("enable"))
                self.estimator.anchor(self._q_est if self._q_est is not None else self.q_start)
                self._arm_cmd = None   # the arm was stopped: start from where it is
                tripped = []   # computed before this rearm
                fresh = state_fresh
                with self._lock:
                    self._watchdog_reason = None
                self._set_mode("tracking" if self._active is not None else "standing")
                mode = self.mode
            else:
                if pending is not None:
                    pending.error = "watchdog: state is not fresh"
                    pending.done.set()
                self._put_lowcmd(self._damping)
                return
        if not fresh:
            ages = ("none" if go2 is None else f"{now - go2.stamp_s:.3f} s",
                    "none" if nero is None else f"{now - nero.stamp_s:.3f} s")
            reason = (f"bridge watchdog tripped: {', '.join(tripped)}" if tripped else
                      f"stale state: go2 {ages[0]}, nero {ages[1]} (limit {timeout:g} s)")
            with self._lock:
                self._watchdog_reason = reason
                self._watchdog_trips += 1
            log.warning("watchdog: %s: damping", reason)
            self._set_mode("watchdog")
            self._put_lowcmd(self._damping)
            if self._placing is not None:
                sw = self._placing[0]
                sw.error = "watchdog tripped while placing"
                sw.done.set()
                self._placing = None
            return
        assert go2 is not None and nero is not None
        if self._placing is not None:
            sw, q_c, deadline = self._placing
            legs = np.array(go2.msg.q[:12])
            legs_tree = legs[self.robot.joint_order.tree_from_wire]
            err = float(np.max(np.abs(legs_tree - q_c[self._leg_q_idx])))
            if err > self.settings.place_tolerance_rad and now < deadline:
                # Until the placement shows in the joints, the legs get the new controller's
                # command at the stance the twin is being put at, at rest: a silent control
                # loop would let the firmware's 50 ms watchdog damp the legs.
                self._send_command(self._controller.step(self._t_of(go2), q_c,
                                                         np.zeros(self.robot.nv)), now)
                return
            self.estimator.anchor(q_c)
            self._placing = None
            self._finish_switch(sw, now)
        elif pending is not None:
            self._apply_switch(pending, now)
            if self._placing is not None:
                return
        last = self._last_computed
        if last is not None and last[0] is go2 and last[1] is self._controller:
            # No new state since the last command: the controller would compute the same one
            # (same state, same time stamp), so it is sent again without the computation.
            self._put_lowcmd(last[2])
            with self._lock:
                self._loop["repeated_commands"] += 1
            return
        self._update_clock_rate(go2)
        q, v = self.estimator.update(go2.msg, nero.q_rad, nero.dq_rad_s)
        t_s = self._t_of(go2)
        cmd = self._controller.step(t_s, *self._controller_state(q, v))
        self._last_computed = (go2, self._controller, self._send_command(cmd, now))
        self._arm_cmd = (np.asarray(cmd.q_des)[self._arm_idx].copy(),
                         np.asarray(cmd.qd_des)[self._arm_idx].copy())
        with self._lock:
            self._q_est = q
        if now - self._snapshot_s >= self.settings.status_period_s:
            self._snapshot_s = now
            snap = _finite_or_none(self._tracking_errors(q, cmd, t_s))
            with self._lock:
                self._snapshot = snap

    def _update_clock_rate(self, go2: _Go2Sample) -> None:
        """Measure the controller's clock (the Go2 tick) against the wall clock (the states'
        receipt) every CLOCK_RATE_WINDOW_S and hand the rate to the controller: below 1 when
        a command-paced twin runs slower than real time, ~1 on the robot."""
        tick, ref = int(go2.msg.tick), self._rate_ref
        if ref is None or tick < ref[0]:
            self._rate_ref = (tick, go2.stamp_s)
            return
        dwall = go2.stamp_s - ref[1]
        if dwall < CLOCK_RATE_WINDOW_S:
            return
        self._rate_ref = (tick, go2.stamp_s)
        rate = (tick - ref[0]) / 1000.0 / dwall
        if rate > 0:
            self._controller.set_clock_rate(rate)
            with self._lock:
                self._loop["clock_rate"] = round(rate, 4)

    def _await_state(self, seen: _Go2Sample | None, deadline: float) -> _Go2Sample | None:
        """Wait until a Go2 state other than ``seen`` arrives or the monotonic clock passes
        ``deadline`` [s]; returns the newest state."""
        with self._lock:
            while self._go2 is seen and not self._stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._state_arrived.wait(left)
            return self._go2

    def _control_loop(self) -> None:
        period = self.control_period_s
        next_t = time.monotonic()
        seen: _Go2Sample | None = None
        k = 0
        while not self._stop.is_set():
            seen = self._await_state(seen, next_t)
            now = time.monotonic()
            try:
                self._tick(now)
            except Exception:
                log.exception("control tick failed: e-stop")
                with self._lock:
                    self._estop = True
                    self._estop_reason = "internal error in the control loop"
                    self._count["tick_errors"] += 1
            k += 1
            done = time.monotonic()
            with self._lock:
                self._loop["ticks"] = k
                self._loop["max_tick_s"] = max(self._loop["max_tick_s"], done - now)
                if done > now + period:     # this tick alone took longer than a period
                    self._loop["late_ticks"] += 1
            # the next tick: on the next state, at the latest one period after this one
            next_t = now + period

    def _status_loop(self) -> None:
        period = self.settings.status_period_s
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                self.server.publish_status()
            except Exception:
                log.exception("status publication failed")
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -1.0:
                next_t = time.monotonic()
            self._stop.wait(max(0.0, delay))

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Start the control and status threads."""
        for target, name in ((self._control_loop, "ctcs-control"),
                             (self._status_loop, "ctcs-status")):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)

    def summary(self) -> dict[str, Any]:
        """The final status document (also printed on exit)."""
        doc = self._handle_status()
        doc["remote"] = _counters_dict(self.server.counters)
        doc["selection_worker"] = {"requests": self.selector.requests,
                                   "restarts": self.selector.restarts}
        return _finite_or_none(doc)

    def close(self) -> None:
        """Stop the threads, the controller, the selection worker and the zenoh entities."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5.0)
        self._threads.clear()
        server = getattr(self, "server", None)
        if server is not None:
            server.close()
        if self._controller is not None:
            self._controller.close()
        for e in reversed(self._entities):
            try:
                e.close()
            except Exception:
                log.exception("closing %s failed", e)
        self._entities.clear()
        try:
            self.session.close()
        except Exception:
            log.exception("closing the zenoh session failed")
        self.selector.close()


def with_commanded_arm(q: np.ndarray, v: np.ndarray,
                       arm_cmd: tuple[np.ndarray, np.ndarray] | None, q_idx: np.ndarray,
                       v_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) with the arm joints q[q_idx] and rates v[v_idx] replaced by the last command
    ``arm_cmd`` = (q_des (7,) [rad], q̇_des (7,) [rad/s]); unchanged when None. The inputs
    are not modified.

    Why: the NERO is a stiff position servo. The whole-body controller's arm torques never
    reach it, so under a tool load the arm sits deflected from its targets (0.1–0.15 rad at a
    50 N load until the servo's integral catches up); a controller that replans from the
    measured arm restarts every plan from the sagged posture, and the arm targets jump at
    10 Hz. Planning from what the arm was told to hold keeps the targets continuous."""
    if arm_cmd is None:
        return q, v
    qc, vc = q.copy(), v.copy()
    qc[q_idx], vc[v_idx] = arm_cmd
    return qc, vc


def _counters_dict(counters: Any) -> dict[str, Any]:
    from dataclasses import asdict

    return asdict(counters)


def encode_relay_twin_load(ee_wrench: Any, support_friction: str | None = None) -> bytes:
    """The twin's load document ``{"ee_wrench": [6], "support_friction": …}`` (schema
    ``ctcs.twin.load/1``): the task's end-effector load [N, N·m] and, if given, the friction
    regime of the supports ("static" sticking, "kinetic" walking; SPEC §8)."""
    import json

    w = [float(x) for x in np.asarray(ee_wrench, dtype=float)]
    doc: dict[str, Any] = {"schema": "ctcs.twin.load/1", "ee_wrench": w}
    if support_friction is not None:
        doc["support_friction"] = support_friction
    return json.dumps(doc).encode()


def encode_place(q: np.ndarray) -> bytes:
    """The twin's placement document ``{"q": [nq]}`` (schema ``ctcs.twin.place/1``)."""
    import json

    return json.dumps({"schema": "ctcs.twin.place/1",
                       "q": [float(x) for x in np.asarray(q, dtype=float)]}).encode()
