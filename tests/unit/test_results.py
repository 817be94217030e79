"""The headline results: the plan validated field by field, the table and the rates read from aggregate.csv
files exactly as the sweeps write them, and the committed table in docs/results.md the one the committed
studies give."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.studies import results as res

ROOT = Path(__file__).resolve().parents[2]

PLAN = """
seeds = 10
seed_start = 500
rates_column = "t_on 40 s"

[[study]]
name = "p40"
controller = "pairing"
column = "t_on 40 s"
grid = {preset = ["paper", "robust"], scenario = ["paper", "real_board"]}

[[study]]
name = "f40"
controller = "flocking"
column = "t_on 40 s"
grid = {preset = ["robust"], scenario = ["paper"]}
"""


def _aggregate(path: Path, rows: list[dict]) -> None:
    path.mkdir(parents=True)
    with (path / "aggregate.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _row(preset: str, scenario: str, splits: int, runs: int = 10) -> dict:
    from swarmsplit.tools.studies.sweep import wilson

    lo, hi = wilson(splits, runs)
    return {
        "preset": preset,
        "scenario": scenario,
        "runs": runs,
        "splits": splits,
        "ci95_low": lo,
        "ci95_high": hi,
        "failures": f"{runs - splits} a lone robot" if splits < runs else "-",
    }


def test_table_and_rates_from_aggregates(tmp_path: Path) -> None:
    (tmp_path / "plan.toml").write_text(PLAN)
    plan = res.load_plan(tmp_path / "plan.toml")
    rows = [
        _row("paper", "paper", 0),
        _row("robust", "paper", 10),
        _row("paper", "real_board", 1),
        _row("robust", "real_board", 9),
    ]
    _aggregate(tmp_path / "p40", rows)
    table = res.table(plan, tmp_path).splitlines()
    assert table[0] == "| preset | controller | `paper`, t_on 40 s | `real_board`, t_on 40 s |"
    assert table[2] == "| `paper` | pairing | 0% [0%, 28%] | 10% [2%, 40%] |"
    assert table[3] == "| `robust` | pairing | 100% [72%, 100%] | 90% [60%, 98%] |"
    # planned but not run yet, and not planned at all, are told apart
    assert table[4] == "| `robust` | flocking | not run |  |"
    rates = res.rates(plan, tmp_path, "abc1234")["rates"]
    assert rates["real_board"]["default"]["robust"] == {
        "splits": 9,
        "runs": 10,
        "wilson95": pytest.approx([0.596, 0.982], abs=1e-3),
        "failures": "1 a lone robot",
        "seeds": [500, 509],
        "commit": "abc1234",
    }
    assert "flocking" not in json.dumps(rates)  # a run quotes its own controller's rate: the paper's


@pytest.mark.parametrize(
    ("change", "names"),
    [
        (("seeds = 10", "seeds = 0"), "seeds"),
        (('controller = "flocking"', 'controller = "boids"'), "study[1].controller"),
        (('grid = {preset = ["robust"], scenario = ["paper"]}', 'grid = {"channel.loss" = [0.1]}'), "study[1].grid"),
        (('column = "t_on 40 s"\ngrid = {preset = ["robust"]', 'grid = {preset = ["robust"]'), "'column'"),
        (('name = "f40"', 'name = "p40"'), "names repeat"),
        (('rates_column = "t_on 40 s"', 'rates_column = "t_on 40 s"\nclaims_study = ["p40", "p41"]'), "claims_study"),
        (('rates_column = "t_on 40 s"', 'rates_column = "t_on 40 s"\nclaims_study = 3'), "claims_study"),
        (('name = "f40"', 'name = "f40"\nseed_start = "late"'), "study[1].seed_start"),
        (('name = "f40"', 'name = "f40"\nseeds = 0'), "study[1].seeds"),
        (('name = "f40"', 'name = "f40"\nblock = "robust"'), "study[1].block"),
        (("seeds = 10", "seeds = 10\nblocks = {robust = -1}"), "blocks"),
    ],
)
def test_bad_plan_names_the_field(tmp_path: Path, change: tuple[str, str], names: str) -> None:
    assert change[0] in PLAN
    (tmp_path / "plan.toml").write_text(PLAN.replace(*change))
    with pytest.raises(ConfigError, match=names.replace("[", r"\[").replace("]", r"\]")):
        res.load_plan(tmp_path / "plan.toml")


def test_a_study_naming_a_block_reads_that_block_and_not_a_seed_start_as_well(tmp_path: Path) -> None:
    plan = PLAN.replace("seeds = 10", "seeds = 10\nblocks = {robust = 1300}")
    (tmp_path / "plan.toml").write_text(plan.replace('name = "f40"', 'name = "f40"\nblock = "robust"'))
    assert [s.seed_start for s in res.load_plan(tmp_path / "plan.toml").studies] == [500, 1300]
    (tmp_path / "plan.toml").write_text(plan.replace('name = "f40"', 'name = "f40"\nblock = "robust"\nseed_start = 3'))
    with pytest.raises(ConfigError, match=r"study\[1\]: block and seed_start both given"):
        res.load_plan(tmp_path / "plan.toml")


def test_the_committed_results_are_the_committed_studies() -> None:
    """tools/experiment/rates.json is what the committed aggregate.csv files give: a study rerun without
    `--write`, or a rate edited by hand, fails here (the page's table: the test of the pages' blocks)."""
    plan = res.load_plan(ROOT / "studies/results/plan.toml")
    out = ROOT / "studies/results"
    committed = json.loads(res.RATES.read_text())["rates"]
    fresh = res.rates(plan, out, "")["rates"]
    for scenario, by_cond in fresh.items():
        for preset, rate in by_cond["default"].items():
            got = {k: v for k, v in committed[scenario]["default"][preset].items() if k != "commit"}
            assert got == {k: v for k, v in rate.items() if k != "commit"}, (scenario, preset)


def _run_row(preset: str, split: bool | None = None, **checks: bool) -> dict:
    """A results.csv row whose checks pass but those given False; its verdicts as the headline and the strict
    criterion give them (world/metrics.py: HEADLINE, STRICT)."""
    from swarmsplit.world.metrics import HEADLINE, STRICT

    every = {f"check_{k}": checks.get(f"check_{k}", True) for k in (*HEADLINE, *STRICT)}
    headline = all(every[f"check_{k}"] for k in HEADLINE)
    return {
        "preset": preset,
        "scenario": "paper",
        "split": headline if split is None else split,
        "split_strict": headline and all(every[f"check_{k}"] for k in STRICT),
        **every,
        "min_group_polarization": 0.95,
        "final_heading_separation_deg": 40.0,
        "mean_abs_omega_final": 0.05,
        "polarization_at_stimulus": 0.99,
        "final_group_sizes": "6-4",
        "split_time_s": 50.0 if (headline if split is None else split) else "",
        "min_group_polarization_window": 0.93,
        "max_robot_abs_omega_final": 0.08,
    }


def test_the_runs_each_change_of_the_criterion_moves_are_counted(tmp_path: Path) -> None:
    (tmp_path / "plan.toml").write_text(PLAN)
    plan = res.load_plan(tmp_path / "plan.toml")
    rows = [
        _run_row("robust"),  # split by both
        _run_row("robust", check_split_during_stimulus=False),  # the headline's, not the older criterion's
        _run_row("robust", check_groups_moving_apart=False, check_split_during_stimulus=False),
        _run_row("robust", check_subgroups_formed_by_t_off=False),  # the older criterion's, not the headline's
        _run_row("robust", check_omega_settled=False),  # neither
    ]
    (tmp_path / "p40").mkdir()
    with (tmp_path / "p40" / "results.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    table = {
        ln.split(" | ")[0].lstrip("| "): ln.split(" | ")[1].rstrip(" |")
        for ln in res.criterion_changes(plan, tmp_path).splitlines()[2:]
    }
    got = {k.split(" (")[0].split(":")[0]: v for k, v in table.items()}
    assert table["runs"] == "5" and table["split by the paper's four claims (the headline)"] == "3"
    assert got["split by the criterion before it"] == "2"
    assert got["split by both the headline and the stricter checks"] == "1"
    assert got["moved in by dropping the stricter checks"] == "2"
    assert table["of the headline splits, failing: the stimulated robots apart for good before t_off"] == "2"
    assert table["of the headline splits, failing: the groups' centroids moving apart"] == "1"
    assert got["moved out by the headings apart at t_off"] == "1"
    claims = res.claims_table(plan, tmp_path, "p40")
    assert "| splits into two subgroups (runs) | 3/5 |" in claims and "6-4 (5)" in claims
    assert res.claims_table(plan, tmp_path, ["p40"]) == claims  # a list of studies, their runs pooled by preset
    assert res.claims_table(plan, tmp_path, ["p40", "p41"]) == "(p41 not run)"


def test_the_searched_preset_is_the_trial_the_results_say_it_is() -> None:
    """Each searched preset holds, field by field, the values of its search's trial the plan names (each
    search's table in docs/results.md is its committed trials.csv's: the test of the pages' blocks)."""
    from swarmsplit.agents.config import load_preset
    from swarmsplit.runtime.typed_toml import to_dict

    plan = res.load_plan(ROOT / "studies/results/plan.toml")
    assert plan.searches
    for search in plan.searches:
        if search.preset is not None:
            trial = res.chosen_trial(search, res.read_trials(search, ROOT))
            preset, paper = to_dict(load_preset(search.preset)), to_dict(load_preset("paper"))
            assert set(search.reverted) | set(dict(search.changed)) <= set(trial["values"]), search
            for key, value in trial["values"].items():
                table, field = key.removeprefix("controller.").split(".")
                want = paper[table][field] if key in search.reverted else dict(search.changed).get(key, value)
                assert preset[table][field] == want, (search.preset, key)


