"""`swarmsplit explain`'s parts: where a chain of leaders ends, the figure's window, and the API's record."""

from __future__ import annotations

import pytest

from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.options import _window
from swarmsplit.tools.review.explain import chain_end_of, chain_ends


def test_a_chain_of_leaders_ends_at_a_stimulated_robot_in_a_loop_or_at_no_leader():
    # 0 -> 3 -> 7 -> 0 loops; 5 -> 4, stimulated; 1 follows 0, into the loop; 2 follows no one; 4 ends its own chain
    partners = [3, 0, -1, 7, -1, 4, -1, 0]
    assert [chain_end_of(partners, {4}, i) for i in (0, 1, 2, 4, 5)] == ["a loop", "a loop", "no leader"] + [
        "a stimulated robot"
    ] * 2
    assert chain_ends(partners, [4]) == {"a loop": 4, "no leader": 2, "a stimulated robot": 2}


@pytest.mark.parametrize(
    ("value", "expected"), [("35,60", (35.0, 60.0)), ((0, 1.5), (0.0, 1.5)), (None, None), ([2, 3], (2.0, 3.0))]
)
def test_the_window_is_two_times_in_order(value, expected):
    assert _window(value, "--window") == expected


@pytest.mark.parametrize("value", ["60,35", "5", "a,b", (1, 2, 3), (-1, 2), (1, float("nan")), (True, 3), "3,3"])
def test_a_bad_window_is_refused_naming_the_flag(value):
    with pytest.raises(ConfigError, match="--window"):
        _window(value, "--window")


def test_the_api_explains_a_run_in_this_process(tmp_path):
    import swarmsplit

    e = swarmsplit.explain(
        preset="announced",
        seed=4,
        duration=30,
        set={"stimulus.t_on": 3, "stimulus.t_off": 9},
        out=tmp_path / "e",
        window=(2, 12),
    )
    assert isinstance(e, swarmsplit.Explanation) and e.out == tmp_path / "e" and e.figure.exists()
    assert e.summary.stimulated and e.lines[0].startswith(f"stimulated robots {e.summary.stimulated}")
    assert e.text.splitlines() == list(e.lines) and not e.warnings
    assert (tmp_path / "e" / "explain.md").read_text().startswith("# announced on paper, seed 4, 10 robots: ")
    assert swarmsplit.explain(preset="announced", out=tmp_path / "c", check=True) is None
    assert not (tmp_path / "c").exists()
    with pytest.raises(ConfigError, match="window"):
        swarmsplit.explain(window=(5, 1))


def test_a_run_made_again_is_named_with_the_fields_set_on_its_preset(tmp_path):
    import swarmsplit

    short = {"stimulus.t_on": 3, "stimulus.t_off": 9, "controller.pairing.sticky_s": 5}
    made = swarmsplit.run(preset="announced", seed=2, duration=30, set=short, transport="inproc", record=False,
                          out=tmp_path / "r")  # fmt: skip
    e = swarmsplit.explain(run=made.out)
    assert e is not None and e.out == made.out / "explain" and not e.warnings
    assert e.title == "announced (pairing.sticky_s=5) on paper, seed 2, 10 robots"
    assert e.summary.final_groups == made.summary.final_groups and e.summary.outcome == made.summary.outcome
    with pytest.raises(ConfigError, match="takes no seed"):
        swarmsplit.explain(run=made.out, seed=3)


def test_a_run_that_did_not_split_says_how_to_ask_why(capsys, tmp_path):
    from swarmsplit.tools.cli.run import print_summary
    from swarmsplit.world.summary import RunSummary

    for split, completed, hint in ((False, True, True), (True, True, False), (False, False, False)):
        s = RunSummary(completed=completed, split=split, outcome="split" if split else "one flock", ticks=10)
        print_summary(s, tmp_path / "r")
        said = capsys.readouterr().out
        assert (f"why: swarmsplit explain {tmp_path / 'r'}" in said) is hint, said


def test_a_study_is_explained_a_row_per_run_that_did_not_split(tmp_path):
    import swarmsplit

    short = {"run.duration_s": 30, "stimulus.t_on": 3, "stimulus.t_off": 9}
    sw = swarmsplit.sweep(out=tmp_path / "s", grid={"preset": ["announced", "paper"]}, fix=short, seeds=2, jobs=1)
    runs = sw.runs
    failed = int((~runs["split"].astype(bool)).sum())
    assert failed >= 2  # the paper's literal preset splits none
    e = swarmsplit.explain(run=tmp_path / "s")
    assert isinstance(e, swarmsplit.StudyExplanation) and e.out == tmp_path / "s" / "explain"
    assert len(e.table) == failed and set(e.table["made_again"]) == {"same"}
    assert {"run", "preset", "seed", "outcome", "no_leader_at_t_off", "groups_at_end"} <= set(e.table.columns)
    assert (e.out / "table.csv").exists() and f"{failed} of its 4 runs made again" in (e.out / "table.md").read_text()
    every = swarmsplit.explain(run=tmp_path / "s", all_runs=True, out=tmp_path / "all", jobs=2)
    assert len(every.table) == 4 and every.table["run"].tolist() == sorted(every.table["run"])  # the cells' order
    assert (
        every.table.set_index("run")
        .loc[e.table["run"]]
        .drop(columns="made_again")
        .equals(e.table.set_index("run").drop(columns="made_again"))
    )  # one job or two: the same rows
    with pytest.raises(ConfigError, match="a study's table has no figure"):
        swarmsplit.explain(run=tmp_path / "s", window=(1, 2))
    with pytest.raises(ConfigError, match="is for a study's directory"):
        swarmsplit.explain(all_runs=True)
    with pytest.raises(ConfigError, match=r"jobs \(--jobs\) is for a study's directory"):
        swarmsplit.explain(jobs=2)


