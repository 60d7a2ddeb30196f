"""Remote commands over zenoh: payload validation codes, a real server and client on loopback."""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from firmware_bridge.remote.client import RemoteClient
from firmware_bridge.remote.messages import (
    ERROR_CODES,
    MAX_NESTING,
    MAX_PAYLOAD_BYTES,
    SCHEMA,
    BadResult,
    InvalidRemoteField,
    NoReply,
    NonFiniteNumber,
    RemoteError,
    make_error,
    make_select_request,
    make_select_result,
    parse_document,
    parse_request,
    parse_status,
    remote_keys,
)
from firmware_bridge.remote.server import RemoteServer

TASK = {
    "schema": "ctcs.task/1",
    "mode": "sticking",
    "ee_wrench": [0.0, 0.0, -10.0, 0.0, 0.0, 0.0],
    "ee_position": [0.5, 0.3, 0.4],
    "base_velocity": [0.0, 0.0, 0.0],
}


def doc(**fields) -> bytes:
    return json.dumps({"schema": SCHEMA, **fields}).encode()


def select_doc(**extra) -> bytes:
    return doc(kind="select", task=TASK, **extra)


def padded_select(size: int) -> bytes:
    """A valid select request of exactly ``size`` bytes (padding in a task field)."""
    base = len(doc(kind="select", task={**TASK, "pad": ""}))
    return doc(kind="select", task={**TASK, "pad": "x" * (size - base)})


# --- validation (no transport) ----------------------------------------------------------

BAD_SELECTS = [
    (None, "empty_payload"),
    (b"", "empty_payload"),
    (b"\xff\xfe{}", "bad_encoding"),
    (b'{"schema": "ctcs.remote/1", "kind": "select", "task": {', "malformed_json"),
    (b'{"a": 1, "a": 2}', "malformed_json"),
    (b"1" * 5000, "malformed_json"),
    (b"[1, 2]", "not_an_object"),
    (b'"select"', "not_an_object"),
    (json.dumps({"kind": "select", "task": TASK}).encode(), "bad_schema"),
    (json.dumps({"schema": "ctcs.remote/2", "kind": "select", "task": TASK}).encode(),
     "bad_schema"),
    (json.dumps({"schema": 1, "kind": "select", "task": TASK}).encode(), "bad_schema"),
    (doc(task=TASK), "missing_field"),
    (doc(kind="select"), "missing_field"),
    (doc(kind="task", task=TASK), "wrong_kind"),
    (doc(kind="select", task=[1, 2, 3]), "invalid_field"),
    (doc(kind="select", task=TASK, request_id=7), "invalid_field"),
    (doc(kind="select", task=TASK, request_id="r" * 65), "invalid_field"),
    (doc(kind="select", task=TASK, priority=1), "unknown_field"),
    (b'{"schema": "ctcs.remote/1", "kind": "select", "task": {"ee_wrench": [NaN]}}', "non_finite"),
    (b'{"schema": "ctcs.remote/1", "kind": "select", "task": {"m": -Infinity}}', "non_finite"),
    (b'{"schema": "ctcs.remote/1", "kind": "select", "task": {"m": 1e999}}', "non_finite"),
    (doc(kind="select", task=json.loads("[" * MAX_NESTING + "]" * MAX_NESTING)), "too_deep"),
    (b"[" * 100_000, "too_large"),
    (b"[" * 60_000 + b"]" * 60_000, "too_large"),
    (b"[" * 30_000 + b"]" * 30_000, "too_deep"),
]


@pytest.mark.parametrize(("payload", "code"), BAD_SELECTS)
def test_bad_select_payloads_raise_the_right_code(payload, code) -> None:
    with pytest.raises(RemoteError) as info:
        parse_request(payload, "select")
    assert info.value.code == code
    assert code in ERROR_CODES


def test_payload_size_limit_is_exact() -> None:
    at_limit = padded_select(MAX_PAYLOAD_BYTES)
    assert len(at_limit) == MAX_PAYLOAD_BYTES
    assert parse_request(at_limit, "select")["task"]["mode"] == "sticking"
    with pytest.raises(RemoteError) as info:
        parse_request(padded_select(MAX_PAYLOAD_BYTES + 1), "select")
    assert info.value.code == "too_large"


def test_request_id_is_kept_on_errors() -> None:
    with pytest.raises(RemoteError) as info:
        parse_request(doc(kind="select", task=TASK, request_id="abc", extra=1), "select")
    assert (info.value.code, info.value.request_id) == ("unknown_field", "abc")


