"""``ctcs remote select|task|estop|status --robot ID``: a small client of the remote API.

Opens its own zenoh session (connects to ``--zenoh-endpoint``, default the stack's), then:
``select`` queries ``ctcs/<ID>/select`` and prints the selection; ``task`` puts the task on
``ctcs/<ID>/task`` and waits for its ack (the outcome of the reselection); ``estop`` puts
``ctcs/<ID>/estop`` and waits for the ack; ``status`` prints the next ``ctcs/<ID>/status``.
A server error exits non-zero with its code and message.
"""

from __future__ import annotations

import argparse
import json
import logging
import queue
import sys
import time
import uuid
from typing import Any

log = logging.getLogger(__name__)


class RemoteCliError(ValueError):
    """A failed request (one-line error from the entry point)."""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``remote`` on the ``ctcs`` sub-command parsers."""
    p = subparsers.add_parser(
        "remote", help="talk to a running controller: select, task, estop, status",
        description="A zenoh client of ctcs/<ID>/...: select (query), task (put, waits for "
        "the ack), estop (put), status (one publication).")
    p.add_argument("action", choices=("select", "task", "estop", "status"))
    p.add_argument("--robot", default=None, metavar="ID", help="robot id (default: config)")
    p.add_argument("--zenoh-endpoint", default=None, metavar="ENDPOINT",
                   help="zenoh locator to connect to (default: configs/onboard.yaml)")
    p.add_argument("--task", metavar="FILE.json", help="task file (select, task)")
    p.add_argument("--preset", metavar="NAME", help="task preset (select, task)")
    p.add_argument("--reason", default=None, help="estop: a reason")
    p.add_argument("--timeout", type=float, default=120.0, metavar="S",
                   help="wait at most S seconds for the answer (default 120)")
    p.add_argument("--config", default=None, metavar="FILE", help="onboard config file")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run_remote_command)
    return p


def _task_doc(args: argparse.Namespace) -> dict[str, Any]:
    from ctcs.task import TaskSpec, preset

    if bool(args.task) == bool(args.preset):
        raise RemoteCliError("give exactly one of --task FILE.json or --preset NAME")
    spec = TaskSpec.from_file(args.task) if args.task else preset(args.preset)
    return spec.to_dict()


def run_remote_command(args: argparse.Namespace) -> int:
    """Handler of ``ctcs remote``."""
    from ctcs.onboard.config import load_onboard_config
    from firmware_bridge.remote import RemoteClient
    from firmware_bridge.remote.messages import RemoteError
    from firmware_bridge.transports import ZenohConfig, open_session

    if not args.timeout > 0:
        raise RemoteCliError(f"--timeout must be > 0 s, got {args.timeout}")
    cfg = load_onboard_config(args.config)
    robot = args.robot or cfg.robot_id
    endpoint = args.zenoh_endpoint or cfg.zenoh_endpoint
    task = _task_doc(args) if args.action in ("select", "task") else None
    session = open_session(ZenohConfig(listen_endpoints=(cfg.peer_listen_endpoint,),
                                       connect_endpoints=(endpoint,)))
    try:
        client = RemoteClient(session, robot)
        try:
            doc = _run(args, client, task)
        except RemoteError as e:
            raise RemoteCliError(f"{e.code}: {e}") from None
        finally:
            client.close()
    finally:
        session.close()
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        sys.stdout.write(_text(args.action, doc) + "\n")
    return 0


def _wait_server(client: Any, timeout_s: float) -> None:
    from firmware_bridge.remote.messages import NoReply

    if not client.wait_for_server(timeout_s):
        raise NoReply(f"no controller serves ctcs/{client.keys.select.split('/')[1]}/ "
                      f"within {timeout_s:g} s")


def _run(args: argparse.Namespace, client: Any, task: dict[str, Any] | None) -> dict[str, Any]:
    from firmware_bridge.remote.messages import NoReply

    deadline = time.monotonic() + args.timeout
    if args.action == "status":
        got: queue.Queue[Any] = queue.Queue()
        client.subscribe_status(lambda m: got.put(m))
        try:
            msg = got.get(timeout=args.timeout)
        except queue.Empty:
            raise NoReply(f"no status within {args.timeout:g} s") from None
        return {"robot": msg.robot, "seq": msg.seq, "status": msg.status, "remote": msg.remote}
    _wait_server(client, min(args.timeout, 30.0))
    if args.action == "select":
        assert task is not None
        return client.select(task, timeout_s=max(0.1, deadline - time.monotonic()))
    acks: queue.Queue[Any] = queue.Queue()
    client.subscribe_acks(acks.put)
    time.sleep(0.2)  # let the ack subscription propagate
    rid = uuid.uuid4().hex[:16]
    if args.action == "task":
        assert task is not None
        client.put_task(task, request_id=rid)
    else:
        client.estop(args.reason, request_id=rid)
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise NoReply(f"no ack within {args.timeout:g} s")
        try:
            reply = acks.get(timeout=left)
        except queue.Empty:
            continue
        if reply.request_id != rid:
            continue
        reply.raise_for_error()
        return reply.result or {}


def _text(action: str, doc: dict[str, Any]) -> str:
    if action == "select":
        return (f"{doc.get('method')}: {doc.get('status')}   surface {doc.get('surface')}   "
                f"J {doc.get('objective')}   {doc.get('selection_s')} s")
    if action == "task":
        return (f"task {doc.get('task_seq')}: surface {doc.get('surface')}   mode "
                f"{doc.get('mode')}   reselection {doc.get('reselection_s')} s")
    if action == "estop":
        return "estop: " + json.dumps(doc)
    s = doc["status"]
    return (f"{doc['robot']} #{doc['seq']}: mode {s.get('mode')}   surface {s.get('surface')}   "
            f"watchdog {'TRIPPED' if s.get('watchdog', {}).get('tripped') else 'ok'}")
