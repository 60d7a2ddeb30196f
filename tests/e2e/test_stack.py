"""End to end: `ctcs up --twin` (twin, Go2 bridge, NERO bridge, controller as separate
processes on loopback; zenoh on a test-chosen port, CAN over udp_multicast on a
test-chosen port) driven by a separate zenoh client, as a user would.

The tests of this module share one stack and run in file order: select query → bad input
→ task (the robot takes the selected support and holds) → changed task (reselection) →
walking task (the trot along the support) → estop → state stream cut (twin paused:
watchdogs) → clean exit of every process.

Timing: nothing is asserted on durations; every wait has a generous timeout. The
watchdog limits in the test config — the bridges', the controller's and the twin's Go2
firmware's — are raised from 50 ms to WATCHDOG_S: on a 2-core machine the four 500 Hz
processes stall the state and command streams past 50 ms every few seconds (measured: 10
firmware trips in 30 s of a held stance, which sank it 10 cm). 1 s sufficed until a slower
host of the same kind (2026-12-19: 14 300 instead of 38 600 LPs/s per core in
benchmarks/lp_throughput.py, the twin at 0.4-0.6 of real time in the stack) showed gaps of
0.3-0.8 s in every relayed stream of a standing stack and tripped 1 s watchdogs in most
runs. The 50 ms defaults are exercised by tests/firmware_bridge and tests/twin.

The twin is command-paced (`ctcs up --twin-pace commands`, docs/twin.md): each physics step
waits for a fresh LowCmd_, so a controller or bridge descheduled by the host slows the
simulated clock instead of leaving the physics under a stale command. Holding is judged over
simulated time. (Paced by the wall clock alone, a CI host on which every control tick ran late
held the 20 N wall stance 9.8 cm off its candidate after 2 s.)
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import pytest


#: Every staleness limit of the stack under test [s] (`ctcs up --watchdog-s`).
WATCHDOG_S = 3.0
#: The longest wall-clock wait for a stretch of simulated time [s] (the command-paced twin
#: runs at ~0.3 of real time on a 2-core host that the stack saturates).
SIM_TIMEOUT_S = 60.0

TASK_A = "paper/sticking/5/20"
# The changed task: another wrench, a new selection and stance on the wall. The 50 N task that
# goes to the 0.22 m rail passes this module too (8 of 8 runs since the controller plans from the
# commanded arm and the twin's arm servo starts a placement holding its load; 1 of ~17 slid off
# the rail before), but the wall is the stance with the widest margin on a loaded CI machine
# (docs/protocols.md §7). A 20 N pull toward the wall (+y): the plate carries it, so the contact
# holds firmly; 13/20 (the load pointing away from the wall, 6-9 N on the plate) left the plate
# touching in only 52 % of the samples on a slower host (2026-12-19, the bound is 60 %).
TASK_B = "paper/sticking/2/20"
# A walking task (0.1 m/s along the wall, 20 N down at the tool): the trot in the stack, with the
# MPC's deadline on the controller's clock (docs/protocols.md §7). Measured on the slow 2-core
# host: 3 of 3 runs walked at 0.11-0.12 m/s with the base at 0.27-0.29 m.
TASK_WALK = "paper/walking/5/20"


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class StatusWatch:
    """Keeps every status publication (thread-safe) and waits for conditions on them."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.messages: list[Any] = []
        self.errors = 0

    def on_status(self, msg: Any) -> None:
        with self._cond:
            self.messages.append(msg)
            self._cond.notify_all()

    def on_error(self, _err: Any) -> None:
        with self._cond:
            self.errors += 1

    @property
    def latest(self) -> Any:
        with self._cond:
            return self.messages[-1] if self.messages else None

    def count(self) -> int:
        with self._cond:
            return len(self.messages)

    def wait_for(self, pred, timeout_s: float, what: str) -> Any:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                if self.messages and pred(self.messages[-1].status):
                    return self.messages[-1]
                left = deadline - time.monotonic()
                if left <= 0:
                    last = self.messages[-1].status if self.messages else None
                    raise AssertionError(f"timed out waiting for {what}; last status: "
                                         f"{json.dumps(last)[:3000]}")
                self._cond.wait(min(left, 0.5))