def test_builders_round_trip_and_check_their_output() -> None:
    request = parse_request(make_select_request(TASK, request_id="r1"), "select")
    assert request == {"schema": SCHEMA, "kind": "select", "request_id": "r1", "task": TASK}
    result = json.loads(make_select_result({"q": np.arange(3.0), "n": np.int64(4)}))
    assert result["result"] == {"q": [0.0, 1.0, 2.0], "n": 4} and result["ok"] is True
    with pytest.raises(BadResult):
        make_select_result({"objective": math.nan})
    with pytest.raises(BadResult):
        make_select_result([1, 2])  # type: ignore[arg-type]
    with pytest.raises(BadResult):
        make_select_result({"blob": "x" * MAX_PAYLOAD_BYTES})
    with pytest.raises(NonFiniteNumber):
        make_select_request({"ee_wrench": [math.inf]})
    err = json.loads(make_error("busy", "m" * 2000, request_id="r2", for_kind="task"))
    assert err == {
        "schema": SCHEMA,
        "kind": "error",
        "request_id": "r2",
        "ok": False,
        "for": "task",
        "error": {"code": "busy", "message": "m" * 512},
    }
    assert parse_document(make_error("busy", "x"))["ok"] is False


def test_robot_ids_must_be_one_key_chunk() -> None:
    assert remote_keys("go2-nero_01").select == "ctcs/go2-nero_01/select"
    for bad in ("", "a/b", "a*", "$x", "-a", "x" * 65, 3):
        with pytest.raises(InvalidRemoteField):
            remote_keys(bad)  # type: ignore[arg-type]


# --- a real server and client on loopback zenoh ----------------------------------------


class Controller:
    """Stand-in handlers recording their calls."""

    def __init__(self) -> None:
        self.tasks: list[dict] = []
        self.selects: list[dict] = []
        self.estops = 0
        self.status_fails = False
        self.lock = threading.Lock()

    def select(self, task: dict) -> dict:
        self.selects.append(task)
        mode = task.get("mode")
        if mode == "reject":
            raise ValueError("mode must be sticking or walking")
        if mode == "crash":
            raise RuntimeError("solver exploded")
        if mode == "nan":
            return {"objective": float("nan")}
        return {"status": "optimal", "surface": "wall", "objective": 1.25,
                "capabilities": {"wrench": 0.5, "reach": 0.25, "mobility": 0.125},
                "echo_mode": mode}

    def task(self, task: dict) -> dict:
        self.tasks.append(task)
        return {"accepted": True}

    def estop(self) -> dict:
        with self.lock:
            self.estops += 1
        return {"stopped": True}

    def status(self) -> dict:
        if self.status_fails:
            raise RuntimeError("no state yet")
        return {"mode": "standing", "tracking_error_m": 0.002, "q": np.zeros(3)}


@pytest.fixture()
def remote(zenoh_pair):
    robot_session, user_session = zenoh_pair
    ctl = Controller()
    server = RemoteServer(
        robot_session, "go2", select=ctl.select, task=ctl.task, estop=ctl.estop, status=ctl.status
    )
    client = RemoteClient(user_session, "go2")
    try:
        assert client.wait_for_server(2.0)
        yield server, client, ctl
    finally:
        client.close()
        server.close()


def wait_until(predicate, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.001)
    return True


def test_select_query_gets_the_handlers_reply(remote) -> None:
    server, client, ctl = remote
    result = client.select(TASK, timeout_s=2.0)
    assert result["status"] == "optimal" and result["echo_mode"] == "sticking"
    assert ctl.selects == [TASK]
    reply = client.query_raw(make_select_request(TASK, request_id="q-7"), timeout_s=2.0)
    assert reply.ok and reply.request_id == "q-7" and reply.result["surface"] == "wall"
    assert server.counters.ok == 2


@pytest.mark.parametrize(
    ("payload", "code"),
    [
        (b"{not json", "malformed_json"),
        (json.dumps({"schema": "ctcs.remote/0", "kind": "select", "task": TASK}).encode(),
         "bad_schema"),
        (padded_select(MAX_PAYLOAD_BYTES + 1), "too_large"),
        (b'{"schema": "ctcs.remote/1", "kind": "select", "task": {"ee_position": [NaN, 0, 0]}}',
         "non_finite"),
        (None, "empty_payload"),
        (b"\xc3\x28", "bad_encoding"),
        (doc(kind="select", task={**TASK, "mode": "reject"}), "rejected"),
        (doc(kind="select", task={**TASK, "mode": "crash"}), "handler_error"),
        (doc(kind="select", task={**TASK, "mode": "nan"}), "bad_result"),
    ],
)
def test_bad_queries_get_error_replies_and_the_server_keeps_serving(remote, payload, code) -> None:
    server, client, _ = remote
    reply = client.query_raw(payload, timeout_s=2.0)
    assert not reply.ok
    assert reply.code == code, reply.message
    assert reply.document["schema"] == SCHEMA and reply.document["ok"] is False
    with pytest.raises(RemoteError) as info:
        reply.raise_for_error()
    assert info.value.code == code
    # Still serving.
    assert client.select(TASK, timeout_s=2.0)["status"] == "optimal"
    assert server.counters.errors == {code: 1}


