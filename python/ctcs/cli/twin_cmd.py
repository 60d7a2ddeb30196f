"""``ctcs twin``: the MuJoCo twin as a long-running process (SPEC §8, §10; docs/twin.md).

The twin listens for zenoh peers on ``--zenoh-endpoint`` (the controller or a Go2 bridge
connects there, as it would to the robot), subscribes ``rt/lowcmd`` and ``ctcs/twin/load``,
publishes ``rt/lowstate``, and runs the emulated NERO firmware on the CAN bus. It runs
until SIGINT/SIGTERM or ``--duration`` seconds of simulated time, then prints a summary
(one JSON document with ``--json``). Heavy imports happen in the handler, so
``ctcs --help`` stays fast.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from ctcs.loads import DEFAULT_EE_LOAD, EE_LOADS

log = logging.getLogger(__name__)

#: Default listen endpoint of the twin (zenoh's usual port, loopback only).
DEFAULT_ZENOH_ENDPOINT = "tcp/127.0.0.1:7447"
#: Default CAN interface: python-can over UDP multicast reaches other processes on the host.
DEFAULT_CAN_INTERFACE = "udp_multicast"
CAN_INTERFACES = ("virtual", "udp_multicast", "socketcan")
#: ``--pace``: real time paced by the wall clock alone, or by the commands as well.
PACES = ("wall", "commands")


class TwinCliError(ValueError):
    """Bad input or an unusable transport: printed as one line by the ``ctcs`` entry point."""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``twin`` on the ``ctcs`` sub-command parsers; returns its parser."""
    p = subparsers.add_parser(
        "twin", help="run the MuJoCo twin: rt/lowcmd, rt/lowstate over zenoh, NERO over CAN",
        description="The MuJoCo twin as a drop-in for the Go2 (zenoh rt/lowcmd, rt/lowstate) "
        "and the NERO arm (CAN). Runs until SIGINT/SIGTERM or --duration, then prints a "
        "summary (counters, real-time factor).")
    p.add_argument("--zenoh-endpoint", default=DEFAULT_ZENOH_ENDPOINT, metavar="ENDPOINT",
                   help=f"zenoh locator the twin listens on (default {DEFAULT_ZENOH_ENDPOINT})")
    p.add_argument("--can-interface", choices=CAN_INTERFACES, default=DEFAULT_CAN_INTERFACE,
                   help=f"python-can interface of the NERO bus (default {DEFAULT_CAN_INTERFACE})")
    p.add_argument("--can-channel", default=None, metavar="CH",
                   help="CAN channel: socketcan interface, virtual bus name or multicast group "
                   "(default: can0, nero, 239.74.163.2)")
    p.add_argument("--can-port", type=int, default=None, metavar="PORT",
                   help="UDP port of the udp_multicast bus (default 43113)")
    p.add_argument("--start-on-command", action="store_true",
                   help="hold the physics at q0 until the first valid LowCmd_ (state is still "
                   "published), so a controller that takes seconds to start finds the robot up")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--preset", metavar="NAME",
                     help="task preset paper/<mode>/<direction>/<magnitude>: support friction "
                     "from its mode, its ee_wrench applied as the load")
    src.add_argument("--task", metavar="FILE", help="task file (JSON, ctcs.task/1)")
    p.add_argument("--q0", metavar="nominal|FILE", default=None,
                   help="initial configuration: 'nominal' (the nominal stand) or a JSON file "
                   "(a list of nq numbers, {'q': [...]}, or a `ctcs select --json` result) "
                   "or .npy; default: the task's q0, else the nominal stand")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds of simulated time (default: run until a signal)")
    p.add_argument("--go2-lost-command-s", type=float, default=None, metavar="S",
                   help="the Go2 firmware's watchdog: a LowCmd_ older than S seconds is no "
                   "longer applied and the motors damp (default: the firmware model's, 50 ms; a "
                   "loaded host's scheduling stalls trip it, see docs/twin.md)")
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", action="store_true",
                      help="do not pace to the wall clock (deterministic, as fast as possible)")
    pace.add_argument("--pace", choices=PACES, default=None,
                      help="real time paced by the wall clock alone ('wall', the default) or also "
                      "by the commands ('commands': each physics step waits for a fresh LowCmd_, "
                      "so a starved controller slows the simulated clock instead of leaving the "
                      "physics uncommanded; for a host too small for the stack, see docs/twin.md)")
    p.add_argument("--ee-load", choices=EE_LOADS, default=DEFAULT_EE_LOAD,
                   help="how end-effector loads (the task's, then each load document's) are "
                   "realised: 'hung' — the downward part a mass hung on the end effector, the rest "
                   "applied; 'applied' — all of it a massless external wrench (default "
                   f"{DEFAULT_EE_LOAD})")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run_twin_command)
    return p


def _load_task(args: argparse.Namespace) -> Any:
    from ctcs.task import TaskSpec, preset

    if args.preset is not None:
        return preset(args.preset)
    if args.task is not None:
        return TaskSpec.from_file(args.task)
    return None