@pytest.mark.parametrize(
    "plan, page",
    [
        ("studies/results/plan.toml", "docs/results.md"),
        ("studies/robustness/plan.toml", "docs/robustness.md"),
        ("studies/curves/plan.toml", "docs/robustness.md"),
    ],
)
def test_the_pages_generated_tables_are_the_committed_studies(plan: str, page: str) -> None:
    """Every generated block of the page is the table the committed studies and searches give today (a study
    rerun without `swarmsplit results --docs`, or a table edited by hand, fails here), and docs/results.md has a
    block for every table of its plan."""
    the_plan = res.load_plan(ROOT / plan)
    parts = res.parts(the_plan, (ROOT / plan).parent, ROOT)
    assert res.refresh_page(ROOT / page, parts, write=False, leave=res.other_plans_blocks(the_plan)) == []
    names = [b["name"] for b in res.BLOCK.finditer((ROOT / page).read_text())]
    assert "table" in names and all(f"curve {c.name}" in names for c in the_plan.curves)
    if page == "docs/results.md":
        assert sorted(names) == sorted(parts)


def test_a_page_s_blocks_take_the_tables_they_name(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    text = (
        "# A page\n\nprose\n<!-- swarmsplit results: table -->\n| old |\n<!-- /swarmsplit results -->\n\nmore\n"
        "<!-- swarmsplit results: search s -->\n| old s |\n\n| two |\n<!-- /swarmsplit results -->\nend\n"
    )
    page.write_text(text)
    parts = {"table": "| new |\n|---|", "search s": "| new s |", "failures": "| f |"}
    assert res.refresh_page(page, parts, write=False) == ["table", "search s"]
    assert page.read_text() == text  # write=False leaves it
    assert res.refresh_page(page, parts) == ["table", "search s"]
    assert page.read_text() == text.replace("| old |", "| new |\n|---|").replace("| old s |\n\n| two |", "| new s |")
    mtime = page.stat().st_mtime_ns
    assert res.refresh_page(page, parts) == []  # nothing changed: not rewritten
    assert page.stat().st_mtime_ns == mtime
    page.write_text(text.replace("search s", "search t"))
    with pytest.raises(ConfigError, match=r"page.md:9: no part 'search t' in the plan's results"):
        res.refresh_page(page, parts)
    page.write_text(text.replace("<!-- /swarmsplit results -->\nend", "end"))
    with pytest.raises(ConfigError, match=r"page.md:9: a block opened with no"):
        res.refresh_page(page, parts)
    page.write_text(text.replace("<!-- /swarmsplit results -->\n\nmore", "\nmore"))  # the first left open
    with pytest.raises(ConfigError, match=r"page.md:4: a block opened with no"):
        res.refresh_page(page, parts)
    with pytest.raises(ConfigError, match=r"cannot read it"):
        res.refresh_page(tmp_path / "none.md", parts)
    page.write_text(text + "<!-- swarmsplit results: curve loss -->\n| theirs |\n<!-- /swarmsplit results -->\n")
    assert res.refresh_page(page, parts, leave=lambda name: name.startswith("curve ")) == ["table", "search s"]
    assert "| theirs |" in page.read_text()  # another plan's block, left as it was
    with pytest.raises(ConfigError, match=r"no part 'curve loss'"):
        res.refresh_page(page, parts)


def test_an_ablation_joins_the_results_by_its_table(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "a/ablation.md").write_text(
        "# Ablation: x against y\n\nscenario paper; seeds 0-1\n\n| variant |\n|---|\n"
    )
    (tmp_path / "plan.toml").write_text(PLAN + '\n[[ablation]]\ndir = "a"\n')
    plan = res.load_plan(tmp_path / "plan.toml")
    assert res.parts(plan, tmp_path, tmp_path)["ablation a"] == "scenario paper; seeds 0-1\n\n| variant |\n|---|"
    (tmp_path / "plan.toml").write_text(PLAN + '\n[[ablation]]\ndir = "b"\n')
    with pytest.raises(ConfigError, match=r"ablation .*b: cannot read its ablation.md"):
        res.parts(res.load_plan(tmp_path / "plan.toml"), tmp_path, tmp_path)
    (tmp_path / "plan.toml").write_text(PLAN + '\n[[ablation]]\ndir = "a"\nseeds = 5\n')
    with pytest.raises(ConfigError, match=r"ablation\[0\]: a table with dir"):
        res.load_plan(tmp_path / "plan.toml")


def test_a_search_table_counts_trials_and_names_the_chosen_one(tmp_path: Path) -> None:
    (tmp_path / "s").mkdir()
    head = "trial,state,controller.pairing.c_star,splits,runs,splits:a,splits:b,score,mean_abs_omega_final\n"
    (tmp_path / "s/trials.csv").write_text(
        head + "0,complete,1.0,10,20,4,6,0.3,0.1\n1,pruned,2.0,0,4,0,0,,\n"
        "2,complete,0.5,14,20,7,7,0.45,0.1\n3,pruned,3.0,1,4,1,0,,\n"
    )
    search_toml = '\n[[search]]\ndir = "s"\ntrials = 10\npreset = "calibrated"\ntrial = {}\n'
    (tmp_path / "plan.toml").write_text(PLAN + search_toml.format(0))
    search = res.load_plan(tmp_path / "plan.toml").searches[0]
    text = res.search_table(search, tmp_path)
    assert "| | 4 | 2 | 2 | 10 |" in text
    assert "| best score so far | 0.300 | 0.300 | 0.450 | 0.450 |" in text
    assert "| best 1 | 2 | 14 / 20 (7 / 7) | 0.450 |" in text
    assert "| `calibrated` | 0 | 10 / 20 (4 / 6) | 0.300 |" in text
    assert res.plot_search(search, tmp_path / "f.png", tmp_path).stat().st_size > 0
    (tmp_path / "plan.toml").write_text(PLAN + search_toml.format(1))
    with pytest.raises(ConfigError, match=r"search s: trial 1 is not a complete trial"):
        res.search_table(res.load_plan(tmp_path / "plan.toml").searches[0], tmp_path)
    (tmp_path / "plan.toml").write_text(PLAN + '\n[[search]]\ndir = "s"\ntrials = "many"\n')
    with pytest.raises(ConfigError, match=r"search\[0\]\.trials: missing or not an integer"):
        res.load_plan(tmp_path / "plan.toml")
    (tmp_path / "plan.toml").write_text(PLAN + '\n[[search]]\ndir = "s"\ntrials = 10\npreset = "calibrated"\n')
    with pytest.raises(ConfigError, match=r"search\[0\]\.trial: missing or not an integer"):
        res.load_plan(tmp_path / "plan.toml")
    changed = 'changed = {"controller.pairing.c_star" = 0.7}\n'
    (tmp_path / "plan.toml").write_text(PLAN + search_toml.format(0) + changed)
    assert "| `calibrated` (c_star 0.7 by a later rule) | 0 |" in res.search_table(
        res.load_plan(tmp_path / "plan.toml").searches[0], tmp_path
    )
    (tmp_path / "plan.toml").write_text(PLAN + '\n[[search]]\ndir = "s"\ntrials = 10\n' + changed)
    with pytest.raises(ConfigError, match=r"search\[0\]\.changed: a table of the chosen trial's fields"):
        res.load_plan(tmp_path / "plan.toml")
    (tmp_path / "plan.toml").write_text(PLAN + '\n[[search]]\ndir = "s"\ntrials = 10\ntrail = 2\n')
    with pytest.raises(ConfigError, match=r"search\[0\]: unknown field 'trail'"):
        res.load_plan(tmp_path / "plan.toml")


def test_a_search_that_made_no_preset_reports_its_best_trials_and_names_none(tmp_path: Path) -> None:
    (tmp_path / "s").mkdir()
    head = "trial,state,controller.pairing.c_star,splits,runs,splits:a,splits:b,score,mean_abs_omega_final\n"
    (tmp_path / "s/trials.csv").write_text(
        head + "0,complete,1.0,10,20,4,6,0.3,0.1\n1,pruned,2.0,0,4,0,0,,\n2,complete,0.5,14,20,7,7,0.45,0.1\n"
    )
    (tmp_path / "plan.toml").write_text(PLAN + '\n[[search]]\ndir = "s"\ntrials = 10\n')
    search = res.load_plan(tmp_path / "plan.toml").searches[0]
    assert search.preset is None and search.trial is None
    text = res.search_table(search, tmp_path)
    assert "| best 1 | 2 | 14 / 20 (7 / 7) | 0.450 |" in text
    assert "| the base | 0 | 10 / 20 (4 / 6) | 0.300 |" in text  # what its best is measured against
    assert not any(line.startswith("| `") for line in text.splitlines())  # no row names a preset
    assert res.plot_search(search, tmp_path / "f.png", tmp_path).stat().st_size > 0


def test_a_curve_of_named_conditions_finds_each_by_its_label_even_one_that_reads_as_a_number(tmp_path: Path) -> None:
    (tmp_path / "plan.toml").write_text(
        'seeds = 2\nseed_start = 0\n[[curve]]\nname = "b"\ncontroller = "pairing"\nfactor = "condition"\n'
        'label = "bursts"\ngrid = {preset = ["robust"], scenario = ["paper"]}\n'
        '[curve.conditions."1 (independent)"]\n"channel.loss" = 0.2\n[curve.conditions."2"]\n"channel.loss" = 0.3\n'
    )
    plan = res.load_plan(tmp_path / "plan.toml")
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "aggregate.csv").write_text(
        "preset,scenario,condition,runs,splits,ci95_low,ci95_high,failures\n"
        "robust,paper,1 (independent),2,2,0.34,1.0,\nrobust,paper,2,2,1,0.09,0.91,1 one flock\n"
    )
    table = res.curve_table(plan.curves[0], tmp_path)
    assert "| 1 (independent) | 100%" in table and "| 2 | 50%" in table and "not run" not in table