def test_a_committed_study_without_its_runs_is_explained_from_its_sweep_json_and_results_csv(tmp_path):
    import shutil

    import swarmsplit

    short = {"run.duration_s": 30, "stimulus.t_on": 3, "stimulus.t_off": 9}
    grid = {"preset": ["announced"], "channel.loss": [0.0, 0.3]}
    swarmsplit.sweep(out=tmp_path / "s", grid=grid, fix=short, seeds=2, jobs=1)
    kept = swarmsplit.explain(run=tmp_path / "s", all_runs=True, out=tmp_path / "kept", jobs=1)
    one = kept.table["run"][0]
    drawn = swarmsplit.explain(run=tmp_path / "s" / "cells" / one, out=tmp_path / "one-kept")
    # what a study commits: its tables and sweep.json, not its runs
    committed = tmp_path / "committed"
    committed.mkdir()
    for name in ("sweep.json", "results.csv", "aggregate.csv"):
        shutil.copy(tmp_path / "s" / name, committed / name)
    again = swarmsplit.explain(run=committed, all_runs=True, out=tmp_path / "again", jobs=2)
    assert again.table.equals(kept.table)  # the same runs, the same rows, in the cells' order
    assert set(again.table["made_again"]) == {"same"} and not again.warnings  # made at this code
    counted = again.by_combination.set_index("channel.loss")
    assert counted["runs"].tolist() == [2, 2] and (again.out / "by_combination.csv").exists()
    assert "![when the stimulated robots' groups parted](parted.png)" in again.markdown
    assert (again.out / "parted.png").stat().st_size > 0 and set(again.table["t_off_s"]) == {9.0}
    for loss, rows in again.table.groupby("channel.loss"):  # each combination's counts, from its rows
        assert counted.loc[loss, "one_group_at_t_off"] == sum("+" not in str(g) for g in rows["groups_at_t_off"])
        assert counted.loc[loss, "a_robot_alone_at_end"] == sum(bool(a) for a in rows["alone_at_end"])
        assert counted.loc[loss, "outcomes"].count(" ") >= 1  # "2 split", "1 split, 1 one flock", ...
    redrawn = swarmsplit.explain(run=committed / "cells" / one)
    assert redrawn.out == committed / "explain" / one and not (committed / "cells").exists()
    assert redrawn.lines == drawn.lines and redrawn.title == drawn.title
    assert redrawn.summary.final_groups == drawn.summary.final_groups and not redrawn.warnings

    lossy = swarmsplit.explain(run=committed, all_runs=True, where={"channel.loss": 0.3}, out=tmp_path / "w")
    assert lossy.table["channel.loss"].tolist() == [0.3, 0.3]
    assert lossy.table.equals(kept.table[kept.table["channel.loss"] == 0.3].reset_index(drop=True))
    assert "2 of its 2 runs with channel.loss=0.3 made again" in lossy.markdown
    with pytest.raises(ConfigError, match=r"--where nope: no such column \(its runs have: channel.loss, outcome"):
        swarmsplit.explain(run=committed, where={"nope": 1})
    with pytest.raises(ConfigError, match=r"--where channel.loss=0.5: no run has it \(channel.loss is 0.0, 0.3\)"):
        swarmsplit.explain(run=committed, where={"channel.loss": 0.5})
    with pytest.raises(ConfigError, match=r"is no cell of its sweep\.json"):
        swarmsplit.explain(run=committed / "cells" / "0123456789-s7")

    # a row its sweep.json does not make, and a study with neither runs nor rows, are refused by name
    rows = (committed / "results.csv").read_text().splitlines()
    (committed / "results.csv").write_text("\n".join([rows[0], rows[1].replace(rows[1].split(",")[3], "ffffffffff")]))
    with pytest.raises(ConfigError, match=r"results\.csv.s row of combo_id ffffffffff, seed .* is no cell"):
        swarmsplit.explain(run=committed)
    (committed / "results.csv").unlink()
    with pytest.raises(ConfigError, match=r"neither cells/ nor results\.csv"):
        swarmsplit.explain(run=committed)
