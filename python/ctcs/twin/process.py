"""The twin as a process: a drop-in for the robot on both drivers (SPEC §8; docs/twin.md).

:class:`TwinProcess` owns the MuJoCo model and data, a zenoh session and a CAN bus:

* ``rt/lowcmd`` (subscribed): ``LowCmd_`` in CDR; decoded with the SDK CRC check. A bad
  CRC is dropped and counted (``lowcmd_bad_crc``), any other decode failure or a
  non-low-level frame (head ≠ 0xFE 0xEF, level_flag ≠ 0xFF) too (``lowcmd_malformed``);
  the previous command stays in force.
* ``rt/lowstate`` (published): ``LowState_`` every ``lowstate_period_steps`` physics
  steps (default every step: 500 Hz of simulated time).
* CAN: NERO commands are fed to the emulated firmware every step; its feedback frames go
  out at its own rates (200 Hz joints and motors, 50 Hz status) in simulated time.
* ``ctcs/twin/load`` (subscribed): ``{"ee_wrench": [fx, fy, fz, mx, my, mz],
  "support_friction": "static" | "kinetic"}`` (N, N·m, the wrench applied TO the end
  effector, world axes; the supports' friction regime, optional: absent keeps it; optional
  ``"schema": "ctcs.twin.load/1"``); anything else is rejected and counted
  (``load_rejected``). :meth:`TwinProcess.set_ee_load` and
  :meth:`TwinProcess.set_support_friction` do the same locally.
* ``ctcs/twin/place`` (subscribed, twin only — the robot has no such key):
  ``{"q": [nq numbers]}`` (Pinocchio configuration [m, xyzw, rad]; optional
  ``"schema": "ctcs.twin.place/1"``): at the next step boundary the robot is put at ``q``
  with zero velocity, its base moved out of any plate penetration along the contact normal
  (C1 puts the contact point on the plane; a tilted plate box can reach in with a corner),
  and both firmwares hold the placed joints until new commands arrive (the Go2 command in
  force is re-targeted to the placed leg joints with zero speed; the NERO targets become the
  placed arm joints). It stands in for the approach walk to a selected stance, which the
  controller does not perform (docs/protocols.md §7); refused payloads count in
  ``place_rejected``. :meth:`TwinProcess.place` does the same locally.
* ``ctcs/twin/truth`` (published, twin only): the ground truth every ``truth_period_steps``
  physics steps (default 10: 50 Hz of simulated time), JSON ``{"schema": "ctcs.twin.truth/1",
  "t_s": simulated time [s], "q": [nq], "v": [nv], "plate_normal_force_N": {surface: N},
  "go2_watchdog_trips": count, "go2_damping_steps": count}`` (q, v in Pinocchio's
  conventions [m, xyzw, rad; m/s, rad/s, base twist in the base frame]; the plate's summed
  normal contact force per touched surface, from step k's acceleration stage like the touch
  sensors; the Go2 firmware's cumulative watchdog trips and damped physics steps, see 3.
  below): what the robot cannot measure, for judging the leg odometry, the support the
  controller holds and whether its command stream kept up.
* ``start_on_command``: the physics stay frozen at q0 (state and feedback are still
  published, simulated time runs) until the first valid ``LowCmd_`` arrives, so a stack
  whose controller takes seconds to start finds the robot standing.

One physics step k → k+1 (2 ms) at the boundary t_k = k·dt:

1. the newest valid command and load received since the last boundary take effect (a
   command is stamped with step k, which makes lockstep runs deterministic);
2. received CAN frames are handed to the NERO firmware;
3. Go2 watchdog: a command stamped k_c is applied while k − k_c < lost_command_s / dt
   (25 steps = 50 ms) in lockstep. In real time it is lost only once it is lost_command_s
   old on both clocks, the simulated one (steps) and the wall clock of its receipt: the
   robot's physics never pause, the twin's do when the host starves it, and a command
   stream judged by one clock alone is misjudged either way — by steps, a twin catching up
   after a late stretch (simulating faster than real time) trips on commands that come on
   time; by the wall clock, a twin that was descheduled for 50 ms trips on resuming, before
   its zenoh callbacks have delivered the commands sent meanwhile, although not a step of
   its physics went uncommanded (a 2-core host running the whole stack does this a few
   times a minute). After that, and before the first command, the motors damp
   (kp 0, kd ``damping_kd_Nms_per_rad``). A fresh valid command ends the damping at once
   (no latch: latching is the controller-side link's job);
4. the firmware laws are evaluated on x_k and written to ``ctrl``; ``mj_step2`` then
   ``mj_step1`` (together exactly one ``mj_step``) advance to x_{k+1} and leave positions,
   velocities and the pos/vel sensors current, the accelerometer, touch and wrist F/T
   sensors from step k's acceleration stage;
5. ``LowState_`` (tick = t_{k+1} in ms) is published and the NERO feedback due at
   t_{k+1} is sent.

Modes: lockstep (:meth:`TwinProcess.step`, :meth:`TwinProcess.run_lockstep`: as fast as
the machine goes, deterministic given the inputs present at each boundary) and real time
(:meth:`TwinProcess.run` paced to the wall clock: step k must finish by t_start + k·dt of
wall time; a step finishing later is counted in ``late_steps`` and the next ones run
without sleeping until back on schedule; more than ``max_lag_s`` behind, the clock is
re-anchored (``clock_slips``) instead of racing to catch up).

Command pacing (``TwinProcessConfig.command_paced``, real time only; ``ctcs twin --pace
commands``): from the first valid ``LowCmd_`` on, after publishing the state of step k the
twin also waits, before taking step k+1, for a ``LowCmd_`` received since the boundary of step
k (the one step k applied has been consumed) — never longer than ``command_wait_s`` of wall
clock, and never faster than real time. A robot's physics do not
wait; a twin on a host too small for the stack (2 cores, four 500 Hz processes) otherwise
runs stretches of physics under a stale command whenever the controller or a bridge is
descheduled, and what the tests then measure is the host, not the controller. With pacing
the simulated clock slows instead (the real-time factor drops, the waits are counted in
``command_waits``); every step is commanded by a command at most a tick or two behind its
state, as on an unloaded machine. A wait in vain (the controller stopped) counts in
``command_wait_timeouts`` and the twin steps on the wall clock alone, its firmware
watchdog judging the silence as in plain real time, until commands come again.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import mujoco
import numpy as np

from ctcs.loads import DEFAULT_EE_LOAD, EE_LOADS, EeLoad, ee_payload_kg_for
from ctcs.model import RobotModel, load_robot
from ctcs.scene import Scene, load_scene
from ctcs.task import TaskSpec
from ctcs.twin.firmware import (
    Go2Firmware,
    Go2FirmwareParams,
    Go2MotorCommand,
    NeroFirmware,
    NeroServoParams,
)
from ctcs.twin.model import (
    KINETIC_FRICTIONS,
    PLATE_CONTACTS,
    SUPPORT_FRICTIONS,
    KineticFriction,
    PlateContact,
    SupportFriction,
    TwinModel,
    build_twin_model,
)
from firmware_bridge.bridges.go2_link import LOWCMD_KEY, LOWSTATE_KEY
from firmware_bridge.codecs.errors import CodecError, CrcMismatch
from firmware_bridge.codecs.unitree_go import (
    HEAD,
    LEVEL_FLAG_LOW,
    decode_lowcmd_motors,
)
from firmware_bridge.nero_emulator import NeroEmulatorConfig
from firmware_bridge.transports.can_transport import CanConfig, CanPort
from firmware_bridge.transports.zenoh_transport import (
    BytesPublisher,
    BytesSubscriber,
    ZenohConfig,
    open_session,
)

log = logging.getLogger(__name__)

__all__ = [
    "LOAD_KEY",
    "LOAD_SCHEMA",
    "PLACE_KEY",
    "PLACE_SCHEMA",
    "TRUTH_KEY",
    "TRUTH_SCHEMA",
    "LoadPayloadError",
    "TwinCounters",
    "TwinProcess",
    "TwinProcessConfig",
    "TwinRunReport",
    "parse_load",
    "parse_place",
    "support_friction_for",
]

#: Zenoh key of the end-effector load (put, JSON).
LOAD_KEY = "ctcs/twin/load"
#: Version of the load payload (``schema`` is optional; absent means this one).
LOAD_SCHEMA = "ctcs.twin.load/1"
#: Largest load payload accepted [bytes].
MAX_LOAD_PAYLOAD_BYTES = 4096
#: Zenoh key of the twin-only placement (put, JSON).
PLACE_KEY = "ctcs/twin/place"
#: Version of the placement payload (``schema`` optional; absent means this one).
PLACE_SCHEMA = "ctcs.twin.place/1"
#: Zenoh key of the twin's ground truth (published, JSON).
TRUTH_KEY = "ctcs/twin/truth"
#: Version of the ground-truth payload.
TRUTH_SCHEMA = "ctcs.twin.truth/1"


class LoadPayloadError(ValueError):
    """A ``ctcs/twin/load`` payload is not a valid load document."""


def go2_command_lost(age_steps: int, lost_steps: int, wall_age_s: float | None,
                     lost_command_s: float) -> bool:
    """The twin's Go2 watchdog rule (step 3 of the module docstring): a command received
    age_steps physics steps ago is lost once age_steps ≥ lost_steps and, in real time
    (wall_age_s [s] since its receipt, not None), once wall_age_s ≥ lost_command_s [s] too."""
    if age_steps < lost_steps:
        return False
    return wall_age_s is None or wall_age_s >= lost_command_s


def _reject_constant(token: str) -> Any:
    raise LoadPayloadError(f"non-finite number {token}")


def _unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise LoadPayloadError(f"duplicate key {k[:40]!r}")
        out[k] = v
    return out


def _parse_json_object(payload: bytes | bytearray | memoryview | None,
                       keys: set[str], schema_expected: str) -> dict[str, Any]:
    """A JSON object with only ``keys`` (+ optional ``schema`` == ``schema_expected``)."""
    if payload is None or len(payload) == 0:
        raise LoadPayloadError("empty payload")
    if len(payload) > MAX_LOAD_PAYLOAD_BYTES:
        raise LoadPayloadError(f"payload of {len(payload)} bytes exceeds {MAX_LOAD_PAYLOAD_BYTES}")
    try:
        doc = json.loads(bytes(payload).decode("utf-8"), parse_constant=_reject_constant,
                         object_pairs_hook=_unique)
    except LoadPayloadError:
        raise
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise LoadPayloadError(f"not UTF-8 JSON: {str(exc)[:200]}") from None
    if not isinstance(doc, dict):
        raise LoadPayloadError(f"expected a JSON object, got {type(doc).__name__}")
    unknown = sorted(set(doc) - keys - {"schema"})
    if unknown:
        raise LoadPayloadError(f"unknown key(s) {unknown}")
    schema = doc.get("schema", schema_expected)
    if schema != schema_expected:
        raise LoadPayloadError(
            f"schema {str(schema)[:80]!r} not supported (expected {schema_expected!r})")
    return doc


def _finite_numbers(doc: dict[str, Any], key: str, n: int) -> np.ndarray:
    """doc[key] as (n,) floats: present, a list of n JSON numbers, all finite."""
    if key not in doc:
        raise LoadPayloadError(f"missing {key!r}")
    v = doc[key]
    if (not isinstance(v, list) or len(v) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
        raise LoadPayloadError(f"{key}: expected a list of {n} numbers")
    try:
        out = np.array([float(x) for x in v])
    except OverflowError:
        raise LoadPayloadError(f"{key}: number out of range") from None
    if not np.all(np.isfinite(out)):
        raise LoadPayloadError(f"{key}: non-finite number")
    return out


def parse_place(payload: bytes | bytearray | memoryview | None, nq: int) -> np.ndarray:
    """The configuration (nq,) of a placement document ``{"q": [nq numbers]}`` (optional
    ``"schema": "ctcs.twin.place/1"``; finite numbers; unit base quaternion within 1e-3,
    renormalised).

    Raises:
        LoadPayloadError: as :func:`parse_load`, or ``q`` missing / not nq finite numbers /
            a non-unit quaternion.
    """
    doc = _parse_json_object(payload, {"q"}, PLACE_SCHEMA)
    out = _finite_numbers(doc, "q", nq)
    n = float(np.linalg.norm(out[3:7]))
    if abs(n - 1.0) > 1e-3:
        raise LoadPayloadError(f"q: base quaternion (x, y, z, w) has norm {n:.6g}, expected 1")
    out[3:7] /= n
    return out


def parse_load(payload: bytes | bytearray | memoryview | None) -> np.ndarray:
    """The wrench (6,) [N, N·m] of a load document (:func:`parse_load_document`)."""
    return parse_load_document(payload)[0]


def parse_load_document(payload: bytes | bytearray | memoryview | None
                        ) -> tuple[np.ndarray, SupportFriction | None]:
    """(wrench (6,) [N, N·m], support friction or None) of a load document
    ``{"ee_wrench": [6 numbers], "support_friction": "static" | "kinetic"}`` — the task's
    conditions for the twin: its end-effector load and the friction regime of the supports
    (optional; absent leaves the regime unchanged). Optional ``"schema": "ctcs.twin.load/1"``;
    no other keys; finite numbers only.

    Raises:
        LoadPayloadError: empty, too large, not UTF-8 JSON, duplicate or unknown keys,
            wrong schema, ``ee_wrench`` missing or not 6 finite numbers, an unknown
            ``support_friction``.
    """
    doc = _parse_json_object(payload, {"ee_wrench", "support_friction"}, LOAD_SCHEMA)
    friction = doc.get("support_friction")
    if friction is not None and friction not in SUPPORT_FRICTIONS:
        raise LoadPayloadError(f"support_friction: expected one of {list(SUPPORT_FRICTIONS)}, "
                               f"got {str(friction)[:40]!r}")
    return _finite_numbers(doc, "ee_wrench", 6), friction


def support_friction_for(task: TaskSpec | None) -> SupportFriction:
    """The twin's single support friction coefficient for a task (SPEC §8): μ_static
    ("static") for sticking tasks and without a task, μ_kinetic ("kinetic") for walking
    (:attr:`ctcs.TaskSpec.support_friction`)."""
    return "static" if task is None else task.support_friction  # type: ignore[return-value]


@dataclass(frozen=True)
class TwinProcessConfig:
    """Settings of :class:`TwinProcess` (defaults live here).

    zenoh: session settings (default: a peer without endpoints, in-process only);
    can: the NERO bus (default python-can ``virtual``, channel ``nero``);
    support_friction: the initial friction regime of the supports, None picks it from the task
    (:func:`support_friction_for`); a load document can switch it at any step boundary;
    kinetic_friction: how the kinetic regime is realised (:data:`ctcs.twin.model.KineticFriction`;
    default "explicit": Coulomb friction applied by the twin, the surfaces frictionless in the
    solver, as in ``ctcs sim``);
    plate_contact: the plate's contact geometry (:data:`ctcs.twin.model.PlateContact`; default
    "by_surface": the face pad against the wall, the box against rails, the edge pad against
    table tops);
    ee_load: how the end-effector load (the task's, then each load document's) is realised
    (:mod:`ctcs.loads`; default "hung": its downward part a mass hung on the end effector,
    re-hung at the step boundary where a load changes, the rest applied; the process works on
    its own copy of a given twin's model, so the caller's twin is never changed);
    lowstate_period_steps: publish ``LowState_`` every this many physics steps (1: 500 Hz);
    truth_period_steps: publish the ground truth every this many physics steps (10: 50 Hz);
    max_lag_s: real-time mode re-anchors its clock when this far behind [s];
    command_paced: real-time mode also waits, before each physics step, for a ``LowCmd_``
    received since the previous step (the stack's lockstep over the wire: a starved
    controller slows the simulated clock instead of leaving the physics uncommanded; see
    "Command pacing" below); command_wait_s: the longest such wait [s of wall clock] (None: the
    Go2 firmware's ``lost_command_s``); after a wait in vain the twin steps on the wall clock
    alone, and its firmware watchdog judges the silence, until commands come again;
    lowcmd_key, lowstate_key, load_key, place_key, truth_key: zenoh keys; start_on_command: freeze
    the physics at q0 until the first valid ``LowCmd_``; go2, nero: firmware parameters;
    nero_emulator: CAN rates and tolerance (None: defaults, joint limits from the URDF).
    """

    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    can: CanConfig = field(default_factory=lambda: CanConfig(interface="virtual"))
    support_friction: SupportFriction | None = None
    kinetic_friction: KineticFriction = "explicit"
    plate_contact: PlateContact = "by_surface"
    ee_load: EeLoad = DEFAULT_EE_LOAD
    lowstate_period_steps: int = 1
    truth_period_steps: int = 10
    max_lag_s: float = 0.1
    command_paced: bool = False
    command_wait_s: float | None = None
    lowcmd_key: str = LOWCMD_KEY
    lowstate_key: str = LOWSTATE_KEY
    load_key: str = LOAD_KEY
    place_key: str = PLACE_KEY
    truth_key: str = TRUTH_KEY
    start_on_command: bool = False
    go2: Go2FirmwareParams = field(default_factory=Go2FirmwareParams)
    nero: NeroServoParams = field(default_factory=NeroServoParams)
    nero_emulator: NeroEmulatorConfig | None = None

    def __post_init__(self) -> None:
        if self.kinetic_friction not in KINETIC_FRICTIONS:
            raise ValueError(f"kinetic_friction must be one of {KINETIC_FRICTIONS}, "
                             f"got {self.kinetic_friction!r}")
        if self.plate_contact not in PLATE_CONTACTS:
            raise ValueError(f"plate_contact must be one of {PLATE_CONTACTS}, got {self.plate_contact!r}")
        if self.ee_load not in EE_LOADS:
            raise ValueError(f"ee_load must be one of {EE_LOADS}, got {self.ee_load!r}")
        if self.support_friction is not None and self.support_friction not in SUPPORT_FRICTIONS:
            raise ValueError(f"support_friction must be None or one of {SUPPORT_FRICTIONS}, "
                             f"got {self.support_friction!r}")
        for name in ("lowstate_period_steps", "truth_period_steps"):
            n = getattr(self, name)
            if type(n) is not int or n < 1:
                raise ValueError(f"{name} must be an int >= 1, got {n!r}")
        if not (math.isfinite(self.max_lag_s) and self.max_lag_s > 0):
            raise ValueError(f"max_lag_s must be > 0, got {self.max_lag_s}")
        if type(self.start_on_command) is not bool:
            raise ValueError(f"start_on_command must be a bool, got {self.start_on_command!r}")
        if type(self.command_paced) is not bool:
            raise ValueError(f"command_paced must be a bool, got {self.command_paced!r}")
        if self.command_wait_s is not None and not (
                isinstance(self.command_wait_s, (int, float))
                and math.isfinite(self.command_wait_s) and self.command_wait_s > 0):
            raise ValueError(f"command_wait_s must be None or > 0, got {self.command_wait_s!r}")
        for name in ("lowcmd_key", "lowstate_key", "load_key", "place_key", "truth_key"):
            key = getattr(self, name)
            if not isinstance(key, str) or not key or any(c in key for c in "*$?#"):
                raise ValueError(f"{name} must be a zenoh key without wildcards, got {key!r}")


@dataclass(frozen=True)
class TwinCounters:
    """Counters since the process started.

    steps, late_steps, clock_slips: physics steps; real-time steps finished after their
    deadline; clock re-anchorings. command_waits, command_wait_timeouts: command-paced steps
    that waited for their ``LowCmd_``; waits that ended without one. lowcmd_received /
    lowcmd_bad_crc / lowcmd_malformed:
    ``LowCmd_`` accepted / dropped for CRC / dropped otherwise (by codec error class in
    lowcmd_rejected_by_type). watchdog_trips: commanded → damping transitions;
    damping_steps: steps without a command in force. lowstate_published: ``LowState_``
    samples. can_received / can_sent / can_send_errors / can_rejected: frames on the bus
    port. can_unknown / can_truncated / can_malformed / can_foreign / nero_ignored: the
    NERO firmware's view (unknown id, DLC ≠ 8, other codec error, arm-to-controller
    frames, commands ignored for e-stop / mode / disabled joint). load_updates /
    load_rejected: load payloads applied / refused. callback_errors: exceptions in the
    zenoh callbacks (should stay 0).
    """

    steps: int = 0
    late_steps: int = 0
    clock_slips: int = 0
    command_waits: int = 0
    command_wait_timeouts: int = 0
    lowcmd_received: int = 0
    lowcmd_bad_crc: int = 0
    lowcmd_malformed: int = 0
    lowcmd_rejected_by_type: dict[str, int] = field(default_factory=dict)
    watchdog_trips: int = 0
    damping_steps: int = 0
    lowstate_published: int = 0
    can_received: int = 0
    can_sent: int = 0
    can_send_errors: int = 0
    can_rejected: int = 0
    can_unknown: int = 0
    can_truncated: int = 0
    can_malformed: int = 0
    can_foreign: int = 0
    nero_ignored: int = 0
    load_updates: int = 0
    load_rejected: int = 0
    place_updates: int = 0
    place_rejected: int = 0
    frozen_steps: int = 0
    callback_errors: int = 0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class TwinRunReport:
    """Outcome of one :meth:`TwinProcess.run` / :meth:`TwinProcess.run_lockstep` call.

    steps: physics steps taken; sim_time_s: their simulated time [s]; wall_time_s: the
    call's wall-clock time [s]; real_time_factor: sim / wall; paced: real-time mode;
    command_paced: each step waited for a fresh ``LowCmd_`` (:class:`TwinProcessConfig`);
    command_wait_s: wall-clock time spent waiting for them [s]; late_steps, clock_slips:
    during this call; counters: cumulative, at the end."""

    steps: int
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    paced: bool
    command_paced: bool
    command_wait_s: float
    late_steps: int
    clock_slips: int
    counters: TwinCounters

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["counters"] = self.counters.as_dict()
        return d


class TwinProcess:
    """The MuJoCo twin speaking ``rt/lowcmd`` / ``rt/lowstate`` over zenoh and the NERO
    protocol over CAN (see the module docstring).

    config: transports and firmware settings; robot, scene: the composite robot and the
    environment (defaults: the project's); task: optional task, whose mode picks the
    support friction, whose ``ee_wrench`` is applied from the start and whose ``q0`` is
    the initial state unless ``q0`` is given; q0: initial Pinocchio configuration (nq,)
    [m, xyzw, rad] (default the task's, else ``robot.nominal_stand``), zero velocity;
    twin: a prebuilt twin for the initial friction regime (its support friction, plate contact
    and kinetic realisation must match the configuration); the other regime's twin is built
    here. The two share every size and index, so one ``mjData`` steps with either:
    :meth:`set_support_friction` (or a load document) swaps them at a step boundary.

    Opens the zenoh session and the CAN bus at once; :meth:`close` (or ``with``) releases
    them. :meth:`step` and the run methods must be called from one thread; zenoh
    callbacks and :meth:`set_ee_load` may come from any thread.

    Raises:
        ValueError: inconsistent arguments; zenoh.ZError, can.CanError, OSError,
            ImportError: a transport could not be opened.
    """

    def __init__(self, config: TwinProcessConfig | None = None, *,
                 robot: RobotModel | None = None, scene: Scene | None = None,
                 task: TaskSpec | None = None, q0: np.ndarray | None = None,
                 twin: TwinModel | None = None) -> None:
        self.config = cfg = config if config is not None else TwinProcessConfig()
        self.robot = robot if robot is not None else load_robot()
        self.task = task
        friction = cfg.support_friction or support_friction_for(task)
        scene = scene if scene is not None else load_scene()

        def build(regime: SupportFriction) -> TwinModel:
            return build_twin_model(self.robot, scene, support_friction=regime,
                                    plate_contact=cfg.plate_contact,
                                    kinetic_friction=cfg.kinetic_friction if regime == "kinetic"
                                    else "solver")

        given = twin is not None
        if twin is None:
            twin = build(friction)
        elif twin.support_friction != friction:
            raise ValueError(f"twin has support friction {twin.support_friction!r}, "
                             f"this process needs {friction!r}")
        elif twin.plate_contact != cfg.plate_contact:
            raise ValueError(f"twin has plate contact {twin.plate_contact!r}, "
                             f"this process is configured for {cfg.plate_contact!r}")
        elif friction == "kinetic" and bool(twin.explicit_friction_mu) != (cfg.kinetic_friction == "explicit"):
            raise ValueError(f"twin's kinetic friction does not match kinetic_friction="
                             f"{cfg.kinetic_friction!r}")
        if given:   # its own model: the loads hang their masses on it
            twin = twin.copy()
        other: SupportFriction = "kinetic" if friction == "static" else "static"
        self._twins: dict[str, TwinModel] = {friction: twin, other: build(other)}
        self.twin = twin
        self.model = twin.model
        self.dt_s = float(self.model.opt.timestep)
        self.data = twin.make_data()
        if q0 is None:
            q0 = task.q0 if task is not None and task.q0 is not None else self.robot.nominal_stand
        self.q0 = self._check_q0(q0)
        twin.set_pin_state(self.data, self.q0)
        self.go2 = Go2Firmware(self.robot, twin, cfg.go2)
        self.nero = NeroFirmware(self.robot, twin, cfg.nero, cfg.nero_emulator)
        self.nero.bind(self.data)
        self._lost_steps = max(1, int(round(cfg.go2.lost_command_s / self.dt_s)))
        self._ee_load = np.zeros(6)
        if task is not None:
            self._ee_load = np.array(task.ee_wrench, dtype=float)
        self._apply_load(self._ee_load)
        mujoco.mj_forward(self.model, self.data)

        self._k = 0                                    # physics steps taken
        self._cmd: Go2MotorCommand | None = None       # last accepted command
        self._cmd_step = 0                             # boundary at which it took effect
        self._cmd_wall_s = -math.inf                   # its receipt, wall clock [s]
        self._paced = False                            # inside run(paced=True)
        self._commanded = False                        # a fresh command was in force last step
        self._lock = threading.Lock()
        self._cmd_arrived = threading.Condition(self._lock)   # notified by _on_lowcmd
        self._pending_cmd: Go2MotorCommand | None = None
        self._pending_cmd_wall_s = -math.inf
        self._pending_load: np.ndarray | None = None
        self._pending_friction: SupportFriction | None = None
        self._pending_place: np.ndarray | None = None
        self._frozen_steps = 0
        self._count: Counter[str] = Counter()     # written by zenoh callbacks, under _lock
        self._rejected: Counter[str] = Counter()  # idem
        # written by the stepping thread only
        self._watchdog_trips = self._damping_steps = self._lowstate_published = 0
        self._late_steps = self._clock_slips = 0
        self._command_waits = self._command_wait_timeouts = 0
        self._closed = False

        self._session = open_session(cfg.zenoh)
        self._subscribers: list[BytesSubscriber] = []
        self._publisher: BytesPublisher | None = None
        self._truth_publisher: BytesPublisher | None = None
        self._plate_forces: dict[str, float] = {}   # of the last truth step's acceleration stage
        self._port: CanPort | None = None
        try:
            self._publisher = BytesPublisher(self._session, cfg.lowstate_key)
            self._truth_publisher = BytesPublisher(self._session, cfg.truth_key)
            self._subscribers.append(BytesSubscriber(self._session, cfg.lowcmd_key,
                                                     self._on_lowcmd))
            self._subscribers.append(BytesSubscriber(self._session, cfg.load_key, self._on_load))
            self._subscribers.append(BytesSubscriber(self._session, cfg.place_key,
                                                     self._on_place))
            self._port = CanPort.open(cfg.can)
        except BaseException:
            self.close()
            raise
        log.info("twin process: support friction %s, zenoh listen %s connect %s, CAN %s/%s, "
                 "load %s", friction, list(cfg.zenoh.listen_endpoints),
                 list(cfg.zenoh.connect_endpoints), cfg.can.interface, cfg.can.channel,
                 self._ee_load.tolist())

    def _check_q0(self, q0: np.ndarray) -> np.ndarray:
        q = self.robot.check_q(q0).copy()
        n = float(np.linalg.norm(q[3:7]))
        if abs(n - 1.0) > 1e-3:
            raise ValueError(f"q0: base quaternion (x, y, z, w) has norm {n:.6g}, expected 1")
        q[3:7] /= n
        return q

    # ------------------------------------------------------------------ zenoh callbacks
    def _on_lowcmd(self, payload: bytes) -> None:
        try:
            msg = decode_lowcmd_motors(payload)
        except CrcMismatch:
            with self._lock:
                self._count["lowcmd_bad_crc"] += 1
                self._rejected["CrcMismatch"] += 1
            return
        except CodecError as exc:
            with self._lock:
                self._count["lowcmd_malformed"] += 1
                self._rejected[type(exc).__name__] += 1
            return
        if msg.head != HEAD or msg.level_flag != LEVEL_FLAG_LOW:
            with self._lock:
                self._count["lowcmd_malformed"] += 1
                self._rejected["NotLowLevel"] += 1
            return
        cmd = Go2MotorCommand.from_lowcmd_motors(msg)
        with self._lock:
            self._pending_cmd = cmd
            self._pending_cmd_wall_s = time.perf_counter()
            self._count["lowcmd_received"] += 1
            self._cmd_arrived.notify_all()

    def _on_load(self, payload: bytes) -> None:
        try:
            wrench, friction = parse_load_document(payload)
        except LoadPayloadError as exc:
            with self._lock:
                self._count["load_rejected"] += 1
            log.warning("load payload rejected: %s", exc)
            return
        with self._lock:
            self._pending_load = wrench
            if friction is not None:
                self._pending_friction = friction
            self._count["load_updates"] += 1

    def _on_place(self, payload: bytes) -> None:
        try:
            q = parse_place(payload, self.robot.nq)
        except LoadPayloadError as exc:
            with self._lock:
                self._count["place_rejected"] += 1
            log.warning("place payload rejected: %s", exc)
            return
        with self._lock:
            self._pending_place = q
            self._count["place_updates"] += 1

    # ------------------------------------------------------------------ inputs and state
    def place(self, q: Sequence[float] | np.ndarray) -> None:
        """Put the robot at configuration q (nq,) [m, xyzw, rad] with zero velocity at the
        next step boundary (twin only). Raises ValueError on a bad q."""
        q_ok = self._check_q0(np.asarray(q, dtype=float))
        with self._lock:
            self._pending_place = q_ok

    def set_ee_load(self, wrench_world: Sequence[float] | np.ndarray) -> None:
        """Set the wrench (6,) [N, N·m] applied TO the end effector (world axes, at the ee
        origin); it takes effect at the next step boundary. Raises ValueError if not 6
        finite numbers."""
        w = np.array(wrench_world, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"ee load must be 6 finite numbers, got {wrench_world!r}")
        with self._lock:
            self._pending_load = w

    def set_support_friction(self, regime: SupportFriction) -> None:
        """Switch the supports' friction regime ("static": μ_s, "kinetic": μ_k) at the next
        step boundary (a load document's ``support_friction`` does the same). Raises
        ValueError on an unknown regime."""
        if regime not in SUPPORT_FRICTIONS:
            raise ValueError(f"support friction must be one of {SUPPORT_FRICTIONS}, got {regime!r}")
        with self._lock:
            self._pending_friction = regime

    @property
    def support_friction(self) -> SupportFriction:
        """The friction regime of the supports in force."""
        return self.twin.support_friction

    @property
    def ee_load(self) -> np.ndarray:
        """The wrench (6,) currently applied to the end effector."""
        return self._ee_load.copy()

    @property
    def time_s(self) -> float:
        """Simulated time [s] = steps × dt."""
        return self._k * self.dt_s

    @property
    def go2_command(self) -> Go2MotorCommand | None:
        """The last accepted ``LowCmd_`` (wire order), None before the first; whether it
        is still applied: :attr:`go2_damping`."""
        return self._cmd

    @property
    def go2_damping(self) -> bool:
        """True when the next step applies damping (no command, or the last is stale)."""
        if self._cmd is None:
            return True
        return go2_command_lost(self._k - self._cmd_step, self._lost_steps,
                                self._cmd_wall_age_s(), self.config.go2.lost_command_s)

    def _cmd_wall_age_s(self) -> float | None:
        """Wall-clock age [s] of the command in force (real time only; None in lockstep)."""
        return time.perf_counter() - self._cmd_wall_s if self._paced else None

    def truth_payload(self) -> bytes:
        """The ``ctcs/twin/truth`` document of the current state (see the module docstring)."""
        q, v = self.pin_state()
        return json.dumps({"schema": TRUTH_SCHEMA, "t_s": self.time_s, "q": q.tolist(),
                           "v": v.tolist(),
                           "plate_normal_force_N": self._plate_forces,
                           "support_friction": self.twin.support_friction,
                           "go2_watchdog_trips": self._watchdog_trips,
                           "go2_damping_steps": self._damping_steps}).encode()

    def pin_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q (nq,), v (nv,)) of the twin in Pinocchio's conventions."""
        return self.twin.pin_state(self.data)

    @property
    def counters(self) -> TwinCounters:
        """Snapshot of the counters (read it from the stepping thread: the NERO firmware
        is not thread-safe)."""
        with self._lock:
            c = dict(self._count)
            rejected = dict(self._rejected)
        e = self.nero.emulator.counters
        port = self._port
        return TwinCounters(
            steps=self._k, late_steps=self._late_steps, clock_slips=self._clock_slips,
            command_waits=self._command_waits,
            command_wait_timeouts=self._command_wait_timeouts,
            lowcmd_received=c.get("lowcmd_received", 0),
            lowcmd_bad_crc=c.get("lowcmd_bad_crc", 0),
            lowcmd_malformed=c.get("lowcmd_malformed", 0), lowcmd_rejected_by_type=rejected,
            watchdog_trips=self._watchdog_trips, damping_steps=self._damping_steps,
            lowstate_published=self._lowstate_published,
            can_received=port.received if port else 0, can_sent=port.sent if port else 0,
            can_send_errors=port.send_errors if port else 0,
            can_rejected=port.rejected if port else 0,
            can_unknown=e.unknown, can_truncated=e.truncated, can_malformed=e.malformed,
            can_foreign=e.foreign,
            nero_ignored=e.ignored_disabled + e.ignored_estop + e.ignored_mode,
            load_updates=c.get("load_updates", 0), load_rejected=c.get("load_rejected", 0),
            place_updates=c.get("place_updates", 0), place_rejected=c.get("place_rejected", 0),
            frozen_steps=self._frozen_steps,
            callback_errors=sum(s.callback_errors for s in self._subscribers),
        )

    # ------------------------------------------------------------------ stepping
    def _place_now(self, q: np.ndarray) -> None:
        """Put the robot at q with zero velocity, out of any plate penetration, with both
        firmwares holding the placed joints (a command received in the same step is
        re-targeted too: it was computed before the placement)."""
        d = self.data
        self.twin.set_pin_state(d, q)
        backoff = self.twin.back_off_plate(d)
        self.nero.hold_placed(d, self._ee_load)   # holds the placed arm under the load
        self.nero.emulator.hold_position()
        if self._cmd is not None:
            self._cmd = self._cmd.holding(self.go2.joint_state(d)[0])
        log.info("twin placed at base %s (plate backed off %.2f mm)",
                 np.round(d.qpos[self.twin.base_qpos_adr:self.twin.base_qpos_adr + 3], 4).tolist(),
                 1e3 * backoff)

    def _apply_load(self, wrench: np.ndarray) -> None:
        """Realise the end-effector load wrench (6,) (``config.ee_load``): hang its downward
        part's mass on both regimes' twins (when it changed), apply the rest."""
        kg = ee_payload_kg_for(wrench, self.config.ee_load)
        for t in self._twins.values():
            t.hang_ee_payload(kg)
        self.twin.set_ee_wrench(self.data, wrench)

    def _switch_friction(self, regime: SupportFriction) -> None:
        """Step in the twin of ``regime`` from this boundary on (same mjData; the explicit
        friction of the old regime is dropped, the new one's starts with the next step's
        contacts)."""
        old = self.twin.support_friction
        self.twin = self._twins[regime]
        self.model = self.twin.model
        self.data.qfrc_applied[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        log.info("twin support friction %s -> %s at t = %.3f s", old, regime, self.time_s)

    def step(self, n: int = 1) -> None:
        """Advance n physics steps (n × dt of simulated time), lockstep."""
        if self._closed:
            raise RuntimeError("TwinProcess is closed")
        if type(n) is not int or n < 0:
            raise ValueError(f"n must be an int >= 0, got {n!r}")
        d = self.data
        port, publisher = self._port, self._publisher
        assert port is not None and publisher is not None
        period = self.config.lowstate_period_steps
        for _ in range(n):
            # 1. inputs received since the last boundary
            with self._lock:
                cmd, self._pending_cmd = self._pending_cmd, None
                cmd_wall_s = self._pending_cmd_wall_s
                load, self._pending_load = self._pending_load, None
                friction, self._pending_friction = self._pending_friction, None
                place, self._pending_place = self._pending_place, None
            if cmd is not None:
                self._cmd, self._cmd_step, self._cmd_wall_s = cmd, self._k, cmd_wall_s
            if friction is not None and friction != self.twin.support_friction:
                self._switch_friction(friction)
            m = self.model
            if load is not None:   # before a placement of the same step: it holds this load
                self._apply_load(load)
                self._ee_load = load
            if place is not None:
                self._place_now(place)
            # 2. NERO commands
            port.pump(self.nero.emulator.on_frame)
            # 3. Go2 watchdog
            damping = self.go2_damping
            if damping:
                if self._commanded:
                    self._watchdog_trips += 1
                    wall = self._cmd_wall_age_s()
                    log.warning("no valid LowCmd_ for %.0f ms (simulated; %.0f ms of wall clock) "
                                "at t = %.3f s: Go2 motors damping",
                                1e3 * (self._k - self._cmd_step) * self.dt_s,
                                math.nan if wall is None else 1e3 * wall,
                                self.time_s)
                self._damping_steps += 1
            self._commanded = not damping
            # 4. firmware laws on x_k, then x_k -> x_{k+1}
            frozen = self.config.start_on_command and self._cmd is None
            if frozen:
                self._frozen_steps += 1
            else:
                self.go2.apply(None if damping else self._cmd, d)
                self.nero.apply(d, self.dt_s)
                mujoco.mj_step2(m, d)
                if (self._k + 1) % self.config.truth_period_steps == 0:
                    # contacts and their forces of the same acceleration stage (mj_step1 below
                    # rebuilds the contacts for x_{k+1} before their forces are solved)
                    self._plate_forces = self.twin.plate_normal_forces_N(d)
                # explicit kinetic friction of the next step from this step's contacts and
                # forces (consistent here, not after mj_step1); zero in the static regime
                self.twin.apply_explicit_friction(d)
                mujoco.mj_step1(m, d)
            self._k += 1
            # 5. outputs at t_{k+1}
            t = self._k * self.dt_s
            if self._k % period == 0:
                publisher.put(self.go2.lowstate_bytes(d, round(t * 1000.0)))
                self._lowstate_published += 1
            for frame in self.nero.emulator.step(t):
                port.send(frame, timeout_s=0.0)
            if self._k % self.config.truth_period_steps == 0 and self._truth_publisher is not None:
                self._truth_publisher.put(self.truth_payload())

    def run_lockstep(self, duration_s: float) -> TwinRunReport:
        """Advance round(duration_s / dt) steps as fast as possible (deterministic)."""
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"duration_s must be >= 0, got {duration_s}")
        return self.run(duration_s=duration_s, paced=False)

    def _await_command(self, stop_event: threading.Event | None,
                       timeout_s: float) -> tuple[bool, float]:
        """Wait up to timeout_s [s, wall clock] for a ``LowCmd_`` received since the last
        step boundary; (one is pending, seconds waited). Returns early on ``stop_event``."""
        with self._lock:
            if self._pending_cmd is not None or timeout_s <= 0:
                return self._pending_cmd is not None, 0.0
            t0 = time.perf_counter()
            end = t0 + timeout_s
            while self._pending_cmd is None:
                left = end - time.perf_counter()
                if left <= 0 or (stop_event is not None and stop_event.is_set()):
                    break
                self._cmd_arrived.wait(min(left, 0.05))
            return self._pending_cmd is not None, time.perf_counter() - t0

    def run(self, stop_event: threading.Event | None = None, duration_s: float | None = None,
            *, paced: bool = True) -> TwinRunReport:
        """Step until ``stop_event`` is set or ``duration_s`` [s] of simulated time have
        passed (None: no limit); paced to the wall clock unless ``paced`` is False, and then
        also to the commands if ``config.command_paced`` (module docstring)."""
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"duration_s must be >= 0, got {duration_s}")
        n_max = None if duration_s is None else int(round(duration_s / self.dt_s))
        if n_max is None and stop_event is None:
            raise ValueError("run: give a stop_event or a duration_s")
        cfg = self.config
        command_paced = paced and cfg.command_paced
        wait_s = cfg.go2.lost_command_s if cfg.command_wait_s is None else cfg.command_wait_s
        unpaced_by_silence = False      # a wait ended in vain: wall clock alone until a command
        k0 = self._k
        late = slips = 0
        waited_s = 0.0
        w0 = time.perf_counter()
        anchor_wall, anchor_k = w0, k0
        self._paced = paced
        try:
            while n_max is None or self._k - k0 < n_max:
                if stop_event is not None and stop_event.is_set():
                    break
                self.step(1)
                if not paced:
                    continue
                waited = 0.0
                if command_paced and self._cmd is not None:   # from the first command on
                    # the wait for the command answering this state overlaps the sleep to the
                    # next deadline; lateness it causes restarts the schedule, not counted late
                    got, waited = self._await_command(stop_event,
                                                      0.0 if unpaced_by_silence else wait_s)
                    if stop_event is not None and stop_event.is_set():
                        break
                    if got:
                        if unpaced_by_silence:
                            log.info("LowCmd_ again at t = %.3f s: stepping on the commands",
                                     self.time_s)
                        unpaced_by_silence = False
                        if waited > 0:
                            self._command_waits += 1
                    elif not unpaced_by_silence:
                        unpaced_by_silence = True
                        self._command_wait_timeouts += 1
                        log.warning("no LowCmd_ for %.3f s of wall clock at t = %.3f s: stepping "
                                    "on the wall clock alone", waited, self.time_s)
                    waited_s += waited
                deadline = anchor_wall + (self._k - anchor_k) * self.dt_s
                now = time.perf_counter()
                if now > deadline and waited > 0:
                    anchor_wall, anchor_k = now, self._k
                elif now > deadline:
                    late += 1
                    if now - deadline > self.config.max_lag_s:
                        slips += 1
                        anchor_wall, anchor_k = now, self._k
                else:
                    time.sleep(deadline - now)
        finally:
            self._paced = False
        wall = time.perf_counter() - w0
        self._late_steps += late
        self._clock_slips += slips
        steps = self._k - k0
        sim = steps * self.dt_s
        report = TwinRunReport(steps=steps, sim_time_s=sim, wall_time_s=wall,
                               real_time_factor=sim / wall if wall > 0 else float("inf"),
                               paced=paced, command_paced=command_paced,
                               command_wait_s=waited_s, late_steps=late, clock_slips=slips,
                               counters=self.counters)
        log.info("twin ran %d steps (%.3f s simulated) in %.3f s: RTF %.2f, %d late steps, "
                 "%.3f s waiting for commands", steps, sim, wall, report.real_time_factor, late,
                 waited_s)
        return report

    # ------------------------------------------------------------------ shutdown
    def close(self) -> None:
        """Undeclare the zenoh entities, close the session and shut the CAN bus down
        (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for s in self._subscribers:
            try:
                s.close()
            except Exception:  # a half-closed session must not stop the shutdown
                log.exception("closing subscriber %s failed", s.key)
        for pub in (self._publisher, self._truth_publisher):
            if pub is None:
                continue
            try:
                pub.close()
            except Exception:
                log.exception("closing publisher %s failed", pub.key)
        try:
            self._session.close()
        except Exception:
            log.exception("closing the zenoh session failed")
        if self._port is not None:
            try:
                self._port.close()
            except Exception:
                log.exception("shutting the CAN bus down failed")
        log.info("twin process closed after %d steps", self._k)

    def __enter__(self) -> TwinProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