def test_a_preset_run_again_in_a_clone_without_the_runs_keeps_the_other_presets_committed_rows(tmp_path: Path) -> None:
    import shutil

    from swarmsplit.tools.studies.sweep import row_cell

    plan_text = """
seeds = 2
seed_start = 500
rates_column = "t_on 40 s"

[[study]]
name = "p40"
controller = "pairing"
column = "t_on 40 s"
grid = {preset = ["paper", "announced"]}
fix = {"run.duration_s" = 30.0, "stimulus.t_on" = 3.0, "stimulus.t_off" = 9.0}
"""
    (tmp_path / "plan.toml").write_text(plan_text)
    plan = res.load_plan(tmp_path / "plan.toml")
    res.run_plan(plan, tmp_path / "out", jobs=1)
    study = tmp_path / "out" / "p40"
    clock = ("wall_s", "ticks_per_s")  # how fast a run went, the one thing a run made again does not repeat

    def table(name: str) -> list[dict]:
        return [{k: v for k, v in r.items() if k not in clock} for r in csv.DictReader((study / name).open())]

    made = {name: table(name) for name in ("results.csv", "aggregate.csv")}
    shutil.rmtree(study / "cells")  # what a clone has: the committed tables, none of the runs
    res.run_plan(plan, tmp_path / "out", jobs=1, presets=["announced"])
    again = [row_cell(r) for r in made["results.csv"] if r["preset"] == "announced"]
    assert sorted(p.name for p in (study / "cells").iterdir()) == sorted(again)  # only announced was run again
    assert {name: table(name) for name in made} == made  # paper's rows kept, announced's made the same
    assert {r["preset"] for r in made["results.csv"]} == {"paper", "announced"}
