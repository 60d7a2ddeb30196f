"""``ctcs up --robot ID --twin``: the whole stack as child processes on one host.

Children (each its own ``ctcs`` process, started in this order): the twin (``--twin``
only; it listens on the stack endpoint and freezes its physics until the first command),
``ctcs bridge go2``, ``ctcs bridge nero``, ``ctcs controller``. Without ``--twin`` the
bridges and the controller connect to the robot's zenoh–DDS bridge at
``--zenoh-endpoint`` and the NERO bus is socketcan (``can0``).

SIGINT/SIGTERM stop the children in reverse order (controller first, so it stops
commanding; the twin last) with SIGTERM, then SIGKILL after ``up.stop_timeout_s``; every
child is reaped. If a child exits on its own, the others are stopped and ``ctcs up``
exits non-zero; it also exits non-zero if a child did not stop cleanly (exit code ≠ 0).
Children get SIGTERM if ``ctcs up`` itself dies (Linux ``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import logging
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from dataclasses import dataclass
from typing import Any

from ctcs.cli.twin_cmd import PACES

log = logging.getLogger(__name__)

_PR_SET_PDEATHSIG = 1


class UpCliError(ValueError):
    """Bad input (one-line error from the entry point)."""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``up`` on the ``ctcs`` sub-command parsers."""
    p = subparsers.add_parser(
        "up", help="bring up twin, bridges and controller as child processes",
        description="Bring up the stack on this host: with --twin the MuJoCo twin, then "
        "`ctcs bridge go2`, `ctcs bridge nero` and `ctcs controller`, each a child process "
        "on loopback; a separate zenoh client can then talk to ctcs/<ID>/... at the stack "
        "endpoint. SIGINT/SIGTERM stop every child cleanly; non-zero exit if a child failed.")
    p.add_argument("--robot", default=None, metavar="ID",
                   help="robot id (default: configs/onboard.yaml robot_id)")
    p.add_argument("--twin", action="store_true",
                   help="run the MuJoCo twin as the robot (otherwise: the real robot)")
    p.add_argument("--zenoh-endpoint", default=None, metavar="ENDPOINT",
                   help="the stack endpoint: the twin listens here, the others connect "
                   "(default: configs/onboard.yaml zenoh.endpoint)")
    p.add_argument("--can-interface", choices=("socketcan", "udp_multicast"), default=None,
                   help="NERO bus (default: udp_multicast with --twin, socketcan without)")
    p.add_argument("--can-channel", default=None, metavar="CH", help="CAN channel")
    p.add_argument("--can-port", type=int, default=None, metavar="PORT",
                   help="UDP port of the udp_multicast bus (pick a free one per stack)")
    p.add_argument("--config", default=None, metavar="FILE", help="onboard config file")
    p.add_argument("--watchdog-s", type=float, default=None, metavar="S",
                   help="set every staleness limit (bridges, controller, the twin's firmware) "
                   "to S seconds instead of the config's 50 ms: for the twin stack on a host "
                   "too small to keep 50 ms (2 cores stall the 500 Hz streams now and then)")
    p.add_argument("--twin-pace", choices=PACES, default=None,
                   help="with --twin: pace the twin by the wall clock alone or by the commands "
                   "too (each physics step waits for a fresh LowCmd_; default: configs/onboard.yaml "
                   "up.twin_pace)")
    p.add_argument("--json", action="store_true", help="print one JSON document on exit")
    p.set_defaults(func=run_up_command)
    return p


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


@dataclass
class _Child:
    name: str
    argv: list[str]
    proc: subprocess.Popen[bytes] | None = None
    returncode: int | None = None
    stopped_by_us: bool = False


def _ctcs(*args: str) -> list[str]:
    return [sys.executable, "-m", "ctcs.cli.main", *args]


def run_up_command(args: argparse.Namespace) -> int:
    """Handler of ``ctcs up``: 0 when every child stopped cleanly after a signal."""
    if args.watchdog_s is None:
        return _run_up(args)
    from ctcs.onboard.config import OnboardConfigError, with_watchdogs

    with tempfile.TemporaryDirectory(prefix="ctcs-up-") as tmp:
        try:
            args.config = str(with_watchdogs(args.config, args.watchdog_s,
                                             Path(tmp) / "onboard.yaml"))
        except OnboardConfigError as e:
            raise UpCliError(f"--watchdog-s: {e}") from None
        log.info("ctcs up: every watchdog limit set to %g s (--watchdog-s)", args.watchdog_s)
        return _run_up(args)


