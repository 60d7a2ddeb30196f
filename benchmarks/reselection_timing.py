"""Online reselection time of the onboard stack (docs/performance.md "Online reselection").

Brings up ``ctcs up --robot bench-… --twin`` on a free loopback port (or talks to a running
stack with ``--endpoint``), waits until it stands, then puts tasks on ``ctcs/<ID>/task``
one after the other and measures, from this separate zenoh client:

* ``put_to_ack_s``: put → the ack (selection done, new controller in force);
* ``put_to_status_s``: put → the first ``status`` that reports the new ``task_seq`` in
  mode ``tracking`` (what an observer sees);
* the server's own figures from the ack: ``selection_s`` (selection worker round trip) and
  ``reselection_s`` (put received → new controller in force, twin placement included).

Usage::

    .venv/bin/python benchmarks/reselection_timing.py [--rounds 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

TASKS = ("paper/sticking/5/20", "paper/sticking/5/50", "paper/sticking/0/20",
         "paper/sticking/3/30")


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=2, help="passes over the task list")
    ap.add_argument("--endpoint", default=None, help="use a running stack at this endpoint")
    ap.add_argument("--robot", default=None, help="robot id of the running stack")
    ap.add_argument("--config", default=None, help="onboard config for `ctcs up`")
    ap.add_argument("--watchdog-s", type=float, default=None,
                    help="`ctcs up --watchdog-s`: every staleness limit set to this [s]")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from ctcs.onboard.config import load_onboard_config
    from ctcs.task import preset
    from firmware_bridge.remote import RemoteClient
    from firmware_bridge.transports import ZenohConfig, open_session

    cfg = load_onboard_config(args.config)
    proc = None
    log = None
    if args.endpoint is None:
        robot = f"bench-{uuid.uuid4().hex[:6]}"
        endpoint = f"tcp/127.0.0.1:{_free_port(socket.SOCK_STREAM)}"
        log = open(Path(tempfile.gettempdir()) / f"reselection_{robot}.log", "wb")
        proc = subprocess.Popen(
            [sys.executable, "-m", "ctcs.cli.main", "up", "--robot", robot, "--twin",
             "--zenoh-endpoint", endpoint, "--can-port", str(_free_port(socket.SOCK_DGRAM)),
             *(["--config", args.config] if args.config else []),
             *(["--watchdog-s", repr(args.watchdog_s)] if args.watchdog_s else []), "--json"],
            stdout=subprocess.PIPE, stderr=log)
        time.sleep(1.0)
    else:
        endpoint, robot = args.endpoint, args.robot or cfg.robot_id
    session = open_session(ZenohConfig(listen_endpoints=(cfg.peer_listen_endpoint,),
                                       connect_endpoints=(endpoint,)))
    cond = threading.Condition()
    statuses: list[tuple[float, dict]] = []
    acks: list[tuple[float, object]] = []

    def on_status(m):
        with cond:
            statuses.append((time.monotonic(), m.status))
            cond.notify_all()

    def on_ack(r):
        with cond:
            acks.append((time.monotonic(), r))
            cond.notify_all()

    client = RemoteClient(session, robot)
    client.subscribe_status(on_status)
    client.subscribe_acks(on_ack)

    def wait(pred, timeout_s):
        deadline = time.monotonic() + timeout_s
        with cond:
            while True:
                hit = pred()
                if hit is not None:
                    return hit
                if time.monotonic() > deadline:
                    raise TimeoutError("timed out")
                cond.wait(0.2)

    rows = []
    try:
        wait(lambda: next((1 for _, s in statuses if s["mode"] in ("standing", "tracking")),
                          None), 180.0)
        client.wait_for_server(30.0)
        for _ in range(args.rounds):
            for name in TASKS:
                rid = uuid.uuid4().hex[:12]
                n0 = len(statuses)
                t_put = time.monotonic()
                client.put_task(preset(name).to_dict(), request_id=rid)
                t_ack, ack = wait(lambda: next(((t, r) for t, r in acks if r.request_id == rid),
                                               None), 180.0)
                if not ack.ok:
                    rows.append({"task": name, "ok": False, "code": ack.code,
                                 "message": ack.message})
                    continue
                seq = ack.result["task_seq"]
                t_st = wait(lambda: next((t for t, s in statuses[n0:]
                                          if s["task_seq"] == seq and s["mode"] == "tracking"),
                                         None), 60.0)
                rows.append({"task": name, "ok": True, "surface": ack.result["surface"],
                             "put_to_ack_s": round(t_ack - t_put, 4),
                             "put_to_status_s": round(t_st - t_put, 4),
                             "selection_s": ack.result["selection_s"],
                             "reselection_s": ack.result["reselection_s"]})
                time.sleep(1.0)  # hold a moment before the next change
    finally:
        client.close()
        session.close()
        if proc is not None:
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=60)
            log.close()

    ok = [r for r in rows if r["ok"]]

    def stats(key):
        v = [r[key] for r in ok]
        return {"median": round(statistics.median(v), 4), "min": min(v), "max": max(v)} if v else None

    doc = {"candidates_per_surface": cfg.controller.selection.candidates_per_surface,
           "puts": len(rows), "ok": len(ok),
           **{k: stats(k) for k in ("put_to_status_s", "put_to_ack_s", "selection_s",
                                    "reselection_s")},
           "rows": rows}
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        for r in rows:
            print(r)
        print({k: v for k, v in doc.items() if k != "rows"})
    return 0 if len(ok) == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