class AckWatch:
    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.replies: list[Any] = []

    def on_ack(self, reply: Any) -> None:
        with self._cond:
            self.replies.append(reply)
            self._cond.notify_all()

    def wait(self, pred, timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for r in self.replies:
                    if pred(r):
                        return r
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError("timed out waiting for an ack")
                self._cond.wait(min(left, 0.5))


class TruthWatch:
    """The twin's ground truth (``ctcs/twin/truth``, 50 Hz): the latest sample, and a window
    of samples over a time interval."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.samples: list[dict] = []

    def on_sample(self, sample: Any) -> None:
        doc = json.loads(bytes(sample.payload.to_bytes()))
        assert doc["schema"] == "ctcs.twin.truth/1"
        with self._lock:
            self.samples.append(doc)
            del self.samples[:-2000]

    def latest(self) -> dict:
        with self._lock:
            assert self.samples, "no ground truth from the twin"
            return self.samples[-1]

    def wait_sim(self, dt_s: float, timeout_s: float) -> float:
        """Wait until dt_s [s] of simulated time have passed (the twin's clock, which a
        command-paced twin slows on a starved host); returns the simulated time reached."""
        t_end = self.latest()["t_s"] + dt_s
        deadline = time.monotonic() + timeout_s
        while (t := self.latest()["t_s"]) < t_end:
            assert time.monotonic() < deadline, (
                f"the twin's clock reached {t:.3f} s of {t_end:.3f} s in {timeout_s} s")
            time.sleep(0.05)
        return t

    def since(self, t_s: float) -> list[dict]:
        """Samples with simulated time ≥ t_s."""
        with self._lock:
            return [d for d in self.samples if d["t_s"] >= t_s]


class Stack:
    def __init__(self, tmp: Path) -> None:
        from firmware_bridge.remote import RemoteClient
        from firmware_bridge.transports import ZenohConfig, open_session

        self.robot = f"e2e-{uuid.uuid4().hex[:8]}"
        self.port = _free_port(socket.SOCK_STREAM)
        self.can_port = _free_port(socket.SOCK_DGRAM)
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.stderr_path = tmp / "up.stderr"
        self._stderr = open(self.stderr_path, "wb")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "ctcs.cli.main", "up", "--robot", self.robot, "--twin",
             "--zenoh-endpoint", self.endpoint, "--can-port", str(self.can_port),
             "--watchdog-s", repr(WATCHDOG_S), "--twin-pace", "commands", "--json"],
            stdout=subprocess.PIPE, stderr=self._stderr, env=env)
        time.sleep(1.0)  # the twin binds the endpoint first
        self.session = None
        for _ in range(60):
            try:
                self.session = open_session(ZenohConfig(
                    listen_endpoints=("tcp/127.0.0.1:0",), connect_endpoints=(self.endpoint,)))
                break
            except Exception:  # noqa: BLE001 - the endpoint is not up yet
                time.sleep(0.5)
        assert self.session is not None, "cannot connect to the stack"
        self.client = RemoteClient(self.session, self.robot)
        self.status = StatusWatch()
        self.acks = AckWatch()
        self.client.subscribe_status(self.status.on_status, self.status.on_error)
        self.client.subscribe_acks(self.acks.on_ack)
        self.truth = TruthWatch()
        self._truth_sub = self.session.declare_subscriber("ctcs/twin/truth", self.truth.on_sample)

    def children(self) -> dict[str, int]:
        """name -> pid of the `ctcs up` children (from /proc)."""
        out: dict[str, int] = {}
        path = Path(f"/proc/{self.proc.pid}/task/{self.proc.pid}/children")
        for pid in path.read_text().split():
            try:
                argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            words = [a.decode() for a in argv]
            if "twin" in words:
                out["twin"] = int(pid)
            elif "bridge" in words:
                out["bridge-" + words[words.index("bridge") + 1]] = int(pid)
            elif "controller" in words:
                out["controller"] = int(pid)
        return out

    def put_task(self, preset_name: str, timeout_s: float = 120.0) -> Any:
        from ctcs.task import preset

        rid = uuid.uuid4().hex[:12]
        self.client.put_task(preset(preset_name).to_dict(), request_id=rid)
        return self.acks.wait(lambda r: r.request_id == rid, timeout_s)

    def stderr_tail(self) -> str:
        self._stderr.flush()
        lines = self.stderr_path.read_text(errors="replace").splitlines()
        return "\n".join(l for l in lines if "no valid LowCmd_" not in l)[-6000:]

    def stop(self, timeout_s: float = 60.0) -> tuple[int, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            out, _ = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        return self.proc.returncode, out.decode()

    def close(self) -> None:
        try:
            self._truth_sub.undeclare()
            self.client.close()
            self.session.close()
        finally:
            if self.proc.poll() is None:
                for pid in self.children().values():
                    try:
                        os.kill(pid, signal.SIGCONT)
                    except OSError:
                        pass
                self.stop()
            self._stderr.close()


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    s = Stack(tmp_path_factory.mktemp("stack"))
    try:
        s.status.wait_for(lambda st: st["mode"] == "standing", 150.0, "the stack standing")
        assert s.client.wait_for_server(30.0)
        yield s
    except BaseException:
        sys.stderr.write(s.stderr_tail() + "\n")
        raise
    finally:
        s.close()


def test_select_query_from_a_separate_client(stack):
    from ctcs.scene import load_scene
    from ctcs.task import preset

    before = stack.status.count()
    result = stack.client.select(preset(TASK_A).to_dict(), timeout_s=120.0)
    assert result["status"] == "selected"
    assert result["surface"] in load_scene().names
    q = result["candidate"]["q"]
    assert len(q) == 26 and all(isinstance(x, float) for x in q)
    assert result["selection_s"] > 0
    # `ctcs up --watchdog-s` handed its limit to the twin
    twin_argv = Path(f"/proc/{stack.children()['twin']}/cmdline").read_bytes().split(b"\0")
    assert float(twin_argv[twin_argv.index(b"--go2-lost-command-s") + 1]) == WATCHDOG_S
    # the controller kept publishing status while it selected
    stack.status.wait_for(lambda st: True, 5.0, "status")
    assert stack.status.count() > before


def test_bad_input_gets_error_replies_and_the_controller_keeps_running(stack):
    from ctcs.task import preset
    from firmware_bridge.remote.messages import MAX_PAYLOAD_BYTES

    task = preset(TASK_A).to_dict()
    good = {"schema": "ctcs.remote/1", "kind": "select", "task": task}
    cases = {
        "malformed_json": b'{"schema": "ctcs.remote/1", "kind": "select", "task": {',
        "bad_schema": json.dumps({**good, "schema": "ctcs.remote/99"}).encode(),
        "non_finite": json.dumps(good).replace('"ee_wrench": [', '"ee_wrench": [NaN, ').encode(),
        "too_large": json.dumps({**good, "pad": "x" * (MAX_PAYLOAD_BYTES + 10)}).encode(),
        "rejected": json.dumps({**good, "task": {**task, "mode": "flying"}}).encode(),
    }
    for code, payload in cases.items():
        reply = stack.client.query_raw(payload, timeout_s=30.0)
        assert not reply.ok and reply.code == code, (code, reply.document)
    # a malformed task put gets an error ack, and the robot keeps standing
    stack.client.put_raw(stack.client.keys.task, b"\xff\xfe not json")
    bad = stack.acks.wait(lambda r: not r.ok and r.document.get("for") == "task", 30.0)
    assert bad.code == "bad_encoding"
    seq0 = stack.status.latest.seq
    stack.status.wait_for(lambda st: st["mode"] == "standing", 10.0, "still standing")
    time.sleep(0.5)
    assert stack.status.latest.seq > seq0
    assert stack.status.errors == 0
    # nothing was lost: a valid query still works
    assert stack.client.select(task, timeout_s=120.0)["status"] == "selected"


def _tracking(stack, seq: int) -> dict:
    """The first status with tracking errors of task ``seq``."""
    return stack.status.wait_for(
        lambda s: s["task_seq"] == seq and s["mode"] == "tracking" and "tracking" in s,
        30.0, f"tracking task {seq}").status


def _check_stance_taken(st: dict, surface: str) -> None:
    assert st["surface"] == surface, st
    tr = st["tracking"]
    assert tr["base_height_m"] > 0.15, tr              # up, not on its belly
    assert tr["base_position_error_m"] < 0.03, tr      # at the selected stance (estimate)


@contextlib.contextmanager
def _with_stack_log(stack):
    """A failed assertion inside carries the tail of the stack's log."""
    try:
        yield
    except AssertionError as e:
        raise AssertionError(f"{e}\n--- the stack's log ---\n{stack.stderr_tail()}") from None


def _truth_window(stack, hold_s: float) -> list[dict]:
    """The twin's ground truth over hold_s of simulated time, after a 0.5 s placement
    transient."""
    t0 = stack.truth.wait_sim(0.5, SIM_TIMEOUT_S)
    stack.truth.wait_sim(hold_s, SIM_TIMEOUT_S)
    window = stack.truth.since(t0)
    assert len(window) >= 10, len(window)
    return window


def _check_holding(stack, ack, hold_s: float) -> None:
    """Over hold_s of simulated time the twin's ground truth stays at the selected stance,
    leaning on the selected support, without sinking; status keeps flowing meanwhile."""
    with _with_stack_log(stack):
        _check_holding_inner(stack, ack, hold_s)


def _check_holding_inner(stack, ack, hold_s: float) -> None:
    import numpy as np

    surface, seq = ack.result["surface"], ack.result["task_seq"]
    q_c = np.array(ack.result["q"])
    seq0 = stack.status.latest.seq
    window = _truth_window(stack, hold_s)
    st = stack.status.latest
    assert st.seq > seq0 + 5                          # status kept flowing
    s = st.status
    assert s["mode"] == "tracking" and s["surface"] == surface and s["task_seq"] == seq, s
    assert s["solve"]["solves"] > 0 and s["watchdog"]["state_fresh"], s
    assert 0.0 < s["solve"]["foot_friction_use_last"] <= s["solve"]["foot_friction_use_max"] < 0.99, s["solve"]
    base = np.array([d["q"][:3] for d in window])
    err = np.linalg.norm(base - q_c[:3], axis=1)
    # Measured on a loaded 2-core machine: ≤ 5 mm from the candidate, ≤ 2 mm of height drift
    # over 6 s (bounds 4×); the plate pressed on the wall in every sample for TASK_A (~15 N),
    # in ~96 % of them for paper/sticking/13/20 (6–9 N; TASK_B before 2026-12-19).
    trips = window[-1]["go2_watchdog_trips"] - window[0]["go2_watchdog_trips"]
    assert err.max() < 0.02, (err.max(), base[-1], q_c[:3], f"{trips} firmware trips",
                              s["loop"])
    assert abs(base[-1, 2] - base[0, 2]) < 0.008, base[:, 2]
    touching = [d["plate_normal_force_N"].get(surface, 0.0) > 0.5 for d in window]
    assert np.mean(touching) > 0.6, [d["plate_normal_force_N"] for d in window][-20:]


def test_task_takes_the_selected_support_and_holds(stack):
    ack = stack.put_task(TASK_A)
    assert ack.ok, ack.document
    surface, seq = ack.result["surface"], ack.result["task_seq"]
    assert len(ack.result["q"]) == 26
    _check_stance_taken(_tracking(stack, seq), surface)
    _check_holding(stack, ack, 2.0)


def test_changed_task_triggers_reselection(stack):
    from ctcs.task import preset

    before = stack.status.latest.status["task_seq"]
    ack = stack.put_task(TASK_B)
    assert ack.ok, ack.document
    seq = ack.result["task_seq"]
    assert seq == before + 1 and ack.result["reselection_s"] > 0
    st = _tracking(stack, seq)
    _check_stance_taken(st, ack.result["surface"])
    assert st["task"]["ee_wrench"] == pytest.approx(list(preset(TASK_B).ee_wrench))
    assert st["reselection_s"]["count"] == 2
    _check_holding(stack, ack, 2.0)


def test_walking_task_walks_along_its_support(stack):
    """A walking task in the stack: reselected, placed, and over 2 s of simulated time the
    twin's ground truth trots along the commanded base velocity without going down."""
    import numpy as np
    from ctcs.task import preset

    task = preset(TASK_WALK)
    ack = stack.put_task(TASK_WALK)
    assert ack.ok, ack.document
    _check_stance_taken(_tracking(stack, ack.result["task_seq"]), ack.result["surface"])
    window = _truth_window(stack, 2.0)
    base = np.array([d["q"][:3] for d in window])
    t = np.array([d["t_s"] for d in window])
    v_req = np.asarray(task.base_velocity_mps)
    along = (base[-1] - base[0]) @ v_req / np.linalg.norm(v_req)
    speed = along / (t[-1] - t[0])
    with _with_stack_log(stack):
        assert base[:, 2].min() > 0.2, base[:, 2].min()            # still up
        assert 0.5 * np.linalg.norm(v_req) < speed < 2.0 * np.linalg.norm(v_req), speed
        st = stack.status.latest.status
        assert st["mode"] == "tracking" and st["task_seq"] == ack.result["task_seq"], st
        # the estimate against the reference walking at the task's velocity (measured 7 mm)
        assert st["tracking"]["base_position_error_m"] < 0.05, st["tracking"]


def test_estop_stops_it(stack):
    rid = uuid.uuid4().hex[:12]
    stack.client.estop("e2e test", request_id=rid)
    ack = stack.acks.wait(lambda r: r.request_id == rid, 30.0)
    assert ack.ok and ack.result["estop"] is True
    st = stack.status.wait_for(lambda s: s["mode"] == "estop", 10.0, "estop").status
    assert st["estop"]["active"] is True
    refused = stack.put_task(TASK_A, timeout_s=30.0)
    assert not refused.ok and refused.code == "estop_latched"
    stack.status.wait_for(
        lambda s: s["watchdog"]["bridges"].get("nero", {}).get("counters", {})
        .get("commands", {}).get("estop", 0) > 0, 10.0, "the arm bridge got the stop")


def test_cutting_the_state_stream_trips_the_watchdogs(stack):
    twin = stack.children()["twin"]
    os.kill(twin, signal.SIGSTOP)
    try:
        st = stack.status.wait_for(
            lambda s: not s["watchdog"]["state_fresh"]
            and s["watchdog"]["bridges"]["go2"]["stale"]
            and s["watchdog"]["bridges"]["nero"]["stale"], 30.0, "watchdogs tripped").status
        go2 = st["watchdog"]["bridges"]["go2"]["counters"]
        assert go2["watchdog_trips"] >= 1 and go2["damping_sent"] > 0
        assert st["watchdog"]["bridges"]["nero"]["counters"]["stop_sent"] > 0
    finally:
        os.kill(twin, signal.SIGCONT)
    stack.status.wait_for(lambda s: s["watchdog"]["state_fresh"], 30.0, "state back")


def test_every_process_exits_cleanly(stack):
    rc, out = stack.stop()
    doc = json.loads(out)
    assert rc == 0, (doc, stack.stderr_tail())
    assert doc["status"] == "ok" and doc["stopped_by"] == "signal"
    names = {c["name"]: c["returncode"] for c in doc["children"]}
    assert names == {"twin": 0, "bridge-go2": 0, "bridge-nero": 0, "controller": 0}
