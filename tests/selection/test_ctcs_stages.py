"""CTCS stages (SPEC §6 steps 3–6) on small problems: R1/R2 anchors, probe, cross-anchor,
shortlist, and the guarantees of the final selection."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ctcs.capability.evaluator import EvalStatus
from ctcs.selection.ctcs import Ctcs, _median_over_present
from ctcs.selection.grouping import dmax_order


def _cfg(evaluator, **kw):
    return dataclasses.replace(evaluator.config.ctcs, **kw)


def _surface_groups(algo, cond, diameter):
    d1 = cond.d1
    sets = []
    for s in np.unique(cond.scene_index[d1]):
        idx = d1[cond.scene_index[d1] == s]
        sets.append((int(s), idx, algo._features(idx)))
    groups = algo._make_groups(sets, diameter, 0)
    return [g for g in groups if len(g.members) >= 3]


def test_anchor_is_the_first_member_passing_r1_and_r2(sticking_run, evaluator):
    cond = sticking_run.condition()
    algo = Ctcs(cond, _cfg(evaluator))
    g = max(_surface_groups(algo, cond, 3.0), key=lambda g: len(g.members))
    order = dmax_order(g.X)[0]
    first, second = int(g.members[order[0]]), int(g.members[order[1]])
    cond.exact(np.array([first, second]))
    assert algo._passes_r1_r2(first) and algo._passes_r1_r2(second)
    # Make the first member fail R1 (a degenerate basis: margin 0 in one directional LP).
    cond.store.margin[first][0, algo.dir_idx[0]] = 0.0
    assert not algo._passes_r1_r2(first)
    algo._find_anchors([g])
    assert g.anchor is not None and g.anchor.index == second
    assert algo.stats.counts["anchor_trials"] == 2


def test_r2_rejects_a_small_reserve(sticking_run, evaluator):
    cond = sticking_run.condition()
    algo = Ctcs(cond, _cfg(evaluator))
    i = int(cond.d1[0])
    cond.exact(np.array([i]))
    assert algo._passes_r1_r2(i)
    k = algo.dir_idx[3]
    cond.store.value[i][0, k] = 0.5 * algo.r_min[k]
    assert not algo._passes_r1_r2(i)


def test_group_without_any_anchor_is_evaluated_exactly(sticking_run, evaluator):
    cond = sticking_run.condition()
    algo = Ctcs(cond, _cfg(evaluator, tau_nd=np.inf))  # no basis is that nondegenerate
    ranked = algo.run()
    assert algo.stats.counts["anchors"] == 0
    assert cond.store.have[cond.d1].all()
    assert cond.exact_evaluations == len(cond.d1)
    ex = sticking_run.run("exhaustive")
    assert int(ranked[0]) == ex.candidate_index


def test_prediction_is_first_order_and_clipped(sticking_run, evaluator):
    cond = sticking_run.condition()
    algo = Ctcs(cond, _cfg(evaluator))
    g = _surface_groups(algo, cond, 3.0)[0]
    algo._find_anchors([g])
    a = g.anchor
    st, val = algo._predict(a, g.members)
    dth = cond.candidates.theta[g.members] - a.theta
    lin = a.value[None] + np.einsum("plk,nk->npl", a.grad, dth)
    opt = a.status == EvalStatus.OPTIMAL
    np.testing.assert_allclose(val[:, opt], np.clip(lin[:, opt], 0.0, None)
                               .clip(None, cond.t_max[None, None, :].repeat(len(a.status), 1)[:, opt]),
                               rtol=0, atol=1e-12)
    assert np.all(val >= 0.0)
    at = int(np.flatnonzero(g.members == a.index)[0])
    np.testing.assert_allclose(val[at][:, algo.dir_idx], a.value[:, algo.dir_idx], atol=1e-12)


def test_probe_catches_a_wrong_prediction(sticking_run, evaluator):
    cond = sticking_run.condition()
    algo = Ctcs(cond, _cfg(evaluator))
    groups = _surface_groups(algo, cond, 3.0)[:4]
    algo._find_anchors(groups)
    groups = [g for g in groups if g.anchor is not None]
    assert groups
    big = {"wrench": 1e9, "reach": 1e9, "mobility": 1e9}
    loose = Ctcs(cond, _cfg(evaluator, eps_pr=big))
    assert all(loose._probe(groups))
    # A wrong anchor (reserves ×5) predicts the farthest member badly: every probe fails.
    for g in groups:
        g.anchor.value = 5.0 * g.anchor.value
    assert not any(algo._probe(groups))
    assert algo.stats.counts["probe_failures"] == len(groups)


def test_probe_failure_regroups_at_half_diameter(sticking_run, evaluator):
    """eps_pr = 0: every probe fails; each failing group is regrouped at Δ/2, probed once more,
    and evaluated exactly when it fails again — the selection equals Exhaustive."""
    zero = {"wrench": 0.0, "reach": 0.0, "mobility": 0.0}
    cond = sticking_run.condition()
    algo = Ctcs(cond, _cfg(evaluator, eps_pr=zero, delta_grp=3.0))
    ranked = algo.run()
    c = algo.stats.counts
    assert c["probe_failures"] >= c["regroups"] > 0
    assert int(ranked[0]) == sticking_run.run("exhaustive").candidate_index


def test_cross_anchor_disagreement_triggers_exact_evaluation(sticking_run, evaluator):
    zero = {"wrench": 0.0, "reach": 0.0, "mobility": 0.0}
    big = {"wrench": 1e9, "reach": 1e9, "mobility": 1e9}
    runs = {}
    for name, eps in (("tight", zero), ("loose", big)):
        cond = sticking_run.condition()
        algo = Ctcs(cond, _cfg(evaluator, eps_x=eps, eps_pr=big, delta_grp=2.0, n_short=1))
        algo.run()
        runs[name] = (cond, algo)
    ct, at = runs["tight"]
    cl, al = runs["loose"]
    assert at.stats.counts["cross_anchor_checks"] > 0
    assert al.stats.counts["cross_anchor_reevaluations"] == 0
    # With ε_× = 0 every checked member whose two predictions differ at all is exact.
    assert at.stats.counts["cross_anchor_reevaluations"] > 0
    # Same anchors and probes in both runs; the extra exact evaluations are the re-evaluations
    # (the one-member shortlist may be among them).
    extra = ct.exact_evaluations - cl.exact_evaluations
    assert 0 <= at.stats.counts["cross_anchor_reevaluations"] - extra <= 1


def test_consensus_is_the_median_over_the_anchors_about_as_near(sticking_run, evaluator):
    """Ĵ of a member still predicted = J of the per-reserve median over every valid anchor on its
    surface within d_own + margin (its own anchor always in), recomputed here member by member;
    with consensus off, the prediction of its own anchor."""
    diameter = 1.6  # a few groups per surface at 24 candidates, so members see several anchors
    margin = 0.5
    runs = {}
    for on in (True, False):
        cond = sticking_run.condition()
        algo = Ctcs(cond, _cfg(evaluator, delta_grp=diameter, n_short=1,
                               consensus_margin=margin if on else None))
        algo.run()
        runs[on] = (cond, algo)
    cond, algo = runs[True]
    d1 = cond.d1
    anchors = [g for g in algo.groups if g.anchor is not None]
    feature = {int(m): g.X[r] for g in algo.groups for r, m in enumerate(g.members)}
    checked = several = 0
    for k, i in enumerate(d1):
        if algo.exact_before_shortlist[k]:
            np.testing.assert_allclose(algo.j_hat[k], cond.objective_of(cond.exact_xi([i]), [i]))
            continue
        s = cond.scene_index[i]
        x = feature[int(i)]
        own = algo.groups[algo.owner[i]].anchor
        d_own = np.linalg.norm(x - feature[own.index])
        preds = []
        for g in anchors:
            if g.surface == s and np.linalg.norm(x - feature[g.anchor.index]) <= d_own + margin:
                preds.append(algo._predict(g.anchor, np.array([i]))[1][0])
        val = np.median(np.array(preds), axis=0)[None]
        st = algo.pred_status[[i]]
        np.testing.assert_allclose(algo.j_hat[k],
                                   cond.objective_of(cond.capabilities_of(st, val), [i])[0],
                                   rtol=0, atol=1e-9)
        checked += 1
        several += len(preds) > 1
    assert checked > 0 and several > 0
    cond0, algo0 = runs[False]
    for k, i in enumerate(d1):
        if not algo0.exact_before_shortlist[k]:
            g = algo0.groups[algo0.owner[i]]
            st, val = algo0._predict(g.anchor, np.array([i]))
            np.testing.assert_allclose(
                algo0.j_hat[k], cond0.objective_of(cond0.capabilities_of(st, val), [i])[0],
                rtol=0, atol=1e-9)


def test_median_over_present_equals_nanmedian():
    rng = np.random.default_rng(0)
    for _ in range(200):
        n, A = int(rng.integers(1, 8)), int(rng.integers(1, 9))
        V = rng.normal(size=(n, A, 2, 3))
        present = rng.random((n, A)) < 0.5
        present[np.arange(n), rng.integers(0, A, n)] = True
        ref = np.nanmedian(np.where(present[:, :, None, None], V, np.nan), axis=1)
        np.testing.assert_allclose(_median_over_present(V, present), ref, rtol=0, atol=1e-15)


def test_shortlist_covering_d1_equals_exhaustive(walking_run, evaluator):
    cond = walking_run.condition()
    algo = Ctcs(cond, _cfg(evaluator, n_short=10**6))
    ranked = algo.run()
    ex = walking_run.run("exhaustive")
    assert int(ranked[0]) == ex.candidate_index
    assert cond.store.have[cond.d1].all()


@pytest.mark.parametrize("method", ["ctcs", "ctcs-nv", "ctcs-sa", "exhaustive"])
def test_selection_is_exact_and_certified(sticking_run, evaluator, method):
    res = sticking_run.run(method)
    assert res.certified
    i = res.candidate_index
    # exact capabilities: an independent re-evaluation of the selected q gives the same ξ
    e = evaluator.evaluate(sticking_run.task, res.q[None], np.array([
        evaluator.scene.names.index(res.surface)]))
    assert e.certified[0]  # T1 in every phase
    assert np.all(e.status[0, :, 0] == EvalStatus.OPTIMAL)
    xi = e.capabilities().xi[0]
    assert res.capabilities["wrench"] == pytest.approx(xi[0], rel=1e-9)
    assert res.capabilities["reach"] == pytest.approx(xi[1], rel=1e-9)
    np.testing.assert_array_equal(res.q, sticking_run.candidates.q[i])
    # C1: the plate point lies on the selected surface, inside its region
    from ctcs.model import load_robot
    import pinocchio as pin

    robot = load_robot()
    s = evaluator.scene.surface(res.surface)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, res.q)
    p_c = data.oMf[robot.frame_id(s.robot_point)].translation
    assert abs(s.signed_distance_m(p_c)) <= 1e-9 and s.contains(p_c)


def test_walking_selection_checks_both_trot_phases(walking_run, evaluator):
    res = walking_run.run("ctcs")
    assert res.certified
    e = evaluator.evaluate(walking_run.task, res.q[None], np.array([
        evaluator.scene.names.index(res.surface)]))
    assert e.status.shape[1] == 2 and np.all(e.status[0, :, 0] == EvalStatus.OPTIMAL)
    assert res.capabilities["mobility"] == pytest.approx(e.capabilities().xi[0][2], rel=1e-9)


@pytest.mark.parametrize("value, ok", [("0.25", 0.25), ("null", None), ("-0.1", False),
                                       (".nan", False), ("abc", False)])
def test_consensus_margin_is_checked_when_the_config_loads(tmp_path, value, ok):
    from ctcs.config import ConfigError, load_config
    from ctcs.paths import configs_dir
    text = (configs_dir() / "ctcs.yaml").read_text()
    line = next(l for l in text.splitlines() if l.strip().startswith("consensus_margin:"))
    p = tmp_path / "ctcs.yaml"
    p.write_text(text.replace(line, f"  consensus_margin: {value}"))
    if ok is False:
        with pytest.raises(ConfigError, match="consensus_margin"):
            load_config(p)
    else:
        assert load_config(p).ctcs.consensus_margin == ok
