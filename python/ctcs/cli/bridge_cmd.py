"""``ctcs bridge go2|nero``: the driver links as long-running processes (SPEC §8, §10).

``go2``: zenoh ``rt/lowcmd`` / ``rt/lowstate`` (the Go2's zenoh–DDS bridge, or the twin)
↔ the controller's ``ctcs/<robot>/go2/*`` keys, with the 50 ms state watchdog (damping)
and a command watchdog. ``nero``: the CAN bus (socketcan ``can0`` on the robot,
``udp_multicast`` with the twin) ↔ ``ctcs/<robot>/nero/*``, with the 50 ms feedback
watchdog (0x150 stop). Both publish ``ctcs/<robot>/bridge/<name>/status`` (counters:
dropped, bad CRC, unknown / truncated / malformed frames; watchdog state) and print the
final counters on exit (SIGINT/SIGTERM). Defaults: configs/onboard.yaml.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
from typing import Any

log = logging.getLogger(__name__)


class BridgeCliError(ValueError):
    """Bad input or an unusable transport (one-line error from the entry point)."""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``bridge`` on the ``ctcs`` sub-command parsers."""
    p = subparsers.add_parser(
        "bridge", help="run a driver link: go2 (zenoh rt/lowcmd, rt/lowstate) or nero (CAN)",
        description="A driver link as a process, between the robot side (Go2: zenoh "
        "rt/lowcmd, rt/lowstate; NERO: CAN) and the onboard controller (ctcs/<robot>/...). "
        "Watchdog: no state for 50 ms -> damping (Go2) / 0x150 stop (NERO). Runs until "
        "SIGINT/SIGTERM, then prints its counters (one JSON document with --json).")
    p.add_argument("which", choices=("go2", "nero"), help="which link")
    p.add_argument("--robot", default=None, metavar="ID",
                   help="robot id, the <robot> of ctcs/<robot>/... (default: configs/onboard.yaml)")
    p.add_argument("--zenoh-endpoint", default=None, metavar="ENDPOINT",
                   help="zenoh locator to connect to (default: configs/onboard.yaml zenoh.endpoint)")
    p.add_argument("--can-interface", choices=("socketcan", "virtual", "udp_multicast"),
                   default=None, help="nero: python-can interface (default: configs/onboard.yaml)")
    p.add_argument("--can-channel", default=None, metavar="CH", help="nero: CAN channel")
    p.add_argument("--can-port", type=int, default=None, metavar="PORT",
                   help="nero: UDP port of the udp_multicast bus")
    p.add_argument("--config", default=None, metavar="FILE", help="onboard config file")
    p.add_argument("--json", action="store_true", help="print one JSON document on exit")
    p.set_defaults(func=run_bridge_command)
    return p


def install_stop_signals(stop: threading.Event) -> dict[int, Any]:
    """SIGINT/SIGTERM set ``stop``; returns the previous handlers."""
    previous: dict[int, Any] = {}

    def on_signal(signum: int, _frame: Any) -> None:
        log.info("signal %d: stopping", signum)
        stop.set()

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    return previous


def exit_now(code: int) -> None:
    """Flush stdout/stderr and end the process at once (after a teardown that did not finish:
    interpreter shutdown would wait for it again)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def run_bridge_command(args: argparse.Namespace) -> int:
    """Handler of ``ctcs bridge``: 0 after a clean stop."""
    import can
    import zenoh

    from ctcs.onboard.config import load_onboard_config
    from firmware_bridge.transports import CLOSE_TIMEOUT_S, CanPort, close_within, open_session

    cfg = load_onboard_config(args.config)
    robot = args.robot or cfg.robot_id
    try:
        zcfg = cfg.zenoh_config(args.zenoh_endpoint)
    except ValueError as e:
        raise BridgeCliError(str(e)) from None
    try:
        session = open_session(zcfg)
    except zenoh.ZError as e:
        raise BridgeCliError(f"zenoh: cannot open a session ({e})") from None
    stop = threading.Event()
    previous = install_stop_signals(stop)
    port = None
    bridge: Any = None
    try:
        if args.which == "go2":
            from firmware_bridge.bridges.go2_bridge import Go2Bridge

            bridge = Go2Bridge(session, robot, cfg.go2_bridge_config())
            where = f"rt/lowcmd, rt/lowstate <-> ctcs/{robot}/go2/*"
        else:
            from firmware_bridge.bridges.nero_bridge import NeroBridge

            try:
                ccfg = cfg.can_config(interface=args.can_interface, channel=args.can_channel,
                                      udp_port=args.can_port)
                port = CanPort.open(ccfg)
            except ValueError as e:
                raise BridgeCliError(str(e)) from None
            except (can.CanError, OSError, ImportError) as e:
                raise BridgeCliError(f"CAN: cannot open the bus: {e}") from None
            bridge = NeroBridge(session, port, robot, cfg.nero_bridge_config())
            port = None  # the bridge owns and closes it
            where = f"CAN {ccfg.interface} {ccfg.channel} <-> ctcs/{robot}/nero/*"
        log.info("bridge %s running (%s, zenoh %s); SIGINT/SIGTERM stops it", args.which, where,
                 list(zcfg.connect_endpoints))
        final = bridge.run(stop)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        closers = [owner.close for owner in (bridge, port) if owner is not None]
        clean = close_within(CLOSE_TIMEOUT_S, *closers, session.close)
    doc = {"status": "ok", **final}
    c = final["counters"]
    log.info("bridge %s stopped: %s", args.which, json.dumps(c))
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        sys.stdout.write(f"bridge {args.which}: " + "   ".join(
            f"{k} {v}" for k, v in c.items() if not isinstance(v, dict)) + "\n")
    if not clean:   # a zenoh teardown still running must not keep the process alive
        exit_now(0)
    return 0
