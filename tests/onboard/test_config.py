"""configs/onboard.yaml: the shipped file loads; each bad value is refused naming its key."""

from __future__ import annotations

import pytest
import yaml

from ctcs.onboard.config import OnboardConfigError, load_onboard_config
from ctcs.paths import configs_dir


def _raw() -> dict:
    return yaml.safe_load((configs_dir() / "onboard.yaml").read_text())


def test_shipped_config_loads():
    cfg = load_onboard_config()
    assert cfg.controller.selection.nice == 10
    assert cfg.controller.support_plane == "observed"
    assert cfg.controller.arm_state == "commanded"
    assert cfg.up.twin_go2_lost_command_s is None       # the twin firmware's own 50 ms
    assert cfg.up.twin_pace == "commands"
    assert cfg.go2_bridge["stale_after_s"] == pytest.approx(0.05)
    assert cfg.controller.approach_offset_max_m > 0 and cfg.controller.approach_support_gap_max_m > 0


def test_approach_limits_may_be_switched_off(tmp_path):
    raw = _raw()
    raw["controller"]["approach_offset_max_m"] = None
    f = tmp_path / "onboard.yaml"
    f.write_text(yaml.safe_dump(raw))
    c = load_onboard_config(f).controller
    assert c.approach_offset_max_m is None and c.approach_support_gap_max_m is not None


def test_twin_watchdog_override(tmp_path):
    raw = _raw()
    raw["up"]["twin_go2_lost_command_s"] = 0.5
    f = tmp_path / "onboard.yaml"
    f.write_text(yaml.safe_dump(raw))
    assert load_onboard_config(f).up.twin_go2_lost_command_s == pytest.approx(0.5)


@pytest.mark.parametrize("path, value, match", [
    (("controller", "selection", "nice"), 25, "nice"),
    (("controller", "selection", "nice"), -1, "nice"),
    (("up", "twin_go2_lost_command_s"), -0.1, "twin_go2_lost_command_s"),
    (("up", "twin_go2_lost_command_s"), "soon", "twin_go2_lost_command_s"),
    (("up", "twin_pace"), "sometimes", "twin_pace"),
    (("controller", "support_plane"), "ceiling", "support_plane"),
    (("controller", "approach_offset_max_m"), -0.1, "approach_offset_max_m"),
    (("controller", "approach_support_gap_max_m"), "near", "approach_support_gap_max_m"),
    (("controller", "arm_state"), "guessed", "arm_state"),
    (("controller", "status_period_s"), 0.5, "10 Hz"),
    (("schema",), "ctcs.onboard/9", "schema"),
    (("up", "bogus_key"), 1.0, "bogus_key"),
])
def test_bad_values_name_their_key(tmp_path, path, value, match):
    raw = _raw()
    node = raw
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    f = tmp_path / "onboard.yaml"
    f.write_text(yaml.safe_dump(raw))
    with pytest.raises(OnboardConfigError, match=match):
        load_onboard_config(f)


def test_missing_key_is_named(tmp_path):
    raw = _raw()
    del raw["controller"]["selection"]["nice"]
    f = tmp_path / "onboard.yaml"
    f.write_text(yaml.safe_dump(raw))
    with pytest.raises(OnboardConfigError, match="nice"):
        load_onboard_config(f)


def test_with_watchdogs_sets_every_limit(tmp_path):
    from ctcs.onboard.config import WATCHDOG_KEYS, with_watchdogs

    out = with_watchdogs(None, 0.7, tmp_path / "relaxed.yaml")
    raw = yaml.safe_load(out.read_text())
    for keys in WATCHDOG_KEYS:
        node = raw
        for k in keys:
            node = node[k]
        assert node == pytest.approx(0.7), keys
    cfg = load_onboard_config(out)
    assert cfg.up.twin_go2_lost_command_s == pytest.approx(0.7)
    assert cfg.controller.state_timeout_s == pytest.approx(0.7)
    # everything else as shipped
    assert cfg.controller.selection == load_onboard_config().controller.selection
    for bad in (0.0, -1.0, float("nan"), "1"):
        with pytest.raises(OnboardConfigError, match="watchdog"):
            with_watchdogs(None, bad, tmp_path / "bad.yaml")
