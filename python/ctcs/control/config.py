"""Controller settings (configs/controller.yaml) as frozen, validated dataclasses.

The YAML file holds the controller's own values (units in the keys). Values that already
exist elsewhere are taken from there, never repeated: foot and end-effector frames and the
foot radius from the robot description, the ground friction from the scene, the foot and
support force bounds from configs/ctcs.yaml (``lp`` section). :meth:`ControllerConfig.mpc_settings`
and :meth:`ControllerConfig.tracker_settings` build the C++ settings structs.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from ctcs.config import default_config
from ctcs.paths import configs_dir

CONTROLLER_SCHEMA = "ctcs.controller/1"


class ControllerConfigError(ValueError):
    """configs/controller.yaml is malformed; the message names the key."""


def _finite(v: Any, where: str, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ControllerConfigError(f"{where}: expected a finite number, got {v!r}")
    if positive and not v > 0:
        raise ControllerConfigError(f"{where}: must be > 0, got {v!r}")
    if nonneg and not v >= 0:
        raise ControllerConfigError(f"{where}: must be >= 0, got {v!r}")
    return float(v)


def _section(raw: Any, name: str) -> dict[str, Any]:
    if not isinstance(raw, dict) or not isinstance(raw.get(name), dict):
        raise ControllerConfigError(f"{name}: missing section")
    return raw[name]


def _fill(cls: type, sec: dict[str, Any], where: str, given: dict[str, Any] | None = None,
          **checks: dict[str, bool]):
    """cls(**sec) with every key required, no unknown key, numbers finite (>= 0 unless
    ``checks`` says otherwise). ``given``: fields already built (nested sections)."""
    given = given or {}
    names = {f.name for f in fields(cls)}
    unknown = set(sec) - names
    if unknown:
        raise ControllerConfigError(f"{where}: unknown key(s) {sorted(unknown)}")
    kwargs = {}
    for f in fields(cls):
        if f.name in given:
            kwargs[f.name] = given[f.name]
            continue
        if f.name not in sec:
            raise ControllerConfigError(f"{where}.{f.name}: missing key")
        v = sec[f.name]
        if f.type in ("int", int):
            if isinstance(v, bool) or not isinstance(v, int):
                raise ControllerConfigError(f"{where}.{f.name}: expected an integer, got {v!r}")
            if v < 0:
                raise ControllerConfigError(f"{where}.{f.name}: must be >= 0, got {v!r}")
        elif f.type in ("bool", bool):
            if not isinstance(v, bool):
                raise ControllerConfigError(f"{where}.{f.name}: expected true/false, got {v!r}")
        else:
            v = _finite(v, f"{where}.{f.name}", **checks.get(f.name, {"nonneg": True}))
        kwargs[f.name] = v
    return cls(**kwargs)


@dataclass(frozen=True)
class LoopConfig:
    """Rates of the two layers and the solve deadline (real-time mode)."""

    replan_period_s: float
    control_period_s: float
    solve_deadline_s: float
    #: while trotting, this many MPC failures in a row make the robot stand at the next
    #: touchdown (0: never; docs/controller.md, "Safe stop")
    safe_stop_after_failures: int
    #: while trotting, this many solves in a row stopped at their deadline without a plan do
    #: the same (real time; 0: never)
    safe_stop_after_missed_deadlines: int
    lockstep_deadline_s: float  #: +inf when the file says ``none``


@dataclass(frozen=True)
class GaitConfig:
    trot_period_s: float
    swing_height_m: float
    step_length_max_m: float


@dataclass(frozen=True)
class MpcWeights:
    w_base_position_per_m2: float
    w_base_orientation_per_rad2: float
    w_leg_joint_per_rad2: float
    w_arm_joint_per_rad2: float
    terminal_weight_factor: float
    w_com_velocity_per_mps2: float
    w_base_angular_velocity_per_radps2: float
    w_joint_velocity_per_radps2: float
    w_ee_position_per_m2: float
    w_ee_force_per_N2: float
    w_ee_moment_per_Nm2: float
    w_foot_force_per_N2: float
    w_support_force_per_N2: float


@dataclass(frozen=True)
class IpoptConfig:
    tol: float
    constr_viol_tol_N: float
    acceptable_tol: float
    acceptable_constr_viol_tol_N: float
    acceptable_iter: int
    max_iter: int
    mu_init_cold: float
    mu_init_warm: float
    warm_start_push: float
    warm_start_duals: bool
    cold_retry: bool
    mumps_pivot_order: int
    mumps_scaling: bool
    print_level: int


@dataclass(frozen=True)
class MpcConfig:
    horizon_knots: int
    dt_s: float
    weights: MpcWeights
    ee_wrench_max: float
    torque_limit_fraction: float
    support_gap_time_constant_s: float
    support_force_min_N: float
    #: The MPC and the tracker plan a sticking support's force inside this fraction of its
    #: static cone: μ_plan = margin · μ_s (docs/controller.md, "Friction margin").
    support_friction_margin: float
    ipopt: IpoptConfig

    @property
    def horizon_s(self) -> float:
        return self.horizon_knots * self.dt_s


@dataclass(frozen=True)
class TrackerConfig:
    leg_kp_Nm_per_rad: float
    leg_kd_Nms_per_rad: float
    swing_kp_Nm_per_rad: float
    swing_kd_Nms_per_rad: float
    arm_kp_Nm_per_rad: float
    arm_kd_Nms_per_rad: float
    base_kp_per_s2: float
    base_kd_per_s: float
    joint_kp_per_s2: float
    joint_kd_per_s: float
    swing_kp_per_s2: float
    swing_kd_per_s: float
    ee_world_feedback: bool
    ee_kp_per_s2: float
    ee_kd_per_s: float
    ee_base_accel_observer_time_constant_s: float
    contact_kd_per_s: float
    support_gap_kp_per_s2: float
    support_normal_force_control: bool
    smooth_feedforward: bool
    swing_target_from_plan: bool
    w_base_acceleration: float
    w_joint_acceleration: float
    w_arm_acceleration: float
    w_swing_acceleration: float
    w_force_per_N2: float
    w_torque_per_Nm2: float
    torque_limit_fraction: float
    qp_eps_abs: float
    qp_max_iter: int


@dataclass(frozen=True)
class ControllerConfig:
    loop: LoopConfig
    gait: GaitConfig
    mpc: MpcConfig
    tracker: TrackerConfig
    source_path: Path

    # ------------------------------------------------------------------ C++ settings
    def _shared(self, robot: Any | None, ground_mu: float | None) -> dict[str, Any]:
        from ctcs.model import load_robot

        r = robot if robot is not None else load_robot()
        if ground_mu is None:
            from ctcs.scene import load_scene

            ground_mu = load_scene().ground_mu
        lp = default_config().lp
        return {
            "foot_frames": list(r.description.foot_frames),
            "ee_frame": "ee",
            "foot_ground_height_m": float(r.description.foot_radius_m),
            "mu_ground": float(ground_mu),
            "foot_force_min_N": float(lp.foot_force_min_N),
            "foot_force_max_N": float(lp.foot_force_max_N),
            "support_force_max_N": float(lp.support_force_max_N),
        }

    def mpc_settings(self, robot: Any | None = None, ground_mu: float | None = None):
        """``ctcs._core.mpc.MpcSettings`` for this configuration.

        robot: :class:`ctcs.model.RobotModel` (default: the composite robot); ground_mu: foot–
        ground μ (default: the default scene's)."""
        from ctcs import _core

        s = _core.mpc.MpcSettings()
        for k, v in self._shared(robot, ground_mu).items():
            setattr(s, k, v)
        s.horizon_knots = self.mpc.horizon_knots
        s.dt_s = self.mpc.dt_s
        for f in fields(MpcWeights):
            setattr(s, f.name, getattr(self.mpc.weights, f.name))
        s.ee_wrench_max = self.mpc.ee_wrench_max
        s.torque_limit_fraction = self.mpc.torque_limit_fraction
        s.support_gap_time_constant_s = self.mpc.support_gap_time_constant_s
        s.support_force_min_N = self.mpc.support_force_min_N
        ip = self.mpc.ipopt
        s.ipopt_tol = ip.tol
        s.ipopt_constr_viol_tol_N = ip.constr_viol_tol_N
        s.ipopt_acceptable_tol = ip.acceptable_tol
        s.ipopt_acceptable_constr_viol_tol_N = ip.acceptable_constr_viol_tol_N
        s.ipopt_acceptable_iter = ip.acceptable_iter
        s.ipopt_max_iter = ip.max_iter
        s.ipopt_mu_init_cold = ip.mu_init_cold
        s.ipopt_mu_init_warm = ip.mu_init_warm
        s.ipopt_warm_start_push = ip.warm_start_push
        s.warm_start_duals = ip.warm_start_duals
        s.ipopt_cold_retry = ip.cold_retry
        s.ipopt_mumps_pivot_order = ip.mumps_pivot_order
        s.ipopt_mumps_scaling = ip.mumps_scaling
        s.ipopt_print_level = ip.print_level
        return s

    def tracker_settings(self, robot: Any | None = None, ground_mu: float | None = None):
        """``ctcs._core.mpc.TrackerSettings`` for this configuration."""
        from ctcs import _core

        s = _core.mpc.TrackerSettings()
        for k, v in self._shared(robot, ground_mu).items():
            setattr(s, k, v)
        for f in fields(TrackerConfig):
            setattr(s, f.name, getattr(self.tracker, f.name))
        s.support_normal_force_min_N = self.mpc.support_force_min_N  # one value for both layers
        s.swing_height_m = self.gait.swing_height_m
        s.step_length_max_m = self.gait.step_length_max_m
        return s


def load_controller_config(path: str | Path | None = None) -> ControllerConfig:
    """Read and validate configs/controller.yaml (or ``path``)."""
    p = Path(path) if path is not None else configs_dir() / "controller.yaml"
    if not p.is_file():
        raise ControllerConfigError(f"controller config not found: {p}")
    try:
        raw = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise ControllerConfigError(f"{p}: not valid YAML ({e})") from e
    if not isinstance(raw, dict) or raw.get("schema", CONTROLLER_SCHEMA) != CONTROLLER_SCHEMA:
        raise ControllerConfigError(f"{p}: not a {CONTROLLER_SCHEMA} file")

    loop_raw = dict(_section(raw, "loop"))
    if "lockstep_deadline" not in loop_raw:
        raise ControllerConfigError("loop.lockstep_deadline: missing key (a time in s, or none)")
    lock = loop_raw.pop("lockstep_deadline")
    lock_s = math.inf if lock in (None, "none") else _finite(lock, "loop.lockstep_deadline", positive=True)
    pos = {"positive": True}
    loop = _fill(LoopConfig, loop_raw, "loop", {"lockstep_deadline_s": lock_s},
                 replan_period_s=pos, control_period_s=pos, solve_deadline_s=pos)
    if loop.control_period_s > loop.replan_period_s:
        raise ControllerConfigError("loop: control_period_s must not exceed replan_period_s")

    gait = _fill(GaitConfig, _section(raw, "gait"), "gait", trot_period_s=pos, step_length_max_m=pos)

    mpc_raw = dict(_section(raw, "mpc"))
    weights = _fill(MpcWeights, _section(mpc_raw, "weights"), "mpc.weights")
    ipopt = _fill(IpoptConfig, _section(mpc_raw, "ipopt"), "mpc.ipopt",
                  tol=pos, constr_viol_tol_N=pos, acceptable_tol=pos,
                  acceptable_constr_viol_tol_N=pos, mu_init_cold=pos,
                  mu_init_warm=pos, warm_start_push=pos)
    mpc = _fill(MpcConfig, mpc_raw, "mpc", {"weights": weights, "ipopt": ipopt},
                dt_s=pos, ee_wrench_max=pos, torque_limit_fraction=pos,
                support_gap_time_constant_s=pos, support_friction_margin=pos)
    if mpc.horizon_knots < 2:
        raise ControllerConfigError("mpc.horizon_knots: must be >= 2")
    if not 0 < mpc.torque_limit_fraction <= 1:
        raise ControllerConfigError("mpc.torque_limit_fraction: must be in (0, 1]")
    if not 0 < mpc.support_friction_margin <= 1:
        raise ControllerConfigError("mpc.support_friction_margin: must be in (0, 1]")
    if ipopt.max_iter < 1:
        raise ControllerConfigError("mpc.ipopt.max_iter: must be >= 1")

    tracker = _fill(TrackerConfig, _section(raw, "tracker"), "tracker",
                    torque_limit_fraction=pos, qp_eps_abs=pos, w_base_acceleration=pos,
                    w_joint_acceleration=pos, w_arm_acceleration=pos, w_force_per_N2=pos, w_torque_per_Nm2=pos)
    if not tracker.torque_limit_fraction <= 1:
        raise ControllerConfigError("tracker.torque_limit_fraction: must be in (0, 1]")
    if tracker.qp_max_iter < 1:
        raise ControllerConfigError("tracker.qp_max_iter: must be >= 1")
    return ControllerConfig(loop=loop, gait=gait, mpc=mpc, tracker=tracker, source_path=p)


@functools.lru_cache(maxsize=1)
def default_controller_config() -> ControllerConfig:
    """configs/controller.yaml, loaded once per process."""
    return load_controller_config()
