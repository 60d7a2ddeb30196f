"""``ctcs controller --robot ID``: the onboard process (SPEC §7, §8, §10; docs/protocols.md §7).

Runs the controller in real-time mode against ``ctcs bridge go2`` and ``ctcs bridge nero``
and serves the remote API under ``ctcs/<ID>/`` (``select``, ``task``, ``estop``,
``status`` at 20 Hz). With ``--twin`` it also drives the twin-only keys (placement at the
selected stance, the task's end-effector load). Runs until SIGINT/SIGTERM, then prints
the final status (one JSON document with ``--json``). Defaults: configs/onboard.yaml.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading

log = logging.getLogger(__name__)


class ControllerCliError(ValueError):
    """Bad input or an unusable transport (one-line error from the entry point)."""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``controller`` on the ``ctcs`` sub-command parsers."""
    p = subparsers.add_parser(
        "controller", help="the onboard process: controller + remote API ctcs/<ID>/...",
        description="The onboard process: the controller (real-time MPC + 500 Hz tracking) "
        "against the Go2 and NERO bridges, and the zenoh remote API under ctcs/<ID>/: select "
        "(query), task (put: online reselection), estop (put), status (published at 20 Hz). "
        "Runs until SIGINT/SIGTERM.")
    p.add_argument("--robot", default=None, metavar="ID",
                   help="robot id (default: configs/onboard.yaml robot_id)")
    p.add_argument("--zenoh-endpoint", default=None, metavar="ENDPOINT",
                   help="zenoh locator to connect to (default: configs/onboard.yaml)")
    p.add_argument("--twin", action="store_true",
                   help="the robot is the twin: place it at each selected stance and apply "
                   "the task's load (ctcs/twin/place, ctcs/twin/load)")
    p.add_argument("--config", default=None, metavar="FILE", help="onboard config file")
    p.add_argument("--json", action="store_true", help="print one JSON document on exit")
    p.set_defaults(func=run_controller_command)
    return p


def run_controller_command(args: argparse.Namespace) -> int:
    """Handler of ``ctcs controller``: 0 after a clean stop."""
    import faulthandler

    import zenoh

    faulthandler.enable()  # a native crash prints the Python stacks to stderr

    from ctcs.cli.bridge_cmd import install_stop_signals
    from ctcs.onboard.config import load_onboard_config
    from ctcs.onboard.process import OnboardProcess
    from firmware_bridge.remote.messages import check_robot_id

    cfg = load_onboard_config(args.config)
    robot = check_robot_id(args.robot or cfg.robot_id)
    stop = threading.Event()
    previous = install_stop_signals(stop)
    try:
        try:
            proc = OnboardProcess(cfg, robot_id=robot, zenoh_endpoint=args.zenoh_endpoint,
                                  twin=args.twin)
        except zenoh.ZError as e:
            raise ControllerCliError(f"zenoh: cannot open a session ({e})") from None
        try:
            proc.start()
            log.info("controller %s running (%s); remote API on ctcs/%s/{select,task,estop,"
                     "status}; SIGINT/SIGTERM stops it", robot, "twin" if args.twin else "robot",
                     robot)
            while not stop.wait(0.5):
                pass
            summary = proc.summary()
        finally:
            proc.close()
    finally:
        import signal

        for sig, handler in previous.items():
            signal.signal(sig, handler)
    doc = {"status": "ok", **summary}
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        sys.stdout.write(f"controller {robot}: mode {doc['mode']}, surface {doc['surface']}, "
                         f"loop {doc['loop']}, watchdog trips {doc['watchdog']['trips']}\n")
    return 0
