"""Presets and scenarios are data, validated on load with errors that name the field."""

from __future__ import annotations

import dataclasses

import pytest

from agents.config import ControllerConfig, load_preset
from support.typed_toml import ConfigError
from world.scenario import load_scenario


def test_bad_configuration_is_rejected_naming_the_field():
    with pytest.raises(ConfigError, match=r"run\.robots"):
        load_scenario(None, {"run.robots": 0})
    with pytest.raises(ConfigError, match=r"channel\.loss"):
        load_scenario(None, {"channel.loss": 1.5})
    with pytest.raises(ConfigError, match="chanel"):
        load_scenario(None, {"chanel.loss": 0.1})
    with pytest.raises(ConfigError, match=r"stimulus\.robots"):
        load_scenario(None, {"stimulus.robots": [0, 99]})
    with pytest.raises(ConfigError, match=r"stimulus\.t_off"):
        load_scenario(None, {"stimulus.t_off": 1.0})
    with pytest.raises(ConfigError, match=r"pairing\.term"):
        load_preset("paper", {"pairing.term": "hug"})
    with pytest.raises(ConfigError, match="not one of"):
        load_preset("nonexistent")
    assert isinstance(load_preset("paper"), ControllerConfig)


def test_scenario_files_are_validated_with_the_file_named(tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text("[run]\nrobots = 'ten'\n")
    with pytest.raises(ConfigError, match=r"s\.toml: run\.robots"):
        load_scenario(bad)
    bad.write_text("[run\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(bad)


def test_the_announced_preset_is_calibrated_plus_exactly_its_four_changes():
    def flat(cfg):
        return {f"{sec}.{k}": v for sec in ("weights", "force", "pairing", "motion", "perception")
                for k, v in dataclasses.asdict(getattr(cfg, sec)).items()}  # fmt: skip

    cal, ann = flat(load_preset("calibrated")), flat(load_preset("announced"))
    assert {k: ann[k] for k in ann if ann[k] != cal[k]} == {
        "weights.alpha": 8.0, "pairing.announce_stimulus": True, "pairing.stimulated_leads": True,
        "pairing.announce_recruit": 1.2,
    }  # fmt: skip


def test_a_preset_file_can_start_from_a_named_preset_and_a_bad_base_is_named(tmp_path):
    mine = tmp_path / "mine.toml"
    mine.write_text('base = "calibrated"\nname = "mine"\n[motion]\nv_max = 0.02\n')
    cfg, cal = load_preset(str(mine)), load_preset("calibrated")
    assert cfg.name == "mine" and cfg.motion.v_max == 0.02
    assert cfg.pairing == cal.pairing and cfg.weights == cal.weights and cfg.motion.k_w == cal.motion.k_w
    for base in ('"nonexistent"', "3", '"' + str(mine) + '"'):
        mine.write_text(f"base = {base}\n")
        with pytest.raises(ConfigError, match=r"mine\.toml: base: expected a preset name"):
            load_preset(str(mine))
    mine.write_text('base = "calibrated"\n[motion]\nv_max = "fast"\n')
    with pytest.raises(ConfigError, match=r"mine\.toml: motion\.v_max"):
        load_preset(str(mine))


def test_more_robots_keep_the_papers_density_unless_the_scenario_sets_a_square():
    from world.scenario import paper_square
    from world.sim import World

    assert load_scenario(None, {}).square_m == 0.5
    assert load_scenario(None, {"run.robots": 40}).square_m == pytest.approx(1.0)
    assert load_scenario(None, {"run.robots": 40, "init.square_m": 0.7}).square_m == 0.7
    assert paper_square(1000) == pytest.approx(0.5 * 10)
    World(load_scenario(None, {"run.robots": 100}))  # places 100 robots in the grown square
    with pytest.raises(ConfigError, match=r"init\.square_m: cannot place 100 robots"):
        World(load_scenario(None, {"run.robots": 100, "init.square_m": 0.3}))
