"""Presets and scenarios are data, validated on load with errors that name the field."""

from __future__ import annotations

import dataclasses

import pytest

from swarmsplit.agents.config import ControllerConfig, load_preset
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.world.scenario import load_scenario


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


def test_the_announced_preset_is_hand_tuned_plus_exactly_its_four_changes():
    def flat(cfg):
        return {
            f"{sec}.{k}": v
            for sec in ("weights", "force", "pairing", "motion", "perception")
            for k, v in dataclasses.asdict(getattr(cfg, sec)).items()
        }

    cal, ann = flat(load_preset("hand_tuned")), flat(load_preset("announced"))
    assert {k: ann[k] for k in ann if ann[k] != cal[k]} == {
        "weights.alpha": 8.0,
        "pairing.announce_stimulus": True,
        "pairing.stimulated_leads": True,
        "pairing.announce_recruit": 1.2,
    }


def test_robust_and_robust_epuck_are_the_old_robust_changed_only_in_fields_of_their_searches():
    import tomllib
    from pathlib import Path

    def flat(cfg):
        return {
            f"{sec}.{k}": v
            for sec in ("weights", "force", "pairing", "motion", "perception")
            for k, v in dataclasses.asdict(getattr(cfg, sec)).items()
        }

    # the searches ran around `robust` as it was, announced with k_w 3 and a control filter of 0.2
    root = Path(__file__).resolve().parents[2] / "studies/search"
    old = flat(load_preset("announced", {"motion.k_w": 3.0, "motion.control_filter": 0.2}))
    # and the fields no search drew, set since by rules of their own (studies/ablate/robust_flock_memory/ and
    # studies/ablate/robust_alignment_near/, their READMEs)
    by_rule = {
        "robust": {
            "perception.flock_memory_ticks",
            "weights.alignment_m",
            "weights.alignment_at_least",
            "pairing.hold_after_s",
        }
    }
    for search, preset in (("robust_both", "robust"), ("robust_epuck", str(root / "robust_epuck/best.toml"))):
        space = tomllib.loads((root / search / "space.toml").read_text())["params"]
        searched = {k.removeprefix("controller.") for k in space}
        new = flat(load_preset(preset))
        assert {k for k in new if new[k] != old[k]} <= searched | by_rule.get(preset, set()), search
        assert not any(k.startswith(("pairing.announce", "pairing.stimulated")) for k in searched)  # never beyond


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


def _sections(cls):
    import typing

    for name, kind in typing.get_type_hints(cls).items():
        yield name, kind
        if dataclasses.is_dataclass(kind):
            yield from ((f"{name}.{f}", k) for f, k in _sections(kind))


@pytest.mark.parametrize("cls", ["swarmsplit.agents.config:ControllerConfig", "swarmsplit.world.scenario:Scenario"])
def test_no_field_has_a_default_but_unset_so_the_paper_files_are_the_one_owner_of_every_value(cls):
    import importlib
    import typing

    module, _, name = cls.partition(":")
    top = getattr(importlib.import_module(module), name)
    kinds = [top] + [k for _, k in _sections(top) if dataclasses.is_dataclass(k)]
    defaults = [
        f"{k.__name__}.{f.name} = {f.default!r}"
        for k in kinds
        for f in dataclasses.fields(k)
        if f.default_factory is not dataclasses.MISSING or f.default not in (dataclasses.MISSING, None)
    ]
    assert defaults == []
    unset_ok = [
        f"{k.__name__}.{f.name}"
        for k in kinds
        for f in dataclasses.fields(k)
        if f.default is None and type(None) not in typing.get_args(typing.get_type_hints(k)[f.name])
    ]
    assert unset_ok == []  # only a field that may be None ("unset") defaults to it


def test_a_file_without_a_base_lays_over_the_paper_and_is_named_after_itself(tmp_path):
    mine = tmp_path / "slow.toml"
    mine.write_text("[motion]\nv_max = 0.02\n")
    cfg, paper = load_preset(str(mine)), load_preset("paper")
    assert cfg.name == "slow" and cfg.motion.v_max == 0.02 and cfg.pairing == paper.pairing
    (tmp_path / "s.toml").write_text("[run]\nrobots = 4\n")
    sc = load_scenario(tmp_path / "s.toml")
    assert sc.name == "s" and sc.run.robots == 4 and sc.channel == load_scenario("paper").channel


def test_a_missing_field_is_an_error_naming_it(tmp_path):
    from swarmsplit.runtime.typed_toml import from_dict

    with pytest.raises(ConfigError, match=r"missing field\(s\) \['motion\.k_w'\]"):
        from_dict(
            ControllerConfig,
            load_preset("paper").to_dict() | {"motion": {"v_max": 0.01, "w_max": 6.0, "control_filter": 1.0}},
        )


def test_more_robots_keep_the_papers_density_unless_the_scenario_sets_a_square():
    from swarmsplit.world.scenario import paper_square
    from swarmsplit.world.sim import World

    assert load_scenario(None, {}).square_m == 0.5
    assert load_scenario(None, {"run.robots": 40}).square_m == pytest.approx(1.0)
    assert load_scenario(None, {"run.robots": 40, "init.square_m": 0.7}).square_m == 0.7
    assert paper_square(1000) == pytest.approx(0.5 * 10)
    World(load_scenario(None, {"run.robots": 100}))  # places 100 robots in the grown square
    with pytest.raises(ConfigError, match=r"init\.square_m: cannot place 100 robots"):
        World(load_scenario(None, {"run.robots": 100, "init.square_m": 0.3}))


def test_a_folded_preset_says_where_it_went():
    with pytest.raises(ConfigError, match=r"preset 'robust_epuck': folded into robust.*robust_epuck/best\.toml"):
        load_preset("robust_epuck")
