"""``ctcs evaluate --json`` (SPEC §10): typed per-candidate results that agree with the maths.

Checked on a condition where the physics gives both outcomes (direction 2, +y, at 50 N in
sticking mode: the sample of a few candidates per surface holds some that cannot sustain it):
certified ⇔ T1 in every phase; a candidate that is not T1 carries its T1 status and no
number for what was not computed (null, never a silent zero); ρ per phase rebuilt from the
reported reserves with SPEC §5's formula; ξ the minimum over phases; J only when certified.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ctcs.capability import EvalStatus, ExactEvaluator
from ctcs.candidates import generate_candidates
from ctcs.cli.main import main
from ctcs.model import load_robot
from ctcs.scene import load_scene
from ctcs.task import preset

PRESET = "paper/sticking/2/50"
SAMPLE = 27


@pytest.fixture(scope="module")
def doc(cli_json) -> dict:
    return cli_json("evaluate", "--preset", PRESET, "--sample", str(SAMPLE))


def _rho(reserves: dict[str, float], prefix: str, axes: int) -> float:
    r = [min(reserves[f"{prefix}{j}+"], reserves[f"{prefix}{j}-"]) for j in range(axes)]
    if min(r) <= 0.0:
        return 0.0
    return sum(x ** -2 for x in r) ** -0.5


def test_a_mix_of_certified_and_not(doc):
    assert doc["count"] == SAMPLE == len(doc["candidates"])
    n_cert = sum(c["certified"] for c in doc["candidates"])
    assert n_cert == doc["certified"]
    assert 0 < n_cert < SAMPLE, "the condition was chosen to give both outcomes"
    assert doc["lp_solves"] > SAMPLE


def test_each_candidate_is_typed_and_consistent(doc):
    for c in doc["candidates"]:
        phases = c["phases"]
        assert c["certified"] == all(ph["t1"] is True for ph in phases)
        for ph in phases:
            st = ph["lp_status"]
            assert st["T1"] in ("optimal", "infeasible", "infeasible_at_assembly",
                                "invalid_data", "iteration_limit", "not_evaluated")
            assert (ph["t1"] is True) == (st["T1"] == "optimal")
            for label, value in ph["reserves"].items():
                if st[label] == "not_evaluated":
                    assert value is None
                else:
                    assert st[label] in ("optimal", "capped", "infeasible", "iteration_limit")
                    assert math.isfinite(value) and value >= 0.0
            if ph["t1"] is not True:
                assert all(st[k] == "not_evaluated" for k in st if k != "T1")
                assert ph["rho"] == {"wrench": None, "reach": None, "mobility": None}
        if c["certified"]:
            assert c["objective"] is not None and math.isfinite(c["objective"])
            for k in ("wrench", "reach"):
                assert c["xi"][k] == pytest.approx(min(ph["rho"][k] for ph in phases), rel=1e-12)
            assert c["xi"]["mobility"] is None   # sticking mode
        else:
            assert c["objective"] is None and c["xi"] == {"wrench": None, "reach": None,
                                                         "mobility": None}


def test_rho_is_rebuilt_from_the_reported_reserves(doc):
    checked = 0
    for c in doc["candidates"]:
        for ph in c["phases"]:
            if ph["t1"] is True:
                assert ph["rho"]["wrench"] == pytest.approx(_rho(ph["reserves"], "wrench", 6),
                                                            rel=1e-9, abs=1e-12)
                assert ph["rho"]["reach"] == pytest.approx(_rho(ph["reserves"], "reach", 3),
                                                           rel=1e-9, abs=1e-12)
                checked += 1
    assert checked > 0


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return a == pytest.approx(b, rel=1e-9, abs=1e-12)
    return a == b


def test_the_sample_is_reproducible(doc, cli_json):
    """Same seed → the same candidates, statuses and (to rounding: the two worker threads
    warm-start the LPs in a different order from run to run) the same numbers."""
    again = cli_json("evaluate", "--preset", PRESET, "--sample", str(SAMPLE))
    assert _same(again["candidates"], doc["candidates"])


def test_bad_sample_is_a_one_line_error(capsys):
    assert main(["evaluate", "--preset", PRESET]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "exactly one of --candidates" in err


def test_given_candidates_are_checked_before_they_are_evaluated(tmp_path, cli_json):
    """--candidates FILE.npz: a configuration that is not a candidate (here off the plane by
    1 cm, or with its tool moved off p_e^d) is reported as such, not certified and with no
    LP evaluated; the others get exactly what the evaluator gives them."""
    task = preset(PRESET)
    cands = generate_candidates(task, per_surface=2, seed=1)
    off_plane = cands.q[0].copy()
    surf0 = cands.surface_index[0]
    scene = load_scene()
    off_plane[0:3] += 0.01 * scene.surface(cands.surface_names[surf0]).normal
    tool_moved = cands.q[1].copy()
    tool_moved[load_robot().q_index("nero_joint1")] += 0.05
    q = np.vstack([cands.q, off_plane, tool_moved])
    sidx = np.concatenate([cands.surface_index, cands.surface_index[:2]])
    path = tmp_path / "given.npz"
    np.savez(path, surface_names=np.array(cands.surface_names), surface_index=sidx, q=q)

    doc = cli_json("evaluate", "--preset", PRESET, "--candidates", str(path))
    n = len(cands)
    assert doc["count"] == n + 2 and doc["not_candidates"] == 2
    assert [c["candidate_status"] for c in doc["candidates"][n:]] == ["c1_plane", "arm_ik"]
    for c in doc["candidates"][n:]:
        assert c["certified"] is False and c["objective"] is None
        assert c["xi"] == {"wrench": None, "reach": None, "mobility": None}
        for ph in c["phases"]:
            assert ph["t1"] is None
            assert set(ph["lp_status"].values()) == {"not_evaluated"}
            assert all(v is None for v in ph["reserves"].values())

    ev = ExactEvaluator()
    direct = ev.evaluate(task, cands.q, cands.scene_index(ev.scene.names))
    assert doc["certified"] == int(direct.certified.sum())
    labels = [s.label for s in direct.specs]
    for i, c in enumerate(doc["candidates"][:n]):
        assert c["candidate_status"] == "accepted"
        assert c["certified"] == bool(direct.certified[i])
        for p, ph in enumerate(c["phases"]):
            for l, label in enumerate(labels):
                assert ph["lp_status"][label] == EvalStatus(int(direct.status[i, p, l])).name.lower()
                if l and direct.status[i, p, l] != EvalStatus.NOT_EVALUATED:
                    assert ph["reserves"][label] == pytest.approx(float(direct.value[i, p, l]),
                                                                  rel=1e-9, abs=1e-9)


def test_a_non_unit_quaternion_in_given_candidates_is_a_one_line_error(tmp_path, capsys):
    task = preset(PRESET)
    cands = generate_candidates(task, per_surface=1, seed=1)
    q = cands.q.copy()
    q[2, 3:7] *= 2.0
    path = tmp_path / "bad.npz"
    np.savez(path, surface_names=np.array(cands.surface_names), surface_index=cands.surface_index,
             q=q)
    assert main(["evaluate", "--preset", PRESET, "--candidates", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not unit" in err and "[2]" in err
