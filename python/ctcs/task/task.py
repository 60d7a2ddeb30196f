"""TaskSpec (SPEC §3): what the end effector must sustain and where, and how fast to walk.

Frames and units: ``ee_wrench`` (6,) = (force [N], moment [N·m]) the environment applies
**to** the end effector, world-aligned axes; ``ee_position_m`` (3,) in the support frame
of whichever surface is considered (x along the surface, z up, origin at the lane's
stance point), so one task asks for the same placement beside every surface;
``base_velocity_mps`` (3,) in the world frame (zero for sticking; tangent to the surface
for walking, the support frame then translating with it).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ctcs.config import Weights, default_config

TASK_SCHEMA = "ctcs.task/1"
MODES = ("sticking", "walking")
#: Stance phases: sticking holds four feet; walking alternates the trot diagonals.
PHASES = {
    "sticking": (("FL", "FR", "RL", "RR"),),
    "walking": (("FL", "RR"), ("FR", "RL")),
}

_S3 = 1.0 / math.sqrt(3.0)
#: The 14 force directions of the paper grid: ±x, ±y, ±z, then the 8 diagonals.
PAPER_DIRECTIONS: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0),
    (0.0, 0.0, -1.0),
    *((sx * _S3, sy * _S3, sz * _S3) for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)),
)
PAPER_MAGNITUDES_N: tuple[float, ...] = tuple(float(m) for m in range(5, 75, 5))


class TaskError(ValueError):
    """A task is malformed or unusable; the message says which field and why."""


def _vector(value: Any, n: int, name: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise TaskError(f"{name}: expected {n} numbers, got {value!r}") from e
    if a.shape != (n,):
        raise TaskError(f"{name}: expected shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise TaskError(f"{name}: contains NaN or inf")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class TaskSpec:
    """A validated task. Construct directly, with :meth:`from_dict` / :meth:`from_file`, or
    from a preset (:func:`preset`). Defaults come from configs/ctcs.yaml."""

    mode: str
    ee_wrench: np.ndarray
    ee_position_m: np.ndarray = field(default=None)  # type: ignore[assignment]
    base_velocity_mps: np.ndarray = field(default=None)  # type: ignore[assignment]
    weights: Weights = field(default=None)  # type: ignore[assignment]
    ell_w_m: float = field(default=None)  # type: ignore[assignment]
    tau_s: float = field(default=None)  # type: ignore[assignment]
    q0: np.ndarray | None = None  #: current configuration (nq,); None = nominal stand
    name: str = ""

    def __post_init__(self) -> None:
        d = default_config().task
        if self.mode not in MODES:
            raise TaskError(f"mode: must be one of {MODES}, got {self.mode!r}")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("ee_wrench", _vector(self.ee_wrench, 6, "ee_wrench"))
        set_("ee_position_m", _vector(d.ee_position_m if self.ee_position_m is None
                                      else self.ee_position_m, 3, "ee_position"))
        if self.base_velocity_mps is None:
            v = [d.walking_speed_mps, 0.0, 0.0] if self.mode == "walking" else [0.0, 0.0, 0.0]
        else:
            v = self.base_velocity_mps
        set_("base_velocity_mps", _vector(v, 3, "base_velocity"))
        if self.weights is None:
            set_("weights", d.weights)
        elif not isinstance(self.weights, Weights):
            raise TaskError("weights: expected a Weights")
        for key, default in (("ell_w_m", d.ell_w_m), ("tau_s", d.tau_s)):
            val = default if getattr(self, key) is None else getattr(self, key)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise TaskError(f"{key}: must be a finite number > 0, got {val!r}")
            set_(key, float(val))
        if self.q0 is not None:
            set_("q0", _vector(self.q0, len(np.asarray(self.q0).ravel()), "q0"))
        speed = float(np.linalg.norm(self.base_velocity_mps))
        if self.mode == "sticking" and speed != 0.0:
            raise TaskError("base_velocity: must be zero in sticking mode")
        if self.mode == "walking":
            if speed == 0.0:
                raise TaskError("base_velocity: walking needs a non-zero base velocity")
            if abs(self.base_velocity_mps[2]) > 1e-12:
                raise TaskError("base_velocity: must be horizontal (tangent to the ground) in "
                                "walking mode")

    # ------------------------------------------------------------------ derived quantities
    @property
    def phases(self) -> tuple[tuple[str, ...], ...]:
        """Stance phases S: tuples of stance feet ("FL", "FR", "RL", "RR")."""
        return PHASES[self.mode]

    @property
    def walking(self) -> bool:
        return self.mode == "walking"

    @property
    def support_friction(self) -> str:
        """The friction regime of the support contact: "static" (sticking: the contact holds
        still, μ_s) or "kinetic" (walking: it slides, μ_k against the sliding direction)."""
        return "kinetic" if self.walking else "static"

    @property
    def speed_mps(self) -> float:
        return float(np.linalg.norm(self.base_velocity_mps))

    @property
    def R_T(self) -> np.ndarray:
        """Task-aligned frame (3, 3), rows = task axes in world-aligned coordinates, so that
        δ_task = R_T δ_world. x along the required force when it is non-zero; then y
        horizontal (z_world × x, or y_world when x is vertical); identity without force."""
        f = self.ee_wrench[:3]
        nf = float(np.linalg.norm(f))
        if nf == 0.0:
            return np.eye(3)
        ex = f / nf
        ey = np.cross([0.0, 0.0, 1.0], ex)
        if np.linalg.norm(ey) < 1e-9:
            ey = np.array([0.0, 1.0, 0.0]) - ex[1] * ex
        ey /= np.linalg.norm(ey)
        ez = np.cross(ex, ey)
        return np.stack([ex, ey, ez])

    @property
    def T_ell_inv(self) -> np.ndarray:
        """T_ℓ⁻¹ = diag(R_Tᵀ, ℓ_w R_Tᵀ) (6, 6): scaled task-frame wrench → world wrench."""
        out = np.zeros((6, 6))
        out[:3, :3] = self.R_T.T
        out[3:, 3:] = self.ell_w_m * self.R_T.T
        return out

    def tangent_to(self, normal: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether v_b^d is tangent to a surface of this normal (always true when sticking)."""
        return abs(float(np.asarray(normal) @ self.base_velocity_mps)) <= tol * max(1.0, self.speed_mps)

    def check_scene(self, scene: Any) -> None:
        """Raise TaskError if walking with a velocity tangent to no surface of the scene."""
        if self.walking and not any(self.tangent_to(s.normal) for s in scene.surfaces):
            raise TaskError("base_velocity: not tangent to any surface of the scene")

    # ------------------------------------------------------------------ (de)serialisation
    @classmethod
    def from_dict(cls, raw: Any, *, name: str = "") -> TaskSpec:
        """Parse a task document (SPEC §10 task file)."""
        if not isinstance(raw, dict):
            raise TaskError("task: expected a JSON object")
        schema = raw.get("schema", TASK_SCHEMA)
        if schema != TASK_SCHEMA:
            raise TaskError(f"schema: unsupported {schema!r} (this ctcs reads {TASK_SCHEMA!r})")
        known = {"mode", "ee_wrench", "ee_position", "base_velocity", "weights", "schema",
                 "ell_w_m", "tau_s", "q0", "name"}
        unknown = set(raw) - known
        if unknown:
            raise TaskError(f"task: unknown key(s) {sorted(unknown)}")
        for key in ("mode", "ee_wrench"):
            if key not in raw:
                raise TaskError(f"{key}: missing")
        weights = None
        if "weights" in raw:
            w = raw["weights"]
            if not isinstance(w, dict):
                raise TaskError("weights: expected an object")
            bad = set(w) - {"wrench", "reach", "mobility", "acquisition"}
            if bad:
                raise TaskError(f"weights: unknown key(s) {sorted(bad)}")
            base = default_config().task.weights
            try:
                weights = Weights(**{k: float(w.get(k, getattr(base, k)))
                                     for k in ("wrench", "reach", "mobility", "acquisition")})
            except (TypeError, ValueError) as e:
                raise TaskError(str(e)) from e
        return cls(mode=raw["mode"], ee_wrench=raw["ee_wrench"],
                   ee_position_m=raw.get("ee_position"), base_velocity_mps=raw.get("base_velocity"),
                   weights=weights, ell_w_m=raw.get("ell_w_m"), tau_s=raw.get("tau_s"),
                   q0=raw.get("q0"), name=str(raw.get("name", name)))

    @classmethod
    def from_json(cls, text: str | bytes, *, name: str = "") -> TaskSpec:
        try:
            raw = json.loads(text)
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise TaskError(f"task: not valid JSON ({e})") from e
        return cls.from_dict(raw, name=name)

    @classmethod
    def from_file(cls, path: str | Path) -> TaskSpec:
        p = Path(path)
        if not p.is_file():
            raise TaskError(f"task file not found: {p}")
        return cls.from_json(p.read_text(), name=p.stem)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "schema": TASK_SCHEMA,
            "mode": self.mode,
            "ee_wrench": self.ee_wrench.tolist(),
            "ee_position": self.ee_position_m.tolist(),
            "base_velocity": self.base_velocity_mps.tolist(),
            "weights": {k: getattr(self.weights, k) for k in ("wrench", "reach", "mobility", "acquisition")},
            "ell_w_m": self.ell_w_m,
            "tau_s": self.tau_s,
        }
        if self.name:
            d["name"] = self.name
        if self.q0 is not None:
            d["q0"] = self.q0.tolist()
        return d

    def with_(self, **changes: Any) -> TaskSpec:
        return replace(self, **changes)


