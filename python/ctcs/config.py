"""The method's defaults (configs/ctcs.yaml) as frozen dataclasses; loaded once."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from ctcs.paths import configs_dir

CONFIG_SCHEMA = "ctcs.config/1"


class ConfigError(ValueError):
    """configs/ctcs.yaml is malformed; the message names the key."""


@dataclass(frozen=True)
class Weights:
    """Objective weights α: wrench [1/N], reach [1/m], mobility [s/m], acquisition [1]."""

    wrench: float
    reach: float
    mobility: float
    acquisition: float

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"weights.{f.name}: must be a finite number >= 0, got {v!r}")


@dataclass(frozen=True)
class TaskDefaults:
    weights: Weights
    ell_w_m: float
    tau_s: float
    ee_position_m: tuple[float, float, float]
    walking_speed_mps: float
    walk_duration_s: float


@dataclass(frozen=True)
class LpConfig:
    friction_facets: int
    foot_force_min_N: float
    foot_force_max_N: float
    support_force_max_N: float
    base_lin_accel_max_mps2: float
    base_ang_accel_max_radps2: float
    epsilon_per_N: float
    rhs_perturbation_N: float
    t_max_wrench_N: float
    t_max_reach_m: float
    t_max_mobility_mps: float


@dataclass(frozen=True)
class AcquisitionConfig:
    travel_scale_m: float
    attitude_scale_rad: float
    joint_scale_rad: float


@dataclass(frozen=True)
class CandidateConfig:
    per_surface: int
    arm_seed_halfwidth_rad: float
    arm_limit_margin_rad: float
    base_along_m: tuple[float, float]
    base_height_offset_m: tuple[float, float]
    base_lateral_m: tuple[float, float]
    roll_rad: tuple[float, float]
    pitch_rad: tuple[float, float]
    foot_dx_m: tuple[float, float]
    foot_dy_m: tuple[float, float]
    nominal_base_height_m: float
    leg_extension_max: float
    clearance_m: float
    max_tries_factor: int


@dataclass(frozen=True)
class CtcsConfig:
    W_theta: dict[str, float]
    w_J: float
    delta_grp: float
    tau_nd: float
    r_min: dict[str, float]
    eps_pr: dict[str, float]
    eps_x: dict[str, float]
    n_short: int
    consensus_margin: float | None
    fixed_contact_surface: str
    trot_balance: bool


@dataclass(frozen=True)
class Config:
    task: TaskDefaults
    lp: LpConfig
    acquisition: AcquisitionConfig
    candidates: CandidateConfig
    ctcs: CtcsConfig
    source_path: Path


def _section(raw: dict[str, Any], name: str, cls: type, convert: dict[str, Any] | None = None):
    if name not in raw or not isinstance(raw[name], dict):
        raise ConfigError(f"{name}: missing section")
    sec = dict(raw[name])
    kwargs = {}
    for f in fields(cls):
        if f.name not in sec:
            raise ConfigError(f"{name}.{f.name}: missing key")
        v = sec[f.name]
        if convert and f.name in convert:
            try:
                v = convert[f.name](v)
            except (TypeError, ValueError) as e:
                raise ConfigError(f"{name}.{f.name}: {e}") from e
        kwargs[f.name] = v
    return cls(**kwargs)


def _pair(v: Any) -> tuple[float, float]:
    a, b = (float(x) for x in v)
    if not a <= b:
        raise ValueError(f"expected [lo, hi] with lo <= hi, got {v}")
    return (a, b)


def _bool(v: Any) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"expected true or false, got {v!r}")
    return v


def _margin_or_none(v: Any) -> float | None:
    if v is None:
        return None
    m = float(v)
    if not (math.isfinite(m) and m >= 0.0):
        raise ValueError(f"expected a finite number >= 0 or null, got {v!r}")
    return m


def load_config(path: str | Path | None = None) -> Config:
    p = Path(path) if path is not None else configs_dir() / "ctcs.yaml"
    raw = yaml.safe_load(p.read_text())
    if not isinstance(raw, dict) or raw.get("schema", CONFIG_SCHEMA) != CONFIG_SCHEMA:
        raise ConfigError(f"{p}: not a {CONFIG_SCHEMA} file")
    task = _section(raw, "task", TaskDefaults, {
        "weights": lambda w: Weights(**{k: float(v) for k, v in w.items()}),
        "ee_position_m": lambda v: tuple(float(x) for x in v),
    })
    cand_pairs = {k: _pair for k in ("base_along_m", "base_height_offset_m", "base_lateral_m",
                                     "roll_rad", "pitch_rad", "foot_dx_m", "foot_dy_m")}
    return Config(
        task=task,
        lp=_section(raw, "lp", LpConfig),
        acquisition=_section(raw, "acquisition", AcquisitionConfig),
        candidates=_section(raw, "candidates", CandidateConfig, cand_pairs),
        ctcs=_section(raw, "ctcs", CtcsConfig, {"consensus_margin": _margin_or_none,
                                                 "trot_balance": _bool}),
        source_path=p,
    )


@functools.lru_cache(maxsize=1)
def default_config() -> Config:
    """configs/ctcs.yaml, loaded once per process."""
    return load_config()