def test_select_raises_the_servers_error(remote) -> None:
    _, client, _ = remote
    with pytest.raises(RemoteError) as info:
        client.select({**TASK, "mode": "reject"}, timeout_s=2.0, request_id="x1")
    assert info.value.code == "rejected" and info.value.request_id == "x1"
    assert "sticking or walking" in str(info.value)


def test_no_server_means_no_reply(zenoh_pair) -> None:
    _, user_session = zenoh_pair
    client = RemoteClient(user_session, "nobody")
    try:
        t0 = time.monotonic()
        with pytest.raises(NoReply) as info:
            client.select(TASK, timeout_s=0.3)
        assert info.value.code == "no_reply" and time.monotonic() - t0 < 1.0
    finally:
        client.close()


def test_task_put_is_acknowledged_and_bad_puts_get_error_acks(remote) -> None:
    server, client, ctl = remote
    acks = []
    client.subscribe_acks(acks.append)
    assert wait_until(lambda: server._ack_pub.has_subscribers())
    client.put_task(TASK, request_id="t1")
    assert wait_until(lambda: len(acks) == 1)
    assert acks[0].ok and acks[0].request_id == "t1" and acks[0].result == {"accepted": True}
    assert acks[0].document["for"] == "task"
    assert ctl.tasks == [TASK]

    client.put_raw(client.keys.task, b'{"schema": "ctcs.remote/1", "kind": "task"}')
    client.put_raw(client.keys.task, doc(kind="task", task={"x": 1}, request_id="t2")[:-1])
    assert wait_until(lambda: len(acks) == 3)
    assert [a.code for a in acks[1:]] == ["missing_field", "malformed_json"]
    assert all(a.document["for"] == "task" for a in acks[1:])
    assert ctl.tasks == [TASK]


def test_estop_put_triggers_the_handler_even_when_malformed(remote) -> None:
    server, client, ctl = remote
    acks = []
    client.subscribe_acks(acks.append)
    assert wait_until(lambda: server._ack_pub.has_subscribers())
    client.estop(reason="operator pressed the button")
    assert wait_until(lambda: len(acks) == 1)
    assert acks[0].ok and acks[0].result == {"stopped": True} and ctl.estops == 1
    client.put_raw(client.keys.estop, b"STOP!!")  # fail-safe: still an e-stop
    assert wait_until(lambda: len(acks) == 2)
    assert ctl.estops == 2 and acks[1].code == "malformed_json"
    assert acks[1].document["for"] == "estop"
    assert server.counters.estops == 2


def test_status_publication_reaches_the_client(remote) -> None:
    server, client, ctl = remote
    statuses, errors = [], []
    client.subscribe_status(statuses.append, on_error=errors.append)
    assert wait_until(lambda: server._status_pub.has_subscribers())
    client.select(TASK, timeout_s=2.0)
    for _ in range(3):
        server.publish_status()
    assert wait_until(lambda: len(statuses) == 3)
    assert [s.seq for s in statuses] == [0, 1, 2]
    first = statuses[0]
    assert first.robot == "go2"
    assert first.status == {"mode": "standing", "tracking_error_m": 0.002, "q": [0.0, 0.0, 0.0]}
    assert first.remote["queries"] == 1 and first.remote["errors"] == 0

    ctl.status_fails = True
    server.publish_status()
    assert wait_until(lambda: len(errors) == 1)
    assert client.status_errors == 1 and len(statuses) == 3
    assert server.counters.status_published == 4


def test_status_payload_is_a_valid_document(remote) -> None:
    server, _, _ = remote
    message = parse_status(server.status_payload())
    assert message.status["mode"] == "standing"


def test_full_queue_answers_busy(zenoh_pair) -> None:
    robot_session, user_session = zenoh_pair
    entered, release = threading.Event(), threading.Event()

    def slow_select(task: dict) -> dict:
        entered.set()
        release.wait(5.0)
        return {"ok": 1}

    server = RemoteServer(
        robot_session, "slow", select=slow_select, task=lambda t: {}, estop=lambda: {},
        status=lambda: {}, queue_size=1,
    )
    client = RemoteClient(user_session, "slow")
    results: list = []
    try:
        assert client.wait_for_server(2.0)
        threads = [threading.Thread(target=lambda: results.append(client.select(TASK, 5.0)))]
        threads[0].start()
        assert entered.wait(2.0)  # the worker is busy with request 1
        threads.append(threading.Thread(target=lambda: results.append(client.select(TASK, 5.0))))
        threads[1].start()
        assert wait_until(lambda: server._queryable.received == 2)  # request 2 queued
        reply = client.query_raw(make_select_request(TASK), timeout_s=2.0)
        assert not reply.ok and reply.code == "busy"
        release.set()
        for t in threads:
            t.join(5.0)
        assert results == [{"ok": 1}, {"ok": 1}]
        assert server.counters.errors == {"busy": 1}
    finally:
        release.set()
        client.close()
        server.close()