def preset(name: str) -> TaskSpec:
    """``paper/<mode>/<direction 0-13>/<magnitude N>`` (SPEC §3 grid)."""
    parts = name.split("/")
    if len(parts) != 4 or parts[0] != "paper":
        raise TaskError(f"preset: unknown {name!r} (expected paper/<mode>/<direction 0-13>/<magnitude N>)")
    _, mode, d, m = parts
    if mode not in MODES:
        raise TaskError(f"preset: mode must be one of {MODES}, got {mode!r}")
    try:
        di, mag = int(d), float(m)
    except ValueError as e:
        raise TaskError(f"preset: direction and magnitude must be numbers in {name!r}") from e
    if not 0 <= di < len(PAPER_DIRECTIONS):
        raise TaskError(f"preset: direction must be 0..13, got {di}")
    if not (math.isfinite(mag) and mag > 0):
        raise TaskError(f"preset: magnitude must be > 0 N, got {m}")
    f = mag * np.array(PAPER_DIRECTIONS[di])
    return TaskSpec(mode=mode, ee_wrench=np.concatenate([f, np.zeros(3)]), name=name)


def paper_grid(mode: str) -> list[str]:
    """The 196 preset names of one mode, direction-major."""
    if mode not in MODES:
        raise TaskError(f"mode: must be one of {MODES}, got {mode!r}")
    return [f"paper/{mode}/{d}/{int(m)}" for d in range(len(PAPER_DIRECTIONS)) for m in PAPER_MAGNITUDES_N]
