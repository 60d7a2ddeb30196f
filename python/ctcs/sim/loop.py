"""Closed loop: the controller (10 Hz MPC + 500 Hz tracker) driving the MuJoCo twin in lockstep.

One physics step of the twin (``TIMESTEP_S`` = 2 ms) per control tick (``loop.control_period_s``
= 2 ms, checked equal). At every tick, on a simulated clock t = k·dt:

1. the measured state (q, v) is read from the twin (Pinocchio conventions);
2. ``Controller.step(t, q, v)`` replans every ``loop.replan_period_s`` (synchronously, no
   wall-clock deadline: deterministic) and returns the motor command;
3. the motor law τ = τ_ff + kp (q_des − q) + kd (q̇_des − q̇) is clipped to the twin's torque
   limits and applied; the task's end-effector wrench (applied TO the end effector, world
   axes, at the ``ee`` origin) stays applied through ``xfrc_applied``; optional pushes on the
   base are added;
4. the twin steps; the wrist force/torque sensor, the EE site, the base velocity and the
   plate–surface contact force are recorded.

Support friction: MuJoCo has one friction coefficient per contact, so the twin is built with
the selected surface's μ_static for sticking tasks (the plate must hold) and μ_kinetic for
walking tasks (the plate slides along the surface). The result says which
(``support_friction``, ``support_mu``).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from ctcs.capability import ExactEvaluator
from ctcs.capability.trot import trot_balance
from ctcs.control import Controller, ControllerConfig, default_controller_config, reference_from_task
from ctcs.loads import ee_payload_kg_for
from ctcs.model import RobotModel, load_robot
from ctcs.scene import Scene, Surface, load_scene
from ctcs.sim import metrics
from ctcs.sim.config import SimConfig
from ctcs.task import TaskSpec
from ctcs.twin.model import TwinModel, build_twin_model

log = logging.getLogger(__name__)


class SimError(ValueError):
    """The closed loop cannot be set up (bad task, no certified selection, bad video path)."""


@dataclass(frozen=True)
class Push:
    """An external force on the base (trunk) body: force_N (3,) world axes [N], applied at the
    base origin from start_s for duration_s [s]."""

    start_s: float
    duration_s: float
    force_N: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and self.start_s >= 0):
            raise SimError(f"push start_s: must be >= 0, got {self.start_s!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise SimError(f"push duration_s: must be > 0, got {self.duration_s!r}")
        if len(self.force_N) != 3 or not all(math.isfinite(f) for f in self.force_N):
            raise SimError(f"push force_N: expected 3 finite numbers, got {self.force_N!r}")


@dataclass(frozen=True)
class PlanDrop:
    """Replans that fall due in [start_s, start_s + duration_s) are dropped (a lost or late
    plan): the tracker keeps following the last accepted plan."""

    start_s: float
    duration_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and self.start_s >= 0):
            raise SimError(f"plan drop start_s: must be >= 0, got {self.start_s!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise SimError(f"plan drop duration_s: must be > 0, got {self.duration_s!r}")


@dataclass(frozen=True, eq=False)
class SimTrace:
    """Per-tick signals of a run (T ticks), world axes, SI units."""

    t_s: np.ndarray                 #: (T,) simulated time after the step [s]
    ee_position_m: np.ndarray       #: (T, 3) measured EE position [m]
    ee_position_ref_m: np.ndarray   #: (T, 3) p_e^d(t) [m]
    ee_wrench_measured: np.ndarray  #: (T, 6) wrist F/T: wrench applied TO the EE [N, N·m]
    ee_wrench_planned: np.ndarray   #: (T, 6) EE wrench the tracker assumed [N, N·m]
    base_position_m: np.ndarray     #: (T, 3) [m]
    base_velocity_mps: np.ndarray   #: (T, 3) world linear velocity of the base [m/s]
    support_normal_force_N: np.ndarray  #: (T,) plate–surface normal force [N]
    support_point_m: np.ndarray     #: (T, 3) plate contact point (plate_face / plate_edge) [m]


@dataclass(frozen=True, eq=False)
class SimResult:
    """Outcome of one closed-loop run; metric definitions in docs/controller.md."""

    mode: str
    surface: str
    support_friction: str             #: "static" (μ_s, sticking) or "kinetic" (μ_k, walking)
    support_mu: float
    plate_contact: str                #: twin plate geometry: "box", "face_pad" or "edge_pad"
    kinetic_friction: str             #: "explicit" (twin-applied Coulomb) or "solver"
    ee_payload_kg: float              #: mass hung on the end effector (SimConfig.ee_load) [kg]
    duration_s: float                 #: simulated time actually run [s]
    fell: bool
    fell_at_s: float | None
    force_rmse_N: float
    force_magnitude_rmse_N: float     #: RMSE of |f_meas| − |f_d| (the paper's "force RMSE") [N]
    planned_force_rmse_N: float
    ee_position_rmse_m: float
    ee_position_max_error_m: float
    base_velocity_mean_error_mps: float | None   #: walking only
    support_contact_fraction: float
    support_normal_force_mean_N: float
    support_slip_m: float | None      #: sticking only: largest tangential drift of the contact point
    #: share of the ticks in which a leg's or the arm's link box touches a surface's solid (a
    #: thigh on a table's edge, a swing calf on a rail; the stance itself is clear of them)
    link_contact_fraction: float
    #: walking only: the start candidate's two trot phases hold with base accelerations that
    #: cancel over a cycle (ctcs.capability.trot; False: a trot of it is likely to drift or fall)
    trot_balanced: bool | None
    mpc_solve_s: dict[str, float | None]          #: wall-clock solve time p50/p99/max [s]
    mpc_solve_cpu_s: dict[str, float | None]      #: solving thread's CPU time p50/p99/max [s]
    mpc_iterations: dict[str, float | None]
    #: p50/p99/max over the fresh plans of the share of its friction pyramid that the most-used
    #: stance foot is asked for (ControllerStats.foot_friction_use; 1: on the edge)
    foot_friction_use: dict[str, float | None]
    solves: int
    deadline_misses: int
    solves_over_budget: int           #: solves slower than loop.solve_deadline_s (wall clock)
    mpc_failures: int
    mpc_cold_retries: int             #: solves whose warm start failed and were run again cold
    safe_stop_s: float | None         #: when the controller stopped the trot and stood (None: never) [s]
    replans_dropped: int
    tracker_qp_not_optimal: int
    real_time_factor: float
    wall_time_s: float
    trace: SimTrace | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "trace"}
        return d


def _surface_for(scene: Scene, name: str) -> Surface:
    try:
        return scene.surface(name)
    except (KeyError, ValueError) as e:
        raise SimError(f"unknown surface {name!r} (scene has {', '.join(scene.names)})") from e


def select_start(task: TaskSpec, scene: Scene, config: SimConfig) -> tuple[np.ndarray, str]:
    """The configuration to track: CTCS selection for ``task`` → (q (nq,), surface name)."""
    from ctcs.selection import select

    res = select(task, scene=scene, method=config.selection_method,
                 candidates_per_surface=config.candidates_per_surface, seed=config.seed,
                 trot_balance=config.trot_balance)
    if not res.certified or res.q is None or res.surface is None:
        raise SimError(f"selection found no certified candidate for this task ({res.status.value})")
    log.info("selected %s (J %.4f) with %s, %d candidates per surface", res.surface,
             res.objective, config.selection_method, config.candidates_per_surface)
    return np.asarray(res.q, dtype=float), res.surface


class ClosedLoop:
    """The controller and the twin in lockstep for one task.

    task: the :class:`ctcs.TaskSpec`; q_start (nq,) and surface: the configuration to track
    and its support surface (default: selected with ``config``); scene (default: the embedded
    scene); pushes / plan_drops: fault injection (:class:`Push`, :class:`PlanDrop`)."""

    def __init__(self, task: TaskSpec, *, q_start: np.ndarray | None = None,
                 surface: str | None = None, scene: Scene | None = None,
                 config: SimConfig | None = None,
                 controller_config: ControllerConfig | None = None,
                 robot: RobotModel | None = None, pushes: tuple[Push, ...] = (),
                 plan_drops: tuple[PlanDrop, ...] = ()) -> None:
        if not isinstance(task, TaskSpec):
            raise SimError(f"task: expected a TaskSpec, got {type(task).__name__}")
        self.task = task
        self.config = config if config is not None else SimConfig()
        self.ccfg = controller_config if controller_config is not None else default_controller_config()
        self.robot = robot if robot is not None else load_robot()
        self.scene = scene if scene is not None else load_scene()
        if (q_start is None) != (surface is None):
            raise SimError("give both q_start and surface, or neither (then the selection runs)")
        if q_start is None:
            q_start, surface = select_start(task, self.scene, self.config)
        self.surface = _surface_for(self.scene, surface)  # type: ignore[arg-type]
        q0 = np.asarray(q_start, dtype=float)
        if q0.shape != (self.robot.nq,) or not np.all(np.isfinite(q0)):
            raise SimError(f"q_start: expected {self.robot.nq} finite numbers, got shape {q0.shape}")
        self.q_start = q0.copy()
        #: walking: whether the start candidate's trot phases balance over a cycle (else None)
        self.trot_balanced: bool | None = None
        if task.walking:
            si = self.scene.names.index(self.surface.name)
            bal = trot_balance(ExactEvaluator(self.robot, self.scene), task, q0, si)
            self.trot_balanced = bal.feasible
            if not bal.feasible:
                log.warning("the start candidate's trot phases do not balance over a cycle (coupled "
                            "T1: %s, phases %s): the trot is likely to drift or fall", bal.status,
                            bal.phases_feasible)
        self.pushes = tuple(pushes)
        self.plan_drops = tuple(plan_drops)
        self.support_friction = task.support_friction
        pc = self.config.plate_contact
        if pc == "auto":
            pc = "box" if self.surface.kind == "horizontal_bar" else "pad"
        self.plate_contact = (pc if pc == "box"
                              else ("edge_pad" if self.surface.robot_point == "plate_edge" else "face_pad"))
        self.kinetic_friction = (self.config.kinetic_friction if self.support_friction == "kinetic"
                                 else "solver")
        self.twin: TwinModel = build_twin_model(self.robot, self.scene,
                                                support_friction=self.support_friction,
                                                plate_contact=self.plate_contact,  # type: ignore[arg-type]
                                                kinetic_friction=self.kinetic_friction,  # type: ignore[arg-type]
                                                ee_payload_kg=ee_payload_kg_for(task.ee_wrench,
                                                                                self.config.ee_load))
        dt = self.twin.model.opt.timestep
        if not math.isclose(dt, self.ccfg.loop.control_period_s, rel_tol=1e-9):
            raise SimError(f"twin step {dt} s differs from loop.control_period_s "
                           f"{self.ccfg.loop.control_period_s} s")
        self.data = self.twin.make_data()
        self._surface_geom = int(self.twin.surface_geom_ids[self.surface.name])
        self.twin.set_pin_state(self.data, self.q_start)
        mujoco.mj_forward(self.twin.model, self.data)
        #: depth [m] by which the start state was moved out of the support along its normal
        self.start_backoff_m = 0.0
        #: the configuration the controller tracks (the candidate, moved out with the start state)
        self.q_ref = self.q_start.copy()
        if self.config.resolve_start_penetration:
            depth = self._support_penetration()
            if depth > 0.0:
                q1 = self.q_start.copy()
                q1[0:3] += depth * np.asarray(self.surface.normal, dtype=float)
                self.twin.set_pin_state(self.data, q1)
                mujoco.mj_forward(self.twin.model, self.data)
                self.start_backoff_m = depth
                self.q_ref = q1
                log.info("start state moved %.2f mm out of %s (plate corner penetration)",
                         1e3 * depth, self.surface.name)
        # The controller's contact point (plate_face / plate_edge) is a point of the plate; the
        # plate itself is a box whose nearest edge touches first when the plate is tilted against
        # the surface. At the start (C1: the point on the plane) that edge sits start_backoff_m
        # inside, so the point's own "touching" plane lies start_backoff_m out along n.
        self.reference = reference_from_task(task, self.q_ref, self.surface, t_ref_s=0.0,
                                             config=self.ccfg, robot=self.robot)
        sc = self.reference.support
        sc.point_m = (np.asarray(self.surface.point_m, dtype=float)
                      + self.start_backoff_m * np.asarray(self.surface.normal, dtype=float))
        self.reference.support = sc
        self.controller = Controller(self.reference, mode="lockstep", config=self.ccfg,
                                     robot=self.robot, ground_mu=self.scene.ground_mu)
        self.twin.set_ee_wrench(self.data, task.ee_wrench)
        pt = self.surface.robot_point
        self._support_body = int(self.twin.frame_body_ids[pt])
        self.t_s = 0.0
        self.ticks = 0

    # ---------------------------------------------------------------- helpers
    def _support_normal_force(self) -> float:
        """Summed normal force [N] between the plate geom and the selected surface geom."""
        return self.twin.plate_normal_forces_N(self.data).get(self.surface.name, 0.0)

    def _support_penetration(self) -> float:
        """Largest penetration depth [m] (≥ 0) of the plate geom into the selected surface."""
        return self.twin.plate_penetration(self.data, self._surface_geom)[0]

    def _push_force(self, t: float) -> np.ndarray:
        f = np.zeros(3)
        for p in self.pushes:
            if p.start_s <= t < p.start_s + p.duration_s:
                f += np.asarray(p.force_N, dtype=float)
        return f

    def _replan_allowed(self, t: float) -> bool:
        return not any(p.start_s <= t < p.start_s + p.duration_s for p in self.plan_drops)

    def _fallen(self, z0: float, R0: np.ndarray) -> bool:
        d, tm = self.data, self.twin
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            return True
        z = float(d.qpos[tm.base_qpos_adr + 2])
        R = d.xmat[tm.base_body_id].reshape(3, 3)
        c = (np.trace(R0.T @ R) - 1.0) / 2.0
        tilt = math.acos(min(1.0, max(-1.0, c)))
        return z < self.config.fall_height_fraction * z0 or tilt > self.config.fall_tilt_rad

    # ---------------------------------------------------------------- run
    def run(self, duration_s: float | None = None, *, video: str | Path | None = None,
            keep_trace: bool = True) -> SimResult:
        """Run for duration_s [s] of simulated time (default ``config.duration_s``); video: a
        ``.gif`` path rendered offscreen at ``config.video_fps`` (needs an OpenGL context)."""
        T = self.config.duration_s if duration_s is None else float(duration_s)
        if not (math.isfinite(T) and T > 0):
            raise SimError(f"duration_s: must be > 0, got {duration_s!r}")
        recorder = _VideoRecorder(self.twin, self.config, video) if video is not None else None
        m, d, tm, ctrl = self.twin.model, self.data, self.twin, self.controller
        dt = m.opt.timestep
        n = int(round(T / dt))
        task = self.task
        lim = tm.torque_limit_Nm
        jq, jv, act = tm.joint_qpos_adr, tm.joint_dof_adr, tm.actuator_ids
        z0 = float(d.qpos[tm.base_qpos_adr + 2])
        R0 = d.xmat[tm.base_body_id].reshape(3, 3).copy()
        rec = {k: np.zeros((n, w)) for k, w in (("pe", 3), ("pr", 3), ("wm", 6), ("wp", 6),
                                                ("pb", 3), ("vb", 3), ("fn", 1), ("pc", 3),
                                                ("lc", 1))}
        ts = np.zeros(n)
        qp_bad = 0
        fell_at: float | None = None
        wall0 = time.perf_counter()
        k_done = 0
        for k in range(n):
            t = self.t_s
            q, v = tm.pin_state(d)
            cmd = ctrl.step(t, q, v, replan=self._replan_allowed(t))
            if cmd.status != "optimal":
                qp_bad += 1
            tau = (np.asarray(cmd.tau_ff) + np.asarray(cmd.kp) * (np.asarray(cmd.q_des) - d.qpos[jq])
                   + np.asarray(cmd.kd) * (np.asarray(cmd.qd_des) - d.qvel[jv]))
            d.ctrl[act] = np.clip(tau, -lim, lim)
            d.xfrc_applied[tm.base_body_id, :3] = self._push_force(t)
            tm.apply_explicit_friction(d)
            mujoco.mj_step(m, d)
            self.ticks += 1
            self.t_s = self.ticks * dt
            ts[k] = self.t_s
            rec["pe"][k] = d.site_xpos[tm.ee_site_id]
            rec["pr"][k] = self.reference.ee_position_at(self.t_s)
            rec["wm"][k] = tm.measured_ee_wrench(d)
            rec["wp"][k] = np.asarray(ctrl.tracker.last_qp.ee_wrench)
            rec["pb"][k] = d.qpos[tm.base_qpos_adr:tm.base_qpos_adr + 3]
            rec["vb"][k] = d.qvel[tm.base_qvel_adr:tm.base_qvel_adr + 3]
            rec["fn"][k] = self._support_normal_force()
            rec["pc"][k] = d.xpos[self._support_body]
            rec["lc"][k] = tm.link_contacts(d)
            k_done = k + 1
            if recorder is not None:
                recorder.maybe_capture(d, self.t_s)
            if self._fallen(z0, R0):
                fell_at = self.t_s
                log.warning("the robot fell at t = %.3f s", self.t_s)
                break
        wall = time.perf_counter() - wall0
        if recorder is not None:
            recorder.close()
        sl = slice(0, k_done)
        trace = SimTrace(t_s=ts[sl], ee_position_m=rec["pe"][sl], ee_position_ref_m=rec["pr"][sl],
                         ee_wrench_measured=rec["wm"][sl], ee_wrench_planned=rec["wp"][sl],
                         base_position_m=rec["pb"][sl], base_velocity_mps=rec["vb"][sl],
                         support_normal_force_N=rec["fn"][sl, 0], support_point_m=rec["pc"][sl])
        link_share = metrics.fraction_true(rec["lc"][sl, 0] > 0)
        return self._result(trace, fell_at, wall, qp_bad, keep_trace, link_share)

    def _result(self, tr: SimTrace, fell_at: float | None, wall: float, qp_bad: int,
                keep_trace: bool, link_contact_fraction: float) -> SimResult:
        task, st = self.task, self.controller.stats
        walking = task.mode == "walking"
        w_d = np.asarray(task.ee_wrench, dtype=float)
        ee_err = np.linalg.norm(tr.ee_position_m - tr.ee_position_ref_m, axis=1)
        v_d = np.asarray(task.base_velocity_mps, dtype=float)
        vel_err = None
        if walking:
            dhat = v_d / np.linalg.norm(v_d)
            vel_err = metrics.mean_signed_error(tr.base_velocity_mps @ dhat, float(np.linalg.norm(v_d)))
        slip = None
        if not walking:
            tang = self.surface.tangents
            dp = (tr.support_point_m - tr.support_point_m[0]) @ tang.T
            slip = float(np.max(np.linalg.norm(dp, axis=1)))
        budget = self.ccfg.loop.solve_deadline_s
        solve_t = np.asarray(st.solve_times_s, dtype=float)
        sim_t = float(tr.t_s[-1])
        use = np.asarray(st.foot_friction_use, dtype=float)
        return SimResult(
            mode=task.mode, surface=self.surface.name, support_friction=self.support_friction,
            support_mu=float(self.surface.mu_static if not walking else self.surface.mu_kinetic),
            plate_contact=self.plate_contact, kinetic_friction=self.kinetic_friction,
            duration_s=sim_t, fell=fell_at is not None, fell_at_s=fell_at,
            ee_payload_kg=self.twin.ee_payload_kg,
            force_rmse_N=metrics.rmse(tr.ee_wrench_measured[:, :3], w_d[:3]),
            force_magnitude_rmse_N=metrics.rmse(np.linalg.norm(tr.ee_wrench_measured[:, :3], axis=1),
                                                float(np.linalg.norm(w_d[:3]))),
            planned_force_rmse_N=metrics.rmse(tr.ee_wrench_planned[:, :3], w_d[:3]),
            ee_position_rmse_m=metrics.rmse(tr.ee_position_m, tr.ee_position_ref_m),
            ee_position_max_error_m=float(np.max(ee_err)),
            base_velocity_mean_error_mps=vel_err,
            support_contact_fraction=metrics.fraction_true(
                tr.support_normal_force_N > self.config.contact_force_threshold_N),
            support_normal_force_mean_N=float(np.mean(tr.support_normal_force_N)),
            support_slip_m=slip,
            link_contact_fraction=link_contact_fraction,
            trot_balanced=self.trot_balanced,
            mpc_solve_s=metrics.summary(solve_t),
            mpc_solve_cpu_s=metrics.summary(np.asarray(st.solve_cpu_times_s, dtype=float)),
            mpc_iterations=metrics.summary(np.asarray(st.iterations, dtype=float)),
            foot_friction_use=metrics.summary(use[np.isfinite(use)]),
            solves=st.solves, deadline_misses=st.deadline_misses,
            solves_over_budget=int(np.count_nonzero(solve_t > budget)),
            mpc_failures=st.failures, mpc_cold_retries=st.cold_retries, safe_stop_s=st.safe_stop_s,
            replans_dropped=st.replans_dropped,
            tracker_qp_not_optimal=qp_bad,
            real_time_factor=sim_t / wall if wall > 0 else math.inf, wall_time_s=wall,
            trace=tr if keep_trace else None,
        )


def check_video_path(path: str | Path) -> Path:
    """The --video path, validated before any work: a ``.gif`` in an existing directory."""
    p = Path(path)
    if p.suffix.lower() != ".gif":
        raise SimError(f"--video: only .gif output is supported (no video encoder here), got {p.name!r}")
    if not p.parent.is_dir():
        raise SimError(f"--video: directory does not exist: {p.parent}")
    return p


class _VideoRecorder:
    """Offscreen frames → animated GIF (Pillow). Raises SimError when no GL context exists."""

    def __init__(self, twin: TwinModel, config: SimConfig, path: str | Path) -> None:
        self.path = check_video_path(path)
        try:
            from PIL import Image  # noqa: F401
        except ImportError as e:
            raise SimError("--video needs Pillow (PIL) to write GIF files") from e
        try:
            self.renderer = mujoco.Renderer(twin.model, config.video_height_px, config.video_width_px)
        except Exception as e:  # no OpenGL context (set MUJOCO_GL=egl or osmesa)
            raise SimError(f"--video: offscreen rendering is unavailable here ({type(e).__name__}: "
                           f"{e}); try MUJOCO_GL=egl or MUJOCO_GL=osmesa") from e
        self.twin = twin
        self.period = 1.0 / config.video_fps
        self.next_t = 0.0
        self.frames: list[Any] = []
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = int(twin.base_body_id)
        # From the robot's right, slightly behind and above (the supports are on its left, +y).
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 1.8, 60.0, -25.0

    def maybe_capture(self, data: mujoco.MjData, t: float) -> None:
        from PIL import Image

        if t + 1e-9 < self.next_t:
            return
        self.next_t += self.period
        self.renderer.update_scene(data, self.camera)
        self.frames.append(Image.fromarray(self.renderer.render()))

    def close(self) -> None:
        if self.frames:
            self.frames[0].save(self.path, save_all=True, append_images=self.frames[1:],
                                duration=int(round(1000 * self.period)), loop=0)
        self.renderer.close()


def run_sim(task: TaskSpec, *, duration_s: float | None = None, scene: Scene | None = None,
            config: SimConfig | None = None, q_start: np.ndarray | None = None,
            surface: str | None = None, video: str | Path | None = None,
            pushes: tuple[Push, ...] = (), plan_drops: tuple[PlanDrop, ...] = (),
            keep_trace: bool = False) -> SimResult:
    """One closed-loop run of ``task`` (see :class:`ClosedLoop`); duration_s [s]."""
    if video is not None:
        check_video_path(video)
    loop = ClosedLoop(task, q_start=q_start, surface=surface, scene=scene, config=config,
                      pushes=pushes, plan_drops=plan_drops)
    return loop.run(duration_s, video=video, keep_trace=keep_trace)
