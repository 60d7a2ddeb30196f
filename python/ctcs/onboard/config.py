"""The onboard stack's defaults (configs/onboard.yaml) as frozen, validated dataclasses."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ctcs.cli.twin_cmd import PACES as TWIN_PACES
from ctcs.control.reference import SUPPORT_PLANES
from ctcs.onboard.selection_worker import MAX_NICE
from ctcs.paths import configs_dir

__all__ = [
    "ControllerSettings",
    "OnboardConfig",
    "OnboardConfigError",
    "SelectionSettings",
    "UpSettings",
    "WATCHDOG_KEYS",
    "load_onboard_config",
    "with_watchdogs",
]

SCHEMA = "ctcs.onboard/1"


class OnboardConfigError(ValueError):
    """configs/onboard.yaml is malformed; the message names the key."""


def _section(raw: Any, where: str, keys: set[str]) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise OnboardConfigError(f"{where}: expected a mapping")
    missing = sorted(keys - set(raw))
    unknown = sorted(set(raw) - keys)
    if missing:
        raise OnboardConfigError(f"{where}: missing {missing}")
    if unknown:
        raise OnboardConfigError(f"{where}: unknown key(s) {unknown}")
    return raw


def _pos(raw: dict[str, Any], key: str, where: str) -> float:
    v = raw[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise OnboardConfigError(f"{where}.{key}: expected a finite number > 0, got {v!r}")
    return float(v)


def _choice(raw: dict[str, Any], key: str, where: str, choices: tuple[str, ...]) -> str:
    v = raw[key]
    if v not in choices:
        raise OnboardConfigError(f"{where}.{key}: expected one of {list(choices)}, got {v!r}")
    return str(v)


def _int(raw: dict[str, Any], key: str, where: str, lo: int) -> int:
    v = raw[key]
    if type(v) is not int or v < lo:
        raise OnboardConfigError(f"{where}.{key}: expected an integer >= {lo}, got {v!r}")
    return v


@dataclass(frozen=True)
class SelectionSettings:
    """Selection inside the onboard process: method, candidates per surface, seed, the
    longest a selection may take [s], and the selection worker's niceness (0–19: how much
    of the CPU it leaves to the real-time loops)."""

    method: str
    candidates_per_surface: int
    seed: int
    timeout_s: float
    nice: int


@dataclass(frozen=True)
class ControllerSettings:
    """``ctcs controller`` (see configs/onboard.yaml for each key's meaning; times in s,
    angles in rad, forces in N)."""

    status_period_s: float
    state_timeout_s: float
    arm_command_period_s: float
    startup_timeout_s: float
    place_timeout_s: float
    place_tolerance_rad: float
    approach_offset_max_m: float | None
    approach_support_gap_max_m: float | None
    stance_force_min_N: float
    support_plane: str
    arm_state: str
    apply_timeout_s: float
    remote_queue_size: int
    selection: SelectionSettings


@dataclass(frozen=True)
class UpSettings:
    """``ctcs up``: SIGTERM → SIGKILL grace per child [s] and, with ``--twin``, the twin's
    Go2 firmware watchdog [s] (None: the firmware model's own) and its pacing (one of
    :data:`ctcs.cli.twin_cmd.PACES`, ``ctcs twin --pace``)."""

    stop_timeout_s: float
    twin_go2_lost_command_s: float | None
    twin_pace: str


@dataclass(frozen=True)
class OnboardConfig:
    """configs/onboard.yaml. ``go2_bridge`` / ``nero_bridge`` / ``can`` / ``zenoh`` are
    the raw validated mappings, turned into the firmware_bridge dataclasses by
    :meth:`go2_bridge_config`, :meth:`nero_bridge_config`, :meth:`can_config`."""

    robot_id: str
    zenoh_endpoint: str
    peer_listen_endpoint: str
    can: dict[str, Any]
    go2_bridge: dict[str, Any]
    nero_bridge: dict[str, Any]
    controller: ControllerSettings
    up: UpSettings
    source_path: Path

    def go2_bridge_config(self):
        from firmware_bridge.bridges.go2_bridge import Go2BridgeConfig
        from firmware_bridge.bridges.go2_link import Go2LinkConfig

        g = self.go2_bridge
        link = Go2LinkConfig(stale_after_s=g["stale_after_s"],
                             damping_kd_Nms_per_rad=g["damping_kd_Nms_per_rad"])
        return Go2BridgeConfig(link=link, command_timeout_s=g["command_timeout_s"],
                               tick_period_s=g["tick_period_s"],
                               status_period_s=g["status_period_s"])

    def nero_bridge_config(self):
        from firmware_bridge.bridges.nero_bridge import NeroBridgeConfig
        from firmware_bridge.bridges.nero_link import NeroLinkConfig

        n = self.nero_bridge
        link = NeroLinkConfig(stale_after_s=n["stale_after_s"], on_stale=n["on_stale"],
                              stop_resend_period_s=n["stop_resend_period_s"])
        return NeroBridgeConfig(link=link, speed_percent=n["speed_percent"],
                                tick_period_s=n["tick_period_s"],
                                state_period_s=n["state_period_s"],
                                status_period_s=n["status_period_s"])

    def can_config(self, *, interface: str | None = None, channel: str | None = None,
                   udp_port: int | None = None):
        """The NERO bus settings, with optional overrides."""
        from firmware_bridge.transports import CanConfig

        iface = interface or self.can["interface"]
        ch = channel if channel is not None else (
            self.can["channel"] if iface == self.can["interface"] else None)
        return CanConfig(interface=iface, channel=ch,
                         udp_port=udp_port if udp_port is not None else self.can["udp_port"])

    def zenoh_config(self, connect: str | None = None, *, listen: bool = False):
        """Session settings of a stack process: connect to the stack endpoint (or listen on
        it with ``listen``), plus the ephemeral peer listener."""
        from firmware_bridge.transports import ZenohConfig

        endpoint = connect or self.zenoh_endpoint
        if listen:
            return ZenohConfig(listen_endpoints=(endpoint,))
        return ZenohConfig(listen_endpoints=(self.peer_listen_endpoint,),
                           connect_endpoints=(endpoint,))


#: The stack's staleness limits (SPEC §8: 50 ms on the robot), as paths into onboard.yaml; the
#: last one is the twin's firmware watchdog (`ctcs up --twin` only).
WATCHDOG_KEYS = (("bridge", "go2", "stale_after_s"), ("bridge", "go2", "command_timeout_s"),
                 ("bridge", "nero", "stale_after_s"), ("controller", "state_timeout_s"),
                 ("up", "twin_go2_lost_command_s"))


def with_watchdogs(path: str | Path | None, limit_s: float, out: str | Path) -> Path:
    """Write to ``out`` the onboard config ``path`` (default: the shipped one) with every
    limit of :data:`WATCHDOG_KEYS` set to limit_s [s] (``ctcs up --watchdog-s``: a host too
    small for 50 ms, e.g. the twin stack on 2 cores), validated; returns ``out``.

    Raises:
        OnboardConfigError: limit_s not a finite number > 0, or the result does not load.
    """
    if isinstance(limit_s, bool) or not isinstance(limit_s, (int, float)) or not (
            math.isfinite(limit_s) and limit_s > 0):
        raise OnboardConfigError(f"watchdog limit: expected a finite number > 0 s, got {limit_s!r}")
    p = Path(path) if path is not None else configs_dir() / "onboard.yaml"
    try:
        raw = yaml.safe_load(p.read_text())
        for keys in WATCHDOG_KEYS:
            node = raw
            for k in keys[:-1]:
                node = node[k]
            node[keys[-1]] = float(limit_s)
    except (OSError, yaml.YAMLError, KeyError, TypeError) as e:
        raise OnboardConfigError(f"{p}: cannot set the watchdog limits ({e!r})") from None
    out = Path(out)
    out.write_text(yaml.safe_dump(raw, sort_keys=False))
    load_onboard_config(out)
    return out


#: What the controller takes as the arm's state (``controller.arm_state``): the NERO is
#: position-controlled, so "commanded" (the arm joints and rates last sent, the measured
#: ones until the first command of a controller) or "measured" (its joint feedback).
ARM_STATES = ("commanded", "measured")


def load_onboard_config(path: str | Path | None = None) -> OnboardConfig:
    """Load and validate configs/onboard.yaml (or ``path``).

    Raises:
        OnboardConfigError: a missing, unknown or invalid key (named in the message).
    """
    p = Path(path) if path is not None else configs_dir() / "onboard.yaml"
    try:
        raw = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise OnboardConfigError(f"{p}: cannot read ({e})") from None
    top = _section(raw, "onboard", {"schema", "robot_id", "zenoh", "can", "bridge",
                                    "controller", "up"})
    if top["schema"] != SCHEMA:
        raise OnboardConfigError(f"schema: expected {SCHEMA!r}, got {top['schema']!r}")
    z = _section(top["zenoh"], "zenoh", {"endpoint", "peer_listen_endpoint"})
    can = _section(top["can"], "can", {"interface", "channel", "udp_port"})
    br = _section(top["bridge"], "bridge", {"go2", "nero"})
    g = _section(br["go2"], "bridge.go2", {"stale_after_s", "damping_kd_Nms_per_rad",
                                           "command_timeout_s", "tick_period_s",
                                           "status_period_s"})
    n = _section(br["nero"], "bridge.nero", {"stale_after_s", "on_stale", "stop_resend_period_s",
                                             "speed_percent", "tick_period_s", "state_period_s",
                                             "status_period_s"})
    c = _section(top["controller"], "controller", {
        "status_period_s", "state_timeout_s", "arm_command_period_s", "startup_timeout_s",
        "place_timeout_s", "place_tolerance_rad", "approach_offset_max_m",
        "approach_support_gap_max_m", "stance_force_min_N", "support_plane", "arm_state",
        "selection", "apply_timeout_s", "remote_queue_size"})
    s = _section(c["selection"], "controller.selection",
                 {"method", "candidates_per_surface", "seed", "timeout_s", "nice"})
    u = _section(top["up"], "up", {"stop_timeout_s", "twin_go2_lost_command_s", "twin_pace"})
    sel = SelectionSettings(method=str(s["method"]),
                            candidates_per_surface=_int(s, "candidates_per_surface",
                                                        "controller.selection", 1),
                            seed=_int(s, "seed", "controller.selection", 0),
                            timeout_s=_pos(s, "timeout_s", "controller.selection"),
                            nice=_int(s, "nice", "controller.selection", 0))
    if sel.nice > MAX_NICE:
        raise OnboardConfigError(f"controller.selection.nice: expected 0..{MAX_NICE}, "
                                 f"got {sel.nice}")
    ctl = ControllerSettings(
        **{k: _pos(c, k, "controller") for k in (
            "status_period_s", "state_timeout_s", "arm_command_period_s", "startup_timeout_s",
            "place_timeout_s", "place_tolerance_rad", "stance_force_min_N", "apply_timeout_s")},
        **{k: None if c[k] is None else _pos(c, k, "controller")
           for k in ("approach_offset_max_m", "approach_support_gap_max_m")},
        support_plane=_choice(c, "support_plane", "controller", SUPPORT_PLANES),
        arm_state=_choice(c, "arm_state", "controller", ARM_STATES),
        remote_queue_size=_int(c, "remote_queue_size", "controller", 1), selection=sel)
    if ctl.status_period_s > 0.1:
        raise OnboardConfigError("controller.status_period_s: status must be published at >= 10 Hz")
    cfg = OnboardConfig(
        robot_id=str(top["robot_id"]), zenoh_endpoint=str(z["endpoint"]),
        peer_listen_endpoint=str(z["peer_listen_endpoint"]), can=dict(can),
        go2_bridge=dict(g), nero_bridge=dict(n), controller=ctl,
        up=UpSettings(_pos(u, "stop_timeout_s", "up"),
                      None if u["twin_go2_lost_command_s"] is None
                      else _pos(u, "twin_go2_lost_command_s", "up"),
                      _choice(u, "twin_pace", "up", TWIN_PACES)),
        source_path=p)
    try:  # the firmware_bridge dataclasses validate the rest
        cfg.go2_bridge_config()
        cfg.nero_bridge_config()
        cfg.can_config()
        cfg.zenoh_config()
    except ValueError as e:
        raise OnboardConfigError(f"{p}: {e}") from None
    return cfg
