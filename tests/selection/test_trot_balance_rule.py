"""The trot-balance selection rule (configs ``ctcs.trot_balance``, ``select(trot_balance=)``):
walking selections keep the best exact candidate whose trot phases balance over a cycle."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from ctcs.capability.trot import trot_balance
from ctcs.config import ConfigError, default_config, load_config
from ctcs.selection import select
from ctcs.task import preset

PER_SURFACE = 60


def test_the_rule_skips_an_unbalanced_optimum(evaluator):
    """walking/12/60 (60 N pulling the tool back, up and away from the support): Exhaustive's
    optimum (on the wall) cannot balance its trot phases; with the rule, the next candidates in
    J order are checked and a balanced one, of lower J, is selected."""
    task = preset("paper/walking/12/60")
    names = evaluator.scene.names
    off = select(task, evaluator.scene, "exhaustive", PER_SURFACE, 0, evaluator=evaluator,
                 trot_balance=False)
    on = select(task, evaluator.scene, "exhaustive", PER_SURFACE, 0, evaluator=evaluator,
                trot_balance=True)
    assert off.certified and on.certified
    assert not trot_balance(evaluator, task, off.q, names.index(off.surface)).feasible
    assert trot_balance(evaluator, task, on.q, names.index(on.surface)).feasible
    assert on.objective < off.objective
    assert on.counts["trot_balance_checks"] >= 2 and "trot_balance_checks" not in off.counts


def test_no_balanced_candidate_is_no_certified_selection(evaluator):
    task = preset("paper/walking/5/60")
    res = select(task, evaluator.scene, "exhaustive", PER_SURFACE, 0, evaluator=evaluator,
                 trot_balance=True)
    assert not res.certified and res.status.value == "no_certified_candidate"
    assert res.counts["trot_balance_checks"] >= 1


def test_sticking_is_unaffected(evaluator):
    task = preset("paper/sticking/8/60")
    a = select(task, evaluator.scene, "ctcs", 24, 0, evaluator=evaluator, trot_balance=True)
    b = select(task, evaluator.scene, "ctcs", 24, 0, evaluator=evaluator, trot_balance=False)
    assert a.candidate_index == b.candidate_index and a.objective == b.objective
    assert "trot_balance_checks" not in a.counts


def test_the_config_key_is_a_boolean(tmp_path):
    assert default_config().ctcs.trot_balance is False  # SPEC §6 as written, by default
    raw = yaml.safe_load(Path(default_config().source_path).read_text())
    raw["ctcs"]["trot_balance"] = "yes"
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="ctcs.trot_balance"):
        load_config(p)


def test_ctcs_select_takes_the_rule_from_the_command_line(cli_json):
    args = ("--preset", "paper/walking/8/60", "--method", "exhaustive",
            "--candidates-per-surface", str(PER_SURFACE))
    on = cli_json("select", *args, "--trot-balance")
    off = cli_json("select", *args, "--no-trot-balance")
    default = cli_json("select", *args)
    assert on["counts"]["trot_balance_checks"] >= 2 and "trot_balance" in on["timings_s"]
    assert "trot_balance_checks" not in off["counts"] and "trot_balance_checks" not in default["counts"]
    # the same selection without the rule (exact values agree to ~1e-13: two evaluation threads)
    assert off["candidate"]["index"] == default["candidate"]["index"]
    assert off["objective"] == pytest.approx(default["objective"], rel=1e-12)
    assert on["objective"] < off["objective"]