def _run_up(args: argparse.Namespace) -> int:
    from ctcs.onboard.config import load_onboard_config
    from firmware_bridge.remote.messages import check_robot_id
    from firmware_bridge.transports import ZenohConfig

    cfg = load_onboard_config(args.config)
    robot = check_robot_id(args.robot or cfg.robot_id)
    endpoint = args.zenoh_endpoint or cfg.zenoh_endpoint
    try:
        ZenohConfig(listen_endpoints=(endpoint,))
    except ValueError as e:
        raise UpCliError(str(e)) from None
    iface = args.can_interface or ("udp_multicast" if args.twin else "socketcan")
    can_args = ["--can-interface", iface]
    if args.can_channel:
        can_args += ["--can-channel", args.can_channel]
    if args.can_port is not None:
        can_args += ["--can-port", str(args.can_port)]
    common = ["--robot", robot, "--zenoh-endpoint", endpoint]
    conf = ["--config", args.config] if args.config else []
    children: list[_Child] = []
    if args.twin:
        lost = cfg.up.twin_go2_lost_command_s
        children.append(_Child("twin", _ctcs(
            "twin", "--zenoh-endpoint", endpoint, "--start-on-command", *can_args,
            "--pace", args.twin_pace or cfg.up.twin_pace,
            *([] if lost is None else ["--go2-lost-command-s", repr(lost)]))))
    children.append(_Child("bridge-go2", _ctcs("bridge", "go2", *common, *conf)))
    children.append(_Child("bridge-nero", _ctcs("bridge", "nero", *common, *can_args, *conf)))
    children.append(_Child("controller", _ctcs("controller", *common, *conf,
                                               *(["--twin"] if args.twin else []))))

    stop = threading.Event()
    signalled: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        signalled.append(signum)
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    failed: list[str] = []
    try:
        for child in children:
            if stop.is_set():
                break
            child.proc = subprocess.Popen(child.argv, preexec_fn=_die_with_parent,
                                          start_new_session=True, stdout=sys.stderr.fileno())
            log.info("ctcs up: started %s (pid %d)", child.name, child.proc.pid)
            if child.name == "twin":
                time.sleep(0.5)  # let the twin bind the stack endpoint first
        log.info("ctcs up: stack %s on %s (%s); SIGINT/SIGTERM stops it", robot, endpoint,
                 "twin" if args.twin else "robot")
        while not stop.is_set():
            for child in children:
                if child.proc is not None and child.proc.poll() is not None:
                    child.returncode = child.proc.returncode
                    log.error("ctcs up: %s exited on its own (code %s): stopping the stack",
                              child.name, child.returncode)
                    failed.append(child.name)
                    stop.set()
                    break
            stop.wait(0.2)
    finally:
        for child in reversed(children):  # controller first, twin last
            proc = child.proc
            if proc is None or proc.poll() is not None:
                if proc is not None:
                    child.returncode = proc.returncode
                continue
            child.stopped_by_us = True
            proc.send_signal(signal.SIGTERM)
            try:
                child.returncode = proc.wait(timeout=cfg.up.stop_timeout_s)
            except subprocess.TimeoutExpired:
                log.error("ctcs up: %s did not stop within %g s: SIGKILL", child.name,
                          cfg.up.stop_timeout_s)
                proc.kill()
                child.returncode = proc.wait()
                failed.append(child.name)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    for child in children:
        if child.returncode not in (0, None) and child.name not in failed:
            failed.append(child.name)
    doc = {
        "status": "ok" if not failed else "failed",
        "robot": robot, "zenoh_endpoint": endpoint, "twin": bool(args.twin),
        "stopped_by": "signal" if signalled else "child_exit",
        "children": [{"name": c.name, "pid": None if c.proc is None else c.proc.pid,
                      "returncode": c.returncode} for c in children],
        "failed": failed,
    }
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        sys.stdout.write("ctcs up: " + ", ".join(
            f"{c['name']} {c['returncode']}" for c in doc["children"]) + f"  -> {doc['status']}\n")
    return 0 if not failed else 1