def _load_q0(spec: str | None, nq: int) -> Any:
    """None (the default rule), the nominal stand marker, or an array (nq,)."""
    import numpy as np

    if spec is None or spec == "nominal":
        return spec
    path = Path(spec)
    if not path.is_file():
        raise TwinCliError(f"--q0: expected 'nominal' or a file, {spec!r} is neither")
    try:
        if path.suffix == ".npy":
            raw: Any = np.load(path, allow_pickle=False)
        else:
            raw = json.loads(path.read_text())
            if isinstance(raw, dict):
                if isinstance(raw.get("candidate"), dict):
                    raw = raw["candidate"]
                if "q" not in raw:
                    raise TwinCliError(f"--q0 {spec}: JSON object without 'q' "
                                       "(or 'candidate': {'q': ...})")
                raw = raw["q"]
        q = np.asarray(raw, dtype=float)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, TypeError, ValueError) as e:
        if isinstance(e, TwinCliError):
            raise
        raise TwinCliError(f"--q0 {spec}: cannot read a configuration ({e})") from None
    if q.shape != (nq,) or not np.all(np.isfinite(q)):
        raise TwinCliError(f"--q0 {spec}: expected {nq} finite numbers, got shape {q.shape}")
    return q


def run_twin_command(args: argparse.Namespace) -> int:
    """Handler of ``ctcs twin``: returns the exit code (0)."""
    if args.duration is not None and not args.duration > 0:
        raise TwinCliError(f"--duration must be > 0 s, got {args.duration}")
    import can
    import zenoh

    from ctcs.model import load_robot
    from ctcs.twin.firmware import Go2FirmwareParams
    from ctcs.twin.process import TwinProcess, TwinProcessConfig
    from firmware_bridge.transports import CanConfig, CanConfigError, ZenohConfig, ZenohConfigError

    task = _load_task(args)
    robot = load_robot()
    q0 = _load_q0(args.q0, robot.nq)
    if isinstance(q0, str):  # "nominal"
        q0 = robot.nominal_stand
    try:
        zcfg = ZenohConfig(listen_endpoints=(args.zenoh_endpoint,))
        can_extra = {} if args.can_port is None else {"udp_port": args.can_port}
        ccfg = CanConfig(interface=args.can_interface, channel=args.can_channel, **can_extra)
    except (ZenohConfigError, CanConfigError) as e:
        raise TwinCliError(str(e)) from None
    go2 = Go2FirmwareParams()
    if args.go2_lost_command_s is not None:
        try:
            go2 = dataclasses.replace(go2, lost_command_s=args.go2_lost_command_s)
        except ValueError as e:
            raise TwinCliError(f"--go2-lost-command-s: {e}") from None
    cfg = TwinProcessConfig(zenoh=zcfg, can=ccfg, start_on_command=args.start_on_command,
                            go2=go2, ee_load=args.ee_load, **({} if args.pace is None
                                        else {"command_paced": args.pace == "commands"}))
    try:
        proc = TwinProcess(cfg, robot=robot, task=task, q0=q0)
    except zenoh.ZError as e:
        raise TwinCliError(f"zenoh: cannot open a session on {args.zenoh_endpoint}: {e}") from None
    except (can.CanError, OSError, ImportError) as e:
        raise TwinCliError(f"CAN: cannot open {args.can_interface} bus: {e}") from None

    stop = threading.Event()
    previous: dict[int, Any] = {}

    def on_signal(signum: int, _frame: Any) -> None:
        log.info("signal %d: stopping the twin", signum)
        stop.set()

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    try:
        log.info("twin running (%s, support friction %s, %s): zenoh %s, CAN %s %s; "
                 "SIGINT/SIGTERM stops it", "lockstep" if args.lockstep else "real time",
                 proc.twin.support_friction, "until a signal" if args.duration is None
                 else f"{args.duration:g} s", args.zenoh_endpoint, ccfg.interface, ccfg.channel)
        report = proc.run(stop, args.duration, paced=not args.lockstep)
        load = proc.ee_load.tolist()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        proc.close()

    doc = {
        "status": "ok",
        "mode": "lockstep" if args.lockstep else "real_time",
        "pace": None if args.lockstep else ("commands" if cfg.command_paced else "wall"),
        "stopped_by": "signal" if stop.is_set() else "duration",
        "task": None if task is None else (task.name or task.mode),
        "support_friction": proc.twin.support_friction,
        "ee_load": load,
        "ee_payload_kg": proc.twin.ee_payload_kg,
        "go2_lost_command_s": cfg.go2.lost_command_s,
        "zenoh_endpoint": args.zenoh_endpoint,
        "can": {"interface": ccfg.interface, "channel": ccfg.channel},
        **report.as_dict(),
    }
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        c = report.counters
        sys.stdout.write(
            f"twin: {report.steps} steps, {report.sim_time_s:.3f} s simulated in "
            f"{report.wall_time_s:.3f} s (RTF {report.real_time_factor:.2f}, "
            f"{report.late_steps} late, {report.command_wait_s:.3f} s waiting for commands)   "
            f"lowcmd {c.lowcmd_received} ok / {c.lowcmd_bad_crc} "
            f"bad CRC / {c.lowcmd_malformed} malformed   watchdog trips {c.watchdog_trips}   "
            f"lowstate {c.lowstate_published}   CAN rx {c.can_received} tx {c.can_sent} "
            f"unknown {c.can_unknown}   load {c.load_updates} ok / {c.load_rejected} rejected\n")
    return 0
